"""The plant for control: the actuator block, the rigid pose tables and the thesis's gravity formula."""

import math

import numpy as np
import pytest

from fbl_cli.control.plant import Actuator, build_plant, pose_tables, thesis_gravity_torque
from fbl_cli.schema.load import load_study
from fbl_cli.schema import Motor
from fbl_cli.sweep.grid import apply_values
from reference_sixbar import RigidSixBar


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


@pytest.fixture(scope="module")
def tables(thesis):
    return pose_tables(thesis)


def test_filter_is_exact_for_a_held_demand():
    """A first-order lag driven by a held demand: x(t) = u (1 - e^(-t/tau)), and the step's mean torque
    is the integral of x over the step divided by h (the impulse is exact)."""
    act = Actuator(Motor(torque_limit_at="output"), "torque", True)
    tau, h, u = act.filter_time, 1e-3, 0.3
    act.reset(0.0)
    means = [act.advance(u, h) for _ in range(20)]
    t = h * np.arange(1, 21)
    np.testing.assert_allclose(act.torque, u * (1 - math.exp(-t[-1] / tau)), rtol=1e-12)
    # integral of u (1 - e^(-s/tau)) over [t - h, t]
    exact = u - u * tau / h * (np.exp(-(t - h) / tau) - np.exp(-t / tau))
    np.testing.assert_allclose(means, exact, rtol=1e-12)


def test_saturation_at_the_stated_shaft():
    shaft = Actuator(Motor(torque_limit=0.45, torque_limit_at="motor_shaft", gear_ratio=21.0), "torque", False)
    output = Actuator(Motor(torque_limit=0.45, torque_limit_at="output"), "torque", False)
    assert shaft.saturate(100.0) == pytest.approx(0.45 * 21.0) and shaft.saturate(-100.0) == pytest.approx(-9.45)
    assert output.saturate(1.0) == 0.45 and output.saturate(0.2) == 0.2


def test_voltage_command_has_back_emf():
    """Algebraic current: T = eta N Kt (V - Ke N w) / R at the output (La/R = 12 us neglected)."""
    m = Motor(torque_limit=0.45, torque_limit_at="motor_shaft")
    act = Actuator(m, "voltage", False)
    V, w = act.saturate(12.0), 2.0
    expected = m.gear_efficiency * m.gear_ratio * m.torque_constant * (V - m.gear_ratio * w / m.speed_constant) / m.resistance
    assert act.demanded_torque(V, w) == pytest.approx(expected, rel=1e-12)
    assert act.saturate(1e3) == m.supply_voltage


def _reference(study):
    return RigidSixBar(masses={k: getattr(study.links, k).link_mass() for k in ("a", "b", "c", "r", "r1")},
                       pins={p: getattr(study.pins, p) for p in ("A", "C", "M", "R")})


def _check_against(table, ref, q):
    """J, V', theta2, theta4 read from the table at q (between its nodes) against the reference.

    Tolerances: 32 Chebyshev points a side fit these smooth functions to ~3e-10 kg m^2 (J),
    3e-9 N m (V') and 5e-10 rad (theta2) against the reference over [-1.9, 1.9]; the reference
    differentiates by Richardson-extrapolated central differences (error ~1e-12).
    """
    assert table.at("inertia", q) == pytest.approx(ref.generalized_inertia(q), rel=1e-6)
    assert table.at("gravity_torque", q) == pytest.approx(ref.dV(q), abs=1e-8)
    assert table.at("coupler_angle", q) == pytest.approx(ref.coupler_angle(q), abs=1e-8)
    assert table.at("r1_angle", q) == pytest.approx(ref.pose(q)["r1"] - math.pi / 2, abs=1e-8)


@pytest.mark.parametrize("q", [-1.8, -1.4, -1.0, -0.6, -0.2, -0.05, 0.05, 0.2, 0.6, 1.0, 1.4, 1.8])
def test_tables_match_the_independent_rigid_model(thesis, tables, q):
    """Both sides of the toggle against a separate 1-DOF virtual-work model of the rigid six-bar.

    q < 0 is computed by the table (its own trim and continuation) and by the reference (a root
    search in the rocker angle: past q = -0.9 the crank turns back at the four-bar's limit), so
    neither side is the other's mirror image.
    """
    _check_against(tables, _reference(thesis), q)


@pytest.fixture(scope="module")
def unsymmetric(thesis):
    study = apply_values(thesis, [("links.a.mass", 0.07)])
    return pose_tables(study), _reference(study)


@pytest.mark.parametrize("q", [-1.4, -0.6, -0.2, 0.2, 0.6, 1.4])
def test_tables_of_an_unsymmetric_sixbar(unsymmetric, q):
    """a heavier than c (0.07 against 0.061852 kg): no mirror symmetry; each side against the reference.

    A mirrored table would be off by |G(q) + G(-q)| > 1e-3 N m here, 1e5 times the tolerance.
    """
    table, ref = unsymmetric
    assert abs(ref.dV(q) + ref.dV(-q)) > 1e-3
    _check_against(table, ref, q)


def test_thesis_gravity_formula_by_hand(thesis):
    """Eq. 4.12-4.14 with the appendix weights, evaluated by hand at one pose."""
    g, L, P = 9.81, thesis.links, thesis.pins
    Ma, Mb, Mc, M1, M2 = (getattr(L, n).link_mass() * g for n in ("a", "b", "c", "r", "r1"))
    y8 = (P.A + P.M + P.C + P.R) * g + Ma + Mb + Mc + M2
    A = (P.A + P.M + P.C) * g + Ma + Mb + Mc + 1.5 * M2
    q, th4 = 0.7, -0.24
    hand = 0.0675 * ((M1 / 2 + y8) * math.sin(q) + A * math.tan(th4) * math.cos(q))
    assert thesis_gravity_torque(thesis, q, th4) == pytest.approx(hand, rel=1e-12)


def test_plant_starts_in_equilibrium_with_the_rotor(thesis):
    """The released plant: motor torque input, the rotor's J N^2 on r, the home pose held by ~0 torque."""
    plant = build_plant(thesis)
    assert plant.reflected_inertia == pytest.approx(thesis.motor.rotor_inertia * thesis.motor.gear_ratio ** 2)
    assert len(plant.built.model.inputs) == 1 and plant.built.driver is None
    assert abs(plant.holding_torque) < 1e-6  # r vertical at the toggle: gravity has no arm


def test_voltage_drive_turns_the_controllers_torque_into_volts():
    """Issue 14 item 9: with command 'voltage' the controllers' torque [N m] is not fed in as volts: the drive
    asks V = R T / (eta N Kt) + N w / Kv, and the motor gives T back at that rate (inside the supply)."""
    m = Motor(torque_limit=0.45, torque_limit_at="motor_shaft")
    act = Actuator(m, "voltage", False)
    for T, w in ((0.5, 0.0), (2.0, 3.0), (-1.0, -5.0)):
        V = act.voltage_for(T, w)
        expected = m.resistance * T / (m.gear_efficiency * m.gear_ratio * m.torque_constant) \
            + m.gear_ratio * w / m.speed_constant
        assert V == pytest.approx(expected, rel=1e-12)
        assert abs(V) < m.supply_voltage and act.demanded_torque(act.saturate(V), w) == pytest.approx(T, rel=1e-12)
    assert act.voltage_for(0.5, 0.0) > 1.0  # 0.5 N m at the output needs ~1.5 V, not 0.5 V
