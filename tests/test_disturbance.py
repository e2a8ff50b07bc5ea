"""Disturbance rejection (fbl_cli.control.disturbance, control.disturbance): the recovery time on series with a
known answer, and a force step on the closed loop against the static balance it must end in."""

import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from small_study import small_study_dict

from fbl_cli import multibody as mb
from fbl_cli.cli.main import main
from fbl_cli.control.controllers import gravity_compensation
from fbl_cli.control.disturbance import add_disturbance, disturbance_force, recovery
from fbl_cli.control.plant import pose_tables
from fbl_cli.control.run import run_control
from fbl_cli.dynamics.trim import trim_at
from fbl_cli.schema import Study

TARGET = 1.5707963
KP = 2.0  # the thesis's PD on the motor angle [N m/rad]


def test_recovery_of_an_exponential_is_tau_log_of_deviation_over_band():
    dt, at, tau, D, band = 1e-4, 0.5, 0.05, 0.1, 0.01
    t = np.arange(0.0, 1.5, dt)
    q = np.where(t < at, 1.0, 1.0 + D * np.exp(-(t - at) / tau))
    r = recovery(t, q, at, 1.0, band, 1.5)
    assert r.time == pytest.approx(tau * math.log(D / band), abs=dt)  # the first sample back inside the band
    assert r.peak_deviation == pytest.approx(D, rel=1e-12)
    assert recovery(t, np.ones_like(t), at, 1.0, band, 1.5).time == 0.0  # never left the band
    stuck = np.where(t < at, 1.0, 1.0 + 2 * band)
    assert recovery(t, stuck, at, 1.0, band, 1.5).time == math.inf  # a standing offset never recovers
    assert math.isnan(recovery(t[:10], q[:10], at, 1.0, band, 1.5).time)  # no record after the disturbance


def test_a_payload_disturbance_is_its_weight():
    data = _data({"at": 0.3, "link": "b", "mass": 0.05})
    assert disturbance_force(Study.model_validate(data)) == pytest.approx((0.0, -0.05 * 9.81), rel=1e-3)


def _data(disturbance: dict, duration: float = 1.3) -> dict:
    data = small_study_dict()
    data["control"] = {"duration": duration, "steps": [{"at": 0.0, "target": TARGET}],
                       "controllers": [{"name": "pd_actuator", "type": "pd", "kp": KP}],
                       "disturbance": disturbance}
    return data


def _held_torque(study: Study, angle: float, disturbed: bool) -> float:
    """Motor torque that holds the plant statically at ``angle``, with or without the disturbance's force."""
    built, eqm = trim_at(study, None, angle)
    assert eqm.success, eqm.message
    if not disturbed:
        return float(eqm.driver_loads(built.model)[0])
    d = study.control.disturbance.model_copy(update={"at": 1.0})  # the trim's ramp ends at t = 1
    add_disturbance(built, study.model_copy(update={"control": study.control.model_copy(update={"disturbance": d})}))
    eq = mb.equilibrium(built.model, eqm.q, t=1.0)
    assert eq.success, eq.message
    return float(eq.driver_loads(built.model)[0])


def test_pd_ends_where_its_stiffness_balances_the_force_statically():
    """A 2 N force down on the coupler's middle at 0.7 s, half-way through the hold at pi/2: the PD (no integral
    action) must end where Kp (r - q) + G(q) = H_F(q), G its gravity table, H_F the torque that holds the plant
    statically at q with the force on; solved by fixed-point iteration on static trims (an independent
    computation: no dynamics)."""
    study = Study.model_validate(_data({"at": 0.7, "link": "b", "position": 0.5, "force": [0.0, -2.0]}))
    run = run_control(study).runs[0]
    t, q = run.frame["time [s]"].to_numpy(), run.frame["motor_angle [rad]"].to_numpy()
    before, after = q[(t > 0.6) & (t < 0.7)].mean(), q[t > 1.2].mean()
    assert np.ptp(q[t > 1.2]) < 1e-3  # settled again
    tables = pose_tables(study)
    qs = TARGET
    for _ in range(4):
        qs = TARGET - (_held_torque(study, qs, True) - gravity_compensation("exact", study, tables, qs)) / KP
    assert abs(before - TARGET) < 0.02 * abs(qs - TARGET)  # the gravity table holds the undisturbed pose
    assert after == pytest.approx(qs, abs=1e-3 * abs(qs - TARGET))  # within 0.1 % of the offset (0.0715 rad)
    m = run.metrics
    assert m["disturbance_peak_deviation [rad]"] >= abs(after - TARGET)
    assert m["disturbance_band [rad]"] == pytest.approx(0.02 * TARGET)
    assert m["disturbance_recovery_time [s]"] == math.inf  # the offset is outside the 2 % band: never back


@pytest.mark.parametrize("disturbance, words", [
    ({"at": 0.5, "link": "b", "force": [0.0, -1.0], "mass": 0.1}, "exactly one of force or mass"),
    ({"at": 2.0, "link": "b", "force": [0.0, -1.0]}, "disturbance.at"),
    ({"at": 0.5, "link": "z", "force": [0.0, -1.0]}, "link"),
])
def test_bad_disturbance_is_one_line_exit_2(tmp_path, disturbance, words):
    path = tmp_path / "d.yaml"
    path.write_text(yaml.safe_dump(_data(disturbance)), encoding="utf-8")
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", str(path), "-o", str(out), "-q"])
    assert res.exit_code == 2 and words in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not out.exists()
