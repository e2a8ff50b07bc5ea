"""Balanced reduction with an unstable part, against closed forms, a block-diagonal construction and SLICOT."""

import control
import numpy as np
import pytest
import scipy.linalg as la
from linear_plants import flexible_pendulum, mixed, response
from slycot import ab09md

from fbl_cli.control import reduction as rd


def relaxation(a: np.ndarray, seed: int = 0):
    """G(s) = sum b_i^2 / (s + a_i), b_i^2 = sqrt(a_i), seen through a random similarity. Its Gramians
    are the Cauchy matrix P = Q = [b_i b_j / (a_i + a_j)], so the Hankel values are P's eigenvalues."""
    b = a ** 0.25
    rng = np.random.default_rng(seed)
    Qo, _ = np.linalg.qr(rng.standard_normal((len(a), len(a))))
    T = np.diag(np.geomspace(1.0, 1e2, len(a))) @ Qo
    Ti = np.linalg.inv(T)
    sys = control.ss(T @ np.diag(-a) @ Ti, T @ b[:, None], b[None, :] @ Ti, 0.0)
    gramian = np.outer(b, b) / (a[:, None] + a[None, :])
    return sys, np.sort(np.linalg.eigvalsh(gramian))[::-1]


def test_hankel_values_of_a_stiff_relaxation_system_match_the_closed_form_gramian():
    """Poles from 1 to 1e7 rad/s, as stiff as the LPM model."""
    sys, expected = relaxation(np.geomspace(1.0, 1e7, 8))
    hsv, n_unstable = rd.hankel_singular_values(sys)
    assert n_unstable == 0
    np.testing.assert_allclose(hsv, expected, rtol=1e-8)


@pytest.mark.parametrize("order", [1, 3, 5])
def test_truncation_error_lies_between_the_next_hankel_value_and_twice_the_discarded_sum(order):
    """sigma_{r+1} <= ||G - G_r||_inf (any order-r model) <= 2 sum(discarded) (balanced truncation),
    the norm taken on a dense grid that covers all the poles."""
    sys, expected = relaxation(np.geomspace(1.0, 1e7, 8))
    res = rd.balanced_reduction(sys, order=order)
    assert res.success, res.message
    assert res.reduced.nstates == order and res.stable_order == order and res.unstable_order == 0
    assert res.error_bound == pytest.approx(2 * expected[order:].sum(), rel=1e-8)
    omega = np.concatenate([[0.0], np.logspace(-2, 9, 3000)])
    err = rd.frequency_response_comparison(sys, res.reduced, omega).max_error
    assert expected[order] * (1 - 1e-6) <= err <= res.error_bound * (1 + 1e-9)


def unstable_example(seed: int = 1):
    """12 stable states (poles 0.5 to 5e4 rad/s, a lightly damped pair) and known unstable poles 3 and
    0.5 +- 2j, 2 inputs, 3 outputs."""
    stable = la.block_diag(np.diag(-np.geomspace(0.5, 5e4, 10)), np.array([[-0.2, 40.0], [-40.0, -0.2]]))
    unstable = la.block_diag(np.array([[3.0]]), np.array([[0.5, 2.0], [-2.0, 0.5]]))
    return mixed(stable, unstable, m=2, p=3, seed=seed)


def test_split_recovers_the_known_unstable_part_and_the_sum_is_the_system():
    sys, (As, Bs, Cs), (Au, Bu, Cu) = unstable_example()
    stable, unstable = rd.stable_unstable_split(sys)
    poles = np.sort_complex(np.linalg.eigvals(unstable.A))
    np.testing.assert_allclose(poles, np.sort_complex([3.0, 0.5 - 2j, 0.5 + 2j]), rtol=1e-9)
    assert np.all(np.linalg.eigvals(stable.A).real < 0)
    omega = np.array([0.0, 0.7, 3.0, 40.0, 1e3])
    gu, gs = response(Au, Bu, Cu, 0.0, omega), response(As, Bs, Cs, 0.0, omega)
    np.testing.assert_allclose(rd._frequency_response(unstable, omega), gu, rtol=1e-8, atol=1e-10 * np.abs(gu).max())
    np.testing.assert_allclose(rd._frequency_response(stable, omega), gs, rtol=1e-8, atol=1e-10 * np.abs(gs).max())


def test_reduction_keeps_the_unstable_part_exactly():
    sys, _, (Au, Bu, Cu) = unstable_example()
    res = rd.balanced_reduction(sys, order=6)
    assert res.success, res.message
    assert (res.unstable_order, res.stable_order, res.reduced.nstates) == (3, 3, 6)
    poles = np.linalg.eigvals(res.reduced.A)
    np.testing.assert_allclose(np.sort_complex(poles[poles.real > 0]), np.sort_complex([3.0, 0.5 - 2j, 0.5 + 2j]),
                               rtol=1e-9)
    _, unstable = rd.stable_unstable_split(res.reduced)
    omega = np.array([0.0, 0.7, 3.0, 40.0])
    gu = response(Au, Bu, Cu, 0.0, omega)
    np.testing.assert_allclose(rd._frequency_response(unstable, omega), gu, rtol=1e-8, atol=1e-10 * np.abs(gu).max())
    # left/right are the projections: left @ right = I and the reduced matrices are left A right
    np.testing.assert_allclose(res.left @ res.right, np.eye(6), atol=1e-9)
    np.testing.assert_allclose(res.left @ sys.A @ res.right, res.reduced.A, atol=1e-8 * np.abs(res.reduced.A).max())


