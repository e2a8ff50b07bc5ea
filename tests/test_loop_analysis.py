"""control.loop_analysis and the controllers' linear forms (control.controllers, control.pd_lqr, control.lti):
margins against a closed form, linear forms against the controllers' own update, and the delay margin
against the nonlinear loop."""

import math

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.control import loop_analysis as la
from fbl_cli.control import lti
from fbl_cli.control.closed_loop import simulate_closed_loop
from fbl_cli.control.controllers import step_reference
from fbl_cli.control.perturb import LoopImperfections
from fbl_cli.control.plant import Actuator, build_plant, pose_tables
from fbl_cli.control.run import _controller
from fbl_cli.schema import Step
from fbl_cli.schema.load import load_study

STUDY = "studies/thesis.yaml"


def _first_order(a=5.0, b=1.0, k=50.0, Ts=1e-3):
    """P(s) = b/(s - a) under u = -k y with a zero-order hold: L(z) = c/(z - p), p = e^(a Ts),
    c = k b (p - 1)/a; the closed-loop pole z = p - c."""
    p = math.exp(a * Ts)
    c = k * b * (p - 1) / a
    plant = la.sampled_plant([[a]], [[b]], [[1.0]], Ts)
    return plant, lti.static([[-k]]), p, c, Ts


def test_margins_of_an_unstable_first_order_loop_match_the_closed_form():
    plant, ctl, p, c, Ts = _first_order()
    m = la.analyse(plant, ctl, np.array([1.0]))
    assert m.stable and m.open_loop_unstable == 1
    assert m.closed_loop_poles[0] == pytest.approx(math.log(p - c) / Ts, rel=1e-9)
    # the gain can fall to (p - 1)/c (pole at z = 1) and rise to (p + 1)/c (pole at z = -1)
    assert m.gain_margin_lower == pytest.approx(20 * math.log10((p - 1) / c), rel=1e-9)
    assert m.gain_margin_upper == pytest.approx(20 * math.log10((p + 1) / c), rel=1e-9)
    # |e^(j th) - p| = c at the crossover; the phase margin is pi + arg L there
    th = math.acos((1 + p * p - c * c) / (2 * p))
    pm = math.pi - np.angle(np.exp(1j * th) - p)
    assert m.crossover_frequency == pytest.approx(th / Ts, rel=1e-9)
    assert m.phase_margin == pytest.approx(pm, rel=1e-9)
    assert m.phase_delay_margin == pytest.approx(pm / (th / Ts), rel=1e-9)
    # a whole number of samples is z^-n exactly: stable while n th < pm, so the margin lies in that sample
    n = math.floor(pm / th)
    assert n * Ts <= m.delay_margin <= (n + 1) * Ts
    assert m.peak_sensitivity == pytest.approx(np.max(np.abs(1 / (1 + m.L))))


def test_an_unstable_loop_is_named_unstable_and_its_margins_not_defined():
    plant = _first_order(k=3.0)[0]  # c < p - 1: the gain is below what holds the pole
    m = la.analyse(plant, lti.static([[-3.0]]), np.array([1.0]))
    assert not m.stable and m.spectral_radius > 1
    # the one closed-loop pole z = p - c (independent: the scalar loop's own algebra) is outside the unit circle
    assert m.closed_loop_poles.size == 1 and m.closed_loop_poles[0].real > 0
    assert m.margin_note == "not defined: closed loop unstable (1 RHP pole)"
    row = m.row()
    assert row["stable [-]"] is False and row["margin_note"] == m.margin_note
    for col in ("gain_margin_upper [dB]", "gain_margin_lower [dB]", "phase_margin [deg]", "delay_margin [s]",
                "phase_delay_margin [s]", "peak_sensitivity [-]", "crossover_frequency [rad/s]"):
        assert row[col] is None, col  # empty in loop_margins.csv, null in control.json: never a number
    assert la.delay_margin(plant.plant, lti.static([[-3.0]]), np.array([1.0]), 1e-3) == 0.0  # the function's contract


def test_a_stable_loop_has_no_margin_note():
    plant, ctl, *_ = _first_order()
    m = la.analyse(plant, ctl, np.array([1.0]))
    assert m.stable and m.margin_note == "" and m.row()["delay_margin [s]"] > 0


