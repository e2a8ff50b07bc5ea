"""Flexible links of the generic `mechanism:` form (schema/generic.py, mechanism/generic.py), against beam theory.

References computed here or in ``reference_beams`` (nothing fbl): the Euler-Bernoulli clamped-free roots, the
pinned-free beam on a hub of inertia J (its characteristic determinant solved numerically), and a one-mode
Galerkin model of the beam in the rotating frame, with and without the centrifugal (geometric) stiffening.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from fbl_cli.api import simulate as api_simulate
from fbl_cli.cli.main import main
from fbl_cli.dynamics.forward import run_forward_dynamics
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.dynamics.modes import run_modes
from fbl_cli.dynamics.static_load import run_statics
from fbl_cli.mechanism import build
from fbl_cli.schema import ALL_PATTERNS, Study
from fbl_cli.schema.load import load_study
from fbl_cli.sweep.grid import SweepError, define_sweep, parse_axis, pattern_order, resolve_patterns
from tests.reference_beams import (
    clamped_free_frequencies,
    clamped_free_roots,
    elastica_tip,
)

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "studies" / "flexible_arm.yaml"
L, EI, RHO_A, J_HUB = 10.0, 14000.0, 1.2, 20.0  # as the study gives them


def _arm(units: int = 10, drivers: bool = True):
    study = load_study(ARM)
    link = study.mechanism.links[0].model_copy(update={"lpm_units": units})
    mech = study.mechanism.model_copy(update={"links": (link,), **({} if drivers else {"drivers": ()})})
    return study.model_copy(update={"mechanism": mech})


def _oscillatory(result) -> np.ndarray:
    frame = result.to_frame()
    return frame.loc[frame["kind"] == "oscillatory", "natural_frequency [Hz]"].to_numpy()


def pinned_free_hub_roots(J: float, count: int) -> np.ndarray:
    """beta L of a beam pinned at a hub of inertia J (free to turn), free at the tip.

    phi = A cosh + B sinh + C cos + D sin (beta x); phi(0) = 0; the hub: J w^2 phi'(0) + EI phi''(0) = 0 (from
    J theta'' = EI w''(0) with theta = w'(0)); the free tip: phi''(L) = phi'''(L) = 0.
    """
    def det(bL):
        b = bL / L
        w2 = b ** 4 * EI / RHO_A
        c, s, ch, sh = math.cos(bL), math.sin(bL), math.cosh(bL), math.sinh(bL)
        return np.linalg.det(np.array([[1, 0, 1, 0], [EI * b * b, J * w2 * b, -EI * b * b, J * w2 * b],
                                       [ch, sh, -c, -s], [sh, ch, s, -c]], float))
    xs = np.linspace(0.5, 12.0, 4000)
    v = [det(x) for x in xs]
    roots = [brentq(det, xs[i], xs[i + 1]) for i in range(len(xs) - 1) if np.sign(v[i]) != np.sign(v[i + 1])]
    return np.array(roots[:count])


def test_pinned_free_roots_reach_their_limits():
    """The reference itself: J = 0 gives the pinned-free beam (3.9266), J -> infinity the clamped-free (1.8751)."""
    assert pinned_free_hub_roots(0.0, 1)[0] == pytest.approx(3.926602, abs=1e-5)
    assert pinned_free_hub_roots(1e9, 1)[0] == pytest.approx(clamped_free_roots(1)[0], abs=1e-5)


def test_clamped_free_frequencies_converge_as_one_over_units_squared():
    """Hub held by the motor driver: the clamped-free beam; LPM error 0.23 % at 10 units, 4x smaller per doubling."""
    exact = clamped_free_frequencies(EI, RHO_A, L, 2)
    errors = []
    for units in (10, 20):
        result = run_modes(_arm(units), None, 0.0, 3)
        assert result.success and result.modes.stable
        f = _oscillatory(result)[:2]
        errors.append(f / exact - 1)
    assert abs(errors[0][0]) < 3e-3 and abs(errors[0][1]) < 1e-2
    assert errors[0][0] / errors[1][0] == pytest.approx(4.0, rel=0.1)  # midpoint rule: O(1/N^2)


def test_pinned_free_frequencies_with_hub_inertia():
    """No driver: the hub turns freely (one neutral rigid-body mode), the beam's modes are the hub-pinned ones."""
    result = run_modes(_arm(20, drivers=False), None, 0.0, 4)
    assert result.success
    assert (result.to_frame()["kind"] == "neutral").any()  # the free rotation
    exact = pinned_free_hub_roots(J_HUB, 2) ** 2 * math.sqrt(EI / (RHO_A * L ** 4)) / (2 * math.pi)
    assert _oscillatory(result)[:2] == pytest.approx(exact, rel=2e-3)


