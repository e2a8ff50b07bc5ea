"""Controller building blocks: exact sampled filters, references, the rigid feedforward."""

import math

import numpy as np
import pytest
import scipy.linalg as la
from numpy.polynomial import Chebyshev
from scipy.optimize import brentq, minimize_scalar

from fbl_cli.control.controllers import (QUINTIC_RISE, Designed, DisturbanceObserver, FilteredDerivative, Integral, Lead,
                                         feedforward_torque, gravity_slope, shaped_reference, shortest_move_time,
                                         step_reference)
from fbl_cli.dynamics.inverse import column_values, run_inverse_dynamics
from fbl_cli.control.plant import pose_tables
from fbl_cli.control.rigid import chebyshev_points
from fbl_cli.control.response import step_metrics
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import DesignedController, ReferenceMotion, Segment, Step
from reference_sixbar import RigidSixBar, quintic


def _zoh_response(A, B, C, D, u, Ts):
    """Exact samples of x' = A x + B u, y = C x + D u for a zero-order-held input (matrix exponential)."""
    n = A.shape[0]
    M = la.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * Ts)
    Ad, Bd = M[:n, :n], M[:n, n:]
    x, out = np.zeros((n, 1)), []
    for uk in u:
        out.append((C @ x).item() + D * uk)
        x = Ad @ x + Bd * uk
    return np.array(out)


def test_filtered_derivative_is_the_exact_zoh_discretisation():
    """Kd N s/(s + N) = Kd N - Kd N^2/(s + N): state x' = -N x + u, y = -Kd N^2 x + Kd N u."""
    Kd, N, Ts = 0.0667, 100.0, 1e-3
    u = np.sin(np.linspace(0, 6, 300)) + (np.arange(300) > 50)
    d = FilteredDerivative(Kd, N, Ts)
    ours = np.array([d.output(x) for x in u])
    # our state is the low-passed input z (z' = N (u - z)), output Kd N (u - z): the same filter
    exact = _zoh_response(np.array([[-N]]), np.array([[N]]), np.array([[-Kd * N]]), Kd * N, u, Ts)
    np.testing.assert_allclose(ours, exact, rtol=1e-10, atol=1e-12)


def test_lead_network_gains():
    """(tau s + 1)/(tau/a s + 1): DC gain 1 (a held input settles to itself), instant gain a."""
    lead = Lead(6.07e-3, 5.0, 1e-3)
    first = lead.output(1.0)
    for _ in range(200):
        last = lead.output(1.0)
    assert first == pytest.approx(5.0) and last == pytest.approx(1.0, abs=1e-9)


def test_step_and_shaped_references():
    steps = (Step(at=0.0, target=1.5), Step(at=1.0, target=0.0))
    ref = step_reference(steps)
    assert ref.evaluate(0.0)[0] == 1.5 and ref.evaluate(0.99)[0] == 1.5 and ref.evaluate(1.0)[0] == 0.0
    shaped = shaped_reference(steps, 0.2)
    assert shaped.evaluate(0.1)[0] == pytest.approx(0.75) and shaped.evaluate(0.2)[0] == pytest.approx(1.5)
    t = np.linspace(0, 1, 10001)
    m = step_metrics(t, shaped.evaluate(t)[0], 0.0, 0.0, 1.5, 1.0)
    # step_metrics interpolates the 10 % and 90 % crossings linearly on the 1e-4 s grid: error ~1e-7 s
    assert m.rise_time == pytest.approx(QUINTIC_RISE * 0.2, abs=1e-6) and m.overshoot == 0.0


def test_quintic_rise_is_the_closed_form():
    """10-90 % of 10s^3 - 15s^4 + 6s^5: the real roots in (0, 1) of 6s^5 - 15s^4 + 10s^3 - level
    (numpy.roots, the companion matrix's eigenvalues), 0.90 minus 0.10; 0.50673 to five digits."""
    def crossing(level):
        roots = np.roots([6.0, -15.0, 10.0, 0.0, 0.0, -level])
        inside = [z.real for z in roots if abs(z.imag) < 1e-9 and 0.0 < z.real < 1.0]
        assert len(inside) == 1
        return inside[0]

    closed_form = crossing(0.9) - crossing(0.1)
    assert QUINTIC_RISE == pytest.approx(closed_form, rel=1e-9)
    assert QUINTIC_RISE == pytest.approx(0.50673, abs=5e-6)


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