def test_delay_weights_are_the_loops_interpolation():
    """(1 - f) y[k-m] + f y[k-m-1] for d = (m + f) Ts, as closed_loop._Loop.measure interpolates."""
    Ts = 7e-4
    w = la.delay_weights(2.3 * Ts, Ts)
    np.testing.assert_allclose(w, [0, 0, 0.7, 0.3], atol=1e-12)
    y = np.sin(np.arange(20) * 0.3)
    k = 10
    assert w @ y[k - np.arange(len(w))] == pytest.approx(np.interp((k - 2.3) * Ts, np.arange(20) * Ts, y))
    np.testing.assert_allclose(la.loop_delays(0.0, True, Ts), [0.0, 1.0])


def test_torque_filter_and_hold_match_an_augmented_continuous_plant():
    """The sampled plant with the low-pass equals the exact ZOH samples of x' = A x + B T, T' = (u - T)/tau."""
    import scipy.linalg as sla

    A, B, C, Ts, tau = np.array([[0.0, 1.0], [4.0, -0.1]]), np.array([[0.0], [2.0]]), np.array([[1.0, 0.0]]), 1e-3, 6e-3
    sp = la.sampled_plant(A, B, C, Ts, tau, torque_factor=0.8)
    Aa = np.block([[A, 0.8 * B], [np.zeros((1, 2)), np.array([[-1 / tau]])]])
    M = sla.expm(np.block([[Aa, np.array([[0], [0], [1 / tau]])], [np.zeros((1, 4))]]) * Ts)
    np.testing.assert_allclose(sp.plant.A, M[:3, :3], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sp.plant.B, M[:3, 3:], rtol=1e-10, atol=1e-14)


@pytest.fixture(scope="module")
def thesis():
    study = load_study(STUDY)
    plant, tables = build_plant(study), pose_tables(study)
    limit = Actuator(study.motor, study.control.command, study.control.command_filter).limit
    ctls, cache = {}, {}
    for spec in study.control.controllers:
        spec = spec.model_copy(update={"sample_time": spec.sample_time or study.integrator.step})
        ctls[spec.name] = _controller(spec, study, tables, plant, limit, cache)
    return study, plant, tables, ctls


def _assert_linear_form_is_update(ctl, q, t0, at, dy):
    """The controller's update with the measurement deviations ``dy`` (samples, measures) about the pose ``at``,
    minus its update at the pose, from ``t0``: its linear form's response to ``dy`` at ``q``."""

    def run(dev):
        ctl.reset()
        return np.array([ctl.update(t0 + k * ctl.sample_time, {n: at[n] + d for n, d in zip(ctl.measures, row)})
                         for k, row in enumerate(dev)])

    nonlinear = run(dy) - run(np.zeros_like(dy))
    linear = ctl.linear_form(q).simulate(dy)[:, 0]
    np.testing.assert_allclose(nonlinear, linear, rtol=1e-4, atol=1e-4 * np.max(np.abs(linear)))


@pytest.mark.parametrize("name", ["pd_actuator", "pd_coupler", "pd_lqr", "designed"])
def test_linear_form_is_the_controllers_own_update(thesis, name):
    """Small measurement deviations at a held pose: the controller's update minus its update at the pose
    equals its linear form's response (gravity compensation to second order, no saturation)."""
    _, _, tables, ctls = thesis
    ctl = ctls[name]
    q = 0.6
    if hasattr(ctl, "move_time"):
        t0 = ctl.move_time + 0.05  # the shaped move is over: the reference holds
        ctl.reference = step_reference((Step(at=0.0, target=q),))
        ctl._feedforward = np.zeros_like(ctl._feedforward)
        ctl._coupler = np.full_like(ctl._coupler, float(tables.at("coupler_angle", q)))
        ctl._coupler_rate = np.zeros_like(ctl._coupler_rate)
    else:
        t0 = 0.0
        ctl.reference = step_reference((Step(at=0.0, target=q),))
    at = {"motor_angle": q, "coupler_angle": float(tables.at("coupler_angle", q)), "b_horizontal_deflection": 0.0}
    if hasattr(ctl, "y_op"):
        at.update({o: v for o, v in zip(ctl.spec.outputs, ctl.y_op) if o == "b_horizontal_deflection"})
    rng = np.random.default_rng(1)
    dy = 1e-6 * rng.standard_normal((60, len(ctl.measures)))
    dy[:, [i for i, n in enumerate(ctl.measures) if n.endswith("deflection")]] *= 1e-3  # metres
    _assert_linear_form_is_update(ctl, q, t0, at, dy)