def _rotating_beam_tip(t: np.ndarray, stiffening: bool) -> np.ndarray:
    """Tip deflection of the first clamped-free mode in the hub frame under the study's cycloidal spin
    (60 rad in 20 s): M q'' + (K + (G - M) rate^2) q = -F accel, G the centrifugal tension's (0 without)."""
    bL = clamped_free_roots(1)[0]
    b = bL / L
    sig = (math.cosh(bL) + math.cos(bL)) / (math.sinh(bL) + math.sin(bL))
    phi = lambda x: np.cosh(b * x) - np.cos(b * x) - sig * (np.sinh(b * x) - np.sin(b * x))
    dphi = lambda x: b * (np.sinh(b * x) + np.sin(b * x) - sig * (np.cosh(b * x) - np.cos(b * x)))
    M = quad(lambda x: RHO_A * phi(x) ** 2, 0, L)[0]
    F = quad(lambda x: RHO_A * x * phi(x), 0, L)[0]
    G = quad(lambda x: RHO_A * (L * L - x * x) / 2 * dphi(x) ** 2, 0, L)[0] if stiffening else 0.0
    if stiffening:
        assert G / M == pytest.approx(1.1933, abs=1e-4)  # Southwell's coefficient of the first mode
    w1 = bL ** 2 * math.sqrt(EI / (RHO_A * L ** 4))
    D, A = 20.0, 60.0
    rate = lambda s: A / D * (1 - math.cos(2 * math.pi * s / D)) if s < D else 0.0
    accel = lambda s: A / D * 2 * math.pi / D * math.sin(2 * math.pi * s / D) if s < D else 0.0
    rhs = lambda s, y: [y[1], -(w1 ** 2 + (G - M) / M * rate(s) ** 2) * y[0] - F / M * accel(s)]
    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-9, atol=1e-12)
    return sol.y[0] * phi(L)


def test_spin_up_stays_bounded_where_the_unstiffened_linear_model_diverges():
    """Spun to 6 rad/s, above the first clamped-free frequency (3.80 rad/s): the LPM chain's tip follows the
    geometrically stiffened one-mode model (peak 0.74 m, within 3 % of it over the run), while the linear
    model without stiffening grows without bound (past 1e6 m)."""
    result = run_inverse_dynamics(load_study(ARM))
    assert result.success, result.message
    t = result.frame["time [s]"].to_numpy()
    tip = result.frame["arm_tip_deflection [m]"].to_numpy()
    stiffened = _rotating_beam_tip(t, stiffening=True)
    peak = np.abs(stiffened).max()
    assert 0.5 < peak < 1.0
    assert np.abs(tip - stiffened).max() < 0.03 * peak
    assert np.abs(_rotating_beam_tip(t, stiffening=False)).max() > 1e6


def test_sensors_and_pattern():
    """The link's deflection sensors exist when flexible; the pattern makes it one rigid body with none."""
    study = load_study(ARM)
    names = [s.name for s in build(study).sensors]
    assert {"arm_mid_deflection", "arm_tip_deflection", "tip_x", "tip_y", "hub_angle"} <= set(names)
    rigid = build(study, "R")
    assert rigid.model.n_bodies == 1 and rigid.pattern == "R"
    assert not any("deflection" in s.name for s in rigid.sensors)
    assert build(study, "arm").pattern == "F" and build(study, "none").pattern == "R"


def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def _arm_dict() -> dict:
    return yaml.safe_load(ARM.read_text(encoding="utf-8"))


