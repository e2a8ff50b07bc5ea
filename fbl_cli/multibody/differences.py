"""The residual's derivatives by central differences, the columns of bodies no force row reads together in one
pair of calls (the static tangent's and the linearisation's): which bodies a force row reads, the groups, and
each compiled model's groups kept for its later tangents."""

from __future__ import annotations

import weakref

import numpy as np

from fbl_cli.multibody import equations as eq
from fbl_cli.multibody.model import Model


def coupled_bodies(model: Model, q: np.ndarray) -> np.ndarray:
    """Which bodies' forces can depend on which bodies' coordinates: (n_bodies, n_bodies) booleans, True on
    the diagonal and for every pair that a joint (a constraint row), a spring or a beam element joins.

    The pattern of the residual F(q, v, lam) = Phi_q^T lam - Q, body by body: a body's force rows read
    only its own coordinates and those of the bodies it is joined to (the loads on a body read its own).
    """
    nb = model.n_bodies
    coupled = np.eye(nb + 1, dtype=bool)  # ground (index nb) dropped at the end
    rows, cols = eq.jacobian_pattern(model)
    members = np.zeros((model.n_constraints, nb + 1), dtype=bool)
    members[rows, cols // 3] = True
    coupled |= (members.T.astype(int) @ members.astype(int)) > 0
    kr, kc, _, _ = eq.force_tangent_entries(model, q, np.zeros(model.n_coordinates))
    coupled[kr // 3, kc // 3] = True
    coupled[kc // 3, kr // 3] = True
    return coupled[:nb, :nb]


def _greedy_colours(near: np.ndarray, order: np.ndarray) -> np.ndarray:
    """A colour per body, each the lowest that no body ``near`` it has, the bodies taken in ``order``."""
    colour = np.full(near.shape[0], -1)
    for b in order:
        taken = set(colour[near[b]].tolist())
        colour[b] = next(c for c in range(near.shape[0]) if c not in taken)
    return colour


def difference_groups(coupled: np.ndarray) -> list[np.ndarray]:
    """Coordinates that can be perturbed together in a central difference of the residual: no force row
    reads two of a group (their bodies are at least three joins apart; greedy colouring of the bodies
    on the square of ``coupled``, in body order or largest neighbourhood first, whichever needs fewer
    colours: e.g. 4 instead of 5 for the thesis six-bar with finite-element links), each body's x, y,
    rotation in three groups of each colour. Any such grouping gives the same differences, bit for bit
    (``grouped_differences``); fewer groups cost fewer residual calls."""
    nb = coupled.shape[0]
    near = (coupled.astype(int) @ coupled.astype(int)) > 0
    orders = (np.arange(nb), np.argsort(-near.sum(axis=1), kind="stable"))
    colour = min((_greedy_colours(near, order) for order in orders), key=lambda c: c.max(initial=-1))
    return [3 * np.flatnonzero(colour == c) + d for c in range(colour.max(initial=-1) + 1) for d in range(3)]


def grouped_differences(fun, x: np.ndarray, step: float, coupled: np.ndarray) -> np.ndarray:
    """d fun / dx by central differences, the columns of a group (``difference_groups``) from one pair of
    calls: the same numbers as one pair per column (a row not read by a perturbed coordinate is
    computed from the same inputs, so it cancels exactly), in 6 to 12 pairs instead of len(x)."""
    return _differences(fun, x, step, *_plan(coupled))


def _plan(coupled: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The groups of ``coupled`` (``difference_groups``) and the rows each body's coordinates can change."""
    rows_of = [np.flatnonzero(np.repeat(coupled[:, b], 3)) for b in range(coupled.shape[0])]
    return difference_groups(coupled), rows_of


_PLANS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # model -> (its force_index, its ``_plan``)


def _model_plan(model: Model, q: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``_plan`` of ``coupled_bodies(model, q)``, made once per compiled model (the pattern does not depend on q;
    a model compiled again, whose ``force_index`` is a new array, gets a new one)."""
    kept = _PLANS.get(model)
    if kept is None or kept[0] is not model.force_index:
        kept = (model.force_index, _plan(coupled_bodies(model, q)))
        _PLANS[model] = kept
    return kept[1]


def model_differences(fun, x: np.ndarray, step: float, model: Model, q: np.ndarray) -> np.ndarray:
    """``grouped_differences`` of ``fun`` at ``x`` with the groups of ``model`` (at pose ``q``), made once per
    compiled model: the same numbers as groups made afresh."""
    return _differences(fun, x, step, *_model_plan(model, q))


def _differences(fun, x: np.ndarray, step: float, groups, rows_of) -> np.ndarray:
    n = len(x)
    D = np.zeros((n, n))
    for group in groups:
        dx = np.zeros(n)
        dx[group] = step
        diff = (fun(x + dx) - fun(x - dx)) / (2 * step)
        for k in group:
            rows = rows_of[k // 3]
            D[rows, k] = diff[rows]
    return D
