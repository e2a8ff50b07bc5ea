"""Minimum-time bang-bang moves: closed forms, a shooting solution of the ODE, and the six-bar's figures."""

import numpy as np
import pytest
from numpy.polynomial import Chebyshev
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from fbl_cli.control.bounds import bang_bang, minimum_time_move
from fbl_cli.control.rigid import chebyshev_points, tabulate_rigid
from fbl_cli.dynamics.trim import trim_at
from fbl_cli.schema.load import load_study
from reference_sixbar import RigidSixBar

QUARTER = 1.5707963  # the thesis's 1.57 rad reference, as in studies/thesis.yaml


def test_constant_inertia_without_gravity_matches_the_closed_form():
    J, T, q0, q1 = 2.4e-3, 0.45, 0.0, 1.5
    d, a = q1 - q0, T / J
    res = bang_bang(lambda q: np.full(np.shape(q), J), lambda q: np.zeros(np.shape(q)),
                    lambda q: np.zeros(np.shape(q)), q0, q1, T)
    assert res.success
    assert res.arrival_time == pytest.approx(2 * np.sqrt(J * d / T), rel=1e-12)
    assert res.switch_time == pytest.approx(np.sqrt(J * d / T), rel=1e-12)
    assert res.switch_angle == pytest.approx(0.75, rel=1e-14)
    # q = a t^2 / 2 to the 10 % point, q1 - a (tf - t)^2 / 2 from the 90 % point
    assert res.rise_time == pytest.approx(2 * np.sqrt(d / a) * (1 - np.sqrt(0.2)), rel=1e-12)
    t, tf = res.t, res.arrival_time
    expected = np.where(t <= res.switch_time, 0.5 * a * t ** 2, q1 - 0.5 * a * (tf - t) ** 2)
    assert np.max(np.abs(res.q - expected)) < 1e-11  # roundoff: times summed over 400 panels
    assert np.max(np.abs(res.rate - np.where(t <= res.switch_time, a * t, a * (tf - t)))) < 1e-9
    frame = res.to_frame()
    assert list(frame.columns) == ["time [s]", "motor_angle [rad]", "motor_rate [rad/s]", "output_torque [N m]"]
    assert set(np.unique(frame["output_torque [N m]"])) == {-T, T}


# a pendulum (V' = m g l sin q) whose inertia varies with q, so the J'(q) q'^2 / 2 term acts
J0, MGL = 0.01, 0.5
inertia = lambda q: J0 * (1 + 0.5 * np.sin(q) ** 2)
d_inertia = lambda q: 0.5 * J0 * np.sin(2 * q)
gravity = lambda q: MGL * np.sin(q)
potential = lambda q: -MGL * np.cos(q)


def shoot(q0, q1, T):
    """Switch time and arrival from the ODE: full torque for t_s, then full braking until q' = 0."""
    s = np.sign(q1 - q0)
    rhs = lambda torque: lambda t, x: [x[1], (torque - 0.5 * d_inertia(x[0]) * x[1] ** 2 - gravity(x[0]))
                                       / inertia(x[0])]
    stop = lambda t, x: x[1]
    stop.terminal, stop.direction = True, -s
    opts = dict(method="DOP853", rtol=1e-12, atol=1e-13)

    def end(ts):
        one = solve_ivp(rhs(s * T), (0.0, ts), [q0, 0.0], dense_output=True, **opts)
        two = solve_ivp(rhs(-s * T), (ts, 10.0), one.y[:, -1], events=stop, dense_output=True, **opts)
        return two.t_events[0][0], two.y_events[0][0][0], one, two

    ts = brentq(lambda x: end(x)[1] - q1, 0.01, 0.5, xtol=1e-14)
    tf, _, one, two = end(ts)
    return ts, tf, one, two


@pytest.mark.parametrize("q0, q1", [(0.2, 1.6), (1.6, 0.2)])
def test_pendulum_with_varying_inertia_matches_shooting_the_ode(q0, q1):
    T = 1.0
    res = bang_bang(inertia, gravity, potential, q0, q1, T)
    assert res.success
    ts, tf, one, two = shoot(q0, q1, T)
    assert res.switch_time == pytest.approx(ts, rel=1e-9)
    assert res.arrival_time == pytest.approx(tf, rel=1e-9)
    q_ode = np.where(res.t <= ts, one.sol(np.minimum(res.t, ts))[0], two.sol(np.maximum(res.t, ts))[0])
    assert np.max(np.abs(res.q - q_ode)) < 1e-8
    # the switch angle depends on V alone: (q0 + q1)/2 + sign (V(q1) - V(q0)) / (2 T)
    assert res.switch_angle == pytest.approx(one.y[0, -1], abs=1e-9)


