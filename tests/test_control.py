"""Closed-loop control of the thesis six-bar: what the thesis's controllers do on this model, and the
designed controller against the thesis's stated result, checked against physical bounds."""

import json
import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from fbl_cli.control.run import BRANCH_TOLERANCE, THESIS_TARGETS, run_control

# The thesis's stated closed-loop result (sec. 5.0.3, ch. 6; docs/thesis.md#headline-results-figs-56-57): written here, not imported
THESIS_RISE, THESIS_SETTLING, THESIS_SUPPRESSION = 0.1, 0.2, 0.06  # [s]
NO_OVERSHOOT = 2.0  # [%]: 'no overshoot', read as within the 2 % settling band
from fbl_cli.cli.main import main
from fbl_cli.schema.load import load_study


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


@pytest.fixture(scope="module")
def result(thesis):
    return run_control(thesis)  # every default controller, the study's (motor-shaft) reading


def run(result, name):
    return next(r for r in result.runs if r.name == name)


def test_torque_never_exceeds_the_limit(result):
    assert result.torque_limit == pytest.approx(0.45 * 21.0)
    for r in result.runs:
        u = r.frame["applied_torque [N m]"].to_numpy()
        assert np.max(np.abs(u)) <= result.torque_limit * (1 + 1e-12), r.name


def test_targets_are_the_thesis_s():
    assert THESIS_TARGETS == {"rise_time [s]": THESIS_RISE, "settling_time [s]": THESIS_SETTLING,
                              "overshoot [%]": NO_OVERSHOOT, "vibration_suppression_time [s]": THESIS_SUPPRESSION}


def test_designed_controller_meets_the_thesis_targets(result):
    """Rise, settling, overshoot and the branch within the thesis's figures, and the vibration, measured from the
    step as the thesis does (issue 14 item 5), suppressed within 0.06 s: with the robust defaults (issue 14
    item 6: 10 Hz, a 0.05 s target rise, the coupler feedback scheduled) 0.056 s; the former 20 Hz design
    took 0.072 s and missed it."""
    m = run(result, "designed").metrics
    assert run(result, "designed").status == "ok" and m["meets_thesis_targets [-]"]
    assert m["vibration_suppression_time [s]"] <= THESIS_SUPPRESSION
    for k in (1, 2):
        assert m[f"step{k}_rise_time [s]"] <= THESIS_RISE
        assert m[f"step{k}_settling_time [s]"] <= THESIS_SETTLING
        assert m[f"step{k}_overshoot [%]"] <= NO_OVERSHOOT
    assert m["right_branch [-]"] and abs(m["final_coupler_angle [rad]"]) < 0.02


def test_designed_rise_is_never_faster_than_the_bang_bang_bound(result):
    """A physics check on the simulation: no controller under the limit beats the time-optimal move."""
    bound = result.bounds["minimum_time_rise_motor_shaft_reading [s]"]
    assert 0.015 < bound < 0.025  # docs/thesis.md#what-closed-loop-control-meets-on-this-model: about 0.04 s arrival at 9.45 N m
    for r in result.runs:
        if r.metrics.get("step1_risen [-]"):
            assert r.metrics["step1_rise_time [s]"] >= bound, r.name


def test_branch_check_catches_the_flipped_four_bar(result):
    """Thesis PD on the motor angle: q returns to ~0 but the four-bar ends on its other branch."""
    m = run(result, "pd_actuator").metrics
    assert abs(m["coupler_branch_error [rad]"]) > 5 * BRANCH_TOLERANCE and not m["right_branch [-]"]
    q_end = run(result, "pd_actuator").frame["motor_angle [rad]"].iloc[-1]
    assert abs(q_end) < 0.1  # the motor angle alone looks fine


def test_thesis_gains_do_not_give_the_thesis_result(result):
    """Kp 2.0, Kd 0.0667, N 100 overshoot a 1.57 rad step by tens of percent on this model (the thesis
    reports none); on the coupler angle the loop runs away at the return to the toggle."""
    assert run(result, "pd_actuator").metrics["step1_overshoot [%]"] > 20.0
    coupler = run(result, "pd_coupler")
    assert not coupler.success and "ran away" in coupler.message
    # issue 16.7: what the record reached before the runaway is no overshoot of the step (8.5 % was shown)
    assert math.isnan(coupler.metrics["step2_overshoot [%]"]) and math.isnan(coupler.metrics["step2_steady_state_error [rad]"])
    assert coupler.metrics["step1_overshoot [%]"] > 20.0  # the first step's record is whole


