"""Model reduction of a linear plant with an unstable part: stable/unstable split, Hankel singular
values and balanced truncation (square-root method), and the responses to compare full and reduced.

Plain functions on python-control ``StateSpace`` objects; nothing here knows the six-bar. Linearised
LPM models are stiff (poles from a few rad/s to ~1e7 rad/s, ||A|| up to ~1e12), so every routine
works in a diagonally balanced basis (LAPACK gebal, powers of two: exact) and takes explicit
frequency and time vectors. python-control is imported inside the functions: importing it takes
~1.3 s and the CLI's start-up path must not pay for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.linalg as la

MARGIN = 1e-3  # [rad/s] poles with Re >= -MARGIN belong to the unstable part (see stable_unstable_split)


def _ss(A, B, C, D, dt=0):
    import control

    return control.ss(A, B, C, D, dt)


def _balance(A: np.ndarray) -> np.ndarray:
    """Diagonal scaling s (powers of two) with diag(s)^-1 A diag(s) balanced; x = diag(s) x_b."""
    if A.size == 0:
        return np.ones(0)
    _, (s, _) = la.matrix_balance(A, permute=False, separate=True)
    return s


@dataclass
class _Parts:
    """Block-diagonal form x = right @ [xs; xu], [xs; xu] = left @ x, with the stable part first."""

    As: np.ndarray
    Bs: np.ndarray
    Cs: np.ndarray
    Au: np.ndarray
    Bu: np.ndarray
    Cu: np.ndarray
    D: np.ndarray
    left: np.ndarray
    right: np.ndarray

    @property
    def k(self) -> int:
        return self.As.shape[0]


def _split(sys, margin: float) -> _Parts:
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    s = _balance(A)
    Ab = A / s[:, None] * s[None, :]
    T, Z, k = la.schur(Ab, output="real", sort=lambda re, im: re < -margin)
    # T = [[T11, T12], [0, T22]]; W = [[I, X], [0, I]] with T11 X - X T22 = -T12 block-diagonalises it
    X = la.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:]) if 0 < k < n else np.zeros((k, n - k))
    W, Wi = np.eye(n), np.eye(n)
    W[:k, k:], Wi[:k, k:] = X, -X
    left = Wi @ Z.T / s[None, :]
    right = s[:, None] * Z @ W
    Bt, Ct = left @ B, C @ right
    return _Parts(T[:k, :k], Bt[:k], Ct[:, :k], T[k:, k:], Bt[k:], Ct[:, k:], D, left, right)


def stable_unstable_split(sys, margin: float = MARGIN):
    """(stable part, unstable part) of a continuous-time system, G = G_stable + G_unstable.

    Ordered real Schur form and a Sylvester equation block-diagonalise A (exact to round-off).
    Poles with Re >= -``margin`` [rad/s] count as unstable: neutral and near-neutral poles go with
    the unstable part so that the stable part's Gramians exist. The feedthrough D stays with the
    stable part; the unstable part has D = 0.
    """
    p = _split(sys, margin)
    return _ss(p.As, p.Bs, p.Cs, p.D), _ss(p.Au, p.Bu, p.Cu, np.zeros_like(p.D))


def _gramian_factors(As: np.ndarray, Bs: np.ndarray, Cs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cholesky factors P = Uc Uc^T, Q = Uo^T Uo of the stable part's Gramians (Hammarling, SLICOT
    sb03od): positive semi-definite by construction, so the square-root method needs no Cholesky of a
    numerically indefinite Gramian."""
    from slycot import sb03od

    k, m, p = As.shape[0], Bs.shape[1], Cs.shape[0]
    Bp = np.zeros((k, max(k, m)))
    Bp[:, :m] = Bs
    Uc, sc, _ = sb03od(k, m, As.copy(), np.eye(k), Bp, "C", fact="N", trans="T")
    Cp = np.zeros((max(k, p), k))
    Cp[:p] = Cs
    Uo, so, _ = sb03od(k, p, As.copy(), np.eye(k), Cp, "C", fact="N", trans="N")
    return np.triu(Uc[:k, :k]) / sc, np.triu(Uo[:k, :k]) / so