def test_rigid_feedforward_is_the_inverse_dynamics_away_from_the_toggle(thesis):
    """The feedforward J q'' + J'/2 q'^2 + G(q) against the multibody inverse dynamics of the rigid
    pattern along the same quintic (a second formulation); near the toggle the r1 spring's transient,
    which the rigid 1-DOF model does not have, sets the multibody torque."""
    tables = pose_tables(thesis)
    ref = Reference.from_schema(ReferenceMotion(start=0.0, segments=(Segment(target=1.5707963, duration=0.3,
                                                                            hold=0.1),)))
    res = run_inverse_dynamics(thesis, "RRR-RR", reference=ref)
    t, tau = column_values(res.frame, "time"), column_values(res.frame, "driving_torque")
    ff = feedforward_torque(tables, 0.0, 0.0, ref, t)
    late = (t > 0.15) & (t < 0.29)  # the transient of leaving the toggle has decayed (2e-5 N m from 0.15 s)
    assert np.max(np.abs(ff[late] - tau[late])) < 2e-4 * np.max(np.abs(tau[late]))
    early = (t > 0.05) & (t < 0.08)
    assert np.max(np.abs(ff[early] - tau[early])) > 1e-2 * np.max(np.abs(tau))  # ... and there it had not


def test_shortest_move_time_uses_the_limit(thesis):
    """The shortest quintic quarter turn whose rigid torque peaks at the limit, against one computed
    without the table or the feedforward: J(q), V'(q) of RigidSixBar (tests/reference_sixbar.py)
    on 32 Chebyshev points, tau = (J + J_r) q'' + J'/2 q'^2 + V' along the quintic, its peak found
    by a bounded search around the densest sample, and the duration by Brent on peak(T) = limit.

    Tolerance: shortest_move_time takes the peak over 401 samples a move, which misses a smooth
    peak by up to |tau''| (ds/2)^2 / 2 / tau ~ 36 (1/800)^2 / 2 = 3e-5 (the inertial term, s the
    move's fraction); the peak goes as 1/T^2, so T by half that, 1.4e-5: rel 2e-5.
    """
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    rotor = thesis.motor.reflected_inertia()
    T = shortest_move_time(tables, rotor, 0.0, steps, 0.45)
    ref = RigidSixBar(masses={k: getattr(thesis.links, k).link_mass() for k in ("a", "b", "c", "r", "r1")},
                      pins={p: getattr(thesis.pins, p) for p in ("A", "C", "M", "R")})
    nodes = chebyshev_points(0.0, 1.5707963, 32)
    J = Chebyshev.fit(nodes, [ref.generalized_inertia(x) for x in nodes], 24, domain=[0.0, 1.5707963])
    dV = Chebyshev.fit(nodes, [ref.dV(x) for x in nodes], 24, domain=[0.0, 1.5707963])
    dJ = J.deriv()

    def torque(s, duration):
        q, qd, qdd = quintic(s * duration, 1.5707963, duration)
        return (J(q) + rotor) * qdd + 0.5 * dJ(q) * qd ** 2 + dV(q)

    def peak(duration):
        s = np.linspace(0.0, 1.0, 20001)
        k = int(np.argmax(np.abs(torque(s, duration))))
        lo, hi = s[max(k - 1, 0)], s[min(k + 1, len(s) - 1)]
        best = minimize_scalar(lambda x: -abs(torque(x, duration)), bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-12})
        return -best.fun

    independent = brentq(lambda d: peak(d) - 0.45, 0.05, 2.0, xtol=1e-12)
    assert T == pytest.approx(independent, rel=2e-5)
    assert math.isinf(shortest_move_time(tables, rotor, 0.0, steps, 0.05))  # below the gravity torque