@pytest.mark.parametrize("change, needles", [
    (lambda d: d["mechanism"]["links"][0].update(lpm_units=0), ["lpm_units", "at least 1"]),
    (lambda d: d["mechanism"]["links"][0].pop("bending_stiffness"), ["arm", "no section"]),
    (lambda d: d["mechanism"]["links"][0].update(bending_stiffness=None, width=0.01, thickness=0.01,
                                                 youngs_modulus=0.0), ["youngs_modulus"]),
    (lambda d: d["mechanism"]["links"][0].update(bending_stiffness=-1.0), ["bending_stiffness"]),
    (lambda d: d["mechanism"]["links"][0].pop("mass_per_length"), ["arm", "no mass"]),
    (lambda d: d["mechanism"]["links"][0].update(end=[0.0, 0.0]), ["arm", "coincide"]),
    (lambda d: d["mechanism"]["joints"][0].update(body_j="beam"), ["unknown body 'beam'"]),
])
def test_bad_link_input_is_one_line_exit_2_nothing_written(tmp_path, change, needles):
    data = _arm_dict()
    change(data)
    study = tmp_path / "bad.yaml"
    study.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = tmp_path / "out"
    result = _runner().invoke(main, ["simulate", str(study), "-o", str(out), "-q"], catch_exceptions=False)
    errors = [ln for ln in result.stderr.splitlines() if ln.lower().startswith("error")]
    assert result.exit_code == 2 and len(errors) == 1, result.stderr
    for needle in needles:
        assert needle in errors[0]
    assert not out.exists()


# ------------------------------------------------------------------------- slider-crank, elastic rod

SLIDER_CRANK = ROOT / "studies" / "slider_crank_flexible.yaml"


def _rod_mid_deflection(units: int) -> tuple[np.ndarray, np.ndarray]:
    study = load_study(SLIDER_CRANK)
    links = (study.mechanism.links[0], study.mechanism.links[1].model_copy(update={"lpm_units": units}))
    study = study.model_copy(update={"mechanism": study.mechanism.model_copy(update={"links": links})})
    result = run_inverse_dynamics(study)
    assert result.success, result.message
    return result.frame["time [s]"].to_numpy(), result.frame["rod_mid_deflection [m]"].to_numpy()


def _quasi_static_mid_deflection(t: np.ndarray) -> np.ndarray:
    """The rod as a pinned-pinned Euler-Bernoulli beam loaded by its rigid-body transverse inertia, at 150 rad/s
    (the crank angle 7.5 rad + 150 (t - 0.1) s): w(L/2) = -rho A (a_A + a_B)/2 * 5 L^4 / (384 EI) (the linear
    part of the load adds nothing at mid-span); forcing at 24 Hz, far below the rod's 410 Hz."""
    r, l, EI, rho_a = 0.05, 0.15, 70e9 * 0.01 * 0.004 ** 3 / 12, 2700 * 0.004 * 0.01
    h = 1e-5
    tt = np.arange(t[0] - 10 * h, t[-1] + 10 * h, h)
    th = 7.5 + 150.0 * (tt - 0.1)
    A = np.stack([r * np.cos(th), r * np.sin(th)], -1)
    phi = np.arcsin(-r * np.sin(th) / l)
    B = A + l * np.stack([np.cos(phi), np.sin(phi)], -1)
    accel = lambda p: np.gradient(np.gradient(p, h, axis=0), h, axis=0)
    n = np.stack([-np.sin(phi), np.cos(phi)], -1)
    a_perp = 0.5 * ((accel(A) * n).sum(1) + (accel(B) * n).sum(1))
    return np.interp(t, tt, -rho_a * a_perp * 5 * l ** 4 / (384 * EI))