@pytest.mark.parametrize("fields", [
    {"observer_bandwidth": 15.0}, {"observer_bandwidth": 15.0, "observer_fade": True},
    {"integral_rate": 8.0, "integral_fade": True}, {"integral_rate": 8.0, "integral_band": 0.02},
])
def test_designed_options_linear_form_is_their_own_update(thesis, fields):
    """The designed controller's options (disturbance observer, faded or banded integral): at a held pose their
    linear form is what their update does with small measurement deviations, as for the defaults above."""
    study, plant, tables, _ = thesis
    spec = next(c for c in study.control.controllers if c.type == "designed")
    spec = spec.model_copy(update={"sample_time": study.integrator.step, **fields})
    limit = Actuator(study.motor, study.control.command, study.control.command_filter).limit
    ctl = _controller(spec, study, tables, plant, limit, {})
    q = 0.6
    t0 = ctl.move_time + 0.05
    ctl.reference = step_reference((Step(at=0.0, target=q),))
    ctl._feedforward = np.zeros_like(ctl._feedforward)
    ctl._coupler = np.full_like(ctl._coupler, float(tables.at("coupler_angle", q)))
    ctl._coupler_rate = np.zeros_like(ctl._coupler_rate)
    at = {"motor_angle": q, "coupler_angle": float(tables.at("coupler_angle", q))}
    # the rate estimates start at the pose: no first-sample spike, which would saturate the command the observer reads
    ctl.rate.initial, ctl.coupler_rate.initial = at["motor_angle"], at["coupler_angle"]
    dy = 1e-6 * np.random.default_rng(2).standard_normal((200, 2))
    _assert_linear_form_is_update(ctl, q, t0, at, dy)


@pytest.mark.parametrize("changes, quiet_at, lost_at", [
    ({"bandwidth": 20.0, "target_rise_time": 0.07, "coupler_span": None, "damping_ratio": 0.8,
      "inertia_schedule": False}, 0.7, 1.25),  # as issue 14 measured it
    ({}, 0.45, 1.25),  # the robust defaults (issue 14 item 6)
])
def test_delay_margin_at_the_toggle_brackets_the_nonlinear_loop(thesis, changes, quiet_at, lost_at):
    """The designed controller rests just off the toggle after the return; the delay margin predicted there
    brackets where the nonlinear loop, 0 -> 1.57 rad -> 0, loses stability at the toggle: bounded and quiet
    at ``quiet_at`` of it, a limit cycle or a runaway at ``lost_at`` of it. Measured: the former design
    2.42 ms predicted, quiet at 1.9 ms, a limit cycle at 2.2 ms; the defaults 10.0 ms predicted, quiet at
    4.5 ms, a limit cycle at 4.9 ms (the 0.05 s design without the inertia schedule: 8.4 ms predicted, quiet
    at 5.0 ms, a limit cycle at 5.5 ms). The toggle's limit cycle is large, through the branch crossing, so it
    sets in below the small-signal margin: for the defaults at less than half of it."""
    study, plant, tables, _ = thesis
    spec = next(c for c in study.control.controllers if c.name == "designed")
    spec = spec.model_copy(update={"sample_time": study.integrator.step, **changes})
    actuator = Actuator(study.motor, study.control.command, study.control.command_filter)
    ref = step_reference(study.control.steps)

    def run(delay):
        ctl = _controller(spec, study, tables, plant, actuator.limit, {})
        res = simulate_closed_loop(plant, ctl, actuator, lambda t: float(ref.evaluate(t)[0]), study.control.duration,
                                   mb.SolverOptions.of(study.integrator), bounds={"motor_angle": 2 * math.pi},
                                   imperfections=LoopImperfections(measurement_delay=delay))
        return ctl, res

    ctl, nominal = run(0.0)
    tr = nominal.trajectory
    rest = la.Rest(plant.built, tr.q[-1], float(tr.u[-1, 0]))
    found = la.analyse_loops(study, study.pattern, {"designed": ctl}, plant.reflected_inertia,
                             poses=[], rests={"designed": rest})
    m = found.margins[0]
    assert m.stable and 1e-3 < m.delay_margin < 2e-2, m.row()
    for factor, stays in ((quiet_at, True), (lost_at, False)):
        _, res = run(factor * m.delay_margin)
        t, u = res.trajectory.t, res.trajectory.u[:, 0]
        last = t > 1.7  # the last 0.3 s of the hold at the toggle
        quiet = res.success and np.ptp(u[last]) < 0.5
        assert quiet == stays, (factor, res.message, np.ptp(u[last]) if last.any() else None)