@pytest.mark.parametrize("q", [0.0, 0.9, 1.5707963])
def test_inertia_schedule_sets_the_motor_loop_for_the_rigid_mechanisms_inertia(thesis, q):
    """With ``inertia_schedule`` the motor loop's Kp, Kd at a held reference q, closed on the rigid mechanism
    (J(q) + J_r) s^2 + Kd s + Kp with J(q) by 1-DOF kinematics (RigidSixBar, not the tables), ring at the
    bandwidth with the damping ratio as the coupler schedule w fades: the natural frequency is
    2 pi bandwidth sqrt(J_sched / (J + J_r)), J_sched >= J_toggle + (1 - w)(J + J_r - J_toggle), so at least
    sqrt(1 - w) of it (w(1.57) = 0.035); at q = 0 the toggle's own gains; without the schedule only
    sqrt(J_toggle / (J + J_r)) of it away from the toggle."""
    tables = pose_tables(thesis)
    rotor = thesis.motor.reflected_inertia()
    ref = RigidSixBar(masses={k: getattr(thesis.links, k).link_mass() for k in ("a", "b", "c", "r", "r1")},
                      pins={p: getattr(thesis.pins, p) for p in ("A", "C", "M", "R")})
    steps = (Step(at=0.0, target=1.5707963),)

    def built(schedule):
        spec = DesignedController(name="d", inertia_schedule=schedule, sample_time=thesis.integrator.step)
        return spec, Designed(spec, thesis, tables, steps, 9.45, 1e-4)

    spec, ctl = built(True)
    kp, kd = ctl.motor_gains(q)
    J = (ref.generalized_inertia(q) if q > 0 else 0.0) + rotor
    w_n = 2 * math.pi * spec.bandwidth
    if q == 0.0:  # the four-bar decouples at the toggle: the gains for rotor and r alone
        assert (kp, kd) == (ctl.kp, ctl.kd) and ctl.kp == pytest.approx(ctl.toggle_inertia * w_n ** 2)
        return
    ratio = math.sqrt(kp / J) / w_n
    assert math.sqrt(1 - ctl.coupler_weight(q)) - 1e-4 <= ratio <= 1 + 1e-4
    assert kd / (2 * math.sqrt(kp * J)) / spec.damping_ratio == pytest.approx(ratio, rel=1e-4)
    _, fixed = built(False)
    assert math.sqrt(fixed.motor_gains(q)[0] / J) / w_n == pytest.approx(math.sqrt(fixed.toggle_inertia / J), rel=1e-4)


def test_toggle_bandwidth_and_inertia_span(thesis):
    """``toggle_bandwidth`` sets the loop at the toggle alone (Kp = J_t (2 pi f_t)^2, Kd = 2 zeta (2 pi f_t) J_t at
    q = 0), ``inertia_span`` the schedule's own width: at q = span the two ends weigh half each."""
    tables = pose_tables(thesis)
    spec = DesignedController(name="d", inertia_schedule=True, toggle_bandwidth=5.0, inertia_span=0.2,
                              sample_time=thesis.integrator.step)
    ctl = Designed(spec, thesis, tables, (Step(at=0.0, target=1.5707963),), 9.45, 1e-4)
    w_t, w_n, Jt = 2 * math.pi * 5.0, 2 * math.pi * spec.bandwidth, ctl.toggle_inertia
    assert ctl.motor_gains(0.0) == pytest.approx((Jt * w_t ** 2, 2 * spec.damping_ratio * w_t * Jt), rel=1e-12)
    J = float(tables.at("inertia", 0.2)) + thesis.motor.reflected_inertia()
    assert ctl.inertia_weight(0.2) == pytest.approx(0.5)
    assert ctl.motor_gains(0.2)[0] == pytest.approx(0.5 * (Jt * w_t ** 2 + J * w_n ** 2), rel=1e-12)


def test_integral_grows_at_its_rate_and_stays_bounded_under_saturation():
    """Integral action's closed form: for a constant error e the torque after k samples is min(k rate Ts e, limit);
    with the command at the torque limit in the direction e pushes it does not grow (conditional integration),
    against it it unwinds; whatever the error, never beyond +-limit."""
    rate, limit, Ts = 10.0, 0.5, 1e-3
    part = Integral(rate, limit, Ts)
    out = np.array([part.output(2.0, 0.0, 9.45) for _ in range(40)])
    assert out == pytest.approx(np.minimum(np.arange(40) * rate * Ts * 2.0, limit), abs=1e-15)
    part.reset()
    assert [part.output(2.0, 9.45, 9.45) for _ in range(50)] == [0.0] * 50  # saturated: no windup
    part.x = 0.3
    unwound = [part.output(-2.0, 9.0, 9.45) for _ in range(5)]  # at the limit (9.0 + 0.3 >= 9.45? no) / against it
    assert unwound == pytest.approx(0.3 - np.arange(5) * rate * Ts * 2.0)
    rng = np.random.default_rng(1)
    part.reset()
    seen = [part.output(e, c, 9.45) for e, c in zip(rng.normal(0, 50, 2000), rng.normal(0, 12, 2000))]
    assert max(abs(x) for x in seen) <= limit