def test_slider_crank_rod_deflection_converges_with_units_and_matches_the_quasi_static_beam():
    """4, 8, 16 units: the mid-span histories' largest differences 2.3e-6 m, 5.7e-7 m (ratio 4.0: O(1/N^2)) on a
    peak of 1.14e-4 m; at 150 rad/s the 16-unit history follows the quasi-static pinned-pinned beam (peak within
    2 %, every sample within 10 % of the peak: what is left is the rod's own 410 Hz vibration)."""
    t, w4 = _rod_mid_deflection(4)
    _, w8 = _rod_mid_deflection(8)
    _, w16 = _rod_mid_deflection(16)
    d1, d2 = np.abs(w4 - w8).max(), np.abs(w8 - w16).max()
    assert d1 / d2 == pytest.approx(4.0, rel=0.1)
    assert d2 < 0.01 * np.abs(w16).max()
    cruise = (t >= 0.16) & (t <= 0.29)
    reference = _quasi_static_mid_deflection(t[cruise])
    assert np.abs(w16[cruise]).max() == pytest.approx(np.abs(reference).max(), rel=0.02)
    assert np.abs(w16[cruise] - reference).max() < 0.1 * np.abs(reference).max()


# ------------------------------------------------------------------------------ statics, elastica

CANTILEVER = ROOT / "studies" / "cantilever_statics.yaml"


def test_cantilever_statics_matches_the_elastica():
    """P L^2 / EI = 3 in 10 load steps, 20 units: the tip within 0.1 % of L of the inextensible elastica
    (drop 0.6033 L, shortening 0.2544 L, linear theory would say 1.0 L), the root moment P x_tip (statics)."""
    study = load_study(CANTILEVER)
    result = run_statics(study)
    assert result.success, result.message
    EI = 200e9 * 0.02 * 0.002 ** 3 / 12
    drop, shortening, _ = elastica_tip(8.0 * 1.0 ** 2 / EI)
    assert -result.values["tip_y [m]"] == pytest.approx(drop, abs=1e-3)
    assert 1.0 - result.values["tip_x [m]"] == pytest.approx(shortening, abs=1e-3)
    assert result.values["root_moment [N m]"] == pytest.approx(8.0 * result.values["tip_x [m]"], rel=1e-6)
    tip = result.to_frame().iloc[-1]
    assert (tip["x [m]"], tip["y [m]"]) == pytest.approx((result.values["tip_x [m]"], result.values["tip_y [m]"]))
    assert api_simulate(study).to_frame().equals(result.to_frame())  # the API's simulate of a static study


def test_examples_through_the_cli(tmp_path):
    """Each example study runs through `fbl` (exit 0) and writes its files; the arm's modes too."""
    runs = {("simulate", CANTILEVER): ["shape.csv", "metrics.json", "shape.png"],
            ("simulate", SLIDER_CRANK): ["timeseries.csv", "metrics.json", "deflection.png", "torque.png"],
            ("modes", ARM): ["modes.csv", "modes.json", "mode_shapes.png"]}
    for (command, study), written in runs.items():
        out = tmp_path / f"{command}_{study.stem}"
        result = _runner().invoke(main, [command, str(study), "-o", str(out)] + (["-q"] * (command == "simulate")),
                                  catch_exceptions=False)
        assert result.exit_code == 0, result.stderr
        for name in written:
            assert (out / name).is_file() and (out / name).stat().st_size > 0, (study, name)
    modes = (tmp_path / "modes_flexible_arm" / "modes.csv").read_text(encoding="utf-8").splitlines()
    assert len(modes) == 7  # header and 6 modes


def test_a_driver_on_a_fixed_joint_and_statics_with_a_driver_are_refused(tmp_path):
    data = yaml.safe_load(CANTILEVER.read_text(encoding="utf-8"))
    data["mechanism"]["drivers"] = [{"name": "m", "joint": "root"}]
    study = tmp_path / "bad.yaml"
    study.write_text(yaml.safe_dump(data), encoding="utf-8")
    result = _runner().invoke(main, ["simulate", str(study), "-o", str(tmp_path / "o"), "-q"])
    assert result.exit_code == 2 and "joint 'root' is fixed" in result.stderr
    assert not (tmp_path / "o").exists()
    data = yaml.safe_load(CANTILEVER.read_text(encoding="utf-8"))
    data.pop("statics")
    data["initial"] = {"from": "given", "joints": {"root": {"value": 0.1}}}
    study.write_text(yaml.safe_dump(data), encoding="utf-8")
    result = _runner().invoke(main, ["simulate", str(study), "-o", str(tmp_path / "o"), "-q"])
    assert result.exit_code == 2 and "joints.root: joint 'root' is fixed" in result.stderr


