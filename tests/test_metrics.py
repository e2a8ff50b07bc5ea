"""Every metric on synthetic signals with a known answer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.signal import butter, sosfiltfilt

from fbl_cli.dynamics.metrics import (deflection_size, energy_drawn, load_metrics, overall_deflection, peak,
                                      quasi_static, rms, rms_columns, settling_time, tail_rate, time_above,
                                      windowed_peak, windowed_range, windowed_settling)
from fbl_cli.dynamics.inverse import (COUPLER_RATE_TOL, R1_TENSION_RATE_TOL, dwell_windows, first_bending_frequency,
                                      mechanism_settling, motion_metrics, quasi_static_cutoff)
from fbl_cli import multibody as mb
from fbl_cli.sweep.worker import configuration_metrics
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import ReferenceMotion, Segment

T = np.linspace(0.0, 2.0 * np.pi, 200001)
STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.fixture
def tiny_study():
    return load_study(STUDIES / "thesis.yaml")


def test_peak_and_rms_of_a_sine():
    y = 3.0 * np.sin(T)
    assert peak(y) == pytest.approx(3.0, rel=1e-9)
    assert rms(T, y) == pytest.approx(3.0 / math.sqrt(2.0), rel=1e-6)


def test_rms_weights_uneven_steps():
    t = np.array([0.0, 0.1, 1.0])
    y = np.array([1.0, 1.0, 1.0])
    assert rms(t, y) == pytest.approx(1.0)


def test_rms_columns_takes_the_largest_signal():
    y = np.column_stack([np.sin(T), 2.0 * np.cos(T)])
    assert rms_columns(T, y) == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-6)


def test_deflection_size_is_the_worst_node_over_time():
    """Two nodes, sines of amplitude 1 and 2 over whole periods: RMS 2/sqrt(2) (the worst node's), not the
    pool of both, sqrt((1/2 + 2) / 2); on uneven steps too (time-weighted)."""
    t = np.concatenate([np.linspace(0.0, 0.5, 2001), np.linspace(0.5, 2.0, 30001)[1:]])
    d = np.column_stack([np.sin(2 * np.pi * t), 2.0 * np.sin(2 * np.pi * t)])
    m = deflection_size(t, d, "b")
    assert m == {"peak_deflection_b [m]": pytest.approx(2.0, rel=1e-9), "rms_deflection_b [m]": pytest.approx(
        math.sqrt(2.0), rel=1e-6)}


def test_load_metrics_of_a_sine():
    t = np.linspace(0.0, 1.0, 100001)
    m = load_metrics(t, 3.0 * np.sin(2 * np.pi * t), "applied_torque", "N m")
    assert m["peak_applied_torque [N m]"] == pytest.approx(3.0, rel=1e-9)
    assert m["rms_applied_torque [N m]"] == pytest.approx(3.0 / math.sqrt(2.0), rel=1e-9)


def test_overall_deflection_takes_the_worst_link_and_keeps_a_never_settling_one():
    a = {"peak_deflection_a [m]": 1.0, "rms_deflection_a [m]": 0.5, "residual_vibration_a [m]": 0.1,
         "quasi_static_drift_a [m]": 0.2, "settling_time_a [s]": 0.3}
    b = {"peak_deflection_b [m]": 2.0, "rms_deflection_b [m]": 0.25, "residual_vibration_b [m]": math.nan,
         "quasi_static_drift_b [m]": 0.1, "settling_time_b [s]": 0.1}
    m = overall_deflection({"a": a, "b": b})
    assert m == {"peak_deflection [m]": 2.0, "rms_deflection [m]": 0.5, "residual_vibration [m]": 0.1,
                 "quasi_static_drift [m]": 0.2, "settling_time [s]": 0.3}
    assert math.isnan(overall_deflection({"a": a, "b": {**b, "settling_time_b [s]": math.nan}})["settling_time [s]"])
    assert overall_deflection({}) == {"peak_deflection [m]": 0.0, "rms_deflection [m]": 0.0,
                                      "residual_vibration [m]": 0.0, "quasi_static_drift [m]": 0.0,
                                      "settling_time [s]": 0.0}


def test_time_above_a_limit_of_half_the_amplitude():
    # |sin| > 1/2 for 2/3 of every period
    assert time_above(T, np.sin(T), 0.5) == pytest.approx(2.0 * np.pi * 2.0 / 3.0, rel=1e-6)
    assert time_above(T, np.sin(T), 2.0) == 0.0
    assert time_above(T, np.sin(T), -1.0) == pytest.approx(2.0 * np.pi)


def test_time_above_interpolates_crossings_on_coarse_samples():
    t = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 2.0, 0.0])  # |y| > 1 from t = 0.5 to 1.5
    assert time_above(t, y, 1.0) == pytest.approx(1.0)


def test_energy_drawn():
    t = np.linspace(0.0, 1.0, 11)
    assert energy_drawn(t, np.full_like(t, 2.0), np.full_like(t, -3.0)) == pytest.approx(6.0)
    # |sin * sin| over a period integrates to pi
    assert energy_drawn(T, np.sin(T), np.sin(T)) == pytest.approx(np.pi, rel=1e-6)


# zero-phase 4th-order Butterworth: |H|^2 = 1/(1 + (f/fc)^8), whose impulse response peaks at
# the integral of |H|^2 over all frequencies, 2 fc (pi/8)/sin(pi/8)
FILTER_PEAK_PER_HZ = 2.0 * (np.pi / 8) / np.sin(np.pi / 8)


def _burst_on_a_ramp(h, f, tau, amplitude, drift):
    """A move until 0.5 s, then a 1 s hold: A e^{-s/tau} sin(2 pi f s) (s from 0.5 s) on a ramp of ``drift``."""
    t = np.arange(0.0, 1.5 + h / 2, h)
    s = np.clip(t - 0.5, 0.0, None)
    sine = np.where(t >= 0.5, amplitude * np.exp(-s / tau) * np.sin(2 * np.pi * f * s), 0.0)
    return t, sine, drift * (t - 0.5) / 1.0


@pytest.mark.parametrize("ratio", [0.1, 0.02])
def test_quasi_static_separates_a_decaying_sine_from_a_slow_ramp(ratio):
    """The oscillatory part recovers the sine, the quasi-static part the ramp's drift over the hold.

    The only error is the sine's own slow content: its net area A w/(w^2 + 1/tau^2) (a burst
    starting at zero), which the low-pass smears into at most that area times its impulse
    response's peak; 2 % over that bound covers the discrete filter's frequency warping.
    """
    f, tau, A, D = 300.0, 0.05, 1e-5, 2e-5
    t, sine, ramp = _burst_on_a_ramp(1e-4, f, tau, A, D)
    cutoff = ratio * f
    slow = quasi_static(t, sine + ramp, cutoff)
    w = 2 * np.pi * f
    bound = 1.02 * FILTER_PEAK_PER_HZ * cutoff * A * w / (w ** 2 + tau ** -2)
    hold = [(0.5, 1.5)]
    assert bound < 0.035 * A  # the test means something: 3.4 % of A at fc = f/10, 0.7 % at f/50
    assert np.max(np.abs(sine + ramp - slow - sine)) <= bound
    # the first crest, a quarter period in: A e^{-1/(4 f tau)}, at a sample (h = 1e-4 s, f / 4 = 1.2e-4 s)
    # within 1 - cos(2 pi f h / 2) of it
    crest = A * np.exp(-1 / (4 * f * tau))
    assert windowed_peak(t, sine, hold) == pytest.approx(crest, rel=1 - np.cos(np.pi * f * 1e-4))
    assert windowed_peak(t, sine + ramp - slow, hold) == pytest.approx(windowed_peak(t, sine, hold), abs=bound)
    assert windowed_range(t, slow, hold) == pytest.approx(D, abs=bound)


def test_quasi_static_of_a_smooth_signal_is_the_signal_up_to_its_ends():
    """A straight line comes back exactly; a sine at a 25th of the cutoff to 5e-5 of its amplitude, the
    record's ends included, where reflecting the record about its ends (scipy's default) misses by 8e-2."""
    t = np.arange(0.0, 1.0 + 5e-5, 1e-4)
    line = 3.0 - 2.0 * t
    assert np.max(np.abs(quasi_static(t, line, 50.0) - line)) < 1e-12
    slow = np.sin(2 * np.pi * 2.0 * t + 0.4)
    assert np.max(np.abs(quasi_static(t, slow, 50.0) - slow)) < 5e-5
    reflected = sosfiltfilt(butter(4, 50.0 * 2 * 1e-4, output="sos"), slow)
    assert np.max(np.abs(reflected - slow)) > 1e-2


def test_quasi_static_with_a_short_last_step_and_columns():
    """The integrator's short final step to the end time is a sample like any other; columns filter apart."""
    t = np.append(np.arange(1429) * 7e-4, 1428 * 7e-4 + 1e-4)
    y = np.column_stack([np.sin(2 * np.pi * 3.0 * t), 2.0 * t])
    slow = quasi_static(t, y, 100.0)
    assert slow.shape == y.shape
    assert np.max(np.abs(slow - y)) < 1e-5


