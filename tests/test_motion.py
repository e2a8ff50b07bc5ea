"""Tests of the reference motion profiles and schedule."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fbl_cli.schema.load import load_study
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import ReferenceMotion, Segment

STUDIES = Path(__file__).resolve().parents[1] / "studies"
SMOOTH = ["quintic", "cycloidal", "trapezoidal"]


def _single(profile: str, q0=0.2, q1=1.4, T=0.8, hold=0.3, **kw) -> Reference:
    """Reference with one move from q0 to q1 over T, then a hold."""
    seg = Segment(target=q1, duration=T, hold=hold, profile=profile, **kw)
    return Reference.from_schema(ReferenceMotion(start=q0, segments=[seg]))


@pytest.mark.parametrize("profile", SMOOTH)
def test_profile_end_points(profile):
    ref = _single(profile)
    for t, q in [(-0.5, 0.2), (0.0, 0.2), (0.8, 1.4), (1.1, 1.4), (5.0, 1.4)]:
        angle, rate, _ = ref.evaluate(t)
        assert angle == pytest.approx(q, abs=1e-12)
        assert rate == pytest.approx(0.0, abs=1e-12)


def test_step_profile():
    ref = _single("step", T=0.0, hold=1.0)
    angle, rate, accel = ref.evaluate(np.array([-0.1, 0.0, 0.5, 2.0]))
    assert angle.tolist() == [0.2, 1.4, 1.4, 1.4]
    assert not rate.any() and not accel.any()
    assert ref.end_time == 1.0 and ref.move_end_times == (0.0,)


def test_step_after_hold_jumps_at_segment_start():
    segs = [Segment(target=1.0, duration=0.5, hold=0.5), Segment(target=-1.0, duration=0.0, hold=1.0, profile="step")]
    ref = Reference.from_schema(ReferenceMotion(segments=segs))
    angle, _, _ = ref.evaluate(np.array([0.999, 1.0, 1.5]))
    assert angle.tolist() == pytest.approx([1.0, -1.0, -1.0])


def test_smooth_profile_needs_duration():
    with pytest.raises(ValueError, match="duration must be > 0"):
        Segment(target=1.0, duration=0.0)


def test_peak_rates():
    q0, q1, T = 0.2, 1.4, 0.8
    t = np.linspace(0.0, T, 20001)
    assert _single("quintic").evaluate(t)[1].max() == pytest.approx(15 / 8 * (q1 - q0) / T, rel=1e-6)
    assert _single("cycloidal").evaluate(t)[1].max() == pytest.approx(2 * (q1 - q0) / T, rel=1e-6)
    f = 0.25
    assert _single("trapezoidal", accel_fraction=f).evaluate(t)[1].max() == pytest.approx(
        (q1 - q0) / (T * (1 - f)), rel=1e-9
    )


@pytest.mark.parametrize("profile", ["quintic", "cycloidal"])
def test_derivatives_consistent(profile):
    t = np.linspace(-0.2, 1.4, 160001)
    angle, rate, accel = _single(profile).evaluate(t)
    inner = slice(2, -2)
    assert np.allclose(np.gradient(angle, t)[inner], rate[inner], atol=1e-4)
    assert np.allclose(np.gradient(rate, t)[inner], accel[inner], atol=1e-2)


def test_trapezoidal_derivatives_away_from_corners():
    f, T = 0.3, 0.8
    t = np.linspace(0.0, T, 80001)
    angle, rate, accel = _single("trapezoidal", T=T, accel_fraction=f).evaluate(t)
    corners = np.array([0.0, f * T, (1 - f) * T, T])
    away = np.min(np.abs(t[:, None] - corners[None, :]), axis=1) > 1e-3
    assert np.allclose(np.gradient(angle, t)[away], rate[away], atol=1e-6)
    assert np.allclose(np.gradient(rate, t)[away], accel[away], atol=1e-6)
    assert np.allclose(np.gradient(angle, t)[1:-1], rate[1:-1], atol=1e-3)


@pytest.mark.parametrize("f", [0.1, 0.25, 0.5])
def test_trapezoidal_reaches_target(f):
    ref = _single("trapezoidal", accel_fraction=f)
    assert ref.evaluate(0.8)[0] == pytest.approx(1.4, abs=1e-12)
    assert ref.evaluate(0.4)[0] == pytest.approx(0.8, abs=1e-12)  # symmetric: half-way at mid-time


def test_table_interpolation_passes_through_points():
    t = np.array([0.0, 0.3, 0.7, 1.0])
    q = np.array([0.0, 0.5, 1.2, 1.0])
    ref = Reference.from_schema(ReferenceMotion(table="x.csv"), table=(t, q))
    assert np.allclose(ref.evaluate(t)[0], q)
    assert ref.evaluate(-1.0) == (0.0, 0.0, 0.0)
    assert ref.evaluate(2.0)[0] == pytest.approx(1.0) and ref.evaluate(2.0)[1] == 0.0
    assert ref.evaluate(0.0)[1] == pytest.approx(0.0, abs=1e-12)  # clamped ends
    assert ref.end_time == 1.0 and ref.move_end_times == (1.0,)


def test_table_reference_needs_arrays():
    with pytest.raises(ValueError, match="load_motion_table"):
        Reference.from_schema(ReferenceMotion(table="x.csv"))


def test_thesis_schedule():
    ref = Reference.from_schema(load_study(STUDIES / "thesis.yaml").reference)
    assert ref.end_time == pytest.approx(2.0)
    assert ref.move_end_times == pytest.approx((0.5, 1.5))
    angle, rate, _ = ref.evaluate(np.array([0.0, 0.25, 0.5, 1.0, 1.25, 1.5, 2.0]))
    assert angle == pytest.approx([0.0, 1.5707963 / 2, 1.5707963, 1.5707963, 1.5707963 / 2, 0.0, 0.0])
    assert rate[1] > 0 and rate[4] < 0


def test_evaluate_shapes():
    ref = _single("quintic")
    assert all(isinstance(x, float) for x in ref.evaluate(0.3))
    out = ref.evaluate(np.zeros((3, 4)))
    assert all(x.shape == (3, 4) for x in out)


@settings(max_examples=60, deadline=None)
@given(
    q0=st.floats(-10, 10),
    q1=st.floats(-10, 10),
    T=st.floats(1e-3, 10.0),
    profile=st.sampled_from(["quintic", "cycloidal"]),
)
def test_smooth_profiles_monotone_between_ends(q0, q1, T, profile):
    ref = _single(profile, q0=q0, q1=q1, T=T, hold=0.0)
    angle, rate, _ = ref.evaluate(np.linspace(0.0, T, 401))
    lo, hi = min(q0, q1), max(q0, q1)
    tol = 1e-9 * (1.0 + abs(q0) + abs(q1))
    assert np.all(angle >= lo - tol) and np.all(angle <= hi + tol)
    steps = np.diff(angle) * np.sign(q1 - q0)
    assert np.all(steps >= -tol)
    assert np.all(rate * np.sign(q1 - q0) >= -tol / T)
    assert angle[0] == pytest.approx(q0, abs=tol) and angle[-1] == pytest.approx(q1, abs=tol)


def test_scalar_fast_path_equals_vectorised():
    """The integrator's per-step scalar evaluation gives the vectorised answer for every profile."""
    from fbl_cli.schema import ReferenceMotion, Segment

    for profile in ("quintic", "cycloidal", "trapezoidal", "step"):
        ref = Reference.from_schema(ReferenceMotion(start=0.1, segments=(
            Segment(target=1.0, duration=0.5, hold=0.2, profile=profile),
            Segment(target=-0.3, duration=0.3, hold=0.1, profile=profile))))
        ts = np.linspace(-0.1, 1.3, 1401)
        vec = np.array(ref.evaluate(ts))
        scalar = np.array([ref.evaluate(float(t)) for t in ts]).T
        assert np.max(np.abs(vec - scalar)) < 1e-12