def hankel_singular_values(sys, margin: float = MARGIN) -> tuple[np.ndarray, int]:
    """(Hankel singular values of the stable part, largest first; number of unstable states).

    Square-root method on Cholesky factors of the Gramians, in the balanced Schur basis. On the
    released six-bar (76 states, ||A|| ~ 3e12) the values agree with an independent modal
    (Cauchy-matrix) evaluation to 1e-10 down to ~3e-8 of the largest, to 1e-7 at 1e-9 of it; the
    largest inherits the ~1e-6 relative uncertainty that double precision leaves on the slow poles of
    so stiff a matrix.
    """
    p = _split(sys, margin)
    if p.k == 0:
        return np.zeros(0), p.Au.shape[0]
    Uc, Uo = _gramian_factors(p.As, p.Bs, p.Cs)
    return la.svdvals(Uo @ Uc), p.Au.shape[0]


@dataclass
class ReductionResult:
    """Balanced reduction: the stable part truncated (or residualised), the unstable part kept exactly.

    ``reduced`` has the kept balanced stable states first (largest Hankel value first), then the
    unstable part's. ``left`` (r x n) maps a full state to the reduced one, ``right`` (n x r) back
    (x ~ right @ x_r). ``error_bound`` = 2 * sum of the discarded Hankel values bounds the H-infinity
    norm of G - G_reduced (the unstable parts cancel exactly). On a model as stiff as the released
    six-bar the split itself is exact only to ~2e-6 of the low-frequency gain (round-off on a matrix
    with ||A|| ~ 3e12), which can exceed a small bound; the truncation, measured against the untruncated
    split (``order`` = the model's), stays within it.
    """

    success: bool
    message: str
    reduced: object  # control.StateSpace
    hsv: np.ndarray  # Hankel singular values of the full model's stable part, largest first
    stable_order: int  # kept stable states
    unstable_order: int
    error_bound: float
    method: str
    left: np.ndarray
    right: np.ndarray

    def to_frame(self) -> pd.DataFrame:
        """One row per stable state of the full model: its Hankel singular value and whether it is kept."""
        return pd.DataFrame({"state [-]": np.arange(1, len(self.hsv) + 1),
                             "hankel_singular_value [-]": self.hsv,
                             "kept [-]": np.arange(len(self.hsv)) < self.stable_order})


def _kept_count(hsv: np.ndarray, n: int, nu: int, order: int | None, threshold: float | None) -> int:
    if (order is None) == (threshold is None):
        raise ValueError("give exactly one of order (total reduced order) or threshold (hsv / largest hsv)")
    if order is not None:
        if not nu <= order <= n:
            raise ValueError(f"order must lie between the unstable order {nu} and the model order {n}, "
                             f"got {order}")
        return order - nu
    if not 0 <= threshold < 1:
        raise ValueError(f"threshold must lie in [0, 1), got {threshold}")
    return int(np.sum(hsv > threshold * hsv[0])) if len(hsv) else 0