def test_literal_pd_lqr_fights_tracking(result):
    """LQR regulating the reduced state to the operating point holds q away from the reference;
    acting on the deviation from the reference's steady state it tracks much closer."""
    literal, deviation = run(result, "pd_lqr_literal").metrics, run(result, "pd_lqr").metrics
    assert abs(literal["step1_steady_state_error [rad]"]) > 0.2
    assert abs(deviation["step1_steady_state_error [rad]"]) < 0.5 * abs(literal["step1_steady_state_error [rad]"])


def test_pd_lqr_design_is_reduced_and_stable(result):
    d = run(result, "pd_lqr").design
    assert d["unstable_order"] == 1 and d["reduced_order"] == 4  # one real RHP pole kept exactly
    assert d["regulator_stable_on_full_model"]
    assert np.all(np.real(d["open_loop_unstable_poles"]) > 0)


def test_output_reading_is_bounded_by_physics(thesis):
    """With 0.45 N m at the output the fastest rise is ~0.09 s (bang-bang): the designed controller,
    which may use 80 % of the limit, is slower than that bound and says so, not faster."""
    motor = thesis.motor.model_copy(update={"torque_limit_at": "output"})
    res = run_control(thesis.model_copy(update={"motor": motor}), names=["designed"])
    m = res.runs[0].metrics
    bound = res.bounds["minimum_time_rise_output_reading [s]"]
    assert bound == pytest.approx(0.0904, abs=2e-3)
    assert m["step1_rise_time [s]"] > bound and not m["meets_thesis_targets [-]"]
    assert np.max(np.abs(res.runs[0].frame["applied_torque [N m]"])) <= 0.45 * (1 + 1e-12)


def _study_with(tmp_path, control):
    data = yaml.safe_load(open("studies/thesis.yaml"))
    data["control"] = control
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("control, field", [
    ({"controllers": [{"name": "x", "type": "pd_lqr", "outputs": ["motor_angle", "nonexistent"]}]}, "outputs"),
    ({"controllers": [{"name": "x", "type": "pd_lqr", "order": 5000}]}, "order"),
    ({"controllers": [{"name": "x", "type": "pd", "kp": -1.0}]}, "kp"),
    ({"controllers": [{"name": "x", "type": "pd", "kd": float("nan")}]}, "kd"),
    ({"controllers": [{"name": "x", "type": "pd", "sample_time": 0.5}]}, "sample_time"),
])
def test_bad_controller_input_is_one_line_exit_2(tmp_path, control, field):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", str(_study_with(tmp_path, control)), "-o", str(out), "-q"])
    assert res.exit_code == 2, res.output
    assert field in res.output and len(res.output.strip().splitlines()) == 1
    assert not out.exists()


