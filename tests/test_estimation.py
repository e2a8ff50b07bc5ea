"""LQR, Kalman and the discrete observer-based regulator against closed forms, the symmetric root locus,
a noisy simulation, and the released six-bar."""

import control
import numpy as np
import pytest
from linear_plants import flexible_pendulum

from fbl_cli.control import estimation as lqg
from fbl_cli.control import reduction as rd


def scalar(a, b=1.0, c=1.0, d=0.0, dt=0):
    return control.ss([[a]], [[b]], [[c]], [[d]], dt)


def test_scalar_lqr_and_kalman_gains_match_the_riccati_closed_forms():
    """x' = a x + b u (a = 2, unstable): K = (a + sqrt(a^2 + b^2 c^2 q / r)) / b for the cost q y^2 + r u^2;
    the Kalman gain is the dual, L = (a + sqrt(a^2 + c^2 g^2 Qn / Rn)) / c."""
    a, b, c, q, r = 2.0, 0.5, 3.0, 100.0, 2.0
    states = lqg.lqr_gain(scalar(a, b, c), q, r, weight_on="states")
    assert states.gain[0, 0] == pytest.approx((a + np.sqrt(a**2 + b**2 * q / r)) / b, rel=1e-12)
    outputs = lqg.lqr_gain(scalar(a, b, c), q, r, weight_on="outputs")
    assert outputs.gain[0, 0] == pytest.approx((a + np.sqrt(a**2 + b**2 * c**2 * q / r)) / b, rel=1e-12)
    assert outputs.poles[0] == pytest.approx(-np.sqrt(a**2 + b**2 * c**2 * q / r), rel=1e-12)
    g, Qn, Rn = 0.7, 1.0, 0.01
    kal = lqg.kalman_gain(scalar(a, b, c), Qn, Rn, G=[[g]])
    assert kal.gain[0, 0] == pytest.approx((a + np.sqrt(a**2 + c**2 * g**2 * Qn / Rn)) / c, rel=1e-12)
    assert kal.poles[0] == pytest.approx(-np.sqrt(a**2 + c**2 * g**2 * Qn / Rn), rel=1e-12)


def test_discrete_scalar_lqr_matches_the_dare_closed_form():
    """x[k+1] = a x + b u: b^2 P^2 + (r (1 - a^2) - q b^2) P - q r = 0, K = a b P / (r + b^2 P)."""
    a, b, q, r = 1.05, 0.1, 10.0, 1.0
    h = r * (1 - a**2) - q * b**2
    P = (-h + np.sqrt(h**2 + 4 * b**2 * q * r)) / (2 * b**2)
    res = lqg.lqr_gain(scalar(a, b, dt=0.01), q, r)
    assert res.gain[0, 0] == pytest.approx(a * b * P / (r + b**2 * P), rel=1e-10)
    assert abs(res.poles[0]) < 1


def test_output_weighted_lqr_poles_are_the_symmetric_root_locus():
    """SISO with feedthrough and an unstable pole: the LQR poles for q y^2 + r u^2 are the left-half-plane
    roots of r Den(s) Den(-s) + q Num(s) Num(-s) (Kalman's return-difference identity)."""
    num = np.array([1.0, 3.0, 0.5, 2.0])  # strictly proper part: degree 3 over 4
    den = np.poly([1.5, -1.0, -3 + 4j, -3 - 4j]).real
    sys = control.tf2ss(control.tf(num, den) + 0.3)
    q, r = 50.0, 2.0
    res = lqg.lqr_gain(sys, q, r, weight_on="outputs")
    N = np.polyadd(num, 0.3 * den)  # numerator of G + D over the same denominator

    def flip(p):  # coefficients of p(-s)
        return p * (-1.0) ** np.arange(len(p) - 1, -1, -1)

    roots = np.roots(np.polyadd(r * np.polymul(den, flip(den)), q * np.polymul(N, flip(N))))
    expected = np.sort_complex(roots[roots.real < 0])
    np.testing.assert_allclose(np.sort_complex(res.poles), expected, rtol=1e-8)


def test_thesis_weights_give_the_same_lqr_and_kalman_poles():
    """LQR on outputs with Q = 100 I, R = 1 and Kalman with Qn = 1 (G = B), Rn = 0.01 I: det(R + G~ Q G)
    and det(Rn + G Qn G~) have the same roots (Sylvester's determinant identity), so the two pole sets
    coincide; here on the reduced flexible plant."""
    red = rd.balanced_reduction(flexible_pendulum(), order=6).reduced
    lq, kf = lqg.lqr_gain(red, 100.0, 1.0, weight_on="outputs"), lqg.kalman_gain(red, 1.0, 0.01)
    np.testing.assert_allclose(np.sort_complex(lq.poles), np.sort_complex(kf.poles), rtol=1e-7)
    assert np.all(lq.poles.real < 0)