def balanced_reduction(sys, order: int | None = None, threshold: float | None = None,
                       method: str = "truncate", margin: float = MARGIN) -> ReductionResult:
    """Balanced reduction of a continuous-time system with an unstable part.

    ``order`` counts the reduced model's states (unstable + kept stable); ``threshold`` keeps the
    stable states whose Hankel value exceeds threshold * the largest. ``method`` "truncate" cuts the
    balanced stable part (square-root method); "matchdc" residualises the discarded states (singular
    perturbation): the DC gain is kept (to the split's round-off), at the price of a feedthrough D and
    possibly fast poles from the residualised dynamics. Stable states whose Hankel value is below the
    round-off level k * eps * largest cannot be balanced: the kept count is capped there, and the
    message says so.
    """
    if method not in ("truncate", "matchdc"):
        raise ValueError(f"method must be 'truncate' or 'matchdc', got {method!r}")
    p = _split(sys, margin)
    n, nu, k = sys.nstates, p.Au.shape[0], p.k
    if k:
        Uc, Uo = _gramian_factors(p.As, p.Bs, p.Cs)
        Wl, hsv, Vt = la.svd(Uo @ Uc)
    else:
        hsv = np.zeros(0)
    r = _kept_count(hsv, n, nu, order, threshold)
    notes = []
    floor = k * np.finfo(float).eps * (hsv[0] if k else 0.0)
    n_min = int(np.sum(hsv > floor))
    if r > n_min:
        notes.append(f"kept stable order capped at {n_min} (asked {r}): the other Hankel values are "
                     f"below round-off ({floor:.2g})")
        r = n_min
    if 0 < r < k and hsv[r] > (1 - 1e-8) * hsv[r - 1]:
        notes.append(f"Hankel values {r} and {r + 1} are equal: the cut splits them, the bound needs distinct ones")
    # balanced coordinates of the numerically minimal stable part: xb = Tl xs, xs = Tr xb
    m = n_min if method == "matchdc" else r
    Tl = (Wl[:, :m].T @ Uo) / np.sqrt(hsv[:m])[:, None] if m else np.zeros((0, k))
    Tr = (Uc @ Vt[:m].T) / np.sqrt(hsv[:m])[None, :] if m else np.zeros((k, 0))
    Ab, Bb, Cb, Dr = Tl @ p.As @ Tr, Tl @ p.Bs, p.Cs @ Tr, p.D.copy()
    if method == "matchdc" and r < m:
        A12, A22i = Ab[:r, r:], np.linalg.inv(Ab[r:, r:])
        Ar, Br = Ab[:r, :r] - A12 @ A22i @ Ab[r:, :r], Bb[:r] - A12 @ A22i @ Bb[r:]
        Cr, Dr = Cb[:, :r] - Cb[:, r:] @ A22i @ Ab[r:, :r], Dr - Cb[:, r:] @ A22i @ Bb[r:]
    else:
        Ar, Br, Cr = Ab[:r, :r], Bb[:r], Cb[:, :r]
    A_red = la.block_diag(Ar, p.Au)
    reduced = _ss(A_red, np.vstack([Br, p.Bu]), np.hstack([Cr, p.Cu]), Dr)
    left = np.vstack([Tl[:r] @ p.left[:k], p.left[k:]])
    right = np.hstack([p.right[:, :k] @ Tr[:, :r], p.right[:, k:]])
    stable_poles = np.linalg.eigvals(Ar) if r else np.zeros(0)
    success = bool(np.all(np.isfinite(A_red)) and np.all(stable_poles.real < 0))
    if not success:
        notes.append("the reduced stable part is not asymptotically stable")
    bound = 2.0 * float(np.sum(hsv[r:]))
    msg = "; ".join([f"kept {r} of {k} stable states and all {nu} unstable; H-infinity error bound {bound:.3g}"]
                    + notes)
    return ReductionResult(success, msg, reduced, hsv, r, nu, bound, method, left, right)


def _frequency_response(sys, omega: np.ndarray) -> np.ndarray:
    """G(j w) as (n_outputs, n_inputs, len(omega)), from solves in the balanced basis."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    s = _balance(A)
    Ab, Bb, Cb = A / s[:, None] * s[None, :], B / s[:, None], C * s[None, :]
    n = A.shape[0]
    omega = np.asarray(omega, dtype=float)
    out = np.empty((len(omega), C.shape[0], B.shape[1]), dtype=complex)
    chunk = max(1, 2_000_000 // max(n * n, 1))  # batched solves, ~32 MB at a time
    for i in range(0, len(omega), chunk):
        w = omega[i:i + chunk]
        if n:
            lhs = 1j * w[:, None, None] * np.eye(n)[None] - Ab[None]
            out[i:i + chunk] = Cb[None] @ np.linalg.solve(lhs, np.broadcast_to(Bb, (len(w),) + Bb.shape)) + D
        else:
            out[i:i + chunk] = D
    return np.moveaxis(out, 0, -1)


@dataclass
class FrequencyComparison:
    """Full and reduced frequency responses on the caller's grid, (n_outputs, n_inputs, len(omega))."""

    omega: np.ndarray  # [rad/s]
    full: np.ndarray
    reduced: np.ndarray
    max_error: float  # max over the grid of the largest singular value of G - G_reduced

    def to_frame(self) -> pd.DataFrame:
        """Long format: one row per frequency, output and input, magnitudes and phases of both."""
        rows = []
        for i in range(self.full.shape[0]):
            for j in range(self.full.shape[1]):
                g, h = self.full[i, j], self.reduced[i, j]
                rows.append(pd.DataFrame({"omega [rad/s]": self.omega, "output [-]": i, "input [-]": j,
                                          "full_magnitude [-]": np.abs(g), "reduced_magnitude [-]": np.abs(h),
                                          "full_phase [rad]": np.unwrap(np.angle(g)),
                                          "reduced_phase [rad]": np.unwrap(np.angle(h))}))
        return pd.concat(rows, ignore_index=True)


REPRESENTED = 0.1  # [-] a channel whose median relative error over the grid exceeds this is not represented