def test_the_loop_analysis_of_a_perturbed_plant_has_the_plants_rotor_and_filter(thesis):
    """control.plant halving the rotor and lengthening the torque filter: the margins fbl control reports at the
    target equal those of the nominal controller closed on a study that simply has that rotor and filter (a
    second route: no plant block, the loop's filter read from the study itself), and differ from the nominal
    plant's (the rotor is most of the inertia the motor sees, so the margins move)."""
    from fbl_cli.control.perturb import plant_study
    from fbl_cli.control.run import run_control
    from fbl_cli.schema import PlantPerturbation

    study, _, _, ctls = thesis
    fields = {"motor.rotor_inertia": "x0.5", "motor.torque_filter_time_constant": "x1.5"}
    perturbed = study.model_copy(update={"control": study.control.model_copy(update={
        "plant": PlantPerturbation(fields=fields), "uncertainty": None})})
    result = run_control(perturbed, names=["designed"])
    reported = next(m for m in result.loop_analysis.margins if m.pose == "target 1")
    real = plant_study(perturbed)
    assert real.motor.rotor_inertia == pytest.approx(0.5 * study.motor.rotor_inertia)
    pose = [("target 1", 1.5707963)]
    ran = ctls["designed"].with_gain(result.runs[0].metrics["loop_gain_estimate [-]"])  # as its run froze it
    direct = la.analyse_loops(real, study.pattern, {"designed": ran}, real.motor.reflected_inertia(),
                              poses=pose).margins[0]
    nominal = la.analyse_loops(study, study.pattern, {"designed": ctls["designed"]},
                               study.motor.reflected_inertia(), poses=pose).margins[0]
    assert reported.delay_margin == pytest.approx(direct.delay_margin, rel=1e-9)
    assert reported.phase_margin == pytest.approx(direct.phase_margin, rel=1e-9)
    assert abs(reported.crossover_frequency / nominal.crossover_frequency - 1) > 0.02


def test_pd_lqr_design_names_the_channel_its_reduction_does_not_represent(thesis):
    """control.pd_lqr (issue 14 item 8): the thesis's order-4 reduction keeps the motor and coupler angles (under
    5 % median error over 0.1-1e5 rad/s, measured 3.1 %) but not the coupler's deflection (18.5 %, its worst at
    its 1.4 Hz notch), which the estimator measures: a warning says so."""
    d = thesis[3]["pd_lqr"].design
    assert d["reduction_median_error_motor_angle [-]"] < 0.05
    assert d["reduction_median_error_coupler_angle [-]"] < 0.05
    assert d["reduction_median_error_b_horizontal_deflection [-]"] > 0.1
    assert 2 * math.pi * 1.2 < d["reduction_max_error_frequency_b_horizontal_deflection [rad/s]"] < 2 * math.pi * 1.6
    assert len(d["warnings"]) == 1 and "b_horizontal_deflection" in d["warnings"][0]