def test_designed_integral_is_in_its_linear_form(thesis):
    """With ``integral_rate`` the linear form at a held pose gains the integrator's pole at z = 1 and, at every z,
    exactly rate Ts/(z - 1) times the PD error's transfer [-Kp - Kd D(z), -w coupler_gain], D(z) = N (1 - (1 - a)/
    (z - a)) the filtered derivative's closed form (a = exp(-N Ts)), against the form without it."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    Ts = thesis.integrator.step

    def built(rate):
        spec = DesignedController(name="d", integral_rate=rate, sample_time=Ts)
        return spec, Designed(spec, thesis, tables, steps, 9.45, 1e-4)

    spec, with_i = built(8.0)
    _, without = built(0.0)
    q = 0.4
    L1, L0 = with_i.linear_form(q), without.linear_form(q)
    assert L1.n_states == L0.n_states + 1 and np.min(np.abs(np.linalg.eigvals(L1.A) - 1.0)) < 1e-12
    z = np.exp(1j * np.linspace(0.05, 3.0, 9))
    kp, kd = with_i.motor_gains(q)
    a, N = math.exp(-spec.derivative_filter * Ts), spec.derivative_filter
    D = N * (1 - (1 - a) / (z - a))
    expected = np.stack([-kp - kd * D, -with_i.coupler_weight(q) * spec.coupler_gain + 0 * z], 1) \
        * (8.0 * Ts / (z - 1))[:, None]
    assert (L1.response(z) - L0.response(z))[:, 0, :] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_designed_integral_only_in_the_holds(thesis):
    """The integral torque is zero during a move (reset at its start); in the hold after it, with q and theta2
    held off the reference (the rate estimates settled to zero), it grows as k rate Ts (Kp dq + w coupler_gain
    dtheta2), the PD error's closed form, up to its clamp."""
    tables = pose_tables(thesis)
    Ts = thesis.integrator.step
    spec = DesignedController(name="d", integral_rate=8.0, sample_time=Ts)
    target = 1.5707963
    ctl = Designed(spec, thesis, tables, (Step(at=0.0, target=target),), 9.45, 1e-4)
    y = {"motor_angle": 1.5, "coupler_angle": float(tables.at("coupler_angle", 1.5))}
    during = []
    for k in range(int(ctl.move_time / Ts) - 1):
        ctl.update(k * Ts, y)
        during.append(ctl.internals()["integral [N m]"])
    assert during == [0.0] * len(during)
    t0 = ctl.move_time + 0.01
    held = []
    for k in range(400):
        ctl.update(t0 + k * Ts, y)
        held.append(ctl.internals()["integral [N m]"])
    kp, _ = ctl.motor_gains(target)
    e = kp * (target - 1.5) + ctl.coupler_weight(target) * spec.coupler_gain * (
        float(tables.at("coupler_angle", target)) - y["coupler_angle"])
    expected = np.clip(np.arange(400) * 8.0 * Ts * e, -spec.integral_limit, spec.integral_limit)
    assert np.array(held) == pytest.approx(expected, rel=1e-6, abs=1e-9)
    assert abs(held[-1]) == spec.integral_limit


