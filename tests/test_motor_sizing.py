"""Motor sizing: hand computations on a synthetic trajectory, and the rotor term against a driven pendulum."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from fbl_cli import multibody as mb
from fbl_cli.dynamics.motor_sizing import MOTOR_COLUMNS, size_motor, size_motor_run
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Motor, ReferenceMotion, Segment

G = 9.81
# a motor unlike the thesis's in every number, so no term can pass by a coincidence of values
MOTOR = Motor(torque_constant=0.02, speed_constant=40.0, resistance=2.0, rotor_inertia=2e-6, rotor_damping=1e-5,
              gear_ratio=10.0, gear_efficiency=0.8, max_speed=600.0, supply_voltage=12.0, torque_limit=0.1,
              torque_limit_at="motor_shaft", continuous_torque=0.05)
W, T0 = 5.0, 0.3  # output rate amplitude [rad/s], mechanism torque amplitude [N m]


def _trajectory(n: int = 200001):
    """One period of w = W sin t (so a = W cos t) with the mechanism's torque T = T0 cos t."""
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return t, T0 * np.cos(t), W * np.sin(t), W * np.cos(t)


def _hand(motor: Motor) -> dict[str, float]:
    """The peaks and RMS by hand: every signal is c cos t + s sin t, amplitude hypot(c, s)."""
    N, eta, Kt, R, Ke = motor.gear_ratio, motor.gear_efficiency, motor.torque_constant, motor.resistance, \
        1.0 / motor.speed_constant
    c_out = T0 + N**2 * motor.rotor_inertia * W  # output torque with rotor: cos and sin parts
    s_out = N**2 * motor.rotor_damping * W
    shaft = math.hypot(c_out, s_out) / (N * eta)
    c_v = R * c_out / (N * eta * Kt)
    s_v = R * s_out / (N * eta * Kt) + Ke * N * W
    return {"out": math.hypot(c_out, s_out), "shaft": shaft, "current": shaft / Kt, "speed": N * W,
            "voltage": math.hypot(c_v, s_v), "rms": shaft / math.sqrt(2.0)}


def test_sizing_by_hand_on_a_sine():
    t, tau, w, a = _trajectory()
    s = size_motor(t, tau, w, a, MOTOR)
    h = _hand(MOTOR)
    m = s.metrics()
    assert s.success and list(m) == list(MOTOR_COLUMNS)
    assert m["peak_torque_with_rotor [N m]"] == pytest.approx(h["out"], rel=1e-8)
    assert m["peak_motor_torque [N m]"] == pytest.approx(h["shaft"], rel=1e-8)
    assert m["peak_current [A]"] == pytest.approx(h["current"], rel=1e-8)
    assert m["peak_motor_speed [rad/s]"] == pytest.approx(h["speed"], rel=1e-8)
    assert m["peak_voltage [V]"] == pytest.approx(h["voltage"], rel=1e-8)
    assert m["rms_motor_torque [N m]"] == pytest.approx(h["rms"], rel=1e-8)
    assert m["continuous_torque_ratio [-]"] == pytest.approx(h["rms"] / MOTOR.continuous_torque, rel=1e-8)
    # both readings of the limit, at the output: 0.1 N m there, or 0.1 * 10 * 0.8 = 0.8 N m
    assert m["torque_over_limit_output_reading [N m]"] == pytest.approx(h["out"] - 0.1, rel=1e-8)
    assert m["torque_over_limit_shaft_reading [N m]"] == 0.0  # h["out"] = 0.301 N m < 0.8 N m
    assert s.feasible and m["feasible [-]"] == 1.0 and m["infeasible_reason [-]"] == ""
    frame = s.to_frame()
    assert frame["voltage [V]"].to_numpy() == pytest.approx(
        MOTOR.resistance * frame["current [A]"] + frame["motor_speed [rad/s]"] / MOTOR.speed_constant)


@pytest.mark.parametrize("change, phrase", [
    ({"torque_limit": 0.99 * _hand(MOTOR)["shaft"]}, "peak torque"),  # just under the peak shaft torque
    ({"torque_limit_at": "output", "torque_limit": 0.3}, "peak torque"),  # 0.3 N m at the output < 0.301
    ({"max_speed": 49.0}, "motor speed"),  # N W = 50 rad/s
    ({"supply_voltage": 1.0}, "voltage"),
])
def test_each_hard_limit_makes_it_infeasible_with_its_reason(change, phrase):
    t, tau, w, a = _trajectory(20001)
    motor = MOTOR.model_copy(update=change)
    s = size_motor(t, tau, w, a, motor)
    assert s.success and s.feasible is False
    assert len(s.reasons) == 1 and s.reasons[0].startswith(phrase)
    assert s.metrics()["feasible [-]"] == 0.0 and s.metrics()["infeasible_reason [-]"].startswith(phrase)


