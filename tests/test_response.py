"""Step-response metrics on signals whose rise, settling and overshoot are known in closed form."""

import numpy as np
import pytest
from scipy.optimize import brentq

from fbl_cli.control.response import (Step, multi_step_metrics, saturation_time, step_metrics, step_segments,
                                      torque_within_limit, vibration_suppression_time)

TAU = 0.05


def first_order(t):
    return np.where(t >= 0, 1.0 - np.exp(-np.maximum(t, 0.0) / TAU), 0.0)


def second_order(t, zeta, wn):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2)."""
    wd = wn * np.sqrt(1 - zeta ** 2)
    return 1.0 - np.exp(-zeta * wn * t) * np.sin(wd * t + np.arccos(zeta)) / np.sqrt(1 - zeta ** 2)


def test_first_order_rise_and_settling_are_tau_ln9_and_tau_ln50():
    t = np.linspace(0.0, 0.5, 50001)
    m = step_metrics(t, first_order(t), 0.0, 0.0, 1.0, 0.5)
    assert m.risen and m.settled
    assert m.rise_time == pytest.approx(TAU * np.log(9.0), rel=1e-7)
    assert m.settling_time == pytest.approx(TAU * np.log(50.0), rel=1e-7)
    assert m.overshoot == 0.0
    # the last 10 % of the window, 0.45..0.5 s: mean of e^{-t/tau} there
    expected = TAU * (np.exp(-0.45 / TAU) - np.exp(-0.5 / TAU)) / 0.05
    assert m.steady_state_error == pytest.approx(expected, rel=1e-6)


def test_second_order_overshoot_peak_and_settling():
    zeta, wn = 0.3, 40.0
    wd = wn * np.sqrt(1 - zeta ** 2)
    t = np.linspace(0.0, 1.0, 100001)
    m = step_metrics(t, second_order(t, zeta, wn), 0.0, 0.0, 1.0, 1.0)
    assert m.overshoot == pytest.approx(100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2)), rel=1e-6)
    assert m.peak_time == pytest.approx(np.pi / wd, abs=2e-5)
    # the envelope bound: e^{-zeta wn t} / sqrt(1 - zeta^2) <= 0.02 from this time on
    bound = np.log(50 / np.sqrt(1 - zeta ** 2)) / (zeta * wn)
    assert m.settled and m.settling_time <= bound
    # exactly: after the last peak beyond the band (peaks at k pi / wd with height e^{-zeta wn k pi / wd}),
    # the response comes back through 1 - 0.02 or 1 + 0.02 once and for all
    k = int(np.floor(np.log(50) / (zeta * wn * np.pi / wd)))
    lo, hi = k * np.pi / wd, ((k + 1) * np.pi - np.arccos(zeta)) / wd
    level = 1 + 0.02 * (-1) ** (k + 1)
    exact = brentq(lambda s: second_order(s, zeta, wn) - level, lo, hi, xtol=1e-14)
    assert m.settling_time == pytest.approx(exact, abs=1e-7)


def test_downward_step_matches_the_mirrored_upward_one():
    zeta, wn = 0.3, 40.0
    t = np.linspace(0.0, 1.0, 20001)
    up = step_metrics(t, second_order(t, zeta, wn), 0.0, 0.0, 1.0, 1.0)
    y = 1.57 - 1.57 * second_order(t - 0.2, zeta, wn) * (t >= 0.2)
    down = step_metrics(t, y, 0.2, 1.57, 0.0, 1.0)
    assert down.overshoot == pytest.approx(up.overshoot, rel=1e-6) and down.overshoot > 30
    assert down.peak < 0.0  # undershoot below the lower target
    assert down.rise_time == pytest.approx(up.rise_time, abs=1e-4)
    assert down.settling_time == pytest.approx(up.settling_time, abs=1e-4)


def test_never_settling_signal_is_reported_not_settled():
    t = np.linspace(0.0, 1.0, 10001)
    y = 1.0 + 0.1 * np.sin(2 * np.pi * 10.25 * (t - 0.1)) * (t > 0.1)  # 0.099 above the target at t = 1
    y[t <= 0.1] = 10 * t[t <= 0.1]
    m = step_metrics(t, y, 0.0, 0.0, 1.0, 1.0)
    assert not m.settled and np.isnan(m.settling_time)
    assert m.to_dict()["settled [-]"] is False
    assert m.overshoot == pytest.approx(10.0, rel=1e-3)
    never = step_metrics(t, 0.5 * np.ones_like(t), 0.0, 0.0, 1.0, 1.0)
    assert not never.risen and np.isnan(never.rise_time) and not never.settled
    assert np.isnan(never.overshoot)  # half-way and held: no overshoot to judge, not 0 %
    assert never.steady_state_error == pytest.approx(0.5)


def test_ramp_rise_settling_and_no_overshoot():
    t = np.linspace(0.0, 1.0, 1001)
    T = 0.4
    m = step_metrics(t, np.minimum(t / T, 1.0), 0.0, 0.0, 1.0, 1.0)
    assert m.rise_time == pytest.approx(0.8 * T, rel=1e-12)  # linear interpolation is exact on a ramp
    assert m.settling_time == pytest.approx(0.98 * T, rel=1e-12)
    assert m.overshoot == 0.0 and m.peak_time == pytest.approx(T) and m.steady_state_error == pytest.approx(0.0)


def test_two_step_reference_and_its_metrics():
    t = np.linspace(0.0, 2.0, 40001)
    r = np.where(t < 0.1, 0.0, np.where(t < 1.1, 1.57, 0.0))
    y = 1.57 * first_order(t - 0.1) - 1.57 * first_order(t - 1.1)
    steps = step_segments(t, r)
    assert steps == [Step(0.1, 0.0, 1.57), Step(1.1, 1.57, 0.0)]
    up, down = multi_step_metrics(t, y, r)
    for m in (up, down):
        assert m.rise_time == pytest.approx(TAU * np.log(9.0), rel=1e-5)
        assert m.settling_time == pytest.approx(TAU * np.log(50.0), rel=1e-5)
    assert (up.end_time, down.end_time) == (1.1, 2.0)
    # a reference sampled through a short ramp is one step from the value before to the value after
    ramped = np.interp(t, [0.0, 0.1, 0.2, 2.0], [0.0, 0.0, 1.0, 1.0])
    assert step_segments(t, ramped) == [Step(float(t[t > 0.1][0]), 0.0, 1.0)]


def test_vibration_suppression_absolute_and_relative_band():
    t = np.linspace(0.0, 1.0, 100001)
    decay, t_end = 20.0, 0.2
    d = np.where(t >= t_end, 1e-3 * np.exp(-decay * (t - t_end)) * np.cos(2 * np.pi * 50 * (t - t_end)), 0.0)
    # the envelope crosses 1e-4 at ln(10)/decay; the signal's last entry lies within one half-period before
    res = vibration_suppression_time(t, d, t_end, 1e-4)
    envelope = np.log(10.0) / decay
    assert res.settled and envelope - 0.01 < res.time <= envelope
    assert abs(abs(np.interp(t_end + res.time, t, d)) - 1e-4) < 1e-7
    rel = vibration_suppression_time(t, d, t_end, 0.1, relative=True)
    assert rel.band == pytest.approx(1e-4) and rel.time == pytest.approx(res.time)
    ringing = vibration_suppression_time(t, 1e-3 * np.cos(2 * np.pi * 50 * t), 0.2, 1e-4)  # 1e-3 at t = 1
    assert not ringing.settled and np.isnan(ringing.time)


def test_saturation_time_and_limit_check():
    t = np.linspace(0.0, 1.0, 100001)
    u = np.clip(2.0 * np.sin(2 * np.pi * t), -1.0, 1.0)
    # |2 sin(2 pi t)| >= 1 on [1/12, 5/12] and [7/12, 11/12]: 2/3 of the period. A clipped sample
    # sits at the limit only from the first sample past each of the 4 edges: short by < 1 step each
    missed = 2.0 / 3.0 - saturation_time(t, u, 1.0)
    assert 0.0 <= missed < 4 * (t[1] - t[0])
    assert torque_within_limit(u, 1.0) and not torque_within_limit(1.01 * u, 1.0)
    assert saturation_time(t, 0.5 * u, 1.0) == 0.0
