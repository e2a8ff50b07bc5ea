"""Discrete linear blocks x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k] and the few ways they combine.

The controllers write their linear form at a pose with these (``linear_form``), from the same filter
objects and gains their ``update`` uses; ``control.loop_analysis`` closes the loop with them. Plain numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Discrete:
    """A discrete state space, inputs y (columns of B and D), outputs u (rows of C and D)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def response(self, z: np.ndarray) -> np.ndarray:
        """Transfer matrix C (z I - A)^-1 B + D at each complex z: (len(z), n_outputs, n_inputs).

        In the Hessenberg form A = Q H Q^T (orthogonal, backward stable): one banded solve per z."""
        import scipy.linalg as sla

        z = np.atleast_1d(np.asarray(z, complex))
        n = self.n_states
        out = np.broadcast_to(self.D.astype(complex), (len(z),) + self.D.shape).copy()
        if not n:
            return out
        if n <= 4:  # a small controller: one batched dense solve
            lhs = z[:, None, None] * np.eye(n)[None] - self.A[None]
            return out + self.C[None] @ np.linalg.solve(lhs, np.broadcast_to(self.B.astype(complex),
                                                                              (len(z),) + self.B.shape))
        band, QB, CQ = self._hessenberg
        band = band.copy()
        diagonal = band[n - 1].copy()
        for k, zk in enumerate(z):
            band[n - 1] = diagonal + zk
            out[k] += CQ @ sla.solve_banded((1, n - 1), band, QB, check_finite=False)
        return out

    @cached_property
    def _hessenberg(self):
        """(-H in solve_banded storage, Q^T B, C Q) of A = Q H Q^T, once per block."""
        import scipy.linalg as sla

        n = self.n_states
        H, Q = sla.hessenberg(self.A, calc_q=True)
        band = np.zeros((n + 1, n), complex)  # one sub-diagonal, n - 1 super-diagonals
        for j in range(n):  # column j holds H[0..j+1, j] at rows n-1-j .. n (ab[u + i - j, j] = a[i, j])
            rows = min(j + 2, n)
            band[n - 1 - j:n - 1 - j + rows, j] = -H[:rows, j]
        return band, Q.T @ self.B, self.C @ Q

    def simulate(self, y: np.ndarray) -> np.ndarray:
        """Outputs (len(y), n_outputs) from zero state for the input samples y (len(y), n_inputs)."""
        x, out = np.zeros(self.n_states), []
        for yk in np.atleast_2d(y):
            out.append(self.C @ x + self.D @ yk)
            x = self.A @ x + self.B @ yk
        return np.array(out)


def static(row) -> Discrete:
    """The gain u = row . y (one output), no state."""
    row = np.atleast_2d(np.asarray(row, float))
    return Discrete(np.zeros((0, 0)), np.zeros((0, row.shape[1])), np.zeros((row.shape[0], 0)), row)


def siso(a: float, b: float, c: float, d: float) -> Discrete:
    """A one-state, one-input, one-output block."""
    return Discrete(np.array([[a]]), np.array([[b]]), np.array([[c]]), np.array([[d]]))


def fed(block: Discrete, row) -> Discrete:
    """``block`` fed with the combination row . y of a wider input y (its input becomes y)."""
    row = np.atleast_2d(np.asarray(row, float))
    return Discrete(block.A, block.B @ row, block.C, block.D @ row)


def added(*blocks: Discrete) -> Discrete:
    """The sum of blocks that read the same input: states side by side, outputs added."""
    A = _block_diag([b.A for b in blocks])
    return Discrete(A, np.vstack([b.B for b in blocks]), np.hstack([b.C for b in blocks]),
                    sum(b.D for b in blocks))


def series(first: Discrete, then: Discrete) -> Discrete:
    """``then`` fed with the output of ``first`` (first's states, then then's)."""
    n1, n2 = first.n_states, then.n_states
    A = np.block([[first.A, np.zeros((n1, n2))], [then.B @ first.C, then.A]])
    B = np.vstack([first.B, then.B @ first.D])
    C = np.hstack([then.D @ first.C, then.C])
    return Discrete(A, B, C, then.D @ first.D)


def _block_diag(mats: list[np.ndarray]) -> np.ndarray:
    n = sum(m.shape[0] for m in mats)
    out, k = np.zeros((n, n)), 0
    for m in mats:
        out[k:k + m.shape[0], k:k + m.shape[0]] = m
        k += m.shape[0]
    return out
