"""Property: any broken study is refused in one line or computed honestly, never a traceback.

Random mutations of every study in studies/ (wrong types, signs, non-finite and huge numbers, missing
and extra fields, duplicate keys, broken YAML) go through `fbl validate`, and for the generic
studies through `fbl simulate` too. Whatever the mutation: no traceback; exit 0, 1 or 2; a refusal
or failure is one error line; exit 0 never comes with an empty or non-finite result; exit 2 never
writes into the output folder. The studies are made cheap first (LPM 2 per link, moves and holds
of at most 0.05 s) so a hundred-odd runs take well under a minute.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fbl_cli.cli.main import main

STUDIES = sorted((Path(__file__).resolve().parents[1] / "studies").glob("*.yaml"))


def _cheap(data: dict) -> dict:
    """The study with LPM 2 per link and moves and holds of at most 0.05 s (same targets)."""
    data = copy.deepcopy(data)
    for link in (data.get("links") or {}).values():
        link["lpm_units"] = 2
    for segment in data["reference"]["segments"]:
        if segment.get("profile") != "step":
            segment["duration"] = min(segment["duration"], 0.05)
        segment["hold"] = min(segment.get("hold", 0.0), 0.05)
    return data


BASES = {p.stem: _cheap(yaml.safe_load(p.read_text(encoding="utf-8"))) for p in STUDIES}
VALUES = ["abc", "", [], {}, None, True, 0, -1, 1e30, -1e30, 1e-300, 10 ** 12, 3.7, [1, 2, 3],
          math.inf, -math.inf, math.nan]


def _paths(node, prefix=()):
    """Every path to a value in a nested mapping/list, the root excluded."""
    if prefix:
        yield prefix
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield from _paths(value, prefix + (key,))


@st.composite
def field_mutants(draw, data: dict) -> str:
    """One or two changes of a field: a value of another type or sign, non-finite, huge, deleted, or an extra key."""
    data = copy.deepcopy(data)
    for _ in range(draw(st.integers(1, 2))):
        paths = list(_paths(data))
        path = paths[draw(st.integers(0, len(paths) - 1))]
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        key, old = path[-1], parent[path[-1]]
        action = draw(st.sampled_from(["value", "value", "negate", "scale", "delete", "extra"]))
        number = isinstance(old, (int, float)) and not isinstance(old, bool)
        if action == "value" or (action in ("negate", "scale") and not number):
            parent[key] = draw(st.sampled_from(VALUES))
        elif action == "negate":
            parent[key] = -old
        elif action == "scale":
            parent[key] = old * draw(st.sampled_from([1e6, 1e-6]))
        elif action == "delete":
            del parent[key]
        elif isinstance(old, dict):
            old["bogus_field"] = 1
        elif isinstance(old, list):
            old.append(copy.deepcopy(old[0]) if old else 1)
        elif isinstance(parent, dict):
            parent["bogus_field"] = 1
        else:
            parent.append(copy.deepcopy(old))
    return yaml.safe_dump(data, sort_keys=False)


@st.composite
def text_mutants(draw, data: dict) -> str:
    """The study's YAML with a line repeated (duplicate key), an unclosed bracket, a tab, or a line cut short."""
    lines = yaml.safe_dump(data, sort_keys=False).splitlines()
    k = draw(st.integers(0, len(lines) - 1))
    action = draw(st.sampled_from(["duplicate", "bracket", "tab", "cut"]))
    if action == "duplicate":
        lines.insert(k, lines[k])
    elif action == "bracket":
        lines[k] += " ["
    elif action == "tab":
        lines[k] = "\t" + lines[k]
    else:
        lines[k] = lines[k][: len(lines[k]) // 2]
    return "\n".join(lines) + "\n"


@st.composite
def mutants(draw) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(BASES)))
    strategy = text_mutants if draw(st.integers(0, 4)) == 0 else field_mutants
    return name, draw(strategy(BASES[name]))


def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def _check(result, command: str, out: Path | None) -> None:
    err = result.stderr
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in err + result.stdout, err
    assert result.exit_code in (0, 1, 2), (result.exit_code, err)
    if result.exit_code:
        errors = [ln for ln in err.splitlines() if ln.lower().startswith("error")]
        assert len(errors) == 1, err
    if result.exit_code == 2 and out is not None:
        assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())
    if result.exit_code == 0:
        shown = [ln for ln in result.stdout.splitlines() if "not judged" not in ln]  # a hold too short: nan, named
        assert not any(re.search(r"\b(nan|inf)\b", ln) for ln in shown), result.stdout
        if command == "validate":
            assert ": valid" in result.stdout
        else:
            frame = pd.read_csv(out / "timeseries.csv")
            assert len(frame) >= 2 and np.isfinite(frame.to_numpy(float)).all()
            assert json.loads((out / "metrics.json").read_text())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutants())
def test_mutated_studies_are_refused_in_one_line_or_computed(mutant):
    name, text = mutant
    runner = _runner()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.yaml"
        path.write_text(text, encoding="utf-8")
        _check(runner.invoke(main, ["validate", str(path)]), "validate", None)
        if "links" not in BASES[name]:  # generic studies are cheap to simulate
            out = Path(tmp) / "out"
            _check(runner.invoke(main, ["simulate", str(path), "-q", "-o", str(out)]), "simulate", out)