@pytest.mark.parametrize("method", ["truncate", "matchdc"])
def test_matches_slycot_ab09md_through_control_balred(method):
    """Hankel values against the well-conditioned block-diagonal stable part (before the badly scaled
    similarity) and SLICOT's ab09md on the mixed system; the reduced transfer function as control.balred's."""
    sys, (As, Bs, Cs), _ = unstable_example(seed=2)
    res = rd.balanced_reduction(sys, order=7, method=method)
    P, Q = la.solve_continuous_lyapunov(As, -Bs @ Bs.T), la.solve_continuous_lyapunov(As.T, -Cs.T @ Cs)
    expected = np.sqrt(np.sort(np.linalg.eigvals(P @ Q).real)[::-1])
    np.testing.assert_allclose(res.hsv, expected, rtol=1e-9)
    *_, ns, hsv = ab09md("C", "B", "N", sys.nstates, 2, 3, sys.A.copy(), sys.B.copy(), sys.C.copy(),
                         alpha=0.0, nr=7, tol=0.0)
    assert ns == 12
    np.testing.assert_allclose(hsv[:ns], expected, rtol=1e-7)  # SLICOT without balancing: 6e-9 here
    ref = control.balred(sys, 7, method=method)
    omega = np.concatenate([[0.0], np.logspace(-2, 6, 200)])
    g, h = rd._frequency_response(ref, omega), rd._frequency_response(res.reduced, omega)
    np.testing.assert_allclose(h, g, rtol=1e-7, atol=1e-9 * np.abs(g).max())


def test_matchdc_keeps_the_dc_gain_and_truncation_does_not():
    sys, _, _ = unstable_example()
    dc = rd._frequency_response(sys, [0.0])[:, :, 0]
    kept = rd.balanced_reduction(sys, order=5, method="matchdc")
    cut = rd.balanced_reduction(sys, order=5, method="truncate")
    np.testing.assert_allclose(rd._frequency_response(kept.reduced, [0.0])[:, :, 0], dc, rtol=1e-9)
    assert np.abs(rd._frequency_response(cut.reduced, [0.0])[:, :, 0] - dc).max() > 1e-4 * np.abs(dc).max()
    omega = np.concatenate([[0.0], np.logspace(-2, 6, 800)])
    assert rd.frequency_response_comparison(sys, kept.reduced, omega).max_error <= kept.error_bound


def test_threshold_order_and_their_errors():
    sys, _, _ = unstable_example()
    hsv, nu = rd.hankel_singular_values(sys)
    assert nu == 3 and len(hsv) == 12
    res = rd.balanced_reduction(sys, threshold=1e-3)
    assert res.stable_order == int(np.sum(hsv > 1e-3 * hsv[0])) and res.reduced.nstates == 3 + res.stable_order
    frame = res.to_frame()
    assert list(frame["kept [-]"]) == [k < res.stable_order for k in range(12)]
    with pytest.raises(ValueError, match="between the unstable order 3 and the model order 15, got 2"):
        rd.balanced_reduction(sys, order=2)
    with pytest.raises(ValueError, match="got 16"):
        rd.balanced_reduction(sys, order=16)
    with pytest.raises(ValueError, match="exactly one of order"):
        rd.balanced_reduction(sys, order=5, threshold=1e-3)
    with pytest.raises(ValueError, match="method must be"):
        rd.balanced_reduction(sys, order=5, method="spa")


def test_a_near_neutral_pole_goes_with_the_unstable_part():
    """A pole at -1e-5 rad/s (inside the default margin) would make the stable Gramians enormous."""
    stable = np.diag([-1.0, -10.0, -1e-5])
    sys, _, _ = mixed(stable, np.array([[2.0]]), m=1, p=1, seed=3)
    hsv, nu = rd.hankel_singular_values(sys)
    assert (nu, len(hsv)) == (2, 2)
    hsv, nu = rd.hankel_singular_values(sys, margin=0.0)
    assert (nu, len(hsv)) == (1, 3)


def test_order_cap_at_the_numerically_minimal_part():
    """A state that no input reaches has a zero Hankel value: it cannot be balanced, the order is capped."""
    A = np.diag([-1.0, -2.0, -3.0])
    sys = control.ss(A, [[1.0], [1.0], [0.0]], [[1.0, 1.0, 1.0]], 0.0)
    res = rd.balanced_reduction(sys, order=3)
    assert res.stable_order == 2 and res.reduced.nstates == 2 and "capped at 2" in res.message
    np.testing.assert_allclose(rd._frequency_response(res.reduced, [0.0, 1.0])[0, 0], [1 + 1 / 2, 1 / (1j + 1) + 1 / (1j + 2)])