def test_quasi_static_cutoff_must_be_below_nyquist():
    t = np.arange(0.0, 0.1, 1e-3)
    with pytest.raises(ValueError, match="Nyquist"):
        quasi_static(t, np.sin(t), 600.0)


def test_cutoff_is_a_tenth_of_the_pinned_beam_frequency_at_most_half_nyquist(tiny_study):
    b = tiny_study.links.b
    # Euler-Bernoulli pinned-pinned: f1 = (pi / 2 L^2) sqrt(EI / mu)
    f1 = np.pi / (2 * 0.135 ** 2) * np.sqrt(b.flexural_rigidity() / (b.link_mass() / 0.135))
    assert first_bending_frequency(b) == pytest.approx(f1)
    assert f1 == pytest.approx(2513.0, rel=1e-3)  # thesis coupler, EI = 233 N m^2, 0.0370 kg
    assert quasi_static_cutoff(b, np.arange(0.0, 0.1, 1e-4)) == pytest.approx(0.1 * f1)
    assert quasi_static_cutoff(b, np.arange(0.0, 0.1, 7e-4)) == pytest.approx(0.1 * f1)  # below 357 Hz
    assert quasi_static_cutoff(b, np.arange(0.0, 0.1, 2e-3)) == pytest.approx(0.25 / 2e-3)  # Nyquist 250 Hz


