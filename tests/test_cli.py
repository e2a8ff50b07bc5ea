"""The ``fbl`` command line, end to end through click's CliRunner: exit codes, messages and files.

Every simulation uses a small study derived from studies/thesis.yaml (4 LPM units per link,
one 0.1 s quintic move with a 0.05 s hold, 1 ms step) so the whole file runs in seconds.
"""

from __future__ import annotations

import copy
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from small_study import small_study_dict
from click.testing import CliRunner

from fbl_cli.cli.common import EXIT_BAD_INPUT, EXIT_FAILED
from fbl_cli.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "studies" / "thesis.yaml"
SIMULATE_FILES = ("timeseries.csv", "coordinates.npz", "metrics.json", "torque.png", "torque.svg", "deflection.png",
                  "deflection.svg")


# ---------------------------------------------------------------------------------------- helpers


def _runner() -> CliRunner:
    """A runner keeping stderr apart from stdout (click < 8.2 needs mix_stderr=False; later always)."""
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def _stderr(result) -> str:
    try:
        return result.stderr
    except ValueError:  # stderr mixed into output (old click without mix_stderr)
        return result.output


def invoke(*args: str):
    return _runner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def write_study(folder: Path, data: dict, name: str = "study.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.fixture()
def small(tmp_path) -> Path:
    return write_study(tmp_path / "studies", small_study_dict())


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """One `fbl simulate SMALL -o OUT -q` run shared by the output checks."""
    base = tmp_path_factory.mktemp("simulated")
    study = write_study(base, small_study_dict())
    out = base / "out"
    result = invoke("simulate", study, "-o", out, "-q", "--svg")  # with the SVG figures too
    return study, out, result


def header(csv_path: Path) -> list[str]:
    return csv_path.read_text(encoding="utf-8").splitlines()[0].split(",")


def assert_one_line_error(result, *needles: str) -> str:
    """Exit code 2, exactly one error line on stderr, naming every needle; returns that line."""
    err = _stderr(result)
    assert result.exit_code == EXIT_BAD_INPUT, (result.exit_code, result.stdout, err)
    error_lines = [ln for ln in err.splitlines() if ln.lower().startswith("error")]
    assert len(error_lines) == 1, err
    line = error_lines[0]
    for needle in needles:
        assert needle in line, (needle, line)
    assert "Traceback" not in err
    return line


# ------------------------------------------------------------------------------------------- help


@pytest.mark.parametrize("args, expected", [
    ([], ["validate", "simulate", "modes", "--help", "--version", "--debug"]),
    (["validate"], ["STUDY", "--pattern"]),
    (["simulate"], ["STUDY", "--pattern", "--out", "--quiet"]),
    (["modes"], ["STUDY", "--pattern", "--angle", "--count", "--out"]),
])
def test_help(args, expected):
    for flag in ("--help", "-h"):
        result = invoke(*args, flag)
        assert result.exit_code == 0, result.stdout
        for word in expected:
            assert word in result.stdout, word


def test_version():
    result = invoke("--version")
    assert result.exit_code == 0
    assert result.stdout.startswith("fbl")


def test_no_command_shows_usage():
    result = _runner().invoke(main, [])
    assert result.exit_code == 2  # no command is a usage error, as for any command line missing a part
    assert "Usage" in result.stdout + _stderr(result)


# --------------------------------------------------------------------------------------- validate


def test_validate_thesis(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = invoke("validate", THESIS)
    assert result.exit_code == 0, _stderr(result)
    out = result.stdout
    assert "valid" in out
    assert "pattern FFR-RR" in out
    for name in ("a", "b", "c", "r", "r1"):
        assert re.search(rf"link {name}\s*:", out), name
    assert re.search(r"^bodies \d+, coordinates \d+, constraints \d+", out, re.M)
    freq = re.search(r"^first natural frequencies at q = 0 rad \(motor held\): (.+) Hz$", out, re.M)
    assert freq, out
    values = [float(v) for v in freq.group(1).split(",")]
    assert len(values) == 3 and values == sorted(values) and values[0] > 100  # the link modes, none clipped to 0
    # the toggle held: the mechanism mode is a real pole pair, one growing (tests/test_analysis.py)
    assert re.search(r"^stability at q = 0 rad \(motor held\): UNSTABLE: 1 pole with a positive real part: "
                     r"\+8\.6\d* 1/s$", out, re.M), out
    assert list(tmp_path.iterdir()) == []  # validate writes nothing


def test_validate_pattern_option_changes_bodies(small):
    rigid = invoke("validate", small, "-p", "RRR-RR")
    flex = invoke("validate", small, "-p", "fff-ff-")
    assert rigid.exit_code == 0 and flex.exit_code == 0
    assert "pattern RRR-RR" in rigid.stdout and "pattern FFF-FF" in flex.stdout
    n = [int(re.search(r"^bodies (\d+)", r.stdout, re.M).group(1)) for r in (rigid, flex)]
    assert n[0] < n[1]
    # rigid at the toggle: its one mode is an unstable real pair, so no frequency to print, and it says so
    assert "(motor held): none (no oscillatory mode: every pole is real)" in rigid.stdout
    assert "(motor held): UNSTABLE: 1 pole" in rigid.stdout


# --------------------------------------------------------------------------------------- simulate


def test_simulate_writes_all_files(simulated):
    _, out, result = simulated
    assert result.exit_code == 0, _stderr(result)
    assert sorted(p.name for p in out.iterdir()) == sorted(SIMULATE_FILES)  # no stray temporary files
    for name in SIMULATE_FILES:
        assert (out / name).stat().st_size > 0, name
    assert (out / "torque.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (out / "torque.svg").read_bytes()[:2000]
    assert "peak driving torque" in result.stdout


def test_simulate_csv_header(simulated):
    _, out, _ = simulated
    cols = header(out / "timeseries.csv")
    assert cols[0] == "time [s]"
    assert "driving_torque [N m]" in cols
    assert "motor_angle_reference [rad]" in cols
    for col in cols:
        assert re.fullmatch(r"[A-Za-z0-9_]+ \[[^\[\]]+\]", col), col
    assert len(cols) == len(set(cols))
    rows = (out / "timeseries.csv").read_text(encoding="utf-8").splitlines()[1:]
    assert len(rows) == 151  # 0 .. 0.15 s at 1 ms
    last = dict(zip(cols, map(float, rows[-1].split(","))))
    assert last["time [s]"] == pytest.approx(0.15)
    assert last["motor_angle_reference [rad]"] == pytest.approx(0.3)
    assert last["motor_angle [rad]"] == pytest.approx(0.3, abs=1e-6)


def test_simulate_metrics_json(simulated):
    _, out, _ = simulated
    data = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert data["pattern"] == "FFR-RR"
    metrics = data["metrics"]
    peak = [v for k, v in metrics.items() if k.startswith("peak_torque")]
    assert len(peak) == 1 and peak[0] > 0
    # pattern FFR-RR: a and b are flexible, c, r, r1 rigid
    assert any(k.startswith("peak_deflection_a") for k in metrics)
    assert any(k.startswith("peak_deflection_b") for k in metrics)
    assert not any(k.startswith(("peak_deflection_c", "peak_deflection_r")) for k in metrics)
    assert data["solver"]["steps"] == 150


def test_simulate_is_reproducible(simulated, tmp_path):
    study, out, _ = simulated
    again = tmp_path / "again"
    result = invoke("simulate", study, "-o", again, "-q")
    assert result.exit_code == 0, _stderr(result)
    assert (again / "timeseries.csv").read_bytes() == (out / "timeseries.csv").read_bytes()
    assert (json.loads((again / "metrics.json").read_text())["metrics"]
            == json.loads((out / "metrics.json").read_text())["metrics"])


def test_simulate_default_output_folder(small, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = invoke("simulate", small, "-q", "-p", "RRR-RR")
    assert result.exit_code == 0, _stderr(result)
    folder = tmp_path / "results" / "thesis" / "RRR-RR" / "simulate"
    names = {p.name for p in folder.iterdir()}
    assert {"timeseries.csv", "metrics.json", "torque.png"} <= names
    assert names <= set(SIMULATE_FILES) and not any(n.endswith(".svg") for n in names)  # PNG only without --svg


@pytest.mark.parametrize("given, expected", [("RRR-RR", "RRR-RR"), ("ffr-rr-", "FFR-RR")])
def test_simulate_pattern_option(small, tmp_path, given, expected):
    out = tmp_path / "out"
    result = invoke("simulate", small, "-p", given, "-o", out, "-q")
    assert result.exit_code == 0, _stderr(result)
    assert json.loads((out / "metrics.json").read_text())["pattern"] == expected
    assert f"pattern {expected}" in result.stdout
    cols = header(out / "timeseries.csv")
    has_deflection = any("deflection" in c for c in cols)
    assert has_deflection == ("F" in expected)


def test_simulate_progress_bar_goes_to_stderr(small, tmp_path):
    out = tmp_path / "out"
    result = invoke("simulate", small, "-p", "RRR-RR", "-o", out)
    assert result.exit_code == 0
    assert "simulating RRR-RR" in _stderr(result)
    assert "simulating" not in result.stdout


# ------------------------------------------------------------------------------------------ modes


def test_modes(small, tmp_path):
    out = tmp_path / "modes"
    result = invoke("modes", small, "-a", "0.5", "-n", "3", "-o", out)
    assert result.exit_code == 0, _stderr(result)
    assert (out / "mode_shapes.png").stat().st_size > 0
    lines = (out / "modes.csv").read_text(encoding="utf-8").splitlines()
    assert len(lines) == 1 + 3
    cols = lines[0].split(",")
    assert {"kind", "natural_frequency [Hz]", "damped_frequency [Hz]", "damping_ratio [-]",
            "growth_rate [1/s]", "unstable"} <= set(cols)
    rows = [dict(zip(cols, ln.split(","))) for ln in lines[1:]]
    natural = [float(r["natural_frequency [Hz]"]) for r in rows]
    assert natural == sorted(natural) and natural[0] > 0  # away from the toggle: no neutral mode
    assert all(float(r["damped_frequency [Hz]"]) <= float(r["natural_frequency [Hz]"]) for r in rows)
    assert "nan" not in "".join(lines).lower()
    assert "q = 0.5 rad" in result.stdout
    assert re.search(r"^  stable \(no pole with a real part above", result.stdout, re.M)  # held there: stable
    assert sorted(p.name for p in out.iterdir()) == ["mode_shapes.npz", "mode_shapes.png", "modes.csv", "modes.json"]


def test_modes_count_out_of_range(small, tmp_path):
    out = tmp_path / "modes"
    result = invoke("modes", small, "-n", "0", "-o", out)
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--count" in _stderr(result)
    assert not out.exists()


# -------------------------------------------------------------------------------------- bad input


def _bad(kind: str, folder: Path) -> Path:
    """A study file with one defect."""
    data = small_study_dict()
    if kind == "pattern":
        data["pattern"] = "FFX-RR"
    elif kind == "negative_length":
        data["links"]["a"]["length"] = -0.2
    elif kind == "unknown_key":
        data["links"]["a"]["colour"] = "red"
    elif kind == "unknown_top_key":
        data["bogus_setting"] = 1
    elif kind == "missing_reference":
        del data["reference"]
    elif kind == "geometry":
        data["links"]["a"]["length"] = 0.05
    elif kind == "coarse_step":  # one step longer than the whole 0.1 s move
        data["integrator"]["step"] = 5.0
    elif kind == "yaml_tag":
        path = write_study(folder, data)
        with path.open("a", encoding="utf-8") as fh:
            fh.write('\nexploit: !!python/object/apply:os.system ["echo hi"]\n')
        return path
    elif kind == "nonexistent":
        return folder / "no_such_study.yaml"
    else:  # pragma: no cover
        raise AssertionError(kind)
    return write_study(folder, data)


BAD_CASES = {
    "pattern": ["pattern", "FFX-RR"],
    "negative_length": ["links.a.length"],
    "unknown_key": ["links.a.colour"],
    "unknown_top_key": ["bogus_setting"],
    "missing_reference": ["reference"],
    "geometry": ["geometry"],
    "coarse_step": ["integrator.step", "cannot resolve the reference motion"],
    "yaml_tag": ["python/object/apply:os.system"],
    "nonexistent": ["no_such_study.yaml"],
}


@pytest.mark.parametrize("command", ["simulate", "modes", "validate"])
@pytest.mark.parametrize("kind", sorted(BAD_CASES))
def test_bad_study_refused(kind, command, tmp_path, monkeypatch, capfd):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    study = _bad(kind, tmp_path / "studies")
    out = tmp_path / "out"
    args = [command, study] + (["-o", out] if command != "validate" else [])
    result = invoke(*args)
    line = assert_one_line_error(result, *BAD_CASES[kind])
    assert line.startswith("error: ")
    assert str(study.name) in line  # names the file
    assert not out.exists()
    assert list(cwd.iterdir()) == []  # no default results/ folder either
    if kind == "yaml_tag":
        assert "hi" not in result.stdout and "hi\n" not in capfd.readouterr().out  # never executed


@pytest.mark.parametrize("command", ["simulate", "modes", "validate"])
def test_bad_pattern_option_refused(command, small, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    args = [command, small, "--pattern", "FFX-RR"] + (["-o", out] if command != "validate" else [])
    result = invoke(*args)
    # click's usage error: "Usage: ...", "Try ...", then one "Error: Invalid value for '--pattern' ..." line
    line = assert_one_line_error(result, "--pattern", "FFX-RR")
    assert "R (rigid) or F (flexible)" in line
    assert not out.exists()
    assert not (tmp_path / "results").exists()


def test_bad_input_leaves_existing_output_untouched(small, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "timeseries.csv").write_text("old\n")
    data = small_study_dict()
    data["links"]["a"]["length"] = -1.0
    bad = write_study(tmp_path / "bad", data)
    result = invoke("simulate", bad, "-o", out, "-q")
    assert result.exit_code == EXIT_BAD_INPUT
    assert [p.name for p in out.iterdir()] == ["timeseries.csv"]
    assert (out / "timeseries.csv").read_text() == "old\n"


# ------------------------------------------------------------------------------ failed simulation


def _violent(folder: Path, delay: float) -> Path:
    """A step of the motor to 1.5 rad with duration 0, after `delay` s at the home pose."""
    data = small_study_dict()
    segments = [{"target": 1.5, "duration": 0.0, "hold": 0.05, "profile": "step"}]
    if delay:
        segments.insert(0, {"target": 0.0, "duration": 0.0, "hold": delay, "profile": "step"})
    data["reference"] = {"start": 0.0, "segments": segments}
    return write_study(folder, data)


def test_violent_step_during_run_fails_honestly(tmp_path, monkeypatch):
    """A 1.5 rad instantaneous step after 20 ms: the integrator cannot follow it; exit 1, nothing written."""
    monkeypatch.chdir(tmp_path)
    study = _violent(tmp_path / "studies", delay=0.02)
    out = tmp_path / "out"
    result = invoke("simulate", study, "-o", out, "-q")
    err = _stderr(result)
    assert result.exit_code == EXIT_FAILED, (result.exit_code, result.stdout, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: simulation failed:"), err
    assert "peak driving torque" not in result.stdout  # no garbage metrics printed
    assert not out.exists()
    assert not (tmp_path / "results").exists()


def test_step_at_start_begins_the_run_at_its_target(tmp_path, monkeypatch):
    """A 1.5 rad step at t = 0 means the motor is at 1.5 rad from the start: the run starts there, at rest."""
    monkeypatch.chdir(tmp_path)
    study = _violent(tmp_path / "studies", delay=0.0)
    out = tmp_path / "out"
    result = invoke("simulate", study, "-o", out, "-q")
    assert result.exit_code == 0, (result.stdout, _stderr(result))
    assert "do not close" not in _stderr(result)
    frame = pd.read_csv(out / "timeseries.csv")
    assert frame["motor_angle [rad]"].iloc[0] == pytest.approx(1.5, abs=1e-9)


def test_validate_accepts_reference_starting_away_from_home(tmp_path):
    data = small_study_dict()
    data["reference"] = {"start": 0.3, "segments": [
        {"target": 0.4, "duration": 0.1, "hold": 0.05, "profile": "quintic"}]}
    study = write_study(tmp_path, data)
    result = invoke("validate", study)
    assert result.exit_code == 0, _stderr(result)



def test_simulate_generic_mechanism_with_a_slide_driver(tmp_path):
    """studies/cart_pendulum.yaml: a prismatic driver reports a force, the reference is in metres."""
    out = tmp_path / "out"
    result = invoke("simulate", ROOT / "studies" / "cart_pendulum.yaml", "-o", out, "-q")
    assert result.exit_code == 0, _stderr(result)
    frame = pd.read_csv(out / "timeseries.csv")
    assert {"driving_force [N]", "driver_reference [m]", "rail_slide [m]"} <= set(frame.columns)
    assert frame["rail_slide [m]"].iloc[-1] == pytest.approx(0.3, abs=1e-9)
    assert (out / "force.png").exists() and "peak driving force" in result.stdout


# ------------------------------------------------------------------ every example study, as described


def _six_bar_cheap(path: Path, folder: Path) -> Path:
    """The study with 4 LPM units per link and every move and hold 5x shorter (same angles), so it runs in seconds."""
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    for link in data["links"].values():
        link["lpm_units"] = 4
    for segment in data["reference"]["segments"]:
        segment["duration"] *= 0.2
        segment["hold"] *= 0.2
    return write_study(folder, data, path.name)


@pytest.fixture(scope="module")
def example_runs(tmp_path_factory):
    """`fbl simulate` of a study in studies/ (six-bars made cheap), run once each: (stdout, stderr, out folder)."""
    base, runs = tmp_path_factory.mktemp("examples"), {}

    def run(stem: str):
        if stem not in runs:
            path = ROOT / "studies" / f"{stem}.yaml"
            if "\nlinks:" in path.read_text(encoding="utf-8"):  # a six-bar (a generic mechanism's are indented)
                path = _six_bar_cheap(path, base / "studies")
            out = base / stem
            result = invoke("simulate", path, "-o", out, "-q")
            assert result.exit_code == 0, (stem, result.stdout, _stderr(result))
            runs[stem] = (result.stdout, _stderr(result), out)
        return runs[stem]

    return run


def _pendulum_swings_from_the_horizontal(run):
    """Released at rest from the horizontal: it swings through the bottom to the other horizontal and back."""
    stdout, stderr, out = run("pendulum")
    f = pd.read_csv(out / "timeseries.csv")
    assert f["pivot_angle [rad]"].iloc[0] == 0.0 and f["pivot_rate [rad/s]"].iloc[0] == 0.0
    assert f["pivot_angle [rad]"].min() == pytest.approx(-np.pi, abs=1e-5)  # energy kept: no higher, no lower
    assert f["pivot_angle [rad]"].iloc[1:].max() < 0.0 and len(_falls(f, "pivot_angle [rad]", -np.pi / 2)) == 2
    data = json.loads((out / "metrics.json").read_text())
    assert data["analysis"] == "forward dynamics" and data["initial"] == {"from": "given", "adjusted": []}
    assert "forward dynamics" in stdout and "warning" not in stderr
    return {"motion.png"}


def _fourbar_turns_its_crank_once(run):
    """Crank-rocker: the crank turns 2 pi while the rocker swings through the Grashof closed-form angle and back.

    The rocker's extremes are where crank and coupler line up, |O2 B| = 0.18 +- 0.05, so its swing
    is the difference of the two angles at O4 in triangles of sides 0.15, 0.12 and |O2 B|.
    """
    _, _, out = run("fourbar")
    f = pd.read_csv(out / "timeseries.csv")
    assert f["O2_angle [rad]"].iloc[-1] == pytest.approx(2 * np.pi, abs=1e-7)  # the study gives 6.2831853
    coupler, rocker = np.hypot(0.166296, 0.068888), np.hypot(0.016296, 0.118888)
    at_O4 = lambda r: np.arccos((0.15 ** 2 + rocker ** 2 - r ** 2) / (2 * 0.15 * rocker))
    swing = at_O4(coupler + 0.05) - at_O4(coupler - 0.05)
    assert np.ptp(f["O4_angle [rad]"]) == pytest.approx(swing, abs=1e-4)
    assert f["O4_angle [rad]"].iloc[-1] == pytest.approx(0.0, abs=1e-8)
    return {"torque.png"}


def _cart_stops_and_the_pendulum_swings_on(run):
    """The cart stops 0.3 m on; the rod then swings under it, losing exactly the hinge damper's work."""
    _, _, out = run("cart_pendulum")
    f = pd.read_csv(out / "timeseries.csv")
    t = f["time [s]"].to_numpy()
    assert f["rail_slide [m]"].iloc[-1] == pytest.approx(0.3, abs=1e-9)
    hold = t > 0.6
    angle = f["hinge_angle [rad]"].to_numpy()
    assert np.ptp(angle[hold]) > 1.0  # a swing of more than +-0.5 rad is left after the move
    m, inertia, c = 0.2, 0.0016667, 0.002  # the rod, and the hinge damper [N m s/rad]
    rate = np.gradient(angle, t)
    vx, vy = np.gradient(f["rod_x [m]"].to_numpy(), t), np.gradient(f["rod_y [m]"].to_numpy(), t)
    energy = 0.5 * m * (vx ** 2 + vy ** 2) + 0.5 * inertia * rate ** 2 + m * 9.81 * f["rod_y [m]"].to_numpy()
    k1, k2 = np.searchsorted(t, [0.6, 1.9])
    damper_work = np.trapezoid(c * rate[k1:k2 + 1] ** 2, t[k1:k2 + 1])
    assert energy[k1] - energy[k2] == pytest.approx(damper_work, rel=1e-3)  # measured 4e-5
    return {"force.png"}


def _follows_quarter_turn_and_back(out: Path) -> dict:
    """Quintic 0 -> pi/2 -> 0, pattern FFR-RR (a and b deflect, c, r, r1 rigid); returns the metrics."""
    f = pd.read_csv(out / "timeseries.csv")
    assert f["motor_angle [rad]"].max() == pytest.approx(np.pi / 2, abs=1e-6)
    assert f["motor_angle [rad]"].iloc[-1] == pytest.approx(0.0, abs=1e-6)
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert {k.split(" [")[0] for k in metrics if k.startswith("peak_deflection_")} == \
        {"peak_deflection_a", "peak_deflection_b"}
    return metrics


def _thesis(run):
    _follows_quarter_turn_and_back(run("thesis")[2])
    return {"torque.png", "deflection.png"}


def _thesis_soft_deflects_more(run):
    """The appendix's second moment makes b 32x softer in bending (EI 7.29 vs 233 N m^2): b deflects far more."""
    soft = _follows_quarter_turn_and_back(run("thesis_soft")[2])
    stiff = _follows_quarter_turn_and_back(run("thesis")[2])
    assert soft["peak_deflection_b [m]"] > 10 * stiff["peak_deflection_b [m]"]  # 23x measured
    return {"torque.png", "deflection.png"}


def _thesis_curved_crank_bends(run):
    """A quarter-circle crank carries the coupler's push by bending, a straight one by axial strain: a deflects more."""
    curved = _follows_quarter_turn_and_back(run("thesis_curved")[2])
    straight = _follows_quarter_turn_and_back(run("thesis")[2])
    assert curved["peak_deflection_a [m]"] > 2 * straight["peak_deflection_a [m]"]  # 6.3x measured
    assert curved["moving_mass [kg]"] > straight["moving_mass [kg]"]  # the arcs are longer than their chords
    return {"torque.png", "deflection.png"}


def _second_sixbar_moves_its_own_mass(run):
    """The second geometry runs the thesis's move; its moving mass is its links' section masses plus the pins
    (tests/test_rigid.py sweeps and controls it against independent references)."""
    from fbl_cli.schema.load import load_study

    metrics = _follows_quarter_turn_and_back(run("sixbar_large")[2])
    study = load_study(ROOT / "studies" / "sixbar_large.yaml")
    links = sum(getattr(study.links, k).link_mass() for k in ("a", "b", "c", "r", "r1"))
    pins = study.pins.A + study.pins.C + study.pins.M + study.pins.R
    assert metrics["moving_mass [kg]"] == pytest.approx(links + pins, rel=1e-9)
    return {"torque.png", "deflection.png"}


def _falls(frame, column: str, level: float) -> np.ndarray:
    x = frame[column].to_numpy() - level
    return np.nonzero((x[:-1] > 0) & (x[1:] <= 0))[0]


def _fourbar_control_turns_and_its_coupler_bends(run):
    """The crank-rocker of fourbar.yaml with a flexible coupler: one crank turn, the rocker's Grashof swing (as
    ``_fourbar_turns_its_crank_once``; its O4 joint measures the other way round), the coupler bending a little
    (`fbl control` on it: tests/test_generic_control.py)."""
    f = pd.read_csv(run("fourbar_control")[2] / "timeseries.csv")
    assert f["O2_angle [rad]"].iloc[-1] == pytest.approx(2 * np.pi, abs=1e-7)
    coupler, rocker = np.hypot(0.166296, 0.068888), np.hypot(0.016296, 0.118888)
    at_O4 = lambda r: np.arccos((0.15 ** 2 + rocker ** 2 - r ** 2) / (2 * 0.15 * rocker))  # noqa: E731
    assert np.ptp(f["O4_angle [rad]"]) == pytest.approx(at_O4(coupler + 0.05) - at_O4(coupler - 0.05), abs=1e-4)
    assert 1e-7 < f["coupler_mid_deflection [m]"].abs().max() < 1e-3
    return {"torque.png", "deflection.png"}


def _arm_spins_and_stays_bounded(run):
    """60 rad of hub turn; the tip deflection stays below 1 m (0.73 m measured; tests/test_generic_flex.py checks
    it against the stiffened one-mode model)."""
    f = pd.read_csv(run("flexible_arm")[2] / "timeseries.csv")
    assert f["hub_angle [rad]"].iloc[-1] == pytest.approx(60.0, abs=1e-6)
    assert 0.5 < f["arm_tip_deflection [m]"].abs().max() < 1.0
    return {"torque.png", "deflection.png"}


def _slider_strokes_and_rod_bends(run):
    """The slider strokes between l - r and l + r (0.10 to 0.20 m); the rod's mid-span bends by about 0.11 mm."""
    f = pd.read_csv(run("slider_crank_flexible")[2] / "timeseries.csv")
    assert f["slider_x [m]"].min() == pytest.approx(0.10, abs=1e-4)
    assert f["slider_x [m]"].max() == pytest.approx(0.20, abs=1e-4)
    assert 1.0e-4 < f["rod_mid_deflection [m]"].abs().max() < 1.3e-4  # 1.14e-4 measured
    return {"torque.png", "deflection.png"}


STATIC_FILES = {"shape.csv", "shape.png", "metrics.json"}


def _cantilever_drops_as_the_elastica(run):
    """P L^2 / EI = 3: the tip drops 0.60 L (the elastica's 0.6033 L; linear theory 1.0 L)."""
    shape = pd.read_csv(run("cantilever_statics")[2] / "shape.csv")
    assert shape["y [m]"].iloc[-1] == pytest.approx(-0.6033, abs=1e-3)
    return STATIC_FILES


EXAMPLE_CHECKS = {"pendulum": _pendulum_swings_from_the_horizontal, "fourbar": _fourbar_turns_its_crank_once,
                  "cart_pendulum": _cart_stops_and_the_pendulum_swings_on, "thesis": _thesis,
                  "thesis_soft": _thesis_soft_deflects_more, "thesis_curved": _thesis_curved_crank_bends,
                  "sixbar_large": _second_sixbar_moves_its_own_mass,
                  "flexible_arm": _arm_spins_and_stays_bounded, "slider_crank_flexible": _slider_strokes_and_rod_bends,
                  "cantilever_statics": _cantilever_drops_as_the_elastica,
                  "fourbar_control": _fourbar_control_turns_and_its_coupler_bends}


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_example_study_does_what_its_description_says(path, example_runs):
    """Each study in studies/ runs through `fbl simulate` and shows what its description promises."""
    assert path.stem in EXAMPLE_CHECKS, f"{path.name}: add a check of what its description says"
    plots = EXAMPLE_CHECKS[path.stem](example_runs)
    out = example_runs(path.stem)[2]
    dynamic = {"timeseries.csv", "coordinates.npz", "metrics.json"}
    assert {p.name for p in out.iterdir()} == (plots if plots == STATIC_FILES else dynamic | plots)


def test_simulate_reports_adjusted_initial_conditions(tmp_path):
    """A free four-bar given two joint angles the loop cannot both take: it runs, and says what moved by how much."""
    data = yaml.safe_load((ROOT / "studies" / "fourbar.yaml").read_text(encoding="utf-8"))
    data["mechanism"]["drivers"] = []
    data["reference"] = {"start": 0.0, "segments": [{"target": 0.0, "duration": 0.0, "hold": 0.05,
                                                     "profile": "step"}]}
    data["initial"] = {"from": "given", "joints": {"O2": {"value": 0.5}, "O4": {"value": 0.3}}}
    out = tmp_path / "out"
    result = invoke("simulate", write_study(tmp_path, data), "-o", out, "-q")
    assert result.exit_code == 0, _stderr(result)
    warnings = [ln for ln in _stderr(result).splitlines() if ln.startswith("warning")]
    assert len(warnings) == 1
    assert warnings[0].startswith("warning: adjusted to close the loops: initial.joints.O4.value: given 0.3 rad")
    assert re.search(r"moved by 0\.52\d rad", warnings[0])
    adjusted = json.loads((out / "metrics.json").read_text())["initial"]["adjusted"]
    assert adjusted == [warnings[0].removeprefix("warning: adjusted to close the loops: ")]
    assert pd.read_csv(out / "timeseries.csv")["O2_angle [rad]"].iloc[0] == pytest.approx(0.5, abs=1e-12)


def test_simulate_help_says_when_it_runs_forward_dynamics():
    text = " ".join(invoke("simulate", "--help").stdout.split())
    assert "forward dynamics" in text and "without drivers" in text and "initial:" in text


# ------------------------------------------------- every bad input is one line, every failure says why


GENERIC = ROOT / "studies"


def _generic(name: str) -> dict:
    return yaml.safe_load((GENERIC / f"{name}.yaml").read_text(encoding="utf-8"))


def _redundant(kind: str) -> dict:
    """pendulum with a second pivot at the same point, or cart_pendulum with a second rail along the first."""
    if kind == "pivot":
        data = _generic("pendulum")
        data["mechanism"]["joints"].append({"name": "pivot2", "type": "revolute", "body_i": "ground",
                                            "body_j": "bob", "at": [0.0, 0.0]})
        return data
    data = _generic("cart_pendulum")
    data["mechanism"]["joints"].append({"name": "rail2", "type": "prismatic", "body_i": "ground",
                                        "body_j": "cart", "at": [0.2, 0.0], "axis": [1.0, 0.0]})
    return data


@pytest.mark.parametrize("command", ["validate", "simulate"])
@pytest.mark.parametrize("kind, joints", [("pivot", "pivot, pivot2"), ("rail", "rail, rail2")])
def test_redundant_joint_refused_naming_joints_and_real_dof(kind, joints, command, tmp_path):
    """Issue 8: validate said 'degrees of freedom -1', simulate died in 'Factor is exactly singular'."""
    study = write_study(tmp_path, _redundant(kind))
    out = tmp_path / "out"
    result = invoke(command, study, *(["-o", out, "-q"] if command == "simulate" else []))
    assert_one_line_error(result, "redundant constraints", f"joints {joints}",
                                 "1 degree of freedom, not -1")
    assert "valid" not in result.stdout
    assert not out.exists()


def test_unexpected_failure_is_one_line_exit_1_and_debug_shows_the_traceback(small, tmp_path, monkeypatch):
    import fbl_cli.dynamics.inverse as inverse  # the command imports it when it runs

    def broken(*args, **kwargs):
        raise RuntimeError("Factor is exactly\nsingular")

    monkeypatch.setattr(inverse, "run_inverse_dynamics", broken)
    out = tmp_path / "out"
    result = invoke("simulate", small, "-o", out, "-q")
    err = _stderr(result)
    assert result.exit_code == EXIT_FAILED
    assert err.strip().splitlines() == ["error: fbl simulate failed: RuntimeError: Factor is exactly singular "
                                        "(unexpected: `fbl --debug simulate ...` shows where)"]
    assert not out.exists()
    debug = _runner().invoke(main, ["--debug", "simulate", str(small), "-o", str(out), "-q"])
    assert isinstance(debug.exception, RuntimeError)  # --debug lets it through, traceback and all


def test_absurd_mass_refused_with_its_bound(tmp_path):
    data = small_study_dict()
    data["links"]["a"]["mass"] = 1e30  # was a LinAlgError traceback
    result = invoke("validate", write_study(tmp_path, data))
    assert_one_line_error(result, "links.a.mass: a body of 1e+30 kg", "within a factor 1e+06 of each other")


def test_absurd_stiffness_runs_and_fails_saying_why(tmp_path):
    """r1 stiffness 1e30: no equilibrium can be found in float64; exit 1 with the reason, nothing written."""
    data = small_study_dict()
    data["r1_spring"]["stiffness"] = 1e30
    study, out = write_study(tmp_path, data), tmp_path / "out"
    for args in (["validate", study], ["simulate", study, "-o", out, "-q"], ["modes", study, "-o", out]):
        result = invoke(*args)
        err = _stderr(result)
        assert result.exit_code == EXIT_FAILED, (args, result.stdout, err)
        lines = [ln for ln in err.splitlines() if ln.startswith("error")]
        assert len(lines) == 1 and "no static equilibrium found" in lines[0], err
    assert not out.exists()


@pytest.mark.parametrize("units", [10000, 10 ** 9])
def test_huge_lpm_units_refused_at_once_with_the_estimate(units, tmp_path):
    """Issue 8: lpm_units 10000 ran for minutes, 1e9 never answered."""
    data = small_study_dict()
    data["links"]["b"]["lpm_units"] = units
    result = invoke("validate", write_study(tmp_path, data))
    assert_one_line_error(result, "links: too large a model", f"b {units}", "bodies", "of memory",
                                 "a simulated second about", "fbl builds at most 1,000 bodies")


def test_duplicate_key_and_unclosed_bracket(tmp_path):
    lines = THESIS.read_text(encoding="utf-8").splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("gravity: ["))
    broken = lines.copy()
    broken[k] = broken[k].replace("]", "")
    path = tmp_path / "broken.yaml"
    path.write_text("\n".join(broken) + "\n", encoding="utf-8")
    assert_one_line_error(invoke("validate", path), f"line {k + 1}: the flow sequence that starts here is not closed")
    twice = lines.copy()
    p = next(i for i, ln in enumerate(lines) if ln.startswith("pattern:"))
    twice.insert(p + 1, "pattern: RRR-RR")
    path.write_text("\n".join(twice) + "\n", encoding="utf-8")
    assert_one_line_error(invoke("validate", path), f"line {p + 2}: duplicate key 'pattern' (first given at line {p + 1})")


@pytest.mark.parametrize("where, value, field", [
    (("r1_spring", "stiffness"), float("inf"), "r1_spring.stiffness"),
    (("links", "a", "mass"), float("nan"), "links.a.mass"),
])
def test_non_finite_field_refused_before_anything_is_printed(where, value, field, tmp_path):
    data = small_study_dict()
    node = data
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    result = invoke("validate", write_study(tmp_path, data))
    assert_one_line_error(result, f"{field}: must be a finite number; got {value}")
    assert result.stdout == ""  # not "valid" first


def test_output_under_a_file_refused_before_computing(small, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("keep\n")
    result = invoke("simulate", small, "-o", afile / "sub", "-q")
    assert_one_line_error(result, f"-o {afile / 'sub'}: {afile} is a file, not a folder")
    assert "simulating" not in _stderr(result) and afile.read_text() == "keep\n"


def test_read_only_output_folder_refused(small, tmp_path, monkeypatch):
    from fbl_cli.output import files as fio

    def refuse(**kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(fio.tempfile, "mkstemp", refuse)  # root ignores chmod, so the refusal is simulated
    result = invoke("modes", small, "-o", tmp_path / "ro" / "out")
    assert_one_line_error(result, f"-o {tmp_path / 'ro' / 'out'}: cannot write in {tmp_path}: Permission denied")


def test_full_disk_before_and_during_the_writes(small, tmp_path, monkeypatch):
    """Too little space: refused before computing. A write that fails part-way: exit 2, nothing of this run left."""
    import errno
    from collections import namedtuple

    from fbl_cli.output import files as fio

    out = tmp_path / "out"
    usage = namedtuple("usage", "total used free")
    with monkeypatch.context() as m:
        m.setattr(fio.shutil, "disk_usage", lambda path: usage(1e9, 1e9, 1000))
        assert_one_line_error(invoke("simulate", small, "-o", out, "-q"), f"-o {out}: only 0.001 MB free")
    assert not out.exists()

    out.mkdir()
    (out / "timeseries.csv").write_text("old\n")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fio, "save_figure", full)  # timeseries.csv and metrics.json are written by then
    result = invoke("simulate", small, "-o", out, "-q")
    assert_one_line_error(result, f"{out}: cannot write the results: No space left on device; nothing was written")
    assert [p.name for p in out.iterdir()] == ["timeseries.csv"] and (out / "timeseries.csv").read_text() == "old\n"


def test_options_that_do_not_apply_are_refused(small, tmp_path):
    generic = GENERIC / "pendulum.yaml"
    for args in (["validate", generic, "-p", "FFF-RR"], ["simulate", generic, "-p", "FFF-RR", "-o", tmp_path / "o"]):
        assert_one_line_error(invoke(*args), "--pattern is for a six-bar study")
    assert_one_line_error(invoke("sweep", small, "--scheduler", "tcp://127.0.0.1:8786", "-o", tmp_path / "s"),
                          "--scheduler: applies only with --executor dask")
    assert_one_line_error(invoke("sweep", small, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:8786",
                                 "-j", "2", "-o", tmp_path / "s"), "--jobs: ")
    assert_one_line_error(invoke("modes", small, "-a", "nan", "-o", tmp_path / "m"), "--angle: must be a finite number")
    data = _generic("pendulum")
    data["pattern"] = "FFF-RR"
    assert_one_line_error(invoke("simulate", write_study(tmp_path, data), "-o", tmp_path / "o"),
                          "pattern: only a six-bar study (`links:`) has a rigid/flexible pattern")
    assert not any((tmp_path / d).exists() for d in ("o", "s", "m"))


def test_thesis_with_a_step_longer_than_its_moves_is_refused(tmp_path, monkeypatch):
    """`integrator.step: 5.0` on the thesis study (0.5 s moves): simulate and sweep refuse it as bad input."""
    monkeypatch.chdir(tmp_path)
    data = yaml.safe_load(THESIS.read_text(encoding="utf-8"))
    data["integrator"]["step"] = 5.0
    study = write_study(tmp_path / "studies", data)
    out = tmp_path / "out"
    for args in (["simulate", study, "-o", out, "-q"], ["sweep", study, "--patterns", "RRR-RR", "-o", out]):
        assert_one_line_error(invoke(*args), "integrator.step", "0.025 s")
        assert not out.exists() and not (tmp_path / "results").exists()
    good = write_study(tmp_path / "studies", yaml.safe_load(THESIS.read_text(encoding="utf-8")), name="good.yaml")
    result = invoke("sweep", good, "--patterns", "RRR-RR", "--set", "integrator.step=5.0", "-o", out)
    assert_one_line_error(result, "integrator.step")
    assert not out.exists()


# ------------------------------------------------------------- names, folders and files (issue 12)


def _files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("name", ["../../escaped", "ABSOLUTE"])
def test_controller_name_cannot_write_outside_the_output_folder(name, tmp_path, monkeypatch):
    """Issue 12.1 and 12.11: a controller named '../../escaped' or '/abs/path' wrote its time series there;
    it is refused when the study loads (validate too), naming the field, before anything runs."""
    monkeypatch.chdir(tmp_path)
    absolute = tmp_path.parent / f"{tmp_path.name}-abs" / "escaped"
    name = str(absolute) if name == "ABSOLUTE" else name
    data = small_study_dict()
    data["control"] = {"controllers": [{"name": name, "type": "pd"}]}
    study = write_study(tmp_path / "studies", data)
    before = _files_under(tmp_path)
    for args in (["control", study, "-o", tmp_path / "out" / "x", "-q"], ["validate", study]):
        line = assert_one_line_error(invoke(*args), "control.controllers.0.pd.name:", "path separator")
        assert ".fbl-writing" not in line  # not an internal staging path
    assert _files_under(tmp_path) == before and not absolute.parent.exists()


@pytest.mark.parametrize("name", ["../../../x", "/abs/x", "two\nlines", "x" * 300])
def test_study_name_cannot_leave_results(name, tmp_path, monkeypatch):
    """Issue 12.2: `name: ../../../x` made `fbl modes` (default output) write outside results/."""
    work = tmp_path / "base" / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    data = small_study_dict()
    data["name"] = name
    study = write_study(work, data)
    assert_one_line_error(invoke("modes", study), "name:")
    assert _files_under(tmp_path / "base") == ["work", "work/study.yaml"]


def test_unicode_name_runs_without_library_warnings(tmp_path, monkeypatch):
    """Issue 12.15: a unicode study name is a fine folder name and draws without missing-glyph warnings
    (matplotlib warns through `warnings`, which pytest records instead of printing: counted here)."""
    import warnings

    monkeypatch.chdir(tmp_path)
    data = small_study_dict()
    data["name"] = "研究 Ünï"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = invoke("simulate", write_study(tmp_path, data), "-q")
    assert result.exit_code == 0, _stderr(result)
    assert [str(w.message) for w in caught if "Glyph" in str(w.message) or "artists" in str(w.message)] == []
    assert "Warning" not in _stderr(result), _stderr(result)
    assert (tmp_path / "results" / "研究 Ünï" / "FFR-RR" / "simulate" / "torque.png").is_file()


@pytest.mark.parametrize("command", ["simulate", "modes", "control", "sweep"])
def test_a_folder_in_use_by_another_run_is_refused_naming_its_pid(command, small, tmp_path):
    """Issue 12.3: two runs into one folder mixed their results; the second is refused (exit 2) while the
    first holds the folder's lock, naming the holder's pid, and writes nothing."""
    from fbl_cli.output.files import LOCK_FILE, run_lock

    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("first run's\n")
    extra = {"simulate": ["-q"], "modes": [], "control": ["-q"], "sweep": ["--patterns", "RRR-RR"]}[command]
    with run_lock(out, "fbl sweep (the first)"):
        result = invoke(command, small, "-o", out, *extra)
        assert_one_line_error(result, f"{out}: another fbl run is writing into this folder (pid {os.getpid()}: "
                                      "fbl sweep (the first))")
        assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE, "keep.txt"]
    assert [p.name for p in out.iterdir()] == ["keep.txt"]  # the lock file goes with its run


def test_a_run_folder_of_another_sweep_definition_is_refused_unless_forced(small, tmp_path):
    """Issue 12.4: `-o` reused by another definition silently replaced its summary and orphaned its configs."""
    out = tmp_path / "run"
    (out / "configs" / "RRR-RR-000000000000").mkdir(parents=True)
    manifest = {"definition": {"hash": "f" * 64, "patterns": ["RRR-RR", "FFR-RR"], "axes": {}, "settings": {}}}
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "summary.csv").write_text("config\n")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    result = invoke("sweep", small, "--patterns", "RRR-RR", "-o", out)
    line = assert_one_line_error(result, f"-o {out}: it holds the sweep of another definition (2 patterns",
                                 "to keep both, give another --out", "to replace it, add --force")
    assert "sweep of" not in _stderr(result).replace(line, "")  # refused before it started
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("args, count", [
    (["--grid", "r1_spring.stiffness=1e6:1e8:1000000000"], "32,000,000,000 configurations (32 patterns x "
                                                           "1,000,000,000 grid points"),
    (["--patterns", "RRR-RR,FFR-RR", "--grid", "r1_spring.stiffness=1e6:1e8:3", "--max-configurations", "5"],
     "6 configurations (2 patterns x 3 grid points"),
])
def test_grid_size_bounded_before_it_is_expanded(args, count, small, tmp_path):
    """Issue 12.5: a grid of 1e6 points expanded for hours, 1e9 ran out of memory; refused at once (exit 2)
    with the count and the estimated cost, overridable with --max-configurations."""
    result = invoke("sweep", small, *args, "-o", tmp_path / "out")
    assert_one_line_error(result, count, "to prepare", "to run on", "--max-configurations N raises the bound")
    assert not (tmp_path / "out").exists()


def test_study_grid_of_a_million_points_refused_by_validate_and_sweep(tmp_path):
    data = small_study_dict()
    data["sweep"] = {"patterns": ["FFR-RR"], "grid": {"links.a.mass": {"start": 0.05, "stop": 0.07, "num": 10 ** 6}}}
    study = write_study(tmp_path, data)
    for args in (["validate", study], ["sweep", study, "-o", tmp_path / "out"]):
        assert_one_line_error(invoke(*args), "1,000,000 configurations (1 patterns x 1,000,000 grid points")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("block, needle", [
    ({"sweep": {"grid": {"links.z.mass": [1.0, 2.0]}}}, "sweep.grid: links.z: Extra inputs are not permitted"),
    ({"sweep": {"grid": {"links.a.mass": ["heavy"]}}}, "sweep.grid: links.a.mass: Input should be a valid number"),
    ({"control": {"steps": []}}, "control.steps: give at least one step"),
    ({"control": {"controllers": [{"name": "lqr", "type": "pd_lqr", "outputs": ["motor_angle", "nope"]}]}},
     "control.controllers[0] (lqr).outputs (pattern FFR-RR): no sensor nope"),
])
def test_validate_checks_the_sweep_and_control_blocks(block, needle, tmp_path):
    """Issue 12.12 and 12.7: validate called valid what `fbl sweep` / `fbl control` then refused or crashed on."""
    data = small_study_dict()
    data.update(block)
    study = write_study(tmp_path, data)
    assert_one_line_error(invoke("validate", study), needle)
    if "control" in block:  # `fbl control` refuses it too, as bad input, before running
        assert_one_line_error(invoke("control", study, "-o", tmp_path / "out", "-q"), needle.split(":")[0])
        assert not (tmp_path / "out").exists()


def test_validate_reports_the_sweep_and_the_controllers(small):
    result = invoke("validate", small)
    assert result.exit_code == 0, _stderr(result)
    assert ("sweep: 32 configurations (32 patterns x 1 grid point); control: 5 controllers (pd_actuator, "
            "pd_coupler, pd_lqr, pd_lqr_literal, designed), 2 steps over 2 s") in result.stdout


def test_sample_time_below_the_step_refused_before_running(tmp_path):
    """Issue 12.6: `sample_time: 1e-6` against a 1e-3 s step ran for minutes."""
    data = small_study_dict()
    data["control"] = {"controllers": [{"name": "fast", "type": "pd", "sample_time": 1e-6}]}
    result = invoke("control", write_study(tmp_path, data), "-o", tmp_path / "out", "-q")
    assert_one_line_error(result, "control.controllers.0.sample_time: 1e-06 s is shorter than the integrator step")
    assert not (tmp_path / "out").exists()


def test_ctrl_c_during_simulate_exits_130_and_writes_nothing(small, tmp_path, monkeypatch):
    """Issue 12.9: Ctrl-C during `fbl simulate` printed "Aborted!" and exited 1."""
    import fbl_cli.dynamics.inverse as inverse  # the command imports it when it runs

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(inverse, "run_inverse_dynamics", interrupted)
    out = tmp_path / "out"
    result = _runner().invoke(main, ["simulate", str(small), "-o", str(out), "-q"])
    assert result.exit_code == 130, (result.exit_code, _stderr(result))
    assert "Aborted" not in _stderr(result) + result.stdout and "interrupted" in _stderr(result)
    assert not out.exists()


def test_set_errors_name_the_option(small, tmp_path):
    """Issue 12.13: a --set error says which --set PATH=VALUE it comes from."""
    assert_one_line_error(invoke("sweep", small, "--set", "links.a.mass=heavy", "-o", tmp_path / "o"),
                          "--set links.a.mass=heavy: Input should be a valid number")
    assert_one_line_error(invoke("sweep", small, "--set", "links.a.mass", "-o", tmp_path / "o"),
                          "--set 'links.a.mass': expected --set PATH=VALUE")
    assert_one_line_error(invoke("sweep", small, "--grid", "name=a,b", "-o", tmp_path / "o"),
                          "--grid name: 'name' is not a grid axis")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("case", ["study folder", "out file", "jobs 0", "report out folder", "missing study"])
def test_click_usage_errors_are_one_line(case, small, tmp_path):
    """Issue 12.14: click's three-line Usage/Try/Error block for a folder as study, -o a file, -j 0."""
    afile = tmp_path / "afile"
    afile.write_text("x\n")
    args, needle = {
        "study folder": (["simulate", tmp_path], f"STUDY: {tmp_path} is a folder, not a file"),
        "out file": (["simulate", small, "-o", afile], f"--out/-o: {afile} is a file, not a folder"),
        "jobs 0": (["sweep", small, "-j", "0"], "--jobs/-j: 0 is not in the range x>=1"),
        "report out folder": (["report", tmp_path, "--out", tmp_path], f"--out/-o: {tmp_path} is a folder, not a file"),
        "missing study": (["simulate"], "Missing argument 'STUDY' (`"),  # `fbl simulate -h` (`main ..` here)
    }[case]
    result = invoke(*args)
    assert_one_line_error(result, needle)
    assert "Usage:" not in _stderr(result) and "Try '" not in _stderr(result)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The session's small sweep folder (tests/report_runs.py): (study file, sweep folder)."""
    from report_runs import make_runs

    study, results = make_runs(tmp_path_factory.getbasetemp() / "report_runs")
    return study, results / "sweep"


def test_jobs_beyond_the_cores_are_capped_with_a_note(small, tmp_path):
    """Issue 12.17: -j beyond the machine's cores is capped, with a note."""
    cores = os.cpu_count() or 1
    result = invoke("sweep", small, "-j", "999", "--set", "links.a.mass=heavy", "-o", tmp_path / "o")
    assert_one_line_error(result, "--set links.a.mass=heavy")
    assert f"note: --jobs 999 is more than this machine's {cores} cores; running {cores}" in _stderr(result)


def _copy(folder: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(folder, to)
    return to


@pytest.mark.parametrize("fixture, name, damage, why", [
    ("swept", "summary.csv", "truncate", "its last line is cut short"),
    ("swept", "summary.csv", "header", "no column"),
    ("swept", "manifest.json", "truncate", "line "),  # the JSON parser's reason, with its line
    ("simulated", "metrics.json", "truncate", "line "),
    ("simulated", "metrics.json", "list", "not a JSON object"),
    ("control", "control_summary.csv", "header", "no column controller"),
])
def test_report_names_an_unreadable_file_and_why(fixture, name, damage, why, swept, simulated, tmp_path):
    """Issues 12.8 and 12.10: a truncated summary.csv was a KeyError (exit 1); a corrupt metrics.json,
    control_summary.csv or manifest.json was "no run folder"; now exit 2 naming the file and why."""
    if fixture == "control":
        folder = tmp_path / "run" / "control"
        folder.mkdir(parents=True)
    else:
        folder = _copy((swept if fixture == "swept" else simulated)[1], tmp_path / "run" / "folder")
    path = folder / name
    text = path.read_text(encoding="utf-8") if path.exists() else "status,rise\nok,0.1\n"
    path.write_text({"truncate": text[: len(text) // 2], "header": "status,rise\nok,0.1\n", "list": "[1, 2]\n"}[damage],
                    encoding="utf-8")
    result = invoke("report", tmp_path / "run")
    assert_one_line_error(result, f"no readable run folder in {tmp_path / 'run'}: {path}: unreadable: ", why)
    assert not list((tmp_path / "run").glob("report.*"))


def test_animate_a_truncated_coordinates_file(simulated, tmp_path):
    """Issue 12.8: `fbl animate` on a truncated coordinates.npz was a BadZipFile, exit 1."""
    folder = _copy(simulated[1], tmp_path / "sim")
    data = (folder / "coordinates.npz").read_bytes()
    (folder / "coordinates.npz").write_bytes(data[: len(data) // 3])
    result = invoke("animate", folder)
    assert_one_line_error(result, f"{folder / 'coordinates.npz'}: unreadable: ")
    assert not list(folder.glob("animation.*"))


def test_animate_refuses_a_manifest_key_that_leaves_the_sweep(swept, tmp_path):
    folder = _copy(swept[1], tmp_path / "sweep")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["recommended"] = "../../escaped"
    manifest["configurations"][0]["key"] = "../../escaped"
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert_one_line_error(invoke("animate", folder), "configuration key '../../escaped': ", "path separator")
    assert not (tmp_path / "escaped").exists()


def test_report_warns_on_the_terminal_when_the_study_differs(swept, tmp_path):
    """Issue 12.16: a --study whose hash differs from the sweep's manifest was said inside the report only."""
    data = small_study_dict()
    data["links"]["a"]["mass"] = 0.06185  # another study
    other = write_study(tmp_path, data, "other.yaml")
    result = invoke("report", swept[1], "--study", other, "--out", tmp_path / "report.html")
    assert result.exit_code == 0, _stderr(result)
    warnings = [ln for ln in _stderr(result).splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and f"{swept[1]}: the sweep was run from another study" in warnings[0]
    assert "is not --study's" in warnings[0]


HEAVY = ("numpy", "scipy", "scipy.signal", "pandas", "matplotlib", "control", "numba", "pydantic",
         "fbl_cli.multibody.kernel")


@pytest.mark.parametrize("args", [["--version"], ["--help"], ["sweep", "--help"], ["control", "--help"]])
def test_start_up_loads_nothing_heavy(args):
    """`fbl --version` and every command's --help load click alone (issue 15: 3.2-3.7 s before, 0.1 s now)."""
    code = ("import sys\nfrom fbl_cli.cli import main\ntry:\n    main(%r)\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in %r if m in sys.modules))" % (args, HEAVY))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip().splitlines()[-1] == "[]"


def test_validate_never_loads_the_integrator_nor_starts_numba():
    """`fbl validate` trims and linearises but never integrates (issue 15: 2.0 s, goal 0.5 s): no integrator,
    no scipy.signal / interpolate / optimize, pandas, matplotlib or python-control, and no numba nor the compiled
    kernel (its trims' residuals in numpy: numba's import and start cost more than they save)."""
    code = ("import sys\nfrom fbl_cli.cli import main\ntry:\n    main(['validate', 'studies/thesis.yaml'])\n"
            "except SystemExit as exc:\n    assert not exc.code, exc.code\n"
            "kernel = sys.modules.get('fbl_cli.multibody.kernel')\n"
            "print(sorted(m for m in %r if m in sys.modules), "
            "kernel is None or kernel.residual is None or not kernel.residual.overloads)" % (VALIDATE_NEVER,))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "first natural frequencies by discretisation" in run.stdout
    assert run.stdout.strip().splitlines()[-1] == "[] True"


def test_simulate_draws_its_figures_without_loading_matplotlib_here(small, tmp_path):
    """`fbl simulate`'s figures come from a process forked before the integration (it loads matplotlib on another
    core meanwhile): the command's own process never imports matplotlib nor scipy.signal (issue 15: simulate
    3.06 s, goal 1.5 s), and the torque and deflection PNGs are written."""
    out = tmp_path / "out"
    code = ("import sys\nfrom fbl_cli.cli import main\ntry:\n    main(['simulate', %r, '-q', '-o', %r])\n"
            "except SystemExit as exc:\n    assert not exc.code, exc.code\n"
            "print(sorted(m for m in ('matplotlib', 'scipy.signal', 'scipy.stats') if m in sys.modules))"
            % (str(small), str(out)))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip().splitlines()[-1] == "[]"
    for name in ("torque.png", "deflection.png", "timeseries.csv", "metrics.json"):
        assert (out / name).stat().st_size > 0


VALIDATE_NEVER = ("fbl_cli.multibody.integrator", "fbl_cli.multibody.simulation", "fbl_cli.multibody.kernel", "numba",
                  "scipy.linalg", "scipy.sparse.linalg", "scipy.signal", "scipy.interpolate", "scipy.optimize",
                  "scipy.stats", "pandas", "matplotlib", "control", "numpy.ma", "numpy.random")


def test_validate_solves_in_numpy_and_imports_no_scipy():
    """`fbl validate`'s trims and modes solve in numpy (``multibody.dense``) and the finite elements' mass coupling
    of its discretisation table is multiplied in numpy (``Model.coupling_times``): no scipy module at all
    (~0.2 s of the 0.5 s goal), for an all-rigid six-bar and for flexible links with the LPM and FE table."""
    code = ("import sys\nfrom fbl_cli.cli import main\ntry:\n    main(['validate', 'studies/thesis.yaml', '-p', %r])\n"
            "except SystemExit as exc:\n    assert not exc.code, exc.code\n"
            "print(sorted(m for m in sys.modules if m == 'scipy' or m.startswith('scipy.')))")
    rigid = subprocess.run([sys.executable, "-c", code % "RRR-RR"], capture_output=True, text=True, check=True)
    assert "stability at q = 0 rad (motor held)" in rigid.stdout
    assert rigid.stdout.strip().splitlines()[-1] == "[]"
    flexible = subprocess.run([sys.executable, "-c", code % "FFR-RR"], capture_output=True, text=True, check=True)
    assert "  fe (a 10, b 10) at target" in flexible.stdout
    assert flexible.stdout.strip().splitlines()[-1] == "[]"


def test_the_maximum_help_shows_is_the_one_enforced():
    from fbl_cli.cli.common import MAX_SHOWN
    from fbl_cli.sweep.size import MAX_CONFIGURATIONS

    assert MAX_SHOWN == f"{MAX_CONFIGURATIONS:,}"


def test_run_folders_record_their_provenance(simulated, small, tmp_path):
    """Issue 16.4: each folder's JSON says the command line, start, finish, compute time and the packages; a
    resumed sweep's manifest keeps what the results cost (the configurations' own times), not the resume's."""
    study, out, result = simulated
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["command"] == f"fbl simulate {study} -o {out} -q --svg"
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d[+-]\d{4}", doc["started"]) and doc["finished"] >= doc["started"]
    assert 0 < doc["compute_time [s]"] == doc["wall_time [s]"] and doc["versions"]["numpy"] == np.__version__
    modes = tmp_path / "modes"
    assert invoke("modes", small, "-a", "0.5", "-o", modes).exit_code == 0
    assert json.loads((modes / "modes.json").read_text())["command"] == f"fbl modes {small} -a 0.5 -o {modes}"
    sweep = tmp_path / "sweep"
    args = ("sweep", small, "--patterns", "RRR-RR,FRR-RR", "-j", "1", "-o", sweep)
    assert invoke(*args).exit_code == 0
    first = json.loads((sweep / "manifest.json").read_text())
    assert invoke(*args).exit_code == 0  # everything resumed
    again = json.loads((sweep / "manifest.json").read_text())
    own = sum(c["wall_time [s]"] for c in first["configurations"])
    assert first["compute_time [s]"] == pytest.approx(own, abs=2e-3) == again["compute_time [s]"]
    assert again["command"] == f"fbl sweep {small} --patterns RRR-RR,FRR-RR -j 1 -o {sweep}"


def test_validate_lists_each_controller_and_its_defaults(small, tmp_path):
    """Issue 16.6: a `{type: pd}` takes the thesis's gains without saying so; validate now lists them."""
    data = small_study_dict()
    data["control"] = {"controllers": [{"name": "mine", "type": "pd"}, {"name": "tuned", "type": "pd", "kp": 5.0}]}
    result = invoke("validate", write_study(tmp_path, data))
    assert result.exit_code == 0, _stderr(result)
    lines = [ln.strip() for ln in result.stdout.splitlines() if ln.strip().startswith("controller ")]
    assert lines[0].startswith("controller mine (pd; every setting its default (the thesis's") and "kp 2 N m/rad" in lines[0]
    head, settings = lines[1].split("): ", 1)
    assert head.startswith("controller tuned (pd; defaults: ") and "kd" in head and "kp" not in head
    assert "kp 5 N m/rad" in settings


def test_an_angle_beyond_a_turn_is_flagged_as_degrees(tmp_path):
    """Issue 16.6: a target of 90 (degrees meant) validated and simulated to 2083 N m with no hint."""
    data = small_study_dict()
    data["reference"]["segments"][0]["target"] = 90.0
    result = invoke("validate", write_study(tmp_path, data))
    warnings = [ln for ln in _stderr(result).splitlines() if ln.startswith("warning:")]
    assert warnings == [f"warning: {tmp_path / 'study.yaml'}: reference.segments[0].target = 90 rad is 14.3 turns: "
                        "angles are in radians (90 degrees would be 1.571 rad)"]
    data["reference"]["segments"][0]["target"] = 1.5
    assert "warning" not in _stderr(invoke("validate", write_study(tmp_path / "ok", data)))


def test_simulate_failing_after_its_figures_were_sent_ends_their_process_before_discarding(tmp_path, monkeypatch):
    """`fbl simulate` sends its figures to the figure process as soon as the integration succeeded; a failure
    after that (here the study hash) must end that process (its drawing done) before the staged folder it
    draws into is removed, as a failure of the integration does: exit 1, nothing written, no process left
    drawing into a folder being removed."""
    from fbl_cli.output import figure_process
    from fbl_cli.schema import load

    painters = []
    original = figure_process.FigureProcess.__init__

    def recorded(self, modules):
        original(self, modules)
        painters.append(self)

    def broken(study):
        raise RuntimeError("boom")

    monkeypatch.setattr(figure_process.FigureProcess, "__init__", recorded)
    monkeypatch.setattr(load, "study_hash", broken)
    out = tmp_path / "out"
    result = _runner().invoke(main, ["simulate", str(ROOT / "studies" / "fourbar.yaml"), "-q", "-o", str(out)])
    assert result.exit_code == 1, result.output
    assert "boom" in result.output + (result.stderr if hasattr(result, "stderr") else "")
    assert len(painters) == 1 and painters[0]._process is None and painters[0]._connection is None
    assert not out.exists() or not any(out.iterdir())