def test_the_other_reading_is_judged_on_its_own():
    t, tau, w, a = _trajectory(20001)
    s = size_motor(t, tau, w, a, MOTOR)
    assert s.feasible and s.reasons_under("motor_shaft") == ()
    (why,) = s.reasons_under("output")
    assert why.startswith("peak torque") and "0.1 N m at the output" in why


def test_continuous_overload_is_a_warning_not_a_limit():
    t, tau, w, a = _trajectory(20001)
    motor = MOTOR.model_copy(update={"continuous_torque": 0.5 * _hand(MOTOR)["rms"]})
    s = size_motor(t, tau, w, a, motor)
    assert s.feasible and s.reasons == ()
    assert len(s.warnings) == 1 and "continuous rating" in s.warnings[0]
    assert s.metrics()["continuous_torque_ratio [-]"] == pytest.approx(2.0, rel=1e-3)


def test_non_finite_input_is_named_not_judged():
    t, tau, w, a = _trajectory(101)
    tau[3] = np.nan
    s = size_motor(t, tau, w, a, MOTOR)
    assert not s.success and s.feasible is None
    m = s.metrics()
    assert math.isnan(m["feasible [-]"]) and "could not be computed" in m["infeasible_reason [-]"]


A, OMEGA = 0.6, 8.0  # q = A (1 - cos(OMEGA t)): smooth in every derivative, so the integrator does not ring


def _motion(t):
    return A * (1 - np.cos(OMEGA * t)), A * OMEGA * np.sin(OMEGA * t), A * OMEGA**2 * np.cos(OMEGA * t)


def _driven_pendulum(inertia: float, damping: float):
    """Arm of mass 0.05 kg, CoM 0.1 m from the pivot, driven along _motion for 1 s; returns (t, torque, rate)."""
    model = mb.Model(gravity=(0.0, -G))
    model.add(mb.Body("arm", 0.05, inertia, (0.1, 0.0), 0.0))
    model.add(mb.Revolute("pivot", mb.GROUND, "arm", (0.0, 0.0)))
    if damping:
        model.add(mb.RotationalSpring("rotor", mb.GROUND, "arm", 0.0, damping))
    model.add(mb.Driver("motor", "pivot", motion=_motion))
    model.compile()
    res = mb.simulate(model, 1.0, step=1e-3)
    assert res.success
    torque = res.sensor(model, mb.DriverLoad("tau", driver="motor"))
    rate = res.sensor(model, mb.JointAngle("w", joint="pivot", rate=True))
    return res.t, torque, rate


def test_rotor_term_equals_a_pendulum_simulated_with_the_rotor_inside():
    """T + J N^2 qdd + B N^2 w from the bare arm = the driving torque of the arm given the rotor's
    reflected inertia and damping, and = (I + m l^2 + J N^2) qdd + B N^2 qd + m g l cos q."""
    motor = Motor(rotor_inertia=1e-6, rotor_damping=2e-6, gear_ratio=21.0)
    icm, m, l = 2e-4, 0.05, 0.1
    t, bare, rate = _driven_pendulum(icm, 0.0)
    q, qd, qdd = _motion(t)
    sized = size_motor(t, bare, rate, qdd, motor).output_torque
    _, inside, _ = _driven_pendulum(icm + motor.reflected_inertia(), motor.rotor_damping * 21.0**2)
    formula = (icm + m * l**2 + motor.reflected_inertia()) * qdd + motor.rotor_damping * 441.0 * qd \
        + m * G * l * np.cos(q)
    assert np.max(np.abs(sized - bare)) > 0.2 * np.max(np.abs(bare))  # the rotor matters here (23 %)
    scale = np.max(np.abs(formula))
    assert np.max(np.abs(sized - inside)) < 2e-5 * scale  # 4e-6 measured: the integrator's error
    assert np.max(np.abs(sized - formula)) < 2e-5 * scale  # 6e-6 measured


def test_run_sizing_takes_the_reference_acceleration():
    """From an inverse-dynamics frame: the rotor term uses the reference's qdd exactly, the frame's rate."""
    ref = Reference.from_schema(ReferenceMotion(segments=(Segment(target=1.0, duration=0.5, hold=0.2),)))
    t = np.linspace(0.0, ref.end_time, 701)
    q, qd, qdd = ref.evaluate(t)
    frame = pd.DataFrame({"time [s]": t, "driving_torque [N m]": np.sin(t), "motor_rate [rad/s]": qd})
    s = size_motor_run(frame, MOTOR, ref)
    n2 = MOTOR.gear_ratio**2
    assert s.output_torque == pytest.approx(np.sin(t) + n2 * (MOTOR.rotor_inertia * qdd + MOTOR.rotor_damping * qd),
                                            rel=1e-12, abs=1e-15)
    assert s.speed == pytest.approx(MOTOR.gear_ratio * qd, rel=1e-12)
