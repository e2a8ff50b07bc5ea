"""The committed field reference (docs/study_fields.md) is the one the schema generates, and it is complete."""

from __future__ import annotations

import re
from pathlib import Path

from fbl_cli.output import schema_doc
from fbl_cli.schema import Link, Study

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "study_fields.md"


def _section(text: str, model: str) -> list[list[str]]:
    """The table rows of one model's section as lists of cells."""
    body = text.split(f"\n## {model}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in body.splitlines() if line.startswith("| `")]
    return [[c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]] for row in rows]


def test_committed_reference_equals_the_generated_one():
    committed = COMMITTED.read_text(encoding="utf-8")
    assert committed == schema_doc.generate(), "docs/study_fields.md is stale: run python -m fbl_cli.schema_doc"
    assert schema_doc.main(["--check", "--out", str(COMMITTED)]) == 0


def test_every_model_reachable_from_study_has_every_field_listed():
    text = schema_doc.generate()
    models = schema_doc.collect(Study)
    assert Link in models and models[Link] == ["links.a", "links.b", "links.c", "links.r", "links.r1"]
    for model in models:
        names = [row[0].strip("`") for row in _section(text, model.__name__)]
        assert names == [f.alias or n for n, f in model.model_fields.items()], model.__name__


def test_units_defaults_and_bounds_come_from_the_fields():
    rows = {r[0].strip("`"): r for r in _section(schema_doc.generate(), "Link")}
    field, kind, default, allowed, unit, text = rows["length"]
    assert (kind, default, allowed, unit) == ("number", "required", "> 0", "m")
    assert text == "Pin-to-pin chord length"
    assert rows["youngs_modulus"][2:5] == ["`70000000000.0`", "> 0", "Pa"]
    assert rows["centre_line"][1] == '`"straight"` \\| `"arc"`'
    assert rows["rigid"][1] == "[RigidVariant](#rigidvariant) or null"


def test_check_fails_on_a_stale_file(tmp_path, capsys):
    stale = tmp_path / "fields.md"
    stale.write_text(schema_doc.generate().replace("Pin-to-pin chord length", "old words"), encoding="utf-8")
    assert schema_doc.main(["--check", "--out", str(stale)]) == 1
    assert "out of date" in capsys.readouterr().err
    assert schema_doc.main(["--out", str(stale)]) == 0
    assert schema_doc.main(["--check", "--out", str(stale)]) == 0