def test_tail_rate_is_the_mean_absolute_rate_at_the_end():
    t = np.linspace(0.0, 1.0, 10001)
    assert tail_rate(t, 3.0 - 2.0 * t, 0.0, 1.0, 0.1) == pytest.approx(2.0)
    # two full periods of a 20 Hz sine in the last 0.1 s: total variation 8 A
    assert tail_rate(t, 0.5 * np.sin(2 * np.pi * 20 * t), 0.0, 1.0, 0.1) == pytest.approx(8 * 0.5 / 0.1, rel=1e-3)
    assert math.isnan(tail_rate(t, t, 2.0, 3.0, 0.1))


def test_mechanism_settling_per_hold():
    """Hold 1 at rest; in hold 2 the coupler creeps and the r1 tension relaxes exponentially."""
    ref = Reference.from_schema(ReferenceMotion(segments=(Segment(target=1.0, duration=0.5, hold=0.5),
                                                          Segment(target=0.0, duration=0.5, hold=0.5))))
    t = np.linspace(0.0, 2.0, 20001)
    s = np.clip(t - 1.5, 0.0, None)
    angle = np.where(t < 1.5, 0.3, 0.3 + 0.01 * s)  # 10 mrad/s
    tension = np.where(t < 1.5, 5.0, 5.0 + 70.0 * np.exp(-s / 0.2))
    frame = pd.DataFrame({"time [s]": t, "coupler_angle [rad]": angle, "r1_spring_tension [N]": tension})
    m = mechanism_settling(frame, dwell_windows(ref))
    assert m["hold_1_settled [-]"] == 1.0 and m["hold_1_coupler_creep_rate [rad/s]"] == 0.0
    assert m["hold_2_settled [-]"] == 0.0 and m["hold_settled [-]"] == 0.0
    assert m["hold_2_coupler_creep_rate [rad/s]"] == pytest.approx(0.01, rel=1e-9)
    # mean |dT/dt| over the last 0.05 s of the hold: the drop of the exponential there over 0.05 s
    drop = 70.0 * (np.exp(-0.45 / 0.2) - np.exp(-0.5 / 0.2))
    assert m["hold_2_r1_tension_rate [N/s]"] == pytest.approx(drop / 0.05, rel=1e-3)  # to a sample of 1e-4 s
    assert m["coupler_creep_rate [rad/s]"] == m["hold_2_coupler_creep_rate [rad/s]"]
    # the rule: each rate within its tolerance
    assert 0.01 > COUPLER_RATE_TOL and drop / 0.05 > R1_TENSION_RATE_TOL
    creep_only = frame.assign(**{"r1_spring_tension [N]": 5.0})
    assert mechanism_settling(creep_only, dwell_windows(ref))["hold_2_settled [-]"] == 0.0
    still = frame.assign(**{"coupler_angle [rad]": 0.3, "r1_spring_tension [N]": 5.0})
    assert mechanism_settling(still, dwell_windows(ref))["hold_settled [-]"] == 1.0