def test_fbl_control_writes_the_loop_analysis(tmp_path):
    """cli.control / output.control_report / output.loop_plots: loop_margins.csv (a row per pose, the return at
    the loop's rest), loop_bode.csv, loop_margins.png and control.json's loop_analysis; --no-margins: none."""
    import json

    import pandas as pd
    from click.testing import CliRunner

    from fbl_cli.cli.main import main as cli

    out = tmp_path / "m"
    res = CliRunner().invoke(cli, ["control", STUDY, "-c", "designed", "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    rows = pd.read_csv(out / "loop_margins.csv")
    assert list(rows["pose"]) == ["home", "mid-move 1/mid-move 2", "target 1", "return (the loop's rest)"]
    assert list(rows["stable [-]"]) == [False, True, True, True]
    assert rows["delay_margin [s]"].iloc[1:].gt(1e-3).all()
    # home is the exact toggle trim, linearly unstable: its margins are empty and the note says why
    assert rows[["gain_margin_upper [dB]", "phase_margin [deg]", "delay_margin [s]",
                 "peak_sensitivity [-]"]].iloc[0].isna().all()
    assert rows["margin_note"].iloc[0].startswith("not defined: closed loop unstable (")
    assert rows["margin_note"].iloc[1:].isna().all()
    bode = pd.read_csv(out / "loop_bode.csv")
    assert len(bode) == 4 * la.GRID and (out / "loop_margins.png").stat().st_size > 10_000
    saved = json.loads((out / "control.json").read_text())["loop_analysis"]["margins"]
    assert [m["pose"] for m in saved] == list(rows["pose"])
    bare = tmp_path / "n"
    res = CliRunner().invoke(cli, ["control", STUDY, "-c", "designed", "-o", str(bare), "-q", "--no-margins"])
    assert res.exit_code == 0, res.output
    assert not (bare / "loop_margins.csv").exists() and "loop_analysis" not in json.loads(
        (bare / "control.json").read_text())


@pytest.mark.parametrize("n", [1, 3, 9, 40])
def test_discrete_block_response_is_the_transfer_matrix(n):
    """control.lti.Discrete.response (Hessenberg form, banded solves) against C (zI - A)^-1 B + D solved directly."""
    rng = np.random.default_rng(n)
    A, B = 0.3 * rng.standard_normal((n, n)), rng.standard_normal((n, 2))
    C, D = rng.standard_normal((3, n)), rng.standard_normal((3, 2))
    z = np.exp(1j * np.linspace(0.01, 3.1, 40)) * 1.1
    direct = np.array([C @ np.linalg.solve(zk * np.eye(n) - A, B) + D for zk in z])
    np.testing.assert_allclose(lti.Discrete(A, B, C, D).response(z), direct, rtol=1e-10, atol=1e-12)
    y = rng.standard_normal((5, 2))  # and simulate is the same recursion
    x, out = np.zeros(n), []
    for yk in y:
        out.append(C @ x + D @ yk)
        x = A @ x + B @ yk
    np.testing.assert_allclose(lti.Discrete(A, B, C, D).simulate(y), np.array(out), rtol=1e-12)


def test_margins_of_a_loop_with_an_integrator_are_where_its_poles_cross():
    """A PI u = -(k + ki Ts/(z - 1)) y on the unstable first-order plant: the controller's pole at z = 1 makes
    |L(1)| infinite (critical gain 0, no bound there, and no failed evaluation); each finite gain margin is where
    the sampled closed loop's eigenvalues (independent of the frequency response) cross the unit circle:
    stable at 0.99 of it, unstable at 1.01."""
    plant, _, _, _, Ts = _first_order()
    k, ki = 50.0, 20.0

    def pi(scale):
        return lti.added(lti.static([[-scale * k]]), lti.siso(1.0, ki * Ts, -scale, 0.0))

    m = la.analyse(plant, pi(1.0), np.array([1.0]))
    assert m.stable and m.delay_margin > 0
    finite = [g for g in (m.gain_margin_lower, m.gain_margin_upper) if math.isfinite(g)]
    assert finite
    for g in finite:
        G = 10 ** (g / 20)
        radius = [la.spectral_radius(la.closed_loop_matrix(plant.plant, pi(G * f), np.array([1.0])))
                  for f in (0.99, 1.01)]
        assert (radius[0] < 1) != (radius[1] < 1), (g, radius)


def test_loop_analysis_takes_a_runs_frozen_gain_estimate():
    """A designed controller with ``gain_window`` is analysed as its run ran it: the loop queue hands the analysis
    the built controller with the estimate its run froze (``loop_gain_estimate [-]`` in the run's metrics) as a
    fixed gain, whose linear form is the feedback over it (c (K - G) + G); the built controller itself is left
    as it was, and a run without the metric is analysed as built."""
    from types import SimpleNamespace

    from fbl_cli.control.controllers import Designed, gravity_slope
    from fbl_cli.control.loop_queue import LoopQueue
    from fbl_cli.schema import DesignedController

    study = load_study("studies/thesis.yaml")
    tables = pose_tables(study)
    Ts = study.integrator.step
    ctl = Designed(DesignedController(name="d", sample_time=Ts, gain_window=(0.1, 0.9), gain_fade=False), study, tables,
                   study.control.steps, 9.45, 1e-4)
    queue = LoopQueue(None, {"d": ctl}, None, None, background=False)
    z = np.exp(1j * np.linspace(0.05, 3.0, 7))
    q = 0.785
    K = ctl.linear_form(q).response(z)
    G = np.array([gravity_slope(ctl.spec.gravity_compensation, study, tables, q), 0.0])
    ran = queue._controller(SimpleNamespace(name="d", metrics={"loop_gain_estimate [-]": 1.25}))
    assert ran is not ctl and ran.gain_estimate.gain == 1.25 and ctl.gain_estimate.gain == 1.0
    assert ran.linear_form(q).response(z) == pytest.approx((K - G) / 1.25 + G, rel=1e-9, abs=1e-12)
    assert queue._controller(SimpleNamespace(name="d", metrics={})) is ctl