def test_checks_name_what_cannot_be_stabilised_seen_or_weighted():
    A = np.diag([2.0, -1.0])
    with pytest.raises(ValueError, match=r"input does not reach the unstable mode\(s\) 2"):
        lqg.lqr_gain(control.ss(A, [[0.0], [1.0]], [[1.0, 1.0]], 0), 1.0, 1.0)
    blind = control.ss(A, [[1.0], [1.0]], [[0.0, 1.0]], 0, outputs=["tip"])
    with pytest.raises(ValueError, match=r"not detectable: the unstable mode 2 is not seen by the outputs \['tip'\]"):
        lqg.kalman_gain(blind, 1.0, 0.01)
    with pytest.raises(ValueError, match=r"input does not reach the unstable mode\(s\) 1.2"):
        lqg.lqr_gain(control.ss(np.diag([1.2, 0.5]), [[0.0], [1.0]], [[1.0, 1.0]], 0, 0.01), 1.0, 1.0)
    with pytest.raises(ValueError, match="does not see the neutral mode"):
        lqg.lqr_gain(scalar(0.0), 0.0, 1.0)
    with pytest.raises(ValueError, match="R must be positive definite"):
        lqg.lqr_gain(scalar(1.0), 1.0, 0.0)
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        lqg.lqr_gain(scalar(1.0), -1.0, 1.0)
    with pytest.raises(ValueError, match=r"Q must be a scalar or a 2x2 matrix"):
        lqg.lqr_gain(blind, np.eye(3), 1.0)
    with pytest.raises(ValueError, match="weight_on must be"):
        lqg.lqr_gain(blind, 1.0, 1.0, weight_on="deflection")


def test_deviation_form_tracks_with_zero_steady_state_error():
    """Unstable SISO: Nu = 1/G(0), Nx = -A^-1 B Nu, and u = -K (x - Nx r) + Nu r holds y = r exactly,
    continuous and sampled; a zero at s = 0 cannot be held."""
    sys = control.tf2ss(control.tf([1.0, 3.0], np.poly([2.0, -1.0, -4.0])))
    Nx, Nu = lqg.reference_steady_state(sys, 0)
    G0 = float(np.real(rd._frequency_response(sys, [0.0])[0, 0, 0]))
    assert Nu[0, 0] == pytest.approx(1 / G0, rel=1e-12)
    np.testing.assert_allclose(Nx, -np.linalg.solve(sys.A, sys.B) * Nu, rtol=1e-12, atol=1e-12 * np.abs(Nx).max())
    K = lqg.lqr_gain(sys, 10.0, 1.0, weight_on="outputs").gain
    loop = control.ss(sys.A - sys.B @ K, sys.B @ (K @ Nx + Nu), sys.C, 0)
    assert float(np.real(rd._frequency_response(loop, [0.0])[0, 0, 0])) == pytest.approx(1.0, rel=1e-12)
    sysd = rd.discretise(sys, 0.01)
    Nxd, Nud = lqg.reference_steady_state(sysd, sys.C)  # a tracking row instead of an index
    np.testing.assert_allclose(Nxd, Nx, rtol=1e-10, atol=1e-10 * np.abs(Nx).max())
    Kd = lqg.lqr_gain(sysd, 10.0, 1.0, weight_on="outputs").gain
    Phi = sysd.A - sysd.B @ Kd
    x_ss = np.linalg.solve(np.eye(3) - Phi, sysd.B @ (Kd @ Nxd + Nud))
    assert (sys.C @ x_ss).item() == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ValueError, match="transmission zero"):
        lqg.reference_steady_state(control.tf2ss(control.tf([1.0, 0.0], np.poly([2.0, -1.0]))), 0)
    with pytest.raises(ValueError, match=r"output index must lie in \[0, 1\)"):
        lqg.reference_steady_state(sys, 1)


@pytest.mark.parametrize("a", [-1e6, -3.0, 3.0])
def test_sampled_process_noise_matches_the_closed_form(a):
    """Qd = g^2 Qn (e^(2 a dt) - 1) / (2 a), also for a stiff pole (a dt = -1e3) and an unstable one."""
    g, Qn, Rn, dt = 0.5, 2.0, 0.01, 1e-3
    Qd, Rd = lqg.discrete_noise(np.array([[a]]), np.array([[g]]), Qn, Rn, dt)
    assert Qd[0, 0] == pytest.approx(g**2 * Qn * np.expm1(2 * a * dt) / (2 * a), rel=1e-10)
    assert Rd == pytest.approx(Rn / dt)