def test_stiff_flexible_plant_reduction_bound_holds():
    """Chain plant: 24 states, poles 4.5 to 2.5e5 rad/s, one unstable; truncation to the unstable pole
    plus 6 stable states."""
    sys = flexible_pendulum()
    res = rd.balanced_reduction(sys, order=7)
    assert res.success and res.unstable_order == 1
    full_poles = np.linalg.eigvals(sys.A)
    red_poles = np.linalg.eigvals(res.reduced.A)
    assert np.max(red_poles.real) == pytest.approx(np.max(full_poles.real), rel=1e-9)
    omega = np.concatenate([[0.0], np.logspace(-1, 7, 4000)])
    cmp = rd.frequency_response_comparison(sys, res.reduced, omega)
    assert cmp.max_error <= res.error_bound
    assert set(cmp.to_frame().columns) >= {"omega [rad/s]", "full_magnitude [-]", "reduced_phase [rad]"}


def test_step_responses_are_exact_at_the_samples_for_stiff_and_unstable_models():
    """G = 1/(s + 1) + 1/(s + 1e7) and G = 1/(s - 2): closed-form steps."""
    t = np.linspace(0.0, 1.0, 201)
    stiff = control.ss(np.diag([-1.0, -1e7]), [[1.0], [1.0]], [[1.0, 1.0]], 0.0)
    first = control.ss([[-1.0]], [[1.0]], [[1.0]], 0.0)
    cmp = rd.step_comparison(stiff, first, t)
    np.testing.assert_allclose(cmp.full[:, 0, 0], (1 - np.exp(-t)) + (1 - np.exp(-1e7 * t)) / 1e7, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cmp.reduced[:, 0, 0], 1 - np.exp(-t), rtol=1e-12, atol=1e-15)
    assert len(cmp.unstable_poles) == 0
    unstable = control.ss([[2.0]], [[1.0]], [[1.0]], 0.0)
    cmp = rd.step_comparison(unstable, unstable, t)
    np.testing.assert_allclose(cmp.full[:, 0, 0], (np.exp(2 * t) - 1) / 2, rtol=1e-12)
    assert "grow like exp(2 t)" in cmp.message and "7.39" in cmp.message
    with pytest.raises(ValueError, match="uniform grid"):
        rd.step_comparison(first, first, np.array([0.0, 0.1, 0.3]))


def test_discretise_is_the_exact_zero_order_hold():
    a, b, dt = np.array([-1.0, -1e7, 3.0]), np.array([1.0, 2.0, 0.5]), 1e-3
    sysd = rd.discretise(control.ss(np.diag(a), b[:, None], np.ones((1, 3)), 0.0), dt)
    assert sysd.dt == dt
    np.testing.assert_allclose(np.diag(sysd.A), np.exp(a * dt), rtol=1e-12)
    np.testing.assert_allclose(sysd.B[:, 0], (np.exp(a * dt) - 1) / a * b, rtol=1e-12)
    sys, _, _ = unstable_example()
    ref = control.c2d(sys, dt, "zoh")
    np.testing.assert_allclose(rd.discretise(sys, dt).A, ref.A, atol=1e-10)
    np.testing.assert_allclose(rd.discretise(sys, dt).B, ref.B, atol=1e-10 * np.abs(ref.B).max())


def test_channel_errors_name_the_channel_the_truncation_drops():
    """Two outputs: y1 = x1 (the slow mode, kept), y2 = x2 + 1e-3 x1, its own fast weak mode (Hankel value
    5e-4 against 0.5): truncated to one state, y1 is kept exactly and y2 keeps only its x1 part, whose
    relative error is |G2 - 1e-3/(s+1)| / |G2| with G2 = 0.05/(s + 50) + 1e-3/(s + 1) (closed form)."""
    sys = control.ss(np.diag([-1.0, -50.0]), [[1.0], [0.05]], [[1.0, 0.0], [1e-3, 1.0]], 0.0)
    res = rd.balanced_reduction(sys, order=1)
    omega = np.logspace(-2, 4, 400)
    kept, dropped = rd.channel_errors(rd.frequency_response_comparison(sys, res.reduced, omega))
    s = 1j * omega
    g2 = 0.05 / (s + 50) + 1e-3 / (s + 1)
    # the balanced state is x1 up to the small cross-Gramian term: the kept part of y2 is ~1e-3/(s + 1)
    assert kept.represented and kept.median_error < 1e-3
    assert not dropped.represented
    assert dropped.median_error == pytest.approx(np.median(np.abs(0.05 / (s + 50) / g2)), rel=0.05)
    assert dropped.max_error_frequency == omega[np.argmax(np.abs(0.05 / (s + 50) / g2))] == omega[-1]
    # the metric itself, evaluated independently through python-control's frequency response
    full, red = sys(s), res.reduced(s)  # (outputs, inputs, frequencies)
    rel = np.abs(full[1, 0] - red[1, 0]) / np.abs(full[1, 0])
    assert dropped.median_error == pytest.approx(np.median(rel), rel=1e-9)
    assert dropped.max_error == pytest.approx(rel.max(), rel=1e-9)