def test_settling_time_of_an_exponential_decay():
    tau, band = 0.1, 0.05
    t = np.linspace(0.0, 2.0, 200001)
    y = np.exp(-t / tau)
    expected = tau * math.log(1.0 / band)  # |y - y(end)| ~ e^{-t/tau} crosses the band once
    assert settling_time(t, y, 0.0, 2.0, band) == pytest.approx(expected, abs=1e-4)


def test_settling_time_of_a_decaying_sine():
    tau, w, band = 0.2, 2 * np.pi * 20, 0.05
    t = np.linspace(0.0, 3.0, 300001)
    y = np.exp(-t / tau) * np.sin(w * t)
    envelope = tau * math.log(1.0 / band)
    ts = settling_time(t, y, 0.0, 3.0, band)
    # the last excursion beyond the band is a peak, at most half a period before the envelope crossing
    assert envelope - np.pi / w <= ts <= envelope + 1e-4
    # exact: the time just after the last sample outside the band
    outside = np.nonzero(np.abs(y) > band)[0][-1]
    assert ts == pytest.approx(t[outside + 1])


def test_undamped_sine_never_settles():
    """A sustained oscillation is not settled, rather than settling just before the window ends."""
    t = np.linspace(0.0, 1.0, 1001)
    y = np.sin(2 * np.pi * 10 * t + 0.3)
    assert math.isnan(settling_time(t, y, 0.0, 1.0, 0.01))
    assert math.isnan(settling_time(t, y, 2.0, 3.0, 0.01))  # empty window


def test_windowed_metrics_take_the_worst_window_and_column():
    t = np.linspace(0.0, 2.0, 20001)
    y1 = np.where(t < 1.0, np.exp(-t / 0.1), 0.0)
    y2 = np.where(t >= 1.0, 2 * np.exp(-(t - 1.0) / 0.05), 0.0)
    y = np.column_stack([y1, y2])
    windows = [(0.0, 0.999), (1.0, 2.0)]
    assert windowed_peak(t, y, windows) == pytest.approx(2.0, rel=1e-6)
    assert windowed_peak(t, y, windows[:1]) == pytest.approx(1.0)
    assert windowed_range(t, y, windows) == pytest.approx(2.0, rel=1e-6)
    assert windowed_range(t, y, [(0.5, 0.999)]) == pytest.approx(np.exp(-5.0) - np.exp(-9.99), rel=1e-6)
    band = 0.1
    # first window: 0.1 ln(1/0.1) = 0.230 s; second: 0.05 ln(2/0.1) = 0.150 s; the longest counts
    assert windowed_settling(t, y, windows, band) == pytest.approx(0.1 * math.log(1 / band), abs=2e-4)
    assert windowed_settling(t, y[:, 1:], windows[1:], band) == pytest.approx(0.05 * math.log(2 / band), abs=2e-4)
    assert windowed_settling(t, y, [(0.0, 0.0)], band) == 0.0


BURST = dict(f=1250.0, tau=0.01, amplitudes=(1e-6, 2e-6), creep=4e-5)  # Hz, s, m (holds 1, 2), m/s