@dataclass
class ChannelError:
    """How well the reduced model represents one output channel (all inputs) on the comparison's grid:
    the relative error |G - G_r| / |G| per frequency, its median and its largest (and where)."""

    output: int
    median_error: float  # [-]
    max_error: float  # [-]
    max_error_frequency: float  # [rad/s]

    @property
    def represented(self) -> bool:
        return self.median_error <= REPRESENTED


def channel_errors(cmp: FrequencyComparison) -> list[ChannelError]:
    """Per output channel of a ``FrequencyComparison``: the relative error of the reduced model's frequency
    response, |G_i - G_r,i| / |G_i| (2-norm over the inputs) at each frequency; its median over the grid and
    its largest value, which sits at a notch of G_i (|G_i| small) when the reduction misplaces it."""
    out = []
    for i in range(cmp.full.shape[0]):
        size = np.linalg.norm(cmp.full[i], axis=0)
        err = np.linalg.norm(cmp.full[i] - cmp.reduced[i], axis=0) / np.maximum(size, np.finfo(float).tiny)
        k = int(np.argmax(err))
        out.append(ChannelError(i, float(np.median(err)), float(err[k]), float(cmp.omega[k])))
    return out


def frequency_response_comparison(full, reduced, omega: np.ndarray) -> FrequencyComparison:
    """G(j w) of both models on an explicit grid ``omega`` [rad/s] (the LPM's poles reach ~1e7 rad/s:
    a grid picked automatically would be dominated by them)."""
    omega = np.asarray(omega, dtype=float)
    g, h = _frequency_response(full, omega), _frequency_response(reduced, omega)
    err = np.max(np.linalg.svd(np.moveaxis(g - h, -1, 0), compute_uv=False)) if len(omega) else 0.0
    return FrequencyComparison(omega, g, h, float(err))


def zoh_matrices(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold Ad = e^(A dt), Bd = int_0^dt e^(A s) ds B, via expm of the augmented
    matrix in the balanced basis (keeps the scaling-and-squaring accurate on stiff models)."""
    n, m = B.shape
    s = _balance(A)
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A / s[:, None] * s[None, :], B / s[:, None]
    F = la.expm(aug * dt)
    return s[:, None] * F[:n, :n] / s[None, :], s[:, None] * F[:n, n:]


def discretise(sys, dt: float):
    """Exact zero-order-hold discretisation with sample time ``dt`` [s]; same states, inputs and outputs."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    Ad, Bd = zoh_matrices(np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float), dt)
    return _ss(Ad, Bd, sys.C, sys.D, dt)


@dataclass
class StepComparison:
    """Unit-step responses (len(t), n_outputs, n_inputs) of both models; ``message`` says when they diverge."""

    t: np.ndarray  # [s]
    full: np.ndarray
    reduced: np.ndarray
    unstable_poles: np.ndarray  # of the full model, Re >= 0 [rad/s]
    message: str


def _step(sys, t: np.ndarray) -> np.ndarray:
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    Ad, Bd = zoh_matrices(A, B, t[1] - t[0])
    X = np.zeros((len(t), A.shape[0], B.shape[1]))
    for i in range(1, len(t)):  # the step is constant over every sample: ZOH is exact
        X[i] = Ad @ X[i - 1] + Bd
    return np.einsum("pn,tnm->tpm", C, X) + D[None]


def step_comparison(full, reduced, t: np.ndarray) -> StepComparison:
    """Unit-step responses on an explicit uniform grid ``t`` from 0 [s], exact at the samples.

    An unstable model's response grows like exp(p t): keep the horizon short (a few 1/p) and read the
    comparison there; the message states the growth over the horizon.
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 2 or t[0] != 0.0 or not np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9, atol=0.0):
        raise ValueError("t must be a uniform grid starting at 0 with at least two points")
    poles = np.linalg.eigvals(np.asarray(full.A, dtype=float)) if full.nstates else np.zeros(0)
    bad = poles[poles.real >= 0]
    msg = "the full model is stable"
    if len(bad):
        pmax = float(np.max(bad.real))
        msg = (f"the full model has {len(bad)} poles with Re >= 0 (largest {pmax:.4g} rad/s): the step "
               f"responses grow like exp({pmax:.4g} t), by {np.exp(pmax * t[-1]):.3g} over the horizon")
    return StepComparison(t, _step(full, t), _step(reduced, t), bad, msg)
