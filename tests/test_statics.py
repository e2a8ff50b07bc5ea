"""The residual's derivatives by grouped central differences (multibody.differences, used by multibody.statics)
against one pair of calls per column, the plain central difference they stand for, and the tangent against a hand
derivation."""

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.dynamics.trim import ramp_reference
from fbl_cli.mechanism import build
from fbl_cli.mechanism.fe import with_link_model
from fbl_cli.multibody import differences, statics
from fbl_cli.schema.load import load_study


def column_by_column(fun, x, step):
    """The reference: one pair of calls per column."""
    n = len(x)
    D = np.empty((n, n))
    for k in range(n):
        dx = np.zeros(n)
        dx[k] = step
        D[:, k] = (fun(x + dx) - fun(x - dx)) / (2 * step)
    return D


def perturbed_state(model, seed=1):
    """An assembled pose moved off it, multipliers and velocities at random: every term of F in play."""
    rng = np.random.default_rng(seed)
    q = mb.assemble(model) + 1e-3 * rng.standard_normal(model.n_coordinates)
    return q, rng.standard_normal(model.n_constraints), rng.standard_normal(model.n_coordinates)


@pytest.mark.parametrize("link_model", ["lpm", "fe"])
@pytest.mark.parametrize("pattern", ["FFR-RR", "FFF-FF", "RRR-RR", "RFR-FR"])
def test_grouped_differences_are_the_column_differences(link_model, pattern):
    """Bit for bit the numbers of one pair of calls per column, for dF/dq and dF/dv of the thesis six-bar
    (LPM: rotational springs, compiled residual; FE: beam elements, numpy residual; the r1 spring)."""
    study = with_link_model(load_study("studies/thesis.yaml"), link_model)
    model = build(study, pattern, reference=ramp_reference(1.0)).model
    q, lam, v = perturbed_state(model)
    F = statics.load_residual_function(model, 0.5)
    u = np.zeros(len(model.inputs))
    coupled = differences.coupled_bodies(model, q)
    K = statics.static_tangent(model, q, lam, 0.5)
    assert np.array_equal(K, column_by_column(lambda x: F(x, v * 0, lam, u), q, 1e-7))
    C = differences.grouped_differences(lambda x: F(q, x, lam, u), v, 1e-7, coupled)
    assert np.array_equal(C, column_by_column(lambda x: F(q, x, lam, u), v, 1e-7))
    groups = differences.difference_groups(coupled)
    assert sorted(np.concatenate(groups).tolist()) == list(range(model.n_coordinates))  # each column once
    assert len(groups) < model.n_coordinates / 5 if model.n_coordinates > 100 else True


def test_groups_never_share_a_row():
    """No body's force rows read two coordinates of one group: a chain of five bodies (each joined to the
    next) needs bodies three joins apart, so three colours, nine groups."""
    m = mb.Model(gravity=(0.0, -9.81))
    names = [f"b{k}" for k in range(5)]
    for k, name in enumerate(names):
        m.add(mb.Body(name, 1.0, 0.1, position=(k + 0.5, 0.0)))
        m.add(mb.Revolute(f"j{k}", mb.GROUND if k == 0 else names[k - 1], name, at=(float(k), 0.0)))
        if k:
            m.add(mb.RotationalSpring(f"s{k}", names[k - 1], name, 10.0, 0.1))
    m.compile()
    q, lam, _ = perturbed_state(m)
    coupled = differences.coupled_bodies(m, q)
    assert np.array_equal(coupled, np.abs(np.subtract.outer(range(5), range(5))) <= 1)
    groups = differences.difference_groups(coupled)
    assert len(groups) == 9
    share = (coupled.astype(int) @ coupled.astype(int)) > 0  # two bodies whose coordinates one row reads
    for g in groups:
        bodies = g // 3
        assert not np.any(share[np.ix_(bodies, bodies)] & ~np.eye(len(bodies), dtype=bool))


def test_the_colouring_with_fewer_groups_is_taken():
    """The thesis six-bar with finite-element links (FFR-RR, 26 bodies): in body order the greedy colouring
    needs 5 colours, largest neighbourhood first 4, so 12 groups (12 pairs of residual calls per tangent,
    not 15), none sharing a row; the differences stay bit for bit (``test_grouped_differences_...``)."""
    model = build(with_link_model(load_study("studies/thesis.yaml"), "fe"), "FFR-RR",
                  reference=ramp_reference(1.0)).model
    coupled = differences.coupled_bodies(model, mb.assemble(model))
    near = (coupled.astype(int) @ coupled.astype(int)) > 0
    assert differences._greedy_colours(near, np.arange(model.n_bodies)).max() + 1 == 5
    groups = differences.difference_groups(coupled)
    assert len(groups) == 12
    for g in groups:
        bodies = g // 3
        assert not np.any(near[np.ix_(bodies, bodies)] & ~np.eye(len(bodies), dtype=bool))