def _synthetic_run():
    """Two moves of 0.5 s with 0.5 s holds. Link a: a quasi-static bump of 1e-4 m in the first
    move and a creep of 4e-5 m/s throughout, plus a decaying 1.25 kHz sine after each move; the
    coupler creeps at 10 mrad/s in the second hold only."""
    ref = Reference.from_schema(ReferenceMotion(segments=(Segment(target=1.0, duration=0.5, hold=0.5),
                                                          Segment(target=0.0, duration=0.5, hold=0.5))))
    t = np.linspace(0.0, 2.0, 20001)
    tau = np.where(t < 0.5, 1.0, 0.0) * np.sin(2 * np.pi * t)  # 1 N m peak, zero after 0.5 s
    rate = np.where(t < 0.5, 2.0, 0.0)
    slow = np.where(t < 0.5, 1e-4 * np.sin(2 * np.pi * t) ** 4, 0.0) + BURST["creep"] * t
    sine = np.zeros_like(t)
    for start, amplitude in zip((0.5, 1.5), BURST["amplitudes"]):
        s = t - start
        sine += np.where(s >= 0, amplitude * np.exp(-s / BURST["tau"]) * np.sin(2 * np.pi * BURST["f"] * s), 0.0)
    defl = slow + sine
    frame = pd.DataFrame({"time [s]": t, "driving_torque [N m]": tau, "motor_rate [rad/s]": rate,
                          "coupler_angle [rad]": 0.2 + 0.01 * np.clip(t - 1.5, 0.0, None),
                          "r1_spring_tension [N]": np.full_like(t, 5.0),
                          "a_deflection_1 [m]": defl, "a_deflection_2 [m]": 0.5 * defl})
    return frame, ref, sine


def _inverse(frame, study, ref):
    """The run's inverse-dynamics metrics, as the sweep gets them: link a measured at its two nodes."""
    return motion_metrics(frame, {"a": ["a_deflection_1", "a_deflection_2"]}, 0.25, ref, study)


def diagonal_modes(omega_squared) -> mb.Modes:
    """Modes of M = I, K = diag(w^2), no damping: oscillatory at sqrt(w^2) / 2pi, or a real pair +/-sqrt(-w^2)."""
    n = len(omega_squared)
    lin = mb.LinearModel(np.eye(n), np.eye(n), np.zeros((n, n)), np.diag(omega_squared), np.zeros((n, 0)),
                         np.zeros((0, n)), np.zeros((0, n)), [], [])
    return mb.modes(lin)