def test_report_and_animate_take_a_generic_study(tmp_path):
    """`fbl report --study` of a generic study: its own links and pattern legend, modes at home and target;
    `fbl animate` of its simulate and modes folders."""
    sim, modes = tmp_path / "runs" / "sim", tmp_path / "runs" / "modes"
    assert _runner().invoke(main, ["simulate", str(SLIDER_CRANK), "-o", str(sim), "-q"]).exit_code == 0
    assert _runner().invoke(main, ["modes", str(SLIDER_CRANK), "-o", str(modes), "-n", "2"]).exit_code == 0
    report = tmp_path / "report.html"
    result = _runner().invoke(main, ["report", str(tmp_path / "runs"), "-s", str(SLIDER_CRANK), "-o", str(report)],
                              catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "| 1 | crank |" in text and "| 2 | rod |" in text and "pattern **RF**" in text
    assert "r1" not in text.split("## Sweep")[0]  # no six-bar legend
    for folder in (sim, modes):
        gif = tmp_path / f"{folder.name}.gif"
        result = _runner().invoke(main, ["animate", str(folder), "-o", str(gif), "--frames", "5"],
                                  catch_exceptions=False)
        assert result.exit_code == 0, result.stderr
        assert gif.stat().st_size > 0


def _quarter_circle_hook(units: int, R: float, EI: float, P: float):
    return Study.model_validate({
        "name": "hook", "gravity": [0.0, 0.0],
        "mechanism": {"links": [{"name": "hook", "start": [0.0, 0.0], "end": [R, R], "centre_line": "arc",
                                 "arc_angle": math.pi / 2, "bending_stiffness": EI, "mass_per_length": 0.1,
                                 "lpm_units": units}],
                      "joints": [{"name": "root", "type": "fixed", "body_i": "ground", "body_j": "hook",
                                  "at": [0.0, 0.0]}]},
        "statics": {"forces": [{"name": "P", "body": "hook", "at": [R, R], "value": [0.0, -P]}], "load_steps": 1},
        "reference": {"start": 0.0, "segments": [{"target": 0.0, "duration": 0.0, "hold": 1.0, "profile": "step"}]}})


def test_curved_link_tip_against_castigliano():
    """A quarter-circle (radius R) clamped where it rises vertically, a small downward tip load P: the bending
    moment P R cos(phi) gives, by Castigliano, the tip moving down pi P R^3 / (4 EI) and out P R^3 / (2 EI)."""
    R, EI, P = 0.5, 2.0, 4e-5  # P R^2 / EI = 5e-6: linear
    moved = []
    for units in (10, 20):
        result = run_statics(_quarter_circle_hook(units, R, EI, P))
        assert result.success, result.message
        tip = result.to_frame().iloc[-1]
        assert (tip["x0 [m]"], tip["y0 [m]"]) == pytest.approx((R, R))
        moved.append((tip["x [m]"] - R, tip["y [m]"] - R))
    out, down = P * R ** 3 / (2 * EI), math.pi * P * R ** 3 / (4 * EI)
    assert moved[1][1] == pytest.approx(-down, rel=1e-3)
    assert moved[1][0] == pytest.approx(out, rel=1e-3)
    assert (moved[0][0] - out) / (moved[1][0] - out) == pytest.approx(4.0, rel=0.1)  # O(1/N^2)


def test_control_of_a_generic_study_says_why_not(tmp_path):
    """A generic study without a `control:` block: one line, exit 2, nothing written (with one, `fbl control`
    runs it: tests/test_generic_control.py)."""
    for args in (["control", str(SLIDER_CRANK), "-o", str(tmp_path / "c")],):
        result = _runner().invoke(main, args)
        errors = [ln for ln in result.stderr.splitlines() if ln.lower().startswith("error")]
        assert result.exit_code == 2 and len(errors) == 1 and "six-bar" in errors[0], result.stderr
    assert list(tmp_path.iterdir()) == []


def test_flexible_pendulum_conserves_energy_in_forward_dynamics():
    """A 1 m flexible rod (8 units, no damping) released from the horizontal: the mechanical energy (kinetic,
    gravity, the LPM springs') stays within 1e-4 of m g L / 2 over 2 s (4e-5 J of 2.45 J measured), and the rod
    swings through to the other horizontal (-pi, as a conservative pendulum)."""
    study = Study.model_validate({
        "name": "flexible_pendulum",
        "mechanism": {"links": [{"name": "rod", "start": [0.0, 0.0], "end": [1.0, 0.0], "bending_stiffness": 50.0,
                                 "mass_per_length": 0.5, "lpm_units": 8}],
                      "joints": [{"name": "pivot", "type": "revolute", "body_i": "ground", "body_j": "rod",
                                  "at": [0.0, 0.0]}]},
        "initial": {"from": "given", "joints": {"pivot": {"value": 0.0, "rate": 0.0}}},
        "reference": {"start": 0.0, "segments": [{"target": 0.0, "duration": 0.0, "hold": 2.0, "profile": "step"}]},
        "integrator": {"step": 1e-3}})
    result = run_forward_dynamics(study)
    assert result.success, result.message
    scale = 0.5 * 9.81 * 0.5
    assert result.metrics["max_energy_change [J]"] < 1e-4 * scale
    assert result.metrics["min_pivot_angle [rad]"] == pytest.approx(-math.pi, abs=5e-3)


def test_fixed_joint_clamps_in_modes():
    """The cantilever study's beam welded to ground by its `fixed` joint: modes of the unloaded study are the
    clamped-free beam's (20 units: 0.06 %, 0.2 %, 0.3 % above 1.6308, 10.220, 28.616 Hz)."""
    result = run_modes(load_study(CANTILEVER), None, 0.0, 3)
    assert result.success
    exact = clamped_free_frequencies(200e9 * 0.02 * 0.002 ** 3 / 12, 7850 * 0.002 * 0.02, 1.0, 3)
    assert _oscillatory(result)[:3] == pytest.approx(exact, rel=4e-3)
    assert np.all(_oscillatory(result)[:3] > exact)  # the LPM chain is stiffer than the beam here


def test_slider_crank_rod_modes_against_the_rayleigh_beam():
    """Crank held at the home pose (dead centre, the rod on the rail's line): the rod's bending modes are a
    pinned-pinned beam's with its section's rotary inertia (r^2 = w^2/12, the LPM pieces' own inertia):
    f_k = (k pi / L)^2 sqrt(EI / rho A) / (2 pi sqrt(1 + (k pi r / L)^2)) (Rayleigh beam), 410.343 and
    1639.93 Hz; 16 units within 1e-4."""
    study = load_study(SLIDER_CRANK)
    links = (study.mechanism.links[0], study.mechanism.links[1].model_copy(update={"lpm_units": 16}))
    study = study.model_copy(update={"mechanism": study.mechanism.model_copy(update={"links": links})})
    result = run_modes(study, None, 0.0, 2)
    assert result.success and result.modes.stable
    EI, rho_a, length, r2 = 70e9 * 0.01 * 0.004 ** 3 / 12, 2700 * 0.004 * 0.01, 0.15, 0.004 ** 2 / 12
    k = np.array([1.0, 2.0])
    exact = (k * math.pi / length) ** 2 * math.sqrt(EI / rho_a) / (2 * math.pi) / np.sqrt(1 + r2 * (k * math.pi / length) ** 2)
    assert _oscillatory(result)[:2] == pytest.approx(exact, rel=1e-4)


def test_generic_trim_follows_the_driven_path(tmp_path):
    """`fbl modes --pose target` of the slider-crank (crank held at 45 rad): the trim follows the crank's path,
    so the rod is not buckled: stable, the holding torque only the links' weight (|tau| < 0.01 N m, 0.0043
    measured), the rod's first mode still within 0.1 % of the dead-centre one (410.3 Hz)."""
    out = tmp_path / "target"
    result = _runner().invoke(main, ["modes", str(SLIDER_CRANK), "--pose", "target", "-n", "2", "-o", str(out)],
                              catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    facts = yaml.safe_load((out / "modes.json").read_text(encoding="utf-8"))
    assert facts["angle [rad]"] == pytest.approx(45.0) and facts["stable"]
    assert abs(facts["holding_torque [N m]"]) < 0.01
    frame = pd.read_csv(out / "modes.csv")
    assert frame["natural_frequency [Hz]"].iloc[0] == pytest.approx(410.34, rel=1e-3)


def test_new_fields_leave_the_hash_of_existing_studies_alone():
    """A study without links, points or statics dumps as before those fields existed (study_hash is provenance
    and the sweep's resume key): no 'statics', 'links' or 'points' keys; the new studies round-trip."""
    for name in ("thesis", "fourbar", "cart_pendulum"):
        dumped = load_study(ROOT / "studies" / f"{name}.yaml").model_dump(mode="json")
        assert "statics" not in dumped and not {"links", "points"} & set(dumped.get("mechanism") or {})
    for path in (ARM, SLIDER_CRANK, CANTILEVER):
        study = load_study(path)
        assert Study.model_validate(study.model_dump(mode="json")) == study


def test_statics_under_self_weight_ramps_gravity_too():
    """A light cantilever sagging under its own weight q (statics block without forces): tip q L^4 / (8 EI) and
    root moment q L^2 / 2 (Euler-Bernoulli); LPM 0.50 % and 0.13 % short at 10 and 20 units (O(1/N^2))."""
    EI, q, L = 2.0, 0.01 * 9.81, 1.0
    sag = []
    for units in (10, 20):
        study = Study.model_validate({
            "name": "sag", "gravity": [0.0, -9.81],
            "mechanism": {"links": [{"name": "beam", "start": [0.0, 0.0], "end": [L, 0.0], "bending_stiffness": EI,
                                     "mass_per_length": 0.01, "lpm_units": units}],
                          "joints": [{"name": "root", "type": "fixed", "body_i": "ground", "body_j": "beam",
                                      "at": [0.0, 0.0]}]},
            "statics": {"load_steps": 2},
            "reference": {"start": 0.0, "segments": [{"target": 0.0, "duration": 0.0, "hold": 1.0, "profile": "step"}]}})
        result = run_statics(study)
        assert result.success, result.message
        assert result.values["root_moment [N m]"] == pytest.approx(q * L * L / 2, rel=1e-4)
        sag.append(-result.to_frame()["y [m]"].iloc[-1])
    exact = q * L ** 4 / (8 * EI)
    assert sag[1] == pytest.approx(exact, rel=2e-3)
    assert (exact - sag[0]) / (exact - sag[1]) == pytest.approx(4.0, rel=0.1)


def test_sweep_patterns_over_a_generic_studys_links():
    """The sweep's pattern resolution over the links in the order given: 'all' is every R/F combination in
    binary order (R = 0, first link most significant: the six-bar's own order); names join with '+'; each
    configuration's study has its links' `flexible` set; bad names refused naming the links."""
    assert sorted(ALL_PATTERNS, key=pattern_order) == list(ALL_PATTERNS)
    study = load_study(SLIDER_CRANK)
    assert resolve_patterns("all", study) == ("RR", "RF", "FR", "FF")
    assert resolve_patterns("rod,crank+rod,none,rf", study) == ("RF", "FF", "RR")
    with pytest.raises(SweepError, match="no link 'beam'.*crank, rod"):
        resolve_patterns("beam", study)
    sweep = define_sweep(study, "FF,RR", axes=[parse_axis("mechanism.links.1.lpm_units=4,8")])
    assert [t.pattern for t in sweep.tasks] == ["RR", "RR", "FF", "FF"]
    assert [[x.flexible for x in t.study.mechanism.links] for t in sweep.tasks[1:3]] == [[False, False], [True, True]]
    assert [t.study.mechanism.links[1].lpm_units for t in sweep.tasks] == [4, 8, 4, 8]
    assert len({t.hash for t in sweep.tasks}) == 4