def test_unknown_controller_name_is_refused(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", "studies/thesis.yaml", "-c", "nope", "-o", str(out), "-q"])
    assert res.exit_code == 2 and "--controller" in res.output and not out.exists()


def test_cli_writes_the_control_report(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", "studies/thesis.yaml", "-c", "designed", "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    for name in ("designed_timeseries.csv", "control_summary.csv", "control.json", "tracking.png", "torque.png",
                 "deflection.png"):
        assert (out / name).exists(), name
    assert "thesis" in res.output and "designed" in res.output
    import pandas as pd
    summary = pd.read_csv(out / "control_summary.csv")
    assert summary.loc[0, "status"] == "ok" and not math.isnan(summary.loc[0, "step2_rise_time [s]"])
    doc = json.loads((out / "control.json").read_text())  # provenance, as every run folder's (issue 16.4)
    assert doc["command"] == f"fbl control studies/thesis.yaml -c designed -o {out} -q" and doc["compute_time [s]"] > 0
    assert len(doc["study_hash"]) == 64 and "numpy" in doc["versions"]
    # --check: designed runs ok and meets the thesis's targets; the thesis's PD on q does not (exit 1)
    res = CliRunner().invoke(main, ["control", "studies/thesis.yaml", "-c", "designed", "-o", str(tmp_path / "c"),
                                    "-q", "--check", "--no-margins"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["control", "studies/thesis.yaml", "-c", "pd_actuator", "-o", str(tmp_path / "d"),
                                    "-q", "--check", "--no-margins"])
    assert res.exit_code == 1 and "pd_actuator" in res.output.splitlines()[-1]
    assert (tmp_path / "d" / "control_summary.csv").exists()  # written all the same


def test_control_plots_of_runs_that_drew_nothing_or_unicode_names_warn_nothing():
    """Issue 12.15: matplotlib's "No artists with labels" (nothing to draw) and missing-glyph warnings (a CJK
    controller name) no longer reach the terminal; the name is kept, drawn with '?' where the font lacks it."""
    import warnings

    import matplotlib.pyplot as plt
    import pandas as pd

    from fbl_cli.control.run import ControllerRun, ControlResult
    from fbl_cli.output.control_report import plot_deflections, plot_torque, plot_tracking

    frame = pd.DataFrame({"time [s]": [0.0, 0.1], "reference [rad]": [0.0, 0.3], "motor_angle [rad]": [0.0, 0.2],
                          "coupler_angle [rad]": [0.0, 0.1], "coupler_angle_reference [rad]": [0.0, 0.1],
                          "applied_torque [N m]": [0.0, 1.0], "a_horizontal_deflection [m]": [0.0, 1e-6]})
    nothing = ControlResult("FFR-RR", 9.45, "output", [ControllerRun("pd", "pd", False, "design: failed")])
    unicode = ControlResult("FFR-RR", 9.45, "output", [ControllerRun("制御 é", "pd", True, "", frame)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for result in (nothing, unicode):
            figures = [plot_tracking(result), plot_torque(result), plot_deflections(result, ["a"])]
            for fig in figures:
                fig.canvas.draw()
                plt.close(fig)
    assert [str(w.message) for w in caught] == []
    labels = plot_torque(unicode).axes[0].get_legend_handles_labels()[1]
    assert labels[0] == "?? é" and labels[1].startswith("limit")


# ---------------------------------------------------------------- the report's figures (issue 16 item 5)


def _drawn(fig):
    import matplotlib

    matplotlib.use("Agg")
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def test_tracking_draws_the_reference_each_controller_tracks(result):
    import matplotlib.pyplot as plt
    from fbl_cli.output.control_report import plot_tracking, tracked_reference

    kinds = {r.name: tracked_reference(r) for r in result.runs}
    assert kinds == {"pd_actuator": "step", "pd_coupler": "coupler", "pd_lqr": "coupler",
                     "pd_lqr_literal": "coupler", "designed": "shaped"}
    fig = plot_tracking(result)
    ax_q, ax_c = fig.axes
    by_label = {ln.get_label(): ln for ax in (ax_q, ax_c) for ln in ax.lines}
    shaped = by_label["shaped move q_s: tracked by designed"]
    assert shaped in ax_q.lines
    designed = run(result, "designed").frame
    t = designed["time [s]"].to_numpy()
    np.testing.assert_allclose(np.interp(t, *shaped.get_data()), designed["shaped_reference [rad]"], atol=1e-12)
    assert len(shaped.get_xdata()) < len(t) / 2  # the holds drawn from their ends
    assert by_label["step q_ref: tracked by pd_actuator"] in ax_q.lines
    assert by_label["\u03b82(q_ref): tracked by pd_coupler, pd_lqr, pd_lqr_literal"] in ax_c.lines
    renderer = _drawn(fig)
    for ax in (ax_q, ax_c):  # beside the axes: the legend covers no curve
        assert not ax.get_legend().get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
    plt.close(fig)


def test_torque_legend_is_off_the_data_and_the_limit_named_above_its_line(result):
    import matplotlib.pyplot as plt
    from fbl_cli.output.control_report import plot_torque

    fig = plot_torque(result)
    ax = fig.axes[0]
    renderer = _drawn(fig)
    frame = ax.get_window_extent(renderer)
    legend = ax.get_legend().get_window_extent(renderer)
    assert not legend.overlaps(frame)  # PD-LQR's fall to the limit stays in view
    (note,) = [t for t in ax.texts if t.get_text().startswith("limit")]
    box = note.get_window_extent(renderer)
    line_y = ax.transData.transform((0, result.torque_limit))[1]
    assert line_y < box.y0 and box.y1 <= frame.y1  # above its line, inside the axes
    peaks = [float(np.max(np.abs(r.frame["applied_torque [N m]"]))) for r in result.runs]
    lo, hi = ax.get_ylim()
    assert -lo > max(peaks) and hi > max(peaks)
    plt.close(fig)


def test_design_plot_is_a_readable_grid_with_the_dominant_poles_in_view(result, tmp_path):
    import matplotlib.pyplot as plt
    from fbl_cli.output.control_report import dominant_rate, plot_design
    from fbl_cli.output.files import save_figure

    r = run(result, "pd_lqr")
    fig = plot_design(r)
    renderer = _drawn(fig)
    texts = [t for ax in fig.axes for t in ax.texts + [ax.title, ax.xaxis.label, ax.yaxis.label]
             + ax.get_xticklabels() + ax.get_yticklabels() if t.get_text()]
    assert min(t.get_fontsize() for t in texts) >= 7.5
    ax_p, ax_all = fig.axes[3], fig.axes[4]
    rate = dominant_rate()
    assert rate == pytest.approx(200.0)
    x0, x1 = ax_p.get_xlim()
    assert -1.1 * rate <= x0 < -rate and x1 > 0  # the dominant region, not out to -1e4
    poles = np.concatenate([np.asarray(r.design[k], complex) for k in
                            ("closed_loop_poles_reduced", "closed_loop_poles_full")])
    slow = poles[poles.real > -rate]
    y0, y1 = ax_p.get_ylim()
    assert len(slow) >= 4 and np.all((slow.imag > y0) & (slow.imag < y1) & (slow.real > x0) & (slow.real < x1))
    assert "faster, not shown here" in ax_p.get_title()
    a0, a1 = ax_all.get_xlim()
    b0, b1 = ax_all.get_ylim()
    assert np.all((poles.real > a0) & (poles.real < a1) & (poles.imag > b0) & (poles.imag < b1))  # every pole
    for a, b in [(fig.axes[i], fig.axes[j]) for i in range(5) for j in range(i)]:
        assert not a.get_window_extent(renderer).overlaps(b.get_window_extent(renderer))
    canvas = fig.bbox  # written as laid out, not cropped to a measured box: every panel's labels on the canvas
    for box in [ax.get_tightbbox(renderer) for ax in fig.axes] + [fig._suptitle.get_window_extent(renderer)]:
        assert canvas.x0 <= box.x0 and box.x1 <= canvas.x1 and canvas.y0 <= box.y0 and box.y1 <= canvas.y1
    png = save_figure(fig, tmp_path / "design")[0]
    height, width = plt.imread(png).shape[:2]
    assert width <= 1800 and height >= 0.55 * width  # a grid, not a 2197 x 503 strip


# ---------------------------------------------------------------- honest status (issue 14 item 4, issue 16 item 2)


def test_status_of_the_thesis_controllers_says_how_each_ran(result):
    """PD on q ends on the other branch and PD-LQR diverges late: neither is ok any more (both read ok before)."""
    status = {r.name: r.status for r in result.runs}
    assert status == {"pd_actuator": "degraded", "pd_coupler": "failed", "pd_lqr": "degraded",
                      "pd_lqr_literal": "degraded", "designed": "ok"}
    reason = {r.name: r.reason for r in result.runs}
    assert "branch lost" in reason["pd_actuator"]
    assert "limit cycle" in reason["pd_lqr"] or "growth" in reason["pd_lqr"]
    assert "not settled" in reason["pd_lqr_literal"]
    assert "ran away" in reason["pd_coupler"] and reason["designed"] == ""
    assert result.success and not result.meets_targets  # every controller ran and was judged
    frame = result.to_frame()
    assert list(frame["status"]) == list(status.values())


def test_metrics_of_a_run_cut_short_never_crash(thesis, result):
    """A runaway shortens the record: a step it never reached is n/a (not settled), not a ValueError, and a
    hold the record stops short of is not settled either (staying in the band to its end cannot be shown)."""
    from fbl_cli.control.plant import pose_tables
    from fbl_cli.control.run import run_metrics

    frame = run(result, "designed").frame
    short = frame[frame["time [s]"] <= 0.5].reset_index(drop=True)
    m = run_metrics(short, thesis, "FFR-RR", pose_tables(thesis), result.torque_limit)
    assert not m["step1_settled [-]"] and m["step1_risen [-]"] and m["step1_rise_time [s]"] < 0.1
    assert not m["step2_settled [-]"] and math.isnan(m["step2_rise_time [s]"])
    assert math.isnan(m["step1_vibration_suppression_time_b [s]"]) and m["vibration_suppression_time [s]"] == math.inf
    assert not m["meets_thesis_targets [-]"]
    whole = run_metrics(frame, thesis, "FFR-RR", pose_tables(thesis), result.torque_limit)
    assert whole["step1_settled [-]"] and whole["step2_settled [-]"]  # the whole run: both holds complete
    tiny = frame.iloc[:1].reset_index(drop=True)
    m = run_metrics(tiny, thesis, "FFR-RR", pose_tables(thesis), result.torque_limit)
    assert not m["step1_settled [-]"] and not m["meets_thesis_targets [-]"]


def _frame(t, q, u):
    import pandas as pd

    return pd.DataFrame({"time [s]": t, "motor_angle [rad]": q, "applied_torque [N m]": u})


def test_judge_finds_a_limit_cycle_growth_and_long_saturation():
    from fbl_cli.control.status import SATURATION_FRACTION, judge
    from fbl_cli.schema.control import Step

    steps = (Step(at=0.0, target=1.0), Step(at=1.0, target=0.0))
    t = np.linspace(0, 2, 2001)
    calm = {"step1_settled [-]": True, "step2_settled [-]": True, "right_branch [-]": True, "time_saturated [s]": 0.0}
    still = _frame(t, np.where(t < 1, 1.0, 0.0), np.zeros_like(t))
    assert judge(True, "done", still, calm, steps, 2.0, 9.45) == ("ok", "done")
    ringing = _frame(t, np.where(t < 1, 1.0, 0.0), 2.0 * np.sin(2 * np.pi * 30 * t))
    status, why = judge(True, "done", ringing, calm, steps, 2.0, 9.45)
    assert status == "degraded" and "limit cycle" in why
    growing = _frame(t, np.where(t < 1, 1.0, 1e-3 * np.exp(8 * (t - 1))), np.zeros_like(t))
    status, why = judge(True, "done", growing, calm, steps, 2.0, 9.45)
    assert status == "degraded" and "growth" in why
    status, why = judge(True, "done", still, {**calm, "time_saturated [s]": 1.01 * SATURATION_FRACTION * 2.0},
                        steps, 2.0, 9.45)
    assert status == "degraded" and "saturated" in why
    assert judge(False, "ran away", still, calm, steps, 2.0, 9.45) == ("failed", "ran away")
    assert judge(False, "design: x", _frame([], [], []), {}, steps, 2.0, 9.45)[0] == "error"


def test_exit_codes_unstable_is_judged_zero_a_design_that_raised_is_one(tmp_path, monkeypatch):
    """Exit 0 for a controller judged failed (it ran away, and was judged); 1 with --check; 1 for a design
    that could not be made."""
    study = _study_with(tmp_path, {"controllers": [{"name": "pd_coupler", "type": "pd", "feedback": "coupler"}]})
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", str(study), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    import pandas as pd
    assert pd.read_csv(out / "control_summary.csv")["status"].tolist() == ["failed"]
    res = CliRunner().invoke(main, ["control", str(study), "-o", str(tmp_path / "out2"), "-q", "--check"])
    assert res.exit_code == 1 and "pd_coupler" in res.output

    import fbl_cli.control.controllers as controllers

    def broken(self, *args, **kwargs):
        raise RuntimeError("no design")

    monkeypatch.setattr(controllers.Designed, "__init__", broken)
    res = CliRunner().invoke(main, ["control", "studies/thesis.yaml", "-c", "designed", "-o", str(tmp_path / "o3"),
                                    "-q"])
    assert res.exit_code == 1 and "no design" in res.output
    assert pd.read_csv(tmp_path / "o3" / "control_summary.csv")["status"].tolist() == ["error"]


# ---------------------------------------------------------------- plant != model (issue 14 item 1)


def _with_plant(study, **plant):
    from fbl_cli.schema import PlantPerturbation

    return study.model_copy(update={"control": study.control.model_copy(update={"plant": PlantPerturbation(**plant)})})


def test_plant_fields_by_factor_change_the_plant_only(thesis):
    from fbl_cli.control.perturb import plant_record, plant_study

    st = _with_plant(thesis, fields={"links.b.youngs_modulus": "x0.7", "motor.rotor_inertia": "x1.5",
                                     "r1_spring.stiffness": 1e5})
    real = plant_study(st)
    assert real.links.b.youngs_modulus == pytest.approx(0.7 * thesis.links.b.youngs_modulus, rel=1e-15)
    assert real.motor.rotor_inertia == pytest.approx(1.5 * thesis.motor.rotor_inertia, rel=1e-15)
    assert real.r1_spring.stiffness == 1e5 and real.links.a == thesis.links.a
    rec = plant_record(st)["fields"]
    assert rec["links.b.youngs_modulus"] == {"nominal": thesis.links.b.youngs_modulus,
                                             "plant": real.links.b.youngs_modulus}
    assert plant_study(thesis) is thesis  # nothing to change: the nominal study itself


def test_a_payload_adds_its_mass_and_first_moment_to_the_plant(thesis):
    """50 g at the coupler's middle: the plant's moving mass rises by exactly 50 g, and its first mass moment
    sum(m_i x_i) by 50 g times the coupler middle M = (0, L_r + L_r1) of the home pose (the geometry)."""
    from fbl_cli.control.plant import build_plant

    base = build_plant(thesis)
    loaded = build_plant(thesis, payloads=[("b", 0.5, 0.05)])
    mass = lambda p: sum(b.mass for b in p.built.model.bodies)  # noqa: E731
    moment = lambda p: sum(b.mass * np.asarray(b.position, float) for b in p.built.model.bodies)  # noqa: E731
    assert mass(loaded) - mass(base) == pytest.approx(0.05, rel=1e-12)
    M = np.array([0.0, thesis.links.r.length + thesis.links.r1.length])
    np.testing.assert_allclose(moment(loaded) - moment(base), 0.05 * M, rtol=0, atol=1e-12)
    tip = build_plant(thesis, payloads=[("r", 1.0, 0.05)])  # at the end of r: the joint R
    np.testing.assert_allclose(moment(tip) - moment(base), 0.05 * np.array([0.0, thesis.links.r.length]),
                               rtol=0, atol=1e-12)


class _OpenLoop:
    """A sampled 'controller' that ignores what it measures: a torque pulse, the same in every run."""

    measures = ("motor_angle",)

    def __init__(self, ts):
        self.sample_time = ts

    def reset(self):
        pass

    def update(self, t, y):
        return 0.5 if 0.0 <= t < 0.02 else 0.0

    def internals(self):
        return {}


def _open_loop(thesis, **imperfections):
    from fbl_cli.control.closed_loop import simulate_closed_loop
    from fbl_cli.control.perturb import LoopImperfections
    from fbl_cli.control.plant import Actuator, build_plant
    from fbl_cli.multibody import SolverOptions

    plant = build_plant(thesis)
    ts = thesis.integrator.step
    res = simulate_closed_loop(plant, _OpenLoop(ts), Actuator(thesis.motor, "torque", True), lambda t: 0.0, 0.06,
                               SolverOptions.of(thesis.integrator), imperfections=LoopImperfections(**imperfections))
    assert res.success, res.message
    return res.to_frame(plant)


def test_a_measurement_delay_shifts_the_measured_signal_by_the_delay(thesis):
    """Open loop (the plant's motion does not depend on what is measured): the measurement delayed by
    d = 1.3 samples is the undelayed one at t - d, interpolated, not rounded to a sample."""
    ts = thesis.integrator.step
    d = 1.3 * ts
    ref, late = _open_loop(thesis, encoder_counts=10 ** 9), _open_loop(thesis, measurement_delay=d)
    t = ref["time [s]"].to_numpy()
    np.testing.assert_allclose(late["motor_angle [rad]"], ref["motor_angle [rad]"], rtol=0, atol=0)  # same motion
    q = ref["motor_angle [rad]"].to_numpy()
    shifted = np.interp(t - d, t, q)
    np.testing.assert_allclose(late["measured_motor_angle [rad]"], shifted, rtol=0, atol=1e-15)
    rounded = np.interp(t - ts, t, q)  # what rounding d to one sample would give: measurably different
    assert np.max(np.abs(late["measured_motor_angle [rad]"] - rounded)) > 1e3 * 1e-15


def test_encoder_quantisation_steps_are_two_pi_over_the_counts(thesis):
    counts = 4096
    frame = _open_loop(thesis, encoder_counts=counts)
    y = frame["measured_motor_angle [rad]"].to_numpy()
    q = frame["motor_angle [rad]"].to_numpy()
    step = 2 * np.pi / counts
    np.testing.assert_allclose(y / step, np.round(y / step), rtol=0, atol=1e-9)  # on the grid
    assert np.max(np.abs(y - q)) <= step / 2 * (1 + 1e-9)  # rounded to the nearest count
    levels = np.unique(np.round(y / step))
    assert len(levels) > 3 and np.all(np.diff(levels) >= 1)


def test_torque_constant_factor_scales_the_torque_the_plant_gets(thesis):
    nominal, weak = _open_loop(thesis), _open_loop(thesis, torque_factor=0.83)
    u0, u1 = nominal["applied_torque [N m]"].to_numpy(), weak["applied_torque [N m]"].to_numpy()
    np.testing.assert_allclose(u1[:3], 0.83 * u0[:3], rtol=1e-12)  # before the motion differs: the same demand


def test_computation_delay_applies_each_command_one_sample_later(thesis):
    nominal, late = _open_loop(thesis), _open_loop(thesis, computation_delay=True)
    c0, c1 = nominal["saturated_command [-]"].to_numpy(), late["saturated_command [-]"].to_numpy()
    np.testing.assert_array_equal(c0, c1)  # the same commands computed
    u0, u1 = nominal["applied_torque [N m]"].to_numpy(), late["applied_torque [N m]"].to_numpy()
    hold = u0[0]
    assert u1[1] == pytest.approx(hold, abs=1e-12)  # one sample of the holding torque before the pulse acts
    np.testing.assert_allclose(u1[2:6], u0[1:5], rtol=1e-9, atol=1e-12)


def _meets_step_targets(m):
    """The thesis's step targets (rise, settling, overshoot per step), the branch and the torque limit: all of
    meets_thesis_targets but the vibration target, which the designed controller misses even nominally."""
    return (m["right_branch [-]"] and m["torque_within_limit [-]"]
            and all(m[f"step{k}_settled [-]"] and m[f"step{k}_rise_time [s]"] <= THESIS_RISE
                    and m[f"step{k}_settling_time [s]"] <= THESIS_SETTLING and m[f"step{k}_overshoot [%]"] <= NO_OVERSHOOT
                    for k in (1, 2)))


def _former_designed(study, **plant):
    """The designed controller as issue 14 measured it (20 Hz, 0.07 s target rise, no coupler schedule)."""
    from fbl_cli.schema import DesignedController

    old = DesignedController(name="designed", bandwidth=20.0, target_rise_time=0.07, coupler_span=None,
                             damping_ratio=0.8, inertia_schedule=False)  # every field that has changed since
    study = _with_plant(study, **plant)
    return study.model_copy(update={"control": study.control.model_copy(update={"controllers": (old,)})})


def test_sensor_delay_at_the_toggle_loses_the_former_designed_controller(thesis):
    """Issue 14's measured case, re-measured here on the design it was measured on (``_former_designed``): it
    still meets the targets with a 0.7 ms sensor delay (one sample) and loses the home toggle at 2.1 ms (three
    samples). "Meets" is the step targets: the vibration target it missed even on the nominal plant (item 5).

    Measured on this model (0.1 ms steps): ok up to 2.0 ms (step 2 overshoot 0.15 / 0.20 / 0.45 / 0.89 % at
    0.7 / 1.6 / 1.8 / 2.0 ms), a limit cycle (9.3 N m peak-to-peak) and step 2 unsettled at 2.1 ms, a runaway
    at 1.18 s with 5.6 ms. So 0.7 ms sits 2.9x below the loss; 2.1 ms only ~5 % above it, hence also 2.8 ms
    (four samples, ~35 % above) is asserted lost."""
    ok = run_control(_former_designed(thesis, measurement_delay=0.7e-3), margins=False).runs[0]
    assert ok.status == "ok" and _meets_step_targets(ok.metrics)
    lost = run_control(_former_designed(thesis, measurement_delay=2.1e-3), margins=False)
    r = lost.runs[0]
    assert r.status in ("degraded", "failed") and not _meets_step_targets(r.metrics)
    assert "limit cycle" in r.reason or "growth" in r.reason or "not settled" in r.reason or r.status == "failed"
    assert lost.plant["measurement_delay [s]"] == 2.1e-3 and lost.plant["perturbed"]
    beyond = run_control(_former_designed(thesis, measurement_delay=2.8e-3), margins=False).runs[0]
    assert beyond.status in ("degraded", "failed") and not _meets_step_targets(beyond.metrics)
    far = run_control(_former_designed(thesis, measurement_delay=5.6e-3), margins=False).runs[0]
    assert far.status == "failed" and "ran away" in far.reason  # its metrics up to there, not a ValueError
    assert not far.metrics["meets_thesis_targets [-]"]


def test_the_designed_controller_holds_the_toggle_with_the_former_losing_delay(thesis):
    """The robust defaults (issue 14 item 6) keep the step targets at 2.8 ms, where the former design lost the
    toggle, and stay ok at 5.3 ms; at 5.8 ms the toggle falls into a limit cycle (the linear analysis's delay
    margin at the loop's rest there is 10.0 ms; without the loop-gain estimate, gain_window, the loop held to
    4.5 ms and lost it at 4.9 ms; the 0.05 s design without the inertia schedule held to 5.0 ms)."""
    held = run_control(_with_plant(thesis, measurement_delay=2.8e-3), names=["designed"], margins=False).runs[0]
    assert held.status == "ok" and _meets_step_targets(held.metrics)
    late = run_control(_with_plant(thesis, measurement_delay=5.3e-3), names=["designed"], margins=False).runs[0]
    assert late.status == "ok", late.reason
    lost = run_control(_with_plant(thesis, measurement_delay=5.8e-3), names=["designed"], margins=False).runs[0]
    assert lost.status == "degraded" and "limit cycle" in lost.reason, lost.reason


@pytest.mark.parametrize("plant, needle", [
    ({"fields": {"links.b.youngs_modulus": "x0"}}, "factor must be a finite number above 0"),
    ({"fields": {"links.b.youngs_modulus": "x-1"}}, "factor must be a finite number above 0"),
    ({"fields": {"links.b.nonexistent": 1.0}}, "links.b.nonexistent"),
    ({"fields": {"lnks.b.youngs_modulus": "x0.7"}}, "lnks"),
    ({"measurement_delay": -1e-3}, "measurement_delay"),
    ({"measurement_delay": 5.0}, "measurement_delay"),
    ({"payloads": [{"link": "b", "at": 0.5, "mass": -0.05}]}, "mass"),
    ({"torque_constant_factor": 0.0}, "torque_constant_factor"),
])
def test_bad_plant_input_is_one_line_exit_2_nothing_written(tmp_path, plant, needle):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", str(_study_with(tmp_path, {"plant": plant})), "-c", "designed",
                                    "-o", str(out), "-q"])
    assert res.exit_code == 2, res.output
    assert needle in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not out.exists()


# ---------------------------------------------------------------- vibration from the step (issue 14 item 5)


def test_vibration_suppression_is_measured_from_the_step(result):
    """Measured from the step, as the thesis does (Fig. 5.6), the coupler's vibration of the designed
    controller lasts into its shaped move (0.099 s): 0.056 s with the robust defaults, 0.07-0.16 s in the
    issue's re-measurement of the former design (before, the clock started when q had settled and gave
    0.6 ms by construction)."""
    m = run(result, "designed").metrics
    assert 0.03 <= m["step1_vibration_suppression_time_b [s]"] <= 0.16
    assert m["vibration_suppression_time [s]"] == max(m["step1_vibration_suppression_time_b [s]"],
                                                      m["step2_vibration_suppression_time_b [s]"])
    for r in result.runs:  # never shorter than zero, never past the end of the step's hold
        for k, hold in ((1, 1.0), (2, 1.0)):
            v = r.metrics.get(f"step{k}_vibration_suppression_time_b [s]", math.nan)
            assert math.isnan(v) or 0.0 <= v <= hold, r.name


def test_cli_records_nominal_and_plant_in_control_json(tmp_path):
    import json

    plant = {"fields": {"links.b.youngs_modulus": "x0.7"}, "payloads": [{"link": "b", "at": 0.5, "mass": 0.05}],
             "measurement_delay": 0.7e-3, "encoder_counts": 4096, "torque_constant_factor": 0.83}
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", str(_study_with(tmp_path, {"plant": plant})), "-c", "designed",
                                    "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert "plant != model" in res.output and "payload 0.05 kg on b" in res.output
    rec = json.loads((out / "control.json").read_text())["plant"]
    assert rec["perturbed"] and rec["fields"]["links.b.youngs_modulus"] == {"nominal": 7e10, "plant": 0.7 * 7e10}
    assert rec["payloads"] == [{"link": "b", "at": 0.5, "mass": 0.05}] and rec["measurement_delay [s]"] == 0.7e-3
    assert rec["encoder_step [rad]"] == pytest.approx(2 * math.pi / 4096, rel=1e-15)
    import pandas as pd
    frame = pd.read_csv(out / "designed_timeseries.csv")
    assert "measured_motor_angle [rad]" in frame.columns
