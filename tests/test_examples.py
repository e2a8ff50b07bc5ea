"""examples/: each script runs as a user would (its own process, from another folder) and writes what it says."""

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
WRITES = {"simulate": ["timeseries.csv"], "modes": ["modes.csv"], "sweep": ["sweep.csv"],
          "control": ["control_summary.csv"], "report": ["report.html", "report.md", "modes/modes.csv"]}


@pytest.mark.parametrize("name", sorted(WRITES))
def test_example_runs_and_writes_its_files(name, tmp_path):
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, str(ROOT / "examples" / f"{name}.py"), str(out)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""  # no library warning on a plain run
    for file in WRITES[name]:
        assert (out / file).is_file() and (out / file).stat().st_size > 0, file
    assert f"wrote {out}" in run.stdout
    if name == "sweep":  # a row per asked pattern, each ok; FFR-RR's peak torque as the README gives it
        table = pd.read_csv(out / "sweep.csv").set_index("pattern")
        assert list(table.index) == ["RRR-RR", "FFR-RR", "FFF-FF"] and (table["status"] == "ok").all()
        assert table.loc["FFR-RR", "peak_torque [N m]"] == pytest.approx(0.890, abs=0.001)
    if name == "control":
        summary = pd.read_csv(out / "control_summary.csv")
        # runs ok and meets the thesis's targets, vibration timed from the step included (issue 14 items 5, 6)
        assert list(summary["controller"]) == ["designed"] and summary["status"][0] == "ok"
        assert bool(summary["meets_thesis_targets [-]"][0])


def test_examples_are_all_tested():
    assert sorted(p.stem for p in (ROOT / "examples").glob("*.py")) == sorted(WRITES)
