"""Small run folders for the report tests, made by cheap real runs of the CLI (shared across test files).

One study (tests/small_study.py, torque limit 3 N m at the output so that FFR-RR breaks it) run as
``fbl simulate``, ``fbl modes``, ``fbl sweep`` over three patterns and ``fbl control`` over one short
step; the simulate folder gets an animation made by matplotlib's ``to_jshtml``, the format
`fbl animate` writes. Built once per test session under pytest's base temporary folder.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from click.testing import CliRunner

from fbl_cli.cli.main import main
from small_study import small_study_dict

PATTERNS = ("FFR-RR", "RRR-RR", "FRF-RR")


def report_study_dict() -> dict:
    data = small_study_dict()
    data["name"] = "small"
    data["motor"].update({"torque_limit": 3.0, "torque_limit_at": "output"})
    data["control"] = {"steps": [{"at": 0.0, "target": 0.3}], "duration": 0.3,
                       "controllers": [{"name": "pd_actuator", "type": "pd", "feedback": "actuator"},
                                       {"name": "designed", "type": "designed"}]}
    return data


def _run(*args) -> str:
    res = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res.stdout


def write_animation(path: Path) -> None:
    """A three-frame animation as matplotlib writes it (to_jshtml), standing in for `fbl animate`."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    fig, ax = plt.subplots(figsize=(3, 2))
    line, = ax.plot([0.0, 1.0], [0.0, 0.0])
    anim = FuncAnimation(fig, lambda k: line.set_ydata([0.0, 0.5 * k]), frames=3)
    path.write_text(anim.to_jshtml(fps=5), encoding="utf-8")
    plt.close(fig)


def make_runs(base: Path) -> tuple[Path, Path]:
    """(study file, results folder) with simulate, modes, sweep and control folders; reused if complete.

    What `fbl sweep` printed is kept in ``base/sweep.out``.
    """
    study, results = base / "small.yaml", base / "results" / "small"
    done = base / "complete"
    if done.is_file():
        return study, results
    base.mkdir(parents=True, exist_ok=True)
    study.write_text(yaml.safe_dump(report_study_dict(), sort_keys=False), encoding="utf-8")
    _run("simulate", study, "-o", results / "FFR-RR" / "simulate", "-q")
    _run("modes", study, "-o", results / "FFR-RR" / "modes", "-n", 4)
    printed = _run("sweep", study, "--patterns", ",".join(PATTERNS), "-j", 1, "-o", results / "sweep")
    (base / "sweep.out").write_text(printed, encoding="utf-8")
    _run("control", study, "-o", results / "FFR-RR" / "control", "-q")
    write_animation(results / "FFR-RR" / "simulate" / "FFR-RR_animation.html")
    done.write_text("ok\n")
    return study, results