def test_refuses_when_gravity_exceeds_the_torque_limit():
    res = bang_bang(inertia, gravity, potential, 0.2, 1.6, 0.9 * MGL)
    assert not res.success and "does not exceed the gravity torque" in res.message
    assert np.isnan(res.arrival_time) and res.to_frame().empty


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


@pytest.fixture(scope="module")
def table(thesis):
    return tabulate_rigid(thesis, QUARTER)


@pytest.fixture(scope="module")
def reference(thesis):
    """J(q), V'(q), V(q) of the rigid six-bar by 1-DOF kinematics, on 32 Chebyshev points through to q = 0."""
    ref = RigidSixBar(masses={k: getattr(thesis.links, k).link_mass() for k in ("a", "b", "c", "r", "r1")},
                      pins={"A": thesis.pins.A, "C": thesis.pins.C, "M": thesis.pins.M, "R": thesis.pins.R})
    x = chebyshev_points(0.0, QUARTER, 32)
    fit = lambda f: Chebyshev.fit(x, [f(a) for a in x], 24, domain=[0.0, QUARTER])
    return ref, fit(ref.generalized_inertia), fit(ref.dV), fit(ref.potential)


def test_rigid_table_matches_the_virtual_work_reference(thesis, table, reference):
    """The model's J = v^T M v and V' = -v^T Q against an independent 1-DOF kinematic model."""
    ref, J, dV, V = reference
    assert table.success, table.message
    assert np.any(table.angles < 0) and np.any(table.angles > 0)  # both sides of the toggle, each computed
    exact_J = np.array([ref.generalized_inertia(a) for a in table.angles])
    exact_dV = np.array([ref.dV(a) for a in table.angles])
    assert np.max(np.abs(table.values["inertia"] / exact_J - 1)) < 1e-6
    assert np.max(np.abs(table.values["gravity_torque"] - exact_dV)) < 1e-8
    # the two fits joined across the toggle gap (|q| < 0.02 rad)
    assert table.inertia(0.0) == pytest.approx(ref.generalized_inertia(0.0), rel=1e-5)
    assert abs(table.gravity_torque(0.0)) < 1e-7
    # the potential is the antiderivative of V' from the toggle, against the reference's own V
    for a in (0.3, 1.2, QUARTER):
        assert table.potential(a) == pytest.approx(ref.potential(a) - ref.potential(0.0), rel=1e-7)
    # V' by virtual work is the holding torque the tool's trim finds (r1 spring 1e7 N/m)
    built, eqm = trim_at(thesis, "RRR-RR", 0.8)
    assert float(eqm.driver_loads(built.model)[0]) == pytest.approx(float(table.gravity_torque(0.8)), rel=1e-4)


@pytest.mark.parametrize("torque_limit", [0.45, 9.45])
def test_sixbar_minimum_time_quarter_turn(thesis, table, reference, torque_limit):
    """0 -> 1.57 rad and back, rotor 1e-6 kg m^2 through 21:1; docs/thesis.md#what-closed-loop-control-meets-on-this-model gives 0.18 s
    (rise 0.09 s) at 0.45 N m and 0.04 s at 9.45 N m, to the digits it states."""
    assert (thesis.motor.rotor_inertia, thesis.motor.gear_ratio) == (1e-6, 21.0)
    up = minimum_time_move(thesis, 0.0, QUARTER, torque_limit, table=table)
    down = minimum_time_move(thesis, QUARTER, 0.0, torque_limit, table=table)
    assert up.success and down.success
    _, J, dV, V = reference
    rotor = 1e-6 * 21.0 ** 2
    independent = bang_bang(lambda q: J(q) + rotor, dV, V, 0.0, QUARTER, torque_limit)
    assert up.arrival_time == pytest.approx(independent.arrival_time, rel=1e-6)
    assert up.rise_time == pytest.approx(independent.rise_time, rel=1e-6)
    assert up.switch_angle == pytest.approx(independent.switch_angle, rel=1e-6)
    # no damping: the return move is the outward one played backwards
    assert down.arrival_time == pytest.approx(up.arrival_time, rel=1e-9)
    assert down.switch_time == pytest.approx(up.arrival_time - up.switch_time, rel=1e-9)
    if torque_limit == 0.45:
        assert up.arrival_time == pytest.approx(0.18, abs=0.005)
        assert up.rise_time == pytest.approx(0.09, abs=0.005)
    else:
        assert up.arrival_time == pytest.approx(0.04, abs=0.005)
