"""The low-pass of the quasi-static metrics (dynamics.lowpass) against the scipy.signal functions it replaces:
the same numbers bit for bit, for the filter's coefficients and for the zero-phase filtering of a real run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from fbl_cli.dynamics import lowpass
from fbl_cli.dynamics.inverse import column_values, quasi_static_cutoff, run_inverse_dynamics
from fbl_cli.dynamics.metrics import quasi_static
from fbl_cli.schema.load import load_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


@pytest.fixture(scope="module")
def run():
    """The thesis FFR-RR by inverse dynamics: its links' deflections, 2,859 samples, 37 columns."""
    study = load_study(STUDY)
    result = run_inverse_dynamics(study)
    assert result.success
    return study, result


@pytest.mark.parametrize("order", [2, 4, 6, 8])
def test_butterworth_sections_are_scipys(order):
    """``butter_sos`` is ``butter(order, wn, output="sos")`` bit for bit, from corners near 0 (the poles' real
    parts within round-off of each other, which scipy sorts by imaginary part) to near Nyquist."""
    for wn in np.concatenate([np.geomspace(1e-5, 0.999, 120), [0.14, 0.5]]):
        assert np.array_equal(lowpass.butter_sos(order, wn), butter(order, wn, output="sos")), wn


def test_butterworth_refuses_what_it_does_not_design():
    for order, wn in ((3, 0.1), (0, 0.1), (4, 0.0), (4, 1.0)):
        with pytest.raises(ValueError, match="order" if order in (0, 3) else "wn"):
            lowpass.butter_sos(order, wn)


def test_zero_phase_filter_of_a_run_is_scipys(run, monkeypatch):
    """``filtfilt`` is ``sosfiltfilt(sos, x, axis=0, padlen=0)`` bit for bit on the run's deflections (every node
    of links a and b), compiled and in numpy; and ``quasi_static`` is what it was with scipy.signal inside."""
    study, result = run
    frame = result.frame
    names = [c for c in frame.columns if "deflection" in c]
    x = frame[names].to_numpy(float)
    assert x.shape[1] > 30 and np.ptp(x) > 1e-6
    for wn in (0.01, 0.14, 0.6):
        sos = butter(4, wn, output="sos")
        expected = sosfiltfilt(sos, x, axis=0, padlen=0)
        assert np.array_equal(lowpass.filtfilt(sos, x), expected)
        y, state = np.array(x.T, order="C"), np.zeros((x.shape[1], 2, 2))
        reference, reference_state = y.copy(), state.copy()
        lowpass._sosfilt_numpy(sos, y, state)  # the loop without numba
        lowpass._sosfilt(sos, reference, reference_state)
        assert np.array_equal(y, reference) and np.array_equal(state, reference_state)
    t = column_values(frame, "time")
    links = [frame[[c for c in names if c.startswith(f"{link}_")]].to_numpy(float) for link in ("a", "b")]
    cutoffs = [quasi_static_cutoff(study.link(link), t) for link in ("a", "b")]
    ours = [quasi_static(t, d, cutoff) for d, cutoff in zip(links, cutoffs)]
    # the reference: quasi_static with scipy.signal's functions in place of these
    monkeypatch.setattr(lowpass, "butter_sos", lambda order, wn: butter(order, wn, output="sos"))
    monkeypatch.setattr(lowpass, "filtfilt", lambda sos, x: sosfiltfilt(sos, x, axis=0, padlen=0))
    for d, cutoff, mine in zip(links, cutoffs, ours):
        assert d.shape[1] > 10 and np.array_equal(mine, quasi_static(t, d, cutoff))


def test_quasi_static_loads_no_scipy_signal():
    """The quasi-static part of a record without importing scipy.signal (0.5-0.8 s at `fbl simulate`'s start),
    and away from the ends a 3 Hz sine below a 30 Hz corner comes out with the zero-phase Butterworth gain
    |H|^2 = 1 / (1 + (3/30)^8), its 300 Hz ripple gone (to 0.1 / (1 + 10^8))."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\nfrom fbl_cli.dynamics.metrics import quasi_static\n"
            "t = np.linspace(0, 1, 2001)\ny = np.sin(2 * np.pi * 3 * t) + 0.1 * np.sin(2 * np.pi * 300 * t)\n"
            "slow = quasi_static(t, y, 30.0)\ninside = (t > 0.2) & (t < 0.8)\n"
            "gain = 1 / (1 + (3 / 30) ** 8)\n"
            "assert abs(slow - gain * np.sin(2 * np.pi * 3 * t))[inside].max() < 3e-9\n"
            "print('scipy.signal' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
