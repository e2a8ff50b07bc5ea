"""Sensors read together (``evaluate_sensors``: one ``TrajectoryPoints`` shared by all) against each sensor read
alone and sample by sample, bit for bit, on real runs and on a hand-built model with every kind; rate sensors
against the time derivative of their positions."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_multibody import every_element_model

from fbl_cli import multibody as mb
from fbl_cli.mechanism import build
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema.load import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
KINDS = {"ChordAngle", "ChordDeflection", "DriverLoad", "JointAngle", "JointSlide", "PointCoordinate", "SpringLoad"}


def fresh(sensors):
    """New instances of ``sensors``: nothing kept on them (initial offsets, body-fixed coordinates)."""
    return [dataclasses.replace(s) for s in sensors]


def assert_shared_equals_alone_and_per_sample(model, sensors, Q, V, L, stride):
    """The shared evaluation equals each sensor's own, on the whole trajectory and one sample at a time (every
    ``stride``-th), bit for bit; and after it, a one-state reading (a closed loop's) equals it too. No two signals
    share memory with each other or with the trajectory (the points they were read from are shared)."""
    shared = mb.evaluate_sensors(model, sensors, Q, V, L)
    owners = [Q, V, L] + shared
    for k, values in enumerate(shared):
        assert not any(np.may_share_memory(values, other) for other in owners[:3] + owners[3:3 + k]), sensors[k].name
    alone = [s.evaluate(model, Q, V, L) for s in fresh(sensors)]
    samples = range(0, Q.shape[0], stride)
    one = fresh(sensors)
    for s, got, own, single in zip(sensors, shared, alone, one):
        assert got.shape == (Q.shape[0],) and np.all(np.isfinite(got)), s.name
        assert got.tobytes() == own.tobytes(), s.name
        per_sample = np.array([single.evaluate(model, Q[k:k + 1], V[k:k + 1], L[k:k + 1])[0] for k in samples])
        assert got[samples.start::stride].tobytes() == per_sample.tobytes(), s.name
        if not isinstance(s, (mb.JointAngle, mb.ChordAngle)):  # those two read one state in floats (test_multibody)
            k = samples[len(samples) // 2]
            assert s.value(model, Q[k], V[k], L[k]) == got[k], s.name
    return shared


def real_run(study_file, pattern=None):
    study = load_study(study_file)
    ref = Reference.from_schema(study.reference)
    built = build(study, pattern, reference=ref)
    start = mb.equilibrium(built.model, t=0.0)
    res = mb.simulate(built.model, ref.end_time, q0=start.q, options=mb.SolverOptions.of(study.integrator))
    assert res.success, res.message
    return built, res


@pytest.mark.parametrize("study_file, pattern", [(STUDIES / "thesis.yaml", "FFR-RR"),
                                                  (STUDIES / "slider_crank_flexible.yaml", None)])
def test_shared_evaluation_of_a_real_run_equals_each_sensor_alone_and_per_sample(study_file, pattern):
    """Thesis FFR-RR (chord angle, 38 chord deflections, driver load, joint angle and rate, r1 spring) and the
    generic flexible slider-crank (joint slide, point coordinates, deflections): every column of the run's time
    series as the run writes it (``SimulationResult.to_frame``) is each sensor read alone, and sample by sample."""
    built, res = real_run(study_file, pattern)
    shared = assert_shared_equals_alone_and_per_sample(built.model, built.sensors, res.q, res.v, res.lam, 13)
    frame = res.to_frame(built.model, fresh(built.sensors))
    for s, values in zip(built.sensors, shared):
        column = frame[f"{s.name} [{s.unit}]" if s.unit else s.name].to_numpy()
        assert column.tobytes() == values.tobytes(), s.name


def test_the_real_runs_hold_every_sensor_kind():
    """Together the two real runs above read every kind of sensor the core has."""
    kinds = {type(s).__name__ for s in build(load_study(STUDIES / "thesis.yaml"), "FFR-RR").sensors}
    kinds |= {type(s).__name__ for s in build(load_study(STUDIES / "slider_crank_flexible.yaml")).sensors}
    assert kinds == KINDS


# (position sensor, its rate sensor) pairs, and the sensors without a rate
RATE_PAIRS = [(mb.JointAngle("knee", "rad", joint="ab", offset=0.1), mb.JointAngle("knee_rate", "rad/s", joint="ab",
                                                                                   rate=True)),
              (mb.JointSlide("slide", "m", joint="bc"), mb.JointSlide("slide_rate", "m/s", joint="bc", rate=True)),
              (mb.PointCoordinate("bx", "m", body="b", at=(0.5, 0.7), axis=0),
               mb.PointCoordinate("bx_rate", "m/s", body="b", at=(0.5, 0.7), axis=0, rate=True)),
              (mb.PointCoordinate("cy", "m", body="c", at=(0.9, 0.4), axis=1),
               mb.PointCoordinate("cy_rate", "m/s", body="c", at=(0.9, 0.4), axis=1, rate=True)),
              (mb.PointCoordinate("gx", "m", body=mb.GROUND, at=(0.2, 0.1), axis=0),
               mb.PointCoordinate("gx_rate", "m/s", body=mb.GROUND, at=(0.2, 0.1), axis=0, rate=True))]
OTHERS = [mb.ChordAngle("ac", "rad", ("a", (0.1, 0.9)), ("c", (0.9, 0.4)), offset=0.3),
          mb.ChordAngle("gc", "rad", (mb.GROUND, (0.0, 0.0)), ("c", (0.9, 0.4))),
          *[mb.ChordDeflection(f"d_{c}", "m", ("a", (0.1, 0.9)), ("c", (0.9, 0.4)), ("b", (0.5, 0.7)), c)
            for c in ("transverse", "x", "y")],
          mb.ChordDeflection("d_ground", "m", (mb.GROUND, (0.0, 0.0)), ("c", (0.9, 0.4)), ("b", (0.4, 0.6))),
          mb.DriverLoad("tau", "N m", driver="d"), mb.DriverLoad("force", "N", driver="slide"),
          mb.SpringLoad("k_torque", "N m", spring="k"), mb.SpringLoad("s_tension", "N", spring="s")]


def smooth_trajectory(m, t):
    """Coordinates q0 + A sin(w t + phi) per coordinate and their exact rates, at times t."""
    rng = np.random.default_rng(7)
    n = m.n_coordinates
    amp, w, phi = 0.05 * rng.uniform(0.5, 1.0, n), rng.uniform(2.0, 9.0, n), rng.uniform(0, 2 * np.pi, n)
    arg = np.outer(t, w) + phi
    return m.initial_coordinates() + amp * np.sin(arg), amp * w * np.cos(arg)


def test_every_kind_read_together_equals_each_alone_and_per_sample():
    """Every kind (rates, ground points, each deflection component) on one model, read in one pass."""
    m = every_element_model()
    t = np.linspace(0.0, 1.0, 401)
    Q, V = smooth_trajectory(m, t)
    L = np.random.default_rng(8).standard_normal((len(t), m.n_constraints))
    sensors = [s for pair in RATE_PAIRS for s in pair] + OTHERS
    sensors.append(dataclasses.replace(sensors[4], name="bx_again"))  # the same point twice: two signals
    assert {type(s).__name__ for s in sensors} == KINDS
    assert_shared_equals_alone_and_per_sample(m, sensors, Q, V, L, 1)


def test_rates_read_together_are_the_time_derivatives_of_the_positions():
    """Each rate sensor, read with the others (velocities worked out only for them), is the central difference in
    time of its position sensor along the smooth trajectory (error O(h^2), here below 1e-7 of the rate's size);
    the spring-damper loads are their elastic part plus the damping times that difference."""
    m = every_element_model()
    h = 1e-5
    t = np.linspace(0.0, 1.0, 101)
    Q, V = smooth_trajectory(m, t)
    Qp, _ = smooth_trajectory(m, t + h)
    Qm, _ = smooth_trajectory(m, t - h)
    L = np.zeros((len(t), m.n_constraints))
    sensors = [s for pair in RATE_PAIRS for s in pair] + OTHERS
    values = dict(zip([s.name for s in sensors], mb.evaluate_sensors(m, sensors, Q, V, L)))
    for position, rate in RATE_PAIRS:
        difference = (position.evaluate(m, Qp, V, L) - position.evaluate(m, Qm, V, L)) / (2 * h)
        assert values[rate.name] == pytest.approx(difference, abs=1e-7 * max(1.0, np.max(np.abs(difference))))
    knee = values["knee"] + 0.1  # the relative angle a-b, as the spring reads it (its rest: the initial one)
    rest = float(RATE_PAIRS[0][0].evaluate(m, m.initial_coordinates()[None], V[:1], L[:1])[0]) + 0.1
    assert values["k_torque"] == pytest.approx(-(30.0 * (knee - rest) + 0.2 * values["knee_rate"]), rel=1e-9, abs=1e-12)
    s_i, s_j = mb.PointCoordinate("", body="b", at=(0.5, 0.7)), mb.PointCoordinate("", body="c", at=(0.9, 0.4))

    def length(X):
        d = [mb.PointCoordinate("", body=p.body, at=p.at, axis=a).evaluate(m, X, V, L) for p in (s_j, s_i)
             for a in (0, 1)]
        return np.hypot(d[0] - d[2], d[1] - d[3])

    stretch_rate = (length(Qp) - length(Qm)) / (2 * h)
    rest_length = float(length(m.initial_coordinates()[None])[0])
    expected = 500.0 * (length(Q) - rest_length) + 3.0 * stretch_rate
    assert values["s_tension"] == pytest.approx(expected, rel=1e-7, abs=1e-9)
