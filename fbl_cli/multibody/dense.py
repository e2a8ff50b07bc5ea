"""Dense linear algebra in numpy alone: the solves of a trim and a linearisation with ``compiled=False``.

A command that never integrates (`fbl validate`) trims and linearises models of a hundred or so coordinates a
few times: importing scipy's linalg and sparse modules (~0.2 s) costs more than all of its solves. These are
LAPACK's factorisations through numpy, as scipy's are: the same results to round-off, not bit for bit (the
compiled path, which every integrating command takes, keeps scipy's).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def lu_solver(A: np.ndarray) -> Callable[[np.ndarray], np.ndarray] | None:
    """x = A^-1 b for the b it is given, or None where A is singular: a pivot exactly zero (as scipy's
    ``lu_factor`` warns) or a factor not finite."""
    try:
        inverse = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(inverse)):
        return None
    return lambda b: inverse @ b


def null_space(A: np.ndarray, rcond: float) -> np.ndarray:
    """An orthonormal basis of A's null space (columns): scipy's ``null_space`` (the right singular vectors
    whose singular value is at most ``rcond`` times the largest)."""
    _, s, vh = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(s > np.max(s, initial=0.0) * rcond))
    return vh[rank:, :].T.conj()


def generalized_eigh(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w, Z) with A Z = B Z diag(w), w ascending and Z^T B Z = I, for A symmetric and B symmetric positive
    definite (scipy's ``eigh(A, B)``), by B's Cholesky factor: raises ``np.linalg.LinAlgError`` if B is not
    positive definite."""
    L = np.linalg.cholesky(B)
    Li = np.linalg.inv(L)
    C = Li @ A @ Li.T
    w, Y = np.linalg.eigh(0.5 * (C + C.T))
    return w, Li.T @ Y