def _regulator(order=6, method="truncate", dt=1e-3):
    full = flexible_pendulum()
    red = rd.balanced_reduction(full, order=order, method=method).reduced
    K = lqg.lqr_gain(rd.discretise(red, dt), np.diag([1e4, 1e6]), 1.0, weight_on="outputs").gain
    Nx, Nu = lqg.reference_steady_state(red, 0)
    return full, red, lqg.DiscreteEstimatorLQR.design(red, K, 1.0, 0.01, dt, Nx=Nx, Nu=Nu)


def test_regulator_update_follows_its_closed_loop_matrix_and_stabilises_the_full_plant():
    """The update() loop on the sampled 24-state plant equals the closed-loop recursion, whose spectral
    radius is below one (LQR and Kalman designed on 6 states)."""
    full, _, reg = _regulator()
    plant = rd.discretise(full, reg.dt)
    Phi, Gamma = reg.closed_loop(plant.A, plant.B, plant.C)
    assert np.max(np.abs(np.linalg.eigvals(Phi))) < 1
    rng = np.random.default_rng(5)
    x = 1e-3 * rng.standard_normal(full.nstates)
    reg.reset()
    u, r, previous = np.zeros(1), 0.01, None
    for _ in range(200):
        u = reg.update(plant.C @ x, u, r)
        z = np.concatenate([x, reg.state])  # [x[k]; x_hat[k|k]]
        if previous is not None:  # the first update has no time update: the recursion starts after it
            np.testing.assert_allclose(z, Phi @ previous + Gamma @ [r], rtol=1e-9, atol=1e-12)
        previous = z
        x = plant.A @ x + plant.B @ u


def test_dc_matched_model_gives_zero_steady_state_error_on_the_full_plant():
    """Designed on the matchdc model (DC gain exact, feedthrough D kept in the innovation), the loop on the
    full sampled plant settles at y = r; the truncated model leaves the error of its DC mismatch."""
    for method, exact in (("matchdc", True), ("truncate", False)):
        full, _, reg = _regulator(order=4, method=method)
        plant = rd.discretise(full, reg.dt)
        Phi, Gamma = reg.closed_loop(plant.A, plant.B, plant.C)
        z = np.linalg.solve(np.eye(len(Phi)) - Phi, Gamma @ [1.0])
        y = float(plant.C[0] @ z[:full.nstates])
        if exact:
            assert y == pytest.approx(1.0, rel=1e-8)
        else:
            assert abs(y - 1.0) > 1e-6


def test_discrete_kalman_estimate_converges_from_a_wrong_prior():
    """The reduced flexible plant as truth, in closed loop, noise-free: the estimate started at zero
    converges, its error following (I - M C) Ad whatever the feedback does (separation)."""
    _, red, reg = _regulator()
    plant = rd.discretise(red, reg.dt)
    F = (np.eye(red.nstates) - reg.M @ reg.C) @ reg.Ad
    x = np.zeros(red.nstates)
    x[0] = 1.0
    reg.reset()
    u = np.zeros(1)
    steps = 10_000  # the slowest estimator pole, the lightly damped chain mode, decays at ~0.9 1/s
    for k in range(steps):
        u = reg.update(red.C @ x, u)
        e = reg.state - x  # x_hat[k|k] - x[k]
        e0 = e if k == 0 else e0
        x = plant.A @ x + plant.B @ u
    assert np.linalg.norm(e) < 1e-3 * np.linalg.norm(e0)
    np.testing.assert_allclose(e, np.linalg.matrix_power(F, steps - 1) @ e0, atol=1e-9 * np.linalg.norm(e0))