def test_toggle_move_time_slows_only_the_move_into_the_toggle(thesis):
    """With ``toggle_move_time`` the return to q = 0 is a quintic of that duration (rise QUINTIC_RISE times it,
    the quintic's closed form), the move away from the toggle keeps the design's own duration."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963), Step(at=1.0, target=0.0))
    spec = DesignedController(name="d", toggle_move_time=0.12, sample_time=thesis.integrator.step)
    ctl = Designed(spec, thesis, tables, steps, 9.45, 1e-4)
    assert ctl.move_times == (ctl.move_time, 0.12) and ctl.move_time < 0.12
    t = np.linspace(0, 2, 20001)
    q = ctl.reference.evaluate(t)[0]
    first, back = step_metrics(t, q, 0.0, 0.0, 1.5707963, 1.0), step_metrics(t, q, 1.0, 1.5707963, 0.0, 2.0)
    assert first.rise_time == pytest.approx(QUINTIC_RISE * ctl.move_time, abs=1e-6)
    assert back.rise_time == pytest.approx(QUINTIC_RISE * 0.12, abs=1e-6)
    assert ctl.reference.evaluate(1.12)[0] == pytest.approx(0.0, abs=1e-12) and ctl.reference.evaluate(1.1)[0] > 0


def _double_integrator(J, Ts, tau=0.0):
    """x = (q, q'[, T]) of J q'' = k T + d with the filter T' = (v - T)/tau (none for 0): exact ZOH matrices
    (inputs v, d)."""
    if tau > 0:
        A = np.array([[0, 1, 0], [0, 0, 1 / J], [0, 0, -1 / tau]])
        B = np.array([[0, 0], [0, 1 / J], [1 / tau, 0]])
    else:
        A, B = np.array([[0, 1], [0, 0]]), np.array([[0, 0], [1 / J, 1 / J]])
    M = la.expm(np.block([[A, B], [np.zeros((2, A.shape[0] + 2))]]) * Ts)
    n = A.shape[0]
    return M[:n, :n], M[:n, n:]


@pytest.mark.parametrize("bandwidth", [5.0, 20.0])
def test_disturbance_observer_estimates_a_constant_torque_at_its_designed_rate(bandwidth):
    """A constant torque d0 on a free inertia (no command): the estimate follows the binomial low-pass's step
    response d0 (1 - e^-wt (1 + wt + (wt)^2/2)), w = 2 pi bandwidth, the closed form, within the lag of its
    sampled input (1.5 samples: the held measurement and the one-sample output) times the response's steepest
    slope 2 e^-2 w d0; never above d0 (the binomial step response does not overshoot)."""
    J, d0, Ts = 4.8e-4, 0.3, 7e-4
    obs = DisturbanceObserver(bandwidth, 6.07e-3, Ts)
    Ad, Bd = _double_integrator(J, Ts)
    x, est = np.zeros(2), []
    for _ in range(int(1.5 / Ts)):
        est.append(obs.estimate(J))
        obs.advance(x[0], 0.0, J)
        x = Ad @ x + Bd @ np.array([0.0, d0])
    t, w = np.arange(len(est)) * Ts, 2 * math.pi * bandwidth
    exact = d0 * (1 - np.exp(-w * t) * (1 + w * t + (w * t) ** 2 / 2))
    assert np.max(np.abs(np.array(est) - exact)) <= 1.5 * Ts * 2 * math.exp(-2) * w * d0
    assert max(est) <= d0 * (1 + 1e-9) and est[-1] == pytest.approx(d0, rel=1e-6)


def test_disturbance_observer_sees_a_torque_constant_error_through_the_filter():
    """The plant driven by k F(v), F the command filter the observer models: a held command v0 from rest makes the
    mismatch (k - 1) F v0, and the estimate settles at (k - 1) v0 (the final value of Q F (k - 1) v0)."""
    J, tau, Ts, k, v0 = 4.8e-4, 6.07e-3, 7e-4, 0.8, 0.5
    obs = DisturbanceObserver(10.0, tau, Ts)
    Ad, Bd = _double_integrator(J, Ts, tau)
    x = np.zeros(3)
    for _ in range(int(0.6 / Ts)):
        d = obs.estimate(J)
        obs.advance(x[0], v0, J)
        x = Ad @ x + Bd @ np.array([k * v0, 0.0])
    assert d == pytest.approx((k - 1) * v0, rel=1e-6)


def test_disturbance_observer_stays_bounded_under_saturation():
    """Cancelling a torque above the limit: the command saturates, q runs away, and the observer, fed the
    saturated command, still estimates the real d0 (monotone, never beyond it): no windup."""
    J, d0, limit, Ts = 4.8e-4, -12.0, 9.45, 7e-4
    obs = DisturbanceObserver(10.0, 0.0, Ts)
    Ad, Bd = _double_integrator(J, Ts)
    x, est = np.zeros(2), []
    for _ in range(int(0.5 / Ts)):
        d = obs.estimate(J)
        u = min(max(-d - 50.0 * x[0], -limit), limit)
        obs.advance(x[0], u, J)
        x = Ad @ x + Bd @ np.array([u, d0])
        est.append(d)
    assert abs(x[0]) > 100  # it ran away: the limit cannot hold d0
    assert min(est) >= d0 * (1 + 1e-9) and est[-1] == pytest.approx(d0, rel=1e-6)
    assert np.all(np.diff(est) <= 1e-12)


@pytest.mark.parametrize("fade", [False, True])
def test_designed_observer_is_in_its_linear_form(thesis, fade):
    """With ``observer_bandwidth`` the linear form at a held pose is the loop u = K0 y - c d_hat, d_hat = Dq e + Dv v
    closed around the nominal form K0: at every z, (K0 - c (Dq - g Dv) [1, 0])/(1 + c Dv), from the observer's and
    the nominal form's own responses (g the gravity compensation's slope; c = 1, or with ``observer_fade`` 1 - the
    coupler schedule's weight)."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    Ts = thesis.integrator.step
    with_o = Designed(DesignedController(name="d", observer_bandwidth=15.0, observer_fade=fade, sample_time=Ts),
                      thesis, tables, steps, 9.45, 1e-4)
    without = Designed(DesignedController(name="d", sample_time=Ts), thesis, tables, steps, 9.45, 1e-4)
    q = 0.6
    z = np.exp(1j * np.linspace(0.02, 3.0, 11))
    K0 = without.linear_form(q).response(z)[:, 0, :]
    D = with_o.observer.state_space(with_o.model_inertia(q)).response(z)[:, 0, :]
    g = gravity_slope("exact", thesis, tables, q)
    c = 1 - with_o.coupler_weight(q) if fade else 1.0
    Dq, Dv = c * D[:, 0], c * D[:, 1]
    expected = (K0 - np.stack([Dq - g * Dv, 0 * z], 1)) / (1 + Dv)[:, None]
    L = with_o.linear_form(q)
    assert L.n_states == without.linear_form(q).n_states + with_o.observer.A.shape[0]
    assert L.response(z)[:, 0, :] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_designed_integral_band_holds_the_integral_outside_it(thesis):
    """With ``integral_band`` the integral grows in the hold only while |q_ref - q| is inside the band (as k rate Ts
    times the PD error, the closed form of test_designed_integral_only_in_the_holds); outside it, it keeps its
    value (the step to the new measurement passes through the rate estimates, not the integral)."""
    tables = pose_tables(thesis)
    Ts = thesis.integrator.step
    target = 1.5707963
    spec = DesignedController(name="d", integral_rate=8.0, integral_band=0.02, sample_time=Ts)
    ctl = Designed(spec, thesis, tables, (Step(at=0.0, target=target),), 9.45, 1e-4)
    t0 = ctl.move_time + 0.01

    def held(q, k0, n):
        y = {"motor_angle": q, "coupler_angle": float(tables.at("coupler_angle", q))}
        out = []
        for k in range(n):
            ctl.update(t0 + (k0 + k) * Ts, y)
            out.append(ctl.internals()["integral [N m]"])
        return np.array(out)

    y = {"motor_angle": target - 0.01, "coupler_angle": float(tables.at("coupler_angle", target - 0.01))}
    for k in range(int(ctl.move_time / Ts) - 1):  # the move: the rate estimates settle on the held measurement
        ctl.update(k * Ts, y)
    inside = held(target - 0.01, 0, 50)
    kp, _ = ctl.motor_gains(target)
    e = kp * 0.01 + ctl.coupler_weight(target) * spec.coupler_gain * (
        float(tables.at("coupler_angle", target)) - float(tables.at("coupler_angle", target - 0.01)))
    assert inside == pytest.approx(np.arange(50) * 8.0 * Ts * e, rel=1e-6, abs=1e-12)
    outside = held(target - 0.05, 50, 50)
    assert outside == pytest.approx(np.full(50, 50 * 8.0 * Ts * e), rel=1e-6)


@pytest.mark.parametrize("q", [0.0, 0.4, 1.5707963])
def test_designed_integral_fade_scales_its_linear_form(thesis, q):
    """With ``integral_fade`` the integrator's part of the linear form (the form less the one without integral) is
    1 - coupler_weight(q) times the unfaded part: none at the toggle q = 0, nearly all at the target."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    Ts = thesis.integrator.step

    def built(**fields):
        return Designed(DesignedController(name="d", sample_time=Ts, **fields), thesis, tables, steps, 9.45, 1e-4)

    faded, plain, none = built(integral_rate=8.0, integral_fade=True), built(integral_rate=8.0), built()
    z = np.exp(1j * np.linspace(0.05, 3.0, 9))
    base = none.linear_form(q).response(z)
    c = 1 - faded.coupler_weight(q)
    assert (faded.linear_form(q).response(z) - base) == pytest.approx(c * (plain.linear_form(q).response(z) - base),
                                                                      rel=1e-9, abs=1e-12)
    assert faded.integral_weight(q) == c and (q != 0.0 or c == 0.0)


def _frozen(ctl: Designed, gain: float) -> Designed:
    """``ctl`` with its loop-gain estimate frozen at ``gain`` (as at its window's end)."""
    ctl.gain_estimate.gain, ctl.gain_estimate.frozen, ctl.gain_estimate.estimated = gain, True, True
    return ctl


@pytest.mark.parametrize("q", [0.0, 0.4, 1.5707963])
@pytest.mark.parametrize("options", [{"gain_fade": False}, {"gain_feedback": False, "gain_fade": False},
                                     {"gain_fade": True}])
def test_designed_gain_estimate_scales_its_linear_form(thesis, q, options):
    """With ``gain_window`` and the estimate frozen at g the linear form is c (K(z) - G) + G at every z, G the
    gravity compensation's slope on q (never scaled): c = 1/g; 1 with ``gain_feedback`` False; w + (1 - w)/g with
    ``gain_fade``, w the inertia schedule's weight (1 at the toggle: no scaling there). Before it is frozen, c = 1."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    Ts = thesis.integrator.step

    def built(**fields):
        return Designed(DesignedController(name="d", sample_time=Ts, **fields), thesis, tables, steps, 9.45, 1e-4)

    plain, estimating = built(gain_window=None), built(gain_window=(0.1, 0.9), **options)
    z = np.exp(1j * np.linspace(0.05, 3.0, 9))
    K = plain.linear_form(q).response(z)
    assert estimating.linear_form(q).response(z) == pytest.approx(K, rel=1e-12, abs=1e-15)
    G = np.array([gravity_slope(plain.spec.gravity_compensation, thesis, tables, q), 0.0])
    w = plain.inertia_weight(q)
    c = (1.0 if not options.get("gain_feedback", True) else w + (1 - w) / 1.6 if options["gain_fade"] else 1 / 1.6)
    assert _frozen(estimating, 1.6).linear_form(q).response(z) == pytest.approx(c * (K - G) + G, rel=1e-9,
                                                                                 abs=1e-12)
    assert q != 0.0 or not options.get("gain_fade") or c == 1.0


@pytest.mark.parametrize("feedback", [True, False])
def test_designed_gain_estimate_window_and_command(thesis, feedback):
    """The window is the ``gain_window`` shares of the first move; once frozen at g the command is the
    feedforward over g, the feedback over g (``gain_feedback``; else as it is) and the gravity compensation (each
    recorded in the internals)."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.1, target=1.5707963), Step(at=1.0, target=0.0))
    Ts = thesis.integrator.step
    ctl = Designed(DesignedController(name="d", sample_time=Ts, gain_window=(0.2, 0.6), gain_feedback=feedback,
                                      gain_fade=False),
                   thesis, tables, steps, 9.45, 1e-4)
    est = ctl.gain_estimate
    assert (est.start, est.end) == pytest.approx((0.1 + 0.2 * ctl.move_times[0], 0.1 + 0.6 * ctl.move_times[0]))
    _frozen(ctl, 2.0)
    y = {"motor_angle": 0.5, "coupler_angle": 0.3}
    command = ctl.update(0.12, y)
    parts = ctl.internals()
    assert parts["loop_gain_estimate [-]"] == 2.0
    assert command == pytest.approx(parts["feedforward [N m]"] / 2.0 + parts["feedback [N m]"] / (2.0 if feedback else 1.0)
                                    + parts["gravity_compensation [N m]"], rel=1e-12)


@pytest.mark.parametrize("fields, message", [({"gain_window": (0.9, 0.1)}, "gain_window"),
                                             ({"gain_window": (0.0, 1.5)}, "gain_window"),
                                             ({"gain_range": (1.2, 2.0)}, "gain_range"),
                                             ({"gain_range": (0.0, 2.0)}, "gain_range")])
def test_designed_gain_fields_reject_bad_input(fields, message):
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match=message):
        DesignedController(name="d", **fields)


def test_designed_gain_estimate_is_fed_the_command_sent_with_the_observer(thesis):
    """With ``observer_bandwidth`` the command sent is the one less the disturbance estimate: the loop-gain estimate
    must be fed that (saturated at the limit), the torque the plant really receives, at every sample of its
    window, not the command before the observer's correction."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    Ts = thesis.integrator.step
    ctl = Designed(DesignedController(name="d", sample_time=Ts, observer_bandwidth=15.0, gain_window=(0.0, 0.9)),
                   thesis, tables, steps, 9.45, 1e-4)
    fed = []
    advance = ctl.gain_estimate.advance
    ctl.gain_estimate.advance = lambda t, q, command, *rest: fed.append(command) or advance(t, q, command, *rest)
    ctl.reset()
    sent, corrections = [], []
    for k in range(60):  # a measured angle lagging the reference: the observer sees a mismatch
        t = k * Ts
        q_s = ctl.reference.evaluate(t)[0]
        sent.append(min(max(ctl.update(t, {"motor_angle": 0.8 * q_s, "coupler_angle": 0.0}), -9.45), 9.45))
        corrections.append(ctl.internals()["disturbance_estimate [N m]"])
    assert max(abs(c) for c in corrections) > 1e-3  # the observer did correct the command
    assert fed == pytest.approx(sent, rel=1e-12, abs=1e-12)


def test_designed_integral_stops_where_the_scaled_command_saturates(thesis):
    """With the loop-gain estimate frozen at g the command sent is ff/g + (fb + integral)/g + G: the integral's
    conditional integration must hold it where that command saturates (pushed further by its error), as without
    the estimate where ff + fb + integral + G does; not judge saturation on the unscaled command."""
    tables = pose_tables(thesis)
    Ts = thesis.integrator.step
    steps = (Step(at=0.0, target=1.5707963),)
    spec = DesignedController(name="d", sample_time=Ts, move_time=0.1, integral_rate=8.0, gain_window=(0.1, 0.9),
                              gain_fade=False)
    g, offset = 0.55, 0.07
    hold = next(k for k in range(10 ** 6) if k * Ts >= 0.1)  # the first sample after the move

    def run(limit):  # the measured angle the shaped reference less an offset: a steady PD error in the hold
        ctl = Designed(spec, thesis, tables, steps, limit, 1e-4)
        ctl.reset()
        _frozen(ctl, g)
        rows = []
        for k in range(hold + 30):
            q = ctl.reference.evaluate(k * Ts)[0] - offset
            command = ctl.update(k * Ts, {"motor_angle": q, "coupler_angle": float(tables.at("coupler_angle", q))})
            rows.append((command, dict(ctl.internals())))
        return rows[hold:]

    free = run(100.0)  # far from saturating: the integral grows in the hold
    command, parts = free[0]
    assert parts["integral [N m]"] == 0.0 and free[-1][1]["integral [N m]"] > 0
    assert command == pytest.approx((parts["feedforward [N m]"] + parts["feedback [N m]"]) / g
                                    + parts["gravity_compensation [N m]"], rel=1e-12)
    unscaled = parts["feedforward [N m]"] + parts["feedback [N m]"] + parts["gravity_compensation [N m]"]
    assert 0 < unscaled < command  # the error pushes the command up; scaled by 1/g it is larger
    held = run(0.5 * (unscaled + command))  # the command sent saturates, the unscaled one would not
    assert all(c >= 0.5 * (unscaled + command) for c, _ in held)
    assert [p["integral [N m]"] for _, p in held] == [0.0] * len(held)


def test_designed_retuned_feedback_is_a_fresh_controllers(thesis):
    """``retuned`` (benchmarks/designed_feasibility.py's designs on one move) keeps the move and changes only the
    feedback: its linear form at a held pose and its command equal those of a controller built from the new
    settings (fields that leave the move as it is: bandwidth, damping, lead, filter), and it leaves the original
    untouched."""
    tables = pose_tables(thesis)
    steps = (Step(at=0.0, target=1.5707963),)
    Ts = thesis.integrator.step
    base = Designed(DesignedController(name="d", sample_time=Ts), thesis, tables, steps, 9.45, 1e-4)
    before = base.linear_form(0.6).response(np.exp(1j * np.linspace(0.02, 3.0, 11)))
    fields = dict(bandwidth=7.0, damping_ratio=0.8, lead_ratio=3.0, derivative_filter=900.0)
    spec = DesignedController(name="d", sample_time=Ts, **fields)
    fresh, tuned = Designed(spec, thesis, tables, steps, 9.45, 1e-4), base.retuned(spec)
    assert tuned.move_time == base.move_time == fresh.move_time
    z = np.exp(1j * np.linspace(0.02, 3.0, 11))
    for q in (0.002, 0.6, 1.5):
        assert tuned.linear_form(q).response(z) == pytest.approx(fresh.linear_form(q).response(z), rel=1e-12)
    for k in range(60):  # the same commands along the start of the move
        t = k * Ts
        y = {"motor_angle": 0.01 * k * Ts, "coupler_angle": 0.0}
        assert tuned.update(t, y) == fresh.update(t, y)
    assert base.linear_form(0.6).response(z) == pytest.approx(before, rel=0, abs=0)