def test_tangent_of_a_torsion_spring_pendulum():
    """The hand-derived tangent of a pinned rod on a torsion spring, with the pin's multipliers at
    equilibrium: d/dtheta of (k theta + m g l/2 cos theta) is k - m g (l/2) sin theta."""
    k, mass, length = 3.0, 2.0, 1.0
    m = mb.Model(gravity=(0.0, -9.81))
    m.add(mb.Body("rod", mass, mass * length ** 2 / 12, position=(0.5, 0.0), angle=0.0))
    m.add(mb.Revolute("pivot", mb.GROUND, "rod", at=(0.0, 0.0)))
    m.add(mb.RotationalSpring("spring", mb.GROUND, "rod", k, 0.0))
    m.compile()
    eqm = mb.equilibrium(m)
    assert eqm.success
    theta = eqm.q[2]
    assert k * theta + mass * 9.81 * length / 2 * np.cos(theta) == pytest.approx(0.0, abs=1e-9)  # balance
    K = statics.static_tangent(m, eqm.q, eqm.lam)
    N = mb.linearize(m, eqm).basis[:, 0]  # the one motion the pin allows
    reduced = N @ K @ N / (N[2] ** 2)
    assert reduced == pytest.approx(k - mass * 9.81 * length / 2 * np.sin(theta), rel=1e-6)


@pytest.mark.parametrize("pattern", ["FFR-RR", "RRR-RR"])
def test_equilibrium_and_modes_without_the_compiled_kernel_are_the_same(pattern):
    """``compiled=False`` (the numpy reference formulation ``equations.dynamic_residual``, what `fbl validate`
    uses so as not to start numba) against the compiled kernel: the thesis six-bar's trim at pi/2, its holding
    torque and its natural frequencies agree to round-off, and the numpy path is the one taken."""
    from fbl_cli.dynamics.modes import run_modes
    from fbl_cli.multibody import equations as eq

    study = load_study("studies/thesis.yaml")
    fast, slow = (run_modes(study, pattern, np.pi / 2, count=None, compiled=c) for c in (True, False))
    assert fast.success and slow.success
    assert np.max(np.abs(fast.q - slow.q)) < 1e-11
    assert slow.holding_torque == pytest.approx(fast.holding_torque, rel=1e-9)
    assert slow.modes.oscillatory_frequencies() == pytest.approx(fast.modes.oscillatory_frequencies(), rel=1e-9)
    model = fast.built.model
    zeros, drive = np.zeros(model.n_coordinates), eq.driver_values(model, 1.0)
    args = (fast.q, zeros, zeros, np.ones(model.n_constraints), 1.0, np.zeros(0), drive)
    numpy_path = eq.dynamic_residual(model, eq.JacobianAssembler(model), *args)[0]
    assert np.array_equal(eq.residual_function(model, compiled=False)(*args)[0], numpy_path)


def test_the_difference_groups_are_made_once_per_compiled_model():
    """``static_tangent`` takes its groups from the model's plan, made once (the residual's pattern does not
    depend on the pose): the same tangent, bit for bit, as grouped differences with the groups made afresh at
    that pose; a model compiled again gets a new plan."""
    study = load_study("studies/thesis.yaml")
    model = build(study, "FFR-RR", reference=ramp_reference(1.0)).model
    first, lam, _ = perturbed_state(model)
    second = first + 1e-3
    tangents = [statics.static_tangent(model, q, lam) for q in (first, second)]
    plan = differences._PLANS[model]
    assert differences._model_plan(model, second) is plan[1]
    F = statics.force_residual_function(model, 0.0, np.zeros(len(model.inputs)))
    for q, K in zip((first, second), tangents):
        fresh = differences.grouped_differences(lambda x: F(x, lam), q, 1e-7, differences.coupled_bodies(model, q))
        assert K.tobytes() == fresh.tobytes()
    model.compile()
    statics.static_tangent(model, first, lam)
    assert differences._PLANS[model] is not plan