def test_discrete_kalman_error_matches_the_riccati_covariance_under_noise():
    """x' = [[0, 1], [4, -1]] x + b (u + w), y = x1 + v, sampled at 10 ms, noise drawn at the sampled
    covariances Qd, Rd: the estimation error's mean square equals trace(P - M C P), the a-posteriori
    covariance, within 4 standard errors of 100 batch means (30 000 samples)."""
    sys = control.ss([[0.0, 1.0], [4.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], 0)
    dt, Qn, Rn = 0.01, 1.0, 1e-4
    K = lqg.lqr_gain(rd.discretise(sys, dt), 10.0, 1.0).gain
    reg = lqg.DiscreteEstimatorLQR.design(sys, K, Qn, Rn, dt)
    plant = rd.discretise(sys, dt)
    Qd, Rd = lqg.discrete_noise(sys.A, sys.B, Qn, Rn, dt)
    P = lqg.kalman_gain(plant, Qd, Rd, G=np.eye(2)).riccati
    expected = np.trace(P - reg.M @ sys.C @ P)
    w, V = np.linalg.eigh(Qd)
    Qhalf = V * np.sqrt(np.clip(w, 0, None))
    rng = np.random.default_rng(11)
    x, u = np.zeros(2), np.zeros(1)
    burn, batches, size = 500, 100, 300
    sq = np.empty(batches * size)
    for k in range(burn + len(sq)):
        u = reg.update(sys.C @ x + np.sqrt(Rd) * rng.standard_normal(1), u)
        if k >= burn:
            sq[k - burn] = np.sum((x - reg.state) ** 2)
        x = plant.A @ x + plant.B @ u + Qhalf @ rng.standard_normal(2)
    means = sq.reshape(batches, size).mean(axis=1) / expected
    stderr = means.std(ddof=1) / np.sqrt(batches)
    assert stderr < 0.04  # so a covariance off by more than ~15 % fails
    assert abs(means.mean() - 1.0) < 4 * stderr


def test_design_refuses_a_gain_that_the_sample_time_cannot_carry():
    red = rd.balanced_reduction(flexible_pendulum(), order=6).reduced
    fast = lqg.lqr_gain(red, 1e6, 1.0, weight_on="states").gain  # continuous poles to 3.6e3 rad/s
    with pytest.raises(ValueError, match="does not stabilise the model sampled at dt = 0.001 s"):
        lqg.DiscreteEstimatorLQR.design(red, fast, 1.0, 0.01, 1e-3)


@pytest.fixture(scope="module")
def released_sixbar():
    """The released FFR-RR six-bar at q = 0.8 rad, 4 LPM units per link: torque -> coupler angle and
    link b's horizontal deflection."""
    from fbl_cli.dynamics.trim import operating_point
    from fbl_cli.schema.load import load_study

    thesis = load_study("studies/thesis.yaml")
    links = {k: getattr(thesis.links, k).model_copy(update={"lpm_units": 4}) for k in ("a", "b", "c", "r", "r1")}
    small = thesis.model_copy(update={"links": thesis.links.model_copy(update=links)})
    op = operating_point(small, "FFR-RR", 0.8, outputs=["coupler_angle", "b_horizontal_deflection"])
    assert op.success, op.message
    return op.linear.state_space()


def test_released_sixbar_reduced_lqg_stabilises_the_full_linear_plant(released_sixbar):
    """Unstable pole kept, truncation error within its bound, and the thesis's weights (on outputs) on the
    order-5 model stabilise the full plant, continuous and sampled at 1 ms.

    The bound is checked against the untruncated split: on this stiff model (||A|| ~ 1e12) the split
    itself carries round-off of ~1e-6 of the low-frequency gain, checked separately.
    """
    full = released_sixbar
    res = rd.balanced_reduction(full, order=5)
    assert res.success and res.unstable_order == 1 and res.stable_order == 4
    p_full, p_red = np.linalg.eigvals(full.A), np.linalg.eigvals(res.reduced.A)
    assert np.max(p_red.real) == pytest.approx(np.max(p_full.real), rel=1e-6)
    omega = np.concatenate([[0.0], np.logspace(-1, 7, 1500)])
    split = rd.balanced_reduction(full, order=full.nstates).reduced  # all numerically nonzero Hankel values
    assert rd.frequency_response_comparison(split, res.reduced, omega).max_error <= res.error_bound
    floor = rd.frequency_response_comparison(full, split, omega)
    assert floor.max_error <= 1e-5 * np.abs(floor.full).max()
    red = res.reduced
    K = lqg.lqr_gain(red, 100.0, 1.0, weight_on="outputs").gain
    L = lqg.kalman_gain(red, 1.0, 0.01).gain
    A, B, C = full.A, full.B, full.C
    loop = np.block([[A, -B @ K], [L @ C, red.A - red.B @ K - L @ red.C]])
    assert np.max(np.linalg.eigvals(loop).real) < 0
    reg = lqg.DiscreteEstimatorLQR.design(red, K, 1.0, 0.01, 1e-3)
    plant = rd.discretise(full, 1e-3)
    assert np.max(np.abs(np.linalg.eigvals(reg.closed_loop(plant.A, plant.B, plant.C)[0]))) < 1