def test_configuration_metrics_known_answers(tiny_study):
    frame, ref, sine = _synthetic_run()
    # the limit read at the output and no rotor, so the torque against it is the frame's own
    motor = tiny_study.motor.model_copy(update={"torque_limit_at": "output", "rotor_inertia": 0.0})
    study = tiny_study.model_copy(update={"residual_band": 0.005, "motor": motor})
    home = diagonal_modes([-(5.0 ** 2), (2 * np.pi * 10.0) ** 2, (2 * np.pi * 20.0) ** 2])  # one unstable
    m = configuration_metrics(frame, study, "FRR-RR", ref, _inverse(frame, study, ref), {"home": home})
    L = study.links
    assert m["moving_mass [kg]"] == 0.25
    assert m["flexible_mass [kg]"] == pytest.approx(L.a.link_mass())
    assert m["rigid_mass [kg]"] == pytest.approx(sum(getattr(L, n).link_mass() for n in ("b", "c", "r", "r1")))
    assert m["peak_torque [N m]"] == pytest.approx(1.0, rel=1e-6)
    limit = study.motor.torque_limit
    assert m["peak_torque_with_rotor [N m]"] == m["peak_torque [N m]"]
    assert m["torque_over_limit [N m]"] == pytest.approx(1.0 - limit, rel=1e-6)
    assert m["torque_over_limit_output_reading [N m]"] == m["torque_over_limit [N m]"]
    assert m["torque_over_limit_shaft_reading [N m]"] == 0.0  # 1 N m < 0.45 * 21
    assert m["feasible [-]"] == 0.0 and m["infeasible_reason [-]"].startswith("peak torque 1 N m > limit 0.45")
    # sin(2 pi t) > limit on (asin(l), pi - asin(l)) / (2 pi), all inside the first 0.5 s
    assert m["time_over_limit [s]"] == pytest.approx((np.pi - 2 * np.arcsin(limit)) / (2 * np.pi), abs=1e-4)
    assert m["energy [J]"] == pytest.approx(2.0 * 1.0 / np.pi, rel=1e-4)  # 2 * integral of sin over half a period
    defl = frame["a_deflection_1 [m]"].to_numpy()
    assert m["peak_deflection_a [m]"] == pytest.approx(np.max(np.abs(defl)))
    assert m["peak_deflection [m]"] == m["peak_deflection_a [m]"]
    # link a: f1 = 978 Hz, cutoff 97.8 Hz; the bursts' slow content (see the decaying-sine test) bounds the error
    cutoff = quasi_static_cutoff(L.a, frame["time [s]"].to_numpy())
    assert cutoff == pytest.approx(97.8, rel=1e-3)
    f, tau, big = BURST["f"], BURST["tau"], BURST["amplitudes"][1]
    w = 2 * np.pi * f
    leak = 1.02 * FILTER_PEAK_PER_HZ * cutoff * big * w / (w ** 2 + tau ** -2)
    crest = windowed_peak(frame["time [s]"].to_numpy(), sine, dwell_windows(ref))
    assert crest == pytest.approx(big * np.exp(-1 / (4 * f * tau)))  # f = 1250 Hz: the crest is a sample
    assert m["residual_vibration_a [m]"] == pytest.approx(crest, abs=leak)
    assert m["quasi_static_drift_a [m]"] == pytest.approx(BURST["creep"] * 0.5, abs=leak)
    assert m["residual_vibration [m]"] == m["residual_vibration_a [m]"]
    assert m["quasi_static_drift [m]"] == m["quasi_static_drift_a [m]"]
    # the larger burst leaves the band last: between its last crest above band + leak and the
    # time its envelope falls to band - leak
    band = 0.005 * m["peak_deflection_a [m]"]
    assert band - leak > 0
    lo, hi = tau * math.log(big / (band + leak)) - 1 / (2 * f), tau * math.log(big / (band - leak))
    assert lo <= m["settling_time_a [s]"] <= hi
    assert m["settling_time [s]"] == m["settling_time_a [s]"]
    for link in ("b", "c", "r", "r1"):
        assert m[f"peak_deflection_{link} [m]"] == 0.0 and m[f"settling_time_{link} [s]"] == 0.0
        assert m[f"quasi_static_drift_{link} [m]"] == 0.0
    assert m["hold_settled [-]"] == 0.0 and m["coupler_creep_rate [rad/s]"] == pytest.approx(0.01)
    assert m["r1_tension_rate [N/s]"] == 0.0
    # f1, f2 are the oscillatory modes (the real pair is counted as unstable instead), none for f3
    assert m["f1_home [Hz]"] == pytest.approx(10.0, rel=1e-12) and m["f2_home [Hz]"] == pytest.approx(20.0, rel=1e-12)
    assert math.isnan(m["f3_home [Hz]"])
    assert m["unstable_poles_home [-]"] == 1.0 and m["max_growth_rate_home [1/s]"] == pytest.approx(5.0, rel=1e-12)
    assert all(math.isnan(m[f"{name}_target [{unit}]"]) for name, unit in  # not computed: no modes given
               [("f1", "Hz"), ("unstable_poles", "-"), ("max_growth_rate", "1/s")])
    stable = configuration_metrics(frame, study, "FRR-RR", ref, _inverse(frame, study, ref),
                                   {"target": diagonal_modes([(2 * np.pi * 3.0) ** 2])})
    assert stable["f1_target [Hz]"] == pytest.approx(3.0, rel=1e-12) and math.isnan(stable["f2_target [Hz]"])
    assert stable["unstable_poles_target [-]"] == 0.0 and stable["max_growth_rate_target [1/s]"] == 0.0


def test_unmeasured_flexible_link_is_nan(tiny_study):
    frame, ref, _ = _synthetic_run()
    m = configuration_metrics(frame, tiny_study, "FRR-RF", ref, _inverse(frame, tiny_study, ref), {})
    assert math.isnan(m["peak_deflection_r1 [m]"])
    peak_a = frame["a_deflection_1 [m]"].abs().max()
    assert m["peak_deflection [m]"] == m["peak_deflection_a [m]"] == pytest.approx(peak_a)


def test_dwell_windows_are_the_holds():
    ref = Reference.from_schema(ReferenceMotion(segments=(Segment(target=1.0, duration=0.5, hold=0.25),
                                                          Segment(target=0.0, duration=0.5, hold=0.5))))
    assert dwell_windows(ref) == [(0.5, 0.75), (1.25, 1.75)]


def test_dwell_window_of_a_table_reference_is_its_final_constant_stretch():
    import numpy as np

    from fbl_cli.mechanism.motion import Reference
    from fbl_cli.schema import ReferenceMotion

    t = np.array([0.0, 0.2, 0.5, 0.8, 1.2])
    angle = np.array([0.0, 0.4, 1.0, 1.0, 1.0])
    ref = Reference.from_schema(ReferenceMotion(table="x.csv"), table=(t, angle))
    assert dwell_windows(ref) == [(0.5, 1.2)]
