"""docs/regenerate.py and the README's control table it writes (fbl_cli.output.readme), checked cheaply: the
table rendered from a stored control_summary.csv of a thesis run (tests/reference/control_summary_thesis.csv,
a `fbl control studies/thesis.yaml` of 2026-12-20), the script run on it into a temporary copy, and the
README's table against docs/control_summary.csv, the summary it was made from."""

from __future__ import annotations

import importlib.util
import math
import shutil
from pathlib import Path

import pandas as pd
import pytest

from fbl_cli.output import readme

ROOT = Path(__file__).resolve().parent.parent
STORED = ROOT / "tests" / "reference" / "control_summary_thesis.csv"


def _script():
    spec = importlib.util.spec_from_file_location("regenerate", ROOT / "docs" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _cells(table: str) -> dict[str, list[str]]:
    """controller -> its cells, from the Markdown table."""
    rows = [line.strip("|").split(" | ") for line in table.splitlines() if line.startswith("| ")][1:]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


def test_the_table_says_what_the_summary_holds():
    summary = pd.read_csv(STORED)
    cells = _cells(readme.control_table(summary))
    assert list(cells) == list(summary["controller"]) + ["thesis"]
    for _, r in summary.iterrows():
        row = cells[r["controller"]]
        assert row[0].split(":")[0].split(" at ")[0] == r["status"]
        assert row[4] == f"{r['peak_applied_torque [N m]']:.2g}"
        assert row[6] == ("**yes**" if r["meets_thesis_targets [-]"] else "no")
        if r["step1_risen [-]"] and r["step2_risen [-]"]:
            assert row[1] == f"{r['step1_rise_time [s]']:.2g} / {r['step2_rise_time [s]']:.2g}"
    assert cells["designed"] == ["ok", "0.076 / 0.083", "0.17 / 0.16", "0.0 / 0.2", "1.9",
                                 "yes (theta2 0.0038 rad, 0.0046 rad off the branch)", "no"]  # vibration: 0.072 s
    assert cells["pd_actuator"][:4] == ["degraded: step 2 not settled; branch lost", "0.026 / 0.021",
                                        "0.33 / not settled", "50 / 46"]
    assert cells["pd_actuator"][5].startswith("no (theta2 -0.83 rad")
    assert cells["pd_coupler"][0] == "failed at t = 1.133 s: the closed loop ran away"
    assert cells["pd_coupler"][3] == "53 / n/a" and cells["pd_coupler"][5] == "-"  # no overshoot of a runaway
    literal = summary.set_index("controller").loc["pd_lqr_literal"]
    assert math.isnan(literal["step1_overshoot [%]"])  # never risen: no overshoot (issue 16 item 7)
    assert cells["pd_lqr_literal"][1:4] == ["never reaches 90 % (0.65 / 0.7 rad short)", "not settled", "n/a"]
    assert cells["thesis"][1:4] == ["0.1", "0.2", "at most 2"]


def test_the_block_between_the_markers_is_replaced_and_nothing_else():
    text = f"intro\n{readme.CONTROL_START}\nold | table\n{readme.CONTROL_END}\nafter\n"
    new = readme.replace_block(text, "| new |")
    assert new == f"intro\n{readme.CONTROL_START}\n\n| new |\n\n{readme.CONTROL_END}\nafter\n"
    assert readme.block_of(new) == "| new |" and readme.replace_block(new, "| new |") == new
    for bad in ("no markers", f"{readme.CONTROL_END}\n{readme.CONTROL_START}", text + readme.CONTROL_START):
        with pytest.raises(ValueError):
            readme.replace_block(bad, "x")


def test_the_script_writes_a_copy_and_checks_it(tmp_path, capsys):
    """The script on a stored run (no rerun, no screenshot) into a copy of README.md: the table is the
    summary's, the rest of the README untouched; --check passes on it and fails once the table is edited."""
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(STORED, run / "control_summary.csv")
    copy = tmp_path / "checkout"
    copy.mkdir()
    shutil.copyfile(ROOT / "README.md", copy / "README.md")
    script = _script()
    assert script.main(["--root", str(copy), "--run", str(run), "--no-screenshot"]) == 0
    before, after = (ROOT / "README.md").read_text(encoding="utf-8"), (copy / "README.md").read_text(encoding="utf-8")
    assert readme.block_of(after) == readme.control_table(pd.read_csv(STORED))
    assert before.split(readme.CONTROL_START)[0] == after.split(readme.CONTROL_START)[0]
    assert before.split(readme.CONTROL_END)[1] == after.split(readme.CONTROL_END)[1]
    assert (copy / "docs" / "control_summary.csv").read_bytes() == STORED.read_bytes()
    assert script.main(["--root", str(copy), "--run", str(run), "--check"]) == 0
    (copy / "README.md").write_text(after.replace("| 1.9 |", "| 2.0 |"), encoding="utf-8")
    assert script.main(["--root", str(copy), "--run", str(run), "--check"]) == 1
    assert "-| designed" in capsys.readouterr().out


def test_the_readme_table_is_the_stored_run_s():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.block_of(text)  # the markers are there, once each
    assert block.splitlines()[-1].startswith("| thesis |")
    if readme.GENERATED not in block:
        pytest.skip("README's control table not generated yet: run `python docs/regenerate.py`")
    assert block == readme.control_table(pd.read_csv(ROOT / "docs" / "control_summary.csv"))


def test_the_readme_performance_section_is_benchmarks_results(tmp_path, capsys):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.block_of(text, readme.PERFORMANCE_START, readme.PERFORMANCE_END)  # the markers, once each
    results = (ROOT / "benchmarks" / "results.md").read_text(encoding="utf-8")
    assert block == readme.performance_block(results)
    copy = tmp_path / "copy"  # the script writes it, and --check tells a difference
    (copy / "benchmarks").mkdir(parents=True)
    (copy / "benchmarks" / "results.md").write_text(results.replace("| `fbl --version` |", "| `fbl -V` |"))
    (copy / "README.md").write_text(text, encoding="utf-8")
    script = _script()
    assert script.main(["--root", str(copy), "--performance", "--check"]) == 1
    assert "+| `fbl -V` |" in capsys.readouterr().out
    assert script.main(["--root", str(copy), "--performance"]) == 0
    assert script.main(["--root", str(copy), "--performance", "--check"]) == 0
