"""Linear-quadratic control design on a (reduced) plant: LQR and Kalman gains with checks that name
what cannot be stabilised or seen, the reference's steady state for the deviation form, and a
discrete-time observer-based regulator with ``update(y, u_applied) -> u`` semantics.

Plain functions on python-control ``StateSpace`` objects and numpy arrays; python-control is
imported inside the functions (its import takes ~1.3 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from fbl_cli.control.reduction import MARGIN, _balance, discretise

PBH_TOL = 1e-10  # a mode counts as unreachable (unseen) when |w^H B| / |B| (|C v| / |C|) is below this


@dataclass
class GainResult:
    """A state-feedback gain K (u = -K x) or an estimator gain L, the Riccati solution and the poles of
    A - B K (closed loop) or A - L C (estimator)."""

    gain: np.ndarray
    riccati: np.ndarray
    poles: np.ndarray


def _weight(W, size: int, name: str, definite: bool) -> np.ndarray:
    """A scalar (times identity) or a symmetric (semi-)definite matrix of the given size."""
    W = np.asarray(W, dtype=float)
    W = W * np.eye(size) if W.ndim == 0 else W
    if W.shape != (size, size):
        raise ValueError(f"{name} must be a scalar or a {size}x{size} matrix, got shape {W.shape}")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"{name} must be symmetric")
    low = np.min(np.linalg.eigvalsh(W)) if size else 1.0
    scale = max(np.max(np.abs(W)), np.finfo(float).tiny)
    if (definite and low <= 1e-14 * scale) or low < -1e-14 * scale:
        raise ValueError(f"{name} must be positive {'definite' if definite else 'semi-definite'} "
                         f"(smallest eigenvalue {low:.3g})")
    return W


def _psd_sqrt(W: np.ndarray) -> np.ndarray:
    """Symmetric square root of a positive semi-definite matrix (round-off negatives clipped)."""
    w, V = np.linalg.eigh(0.5 * (W + W.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _blind_modes(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float, neutral_only: bool) -> tuple[list, list]:
    """(modes B does not reach, modes C does not see) among the unstable ones (Re >= -MARGIN), or only
    the neutral ones (|Re| <= MARGIN) with ``neutral_only``: PBH tests on unit eigenvectors in the
    balanced basis. A discrete system's poles p (dt > 0) are compared by Re = ln|p| / dt."""
    s = _balance(A)
    Ab, Bb, Cb = A / s[:, None] * s[None, :], B / s[:, None], C * s[None, :]
    poles, Wl, Vr = la.eig(Ab, left=True, right=True)
    with np.errstate(divide="ignore"):
        dist = np.log(np.abs(poles)) / dt if dt else poles.real
    chosen = np.abs(dist) <= MARGIN if neutral_only else dist >= -MARGIN
    tiny = np.finfo(float).tiny
    rows = np.linalg.norm(Cb, axis=1)
    unreached, unseen = [], []
    for i in np.flatnonzero(chosen):
        w, v = Wl[:, i] / np.linalg.norm(Wl[:, i]), Vr[:, i] / np.linalg.norm(Vr[:, i])
        if np.linalg.norm(w.conj() @ Bb) <= PBH_TOL * max(np.linalg.norm(Bb), tiny):
            unreached.append(poles[i])
        if all(abs(Cb[j] @ v) <= PBH_TOL * max(rows[j], tiny) for j in range(C.shape[0])):
            unseen.append(poles[i])
    return unreached, unseen


def _pole_text(p: complex) -> str:
    return f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 0 else f"{p.real:.4g}"


def lqr_gain(sys, Q, R, weight_on: str = "states") -> GainResult:
    """LQR gain K (u = -K x) minimising the integral (sum, for a discrete ``sys``) of z^T Q z + u^T R u.

    ``weight_on="states"``: z = x (Q is n x n); ``"outputs"``: z = y = C x + D u (Q is p x p, the
    state weight C^T Q C with its cross term), as MATLAB's lqry. The thesis's "Q = 100*I, R = 1 on the
    deflection output" reads as the output form on a system whose output is the deflection; with
    outputs in mixed units (rad and m) a scalar Q weighs a micrometre deflection 1e-6 as much as a
    milliradian, so scale the outputs first. A scalar Q or R means that multiple of the identity.
    Raises ValueError naming an unstable mode the input does not reach.
    """
    import control

    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n, m = B.shape
    Rm = _weight(R, m, "R", definite=True)
    if weight_on == "states":
        Qx, N = _weight(Q, n, "Q", definite=False), np.zeros((n, m))
    elif weight_on == "outputs":
        Qy = _weight(Q, C.shape[0], "Q", definite=False)
        Qx, N, Rm = C.T @ Qy @ C, C.T @ Qy @ D, Rm + D.T @ Qy @ D
        Qx, Rm = 0.5 * (Qx + Qx.T), 0.5 * (Rm + Rm.T)
    else:
        raise ValueError(f"weight_on must be 'states' or 'outputs', got {weight_on!r}")
    discrete = bool(sys.isdtime(strict=True))
    dt = float(sys.dt) if discrete else 0.0
    unreached, _ = _blind_modes(A, B, C, dt, neutral_only=False)
    if unreached:
        raise ValueError(f"not stabilisable: the input does not reach the unstable mode(s) "
                         f"{', '.join(_pole_text(p) for p in unreached)}")
    # a stabilising Riccati solution exists only if the weight sees every neutral mode
    _, hidden = _blind_modes(A, B, _psd_sqrt(Qx - N @ np.linalg.solve(Rm, N.T)), dt, neutral_only=True)
    if hidden:
        raise ValueError(f"the weight Q does not see the neutral mode(s) {', '.join(_pole_text(p) for p in hidden)}: "
                         "weight the states or outputs that move them")
    K, S, _ = (control.dlqr if discrete else control.lqr)(A, B, Qx, Rm, N)
    K = np.asarray(K, dtype=float)
    return GainResult(K, np.asarray(S, dtype=float), np.linalg.eigvals(A - B @ K))  # python-control's are complex64


def kalman_gain(sys, Qn, Rn, G=None, output_names: list[str] | None = None) -> GainResult:
    """Stationary Kalman gain L for x' = A x + B u + G w, y = C x + v, with noise intensities
    (covariances, for a discrete ``sys``) E{w w^T} = Qn, E{v v^T} = Rn.

    G defaults to B (the noise enters with the input, as MATLAB's kalman(sys, Qn, Rn), so a scalar Qn
    is the input disturbance's intensity). A continuous ``sys`` gives the estimator
    x_hat' = A x_hat + B u + L (y - C x_hat); a discrete one control.dlqe's predictive gain,
    x_hat[k+1] = A x_hat[k] + B u[k] + L (y[k] - C x_hat[k]), with ``riccati`` the a-priori covariance.
    Raises ValueError naming an unstable mode the outputs (``output_names``, default the system's) do
    not see, or one the noise does not excite.
    """
    import control

    A, B, C = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    G = B if G is None else np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != A.shape[0]:
        raise ValueError(f"G must have {A.shape[0]} rows, got shape {G.shape}")
    Qm = _weight(Qn, G.shape[1], "Qn", definite=False)
    Rm = _weight(Rn, C.shape[0], "Rn", definite=True)
    discrete = bool(sys.isdtime(strict=True))
    dt = float(sys.dt) if discrete else 0.0
    names = output_names or list(sys.output_labels)
    _, unseen = _blind_modes(A, B, C, dt, neutral_only=False)
    if unseen:
        raise ValueError("not detectable: " + "; ".join(
            f"the unstable mode {_pole_text(p)} is not seen by the outputs {names}" for p in unseen))
    unexcited, _ = _blind_modes(A, G @ _psd_sqrt(Qm), C, dt, neutral_only=True)
    if unexcited:
        raise ValueError(f"the process noise G Qn G^T does not excite the neutral mode(s) "
                         f"{', '.join(_pole_text(p) for p in unexcited)}")
    L, P, _ = (control.dlqe if discrete else control.lqe)(A, G, C, Qm, Rm)
    L = np.asarray(L, dtype=float)
    return GainResult(L, np.asarray(P, dtype=float), np.linalg.eigvals(A - L @ C))


def reference_steady_state(sys, output: int | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Nx, Nu): the state and input that hold the tracked output at r in steady state, x = Nx r, u = Nu r.

    Solves [A B; C_t D_t] [Nx; Nu] = [0; I] ([A - I B; C_t D_t] for a discrete ``sys``); ``output`` is an
    output index or a tracking row (matrix) C_t. Used in the deviation form u = -K (x - Nx r) + Nu r.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n, m = B.shape
    if np.ndim(output) == 0:
        idx = int(output)
        if not 0 <= idx < C.shape[0]:
            raise ValueError(f"output index must lie in [0, {C.shape[0]}), got {idx}")
        Ct, Dt = C[idx:idx + 1], D[idx:idx + 1]
    else:
        Ct = np.atleast_2d(np.asarray(output, dtype=float))
        Dt = np.zeros((Ct.shape[0], m))
        if Ct.shape[1] != n:
            raise ValueError(f"the tracking row C_t must have {n} columns, got shape {Ct.shape}")
    k = Ct.shape[0]
    if k != m:
        raise ValueError(f"need as many tracked outputs as inputs ({m}), got {k}")
    Am = A - np.eye(n) if sys.isdtime(strict=True) else A
    M = np.block([[Am, B], [Ct, Dt]])
    if np.linalg.cond(M) > 1e14:
        raise ValueError("the tracked output has a transmission zero at steady state (s = 0): "
                         "no input holds it at r")
    sol = np.linalg.solve(M, np.vstack([np.zeros((n, k)), np.eye(k)]))
    return sol[:n], sol[n:]


def discrete_noise(A: np.ndarray, G: np.ndarray, Qn, Rn, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Qd, Rd): covariances of the sampled noise for continuous intensities Qn (process, via G) and Rn.

    Qd = int_0^dt e^(A s) G Qn G^T e^(A^T s) ds exactly: Van Loan's exponential over dt / 2^k (short
    enough that e^(-A h) cannot overflow on a stiff A), then k doublings
    Qd(2h) = Qd(h) + e^(A h) Qd(h) e^(A^T h). Rd = Rn / dt, the measurement noise averaged over one
    sample (an anti-aliasing filter's view of white noise).
    """
    n = A.shape[0]
    Qm = _weight(Qn, G.shape[1], "Qn", definite=False)
    Rd = np.asarray(Rn, dtype=float) / dt  # a scalar stays a scalar (times the identity)
    _weight(Rd, Rd.shape[0] if Rd.ndim else 1, "Rn", definite=True)
    k = int(np.ceil(np.log2(max(la.norm(A, 1) * dt / 0.5, 1.0))))
    h = dt / 2**k
    F = la.expm(np.block([[-A, G @ Qm @ G.T], [np.zeros((n, n)), A.T]]) * h)
    Ad = F[n:, n:].T
    Qd = Ad @ F[:n, n:]
    for _ in range(k):
        Qd, Ad = Qd + Ad @ Qd @ Ad.T, Ad @ Ad
    return 0.5 * (Qd + Qd.T), Rd


@dataclass
class DiscreteEstimatorLQR:
    """Observer-based regulator at sample time dt, current form (u[k] uses y[k]: no computation delay).
    The output is sampled just before the new input is applied, y[k] = C x[k] + D u[k-1]:

        x_pred = Ad x_hat + Bd u_applied                         (time update with the input held)
        x_hat  = x_pred + M (y - C x_pred - D u_applied)         (measurement update, current-form M)
        u      = -K (x_hat - Nx r) + Nu r                        (Nx = 0, Nu = 0: the thesis's literal form)

    Plain matrices; ``reset`` sets the prior, ``update`` runs one sample, ``state`` is x_hat[k|k].
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    M: np.ndarray
    Nx: np.ndarray
    Nu: np.ndarray
    dt: float

    def __post_init__(self):
        self.reset()

    @classmethod
    def design(cls, sys, K: np.ndarray, Qn, Rn, dt: float, G=None, Nx=None, Nu=None) -> "DiscreteEstimatorLQR":
        """From a continuous model: exact ZOH plant, noise sampled by ``discrete_noise`` (Qn, Rn the
        continuous intensities, G as in ``kalman_gain``), and the discrete Kalman gain (control.dlqe)
        turned into the current form M = P C^T (C P C^T + Rd)^-1. K is used as given: a continuous LQR
        gain (emulation, fine for dt well below the closed loop's time constants) or one from
        ``lqr_gain(discretise(sys, dt), ...)``; ValueError if it does not stabilise the sampled model."""
        A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        n, m = B.shape
        K = np.atleast_2d(np.asarray(K, dtype=float))
        if K.shape != (m, n):
            raise ValueError(f"K must be {m}x{n}, got shape {K.shape}")
        G = B if G is None else np.asarray(G, dtype=float)
        sysd = discretise(sys, dt)
        Qd, Rd = discrete_noise(A, G, Qn, Rn, dt)
        kal = kalman_gain(sysd, Qd, Rd, G=np.eye(n), output_names=list(sys.output_labels))
        P, Rd = kal.riccati, _weight(Rd, C.shape[0], "Rn", definite=True)
        M = P @ C.T @ np.linalg.inv(C @ P @ C.T + Rd)
        Nx = np.zeros((n, m)) if Nx is None else np.asarray(Nx, dtype=float).reshape(n, -1)
        Nu = np.zeros((m, m)) if Nu is None else np.asarray(Nu, dtype=float).reshape(m, -1)
        reg = cls(np.asarray(sysd.A), np.asarray(sysd.B), C, D, K, M, Nx, Nu, dt)
        radius = np.max(np.abs(np.linalg.eigvals(reg.closed_loop(reg.Ad, reg.Bd, C, D)[0])))
        if radius >= 1:
            raise ValueError(f"K does not stabilise the model sampled at dt = {dt:g} s (spectral radius "
                             f"{radius:.4g}): design K on discretise(sys, dt) with lqr_gain")
        return reg

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Start again from the prior estimate ``x0`` (default zero); the next update skips the time update."""
        self.state = np.zeros(self.Ad.shape[0]) if x0 is None else np.array(x0, dtype=float)
        self._started = False

    def update(self, y, u_applied, r=0.0) -> np.ndarray:
        """One sample: measurement y[k], the input held since the last sample (its operating value, 0,
        before the first) and the reference r[k] -> the input u[k]. The time update is skipped on the
        first call after ``reset``."""
        u_applied = np.atleast_1d(np.asarray(u_applied, dtype=float))
        if self._started:
            self.state = self.Ad @ self.state + self.Bd @ u_applied
        self.state = self.state + self.M @ (np.atleast_1d(y) - self.C @ self.state - self.D @ u_applied)
        self._started = True
        r = np.atleast_1d(r)
        return -self.K @ (self.state - self.Nx @ r) + self.Nu @ r

    def closed_loop(self, Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, D: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Gamma) of this regulator on a discrete plant (Ad, Bd, C, D) without saturation: state
        [x_plant; x_hat], z[k+1] = Phi z[k] + Gamma r. Spectral radius of Phi < 1: stable on that plant."""
        D = np.zeros((C.shape[0], Bd.shape[1])) if D is None else np.asarray(D, dtype=float)
        # u = -K x_hat + E r;  x[k+1] = Ad x + Bd u;  y[k+1] = C x[k+1] + D u
        # x_hat[k+1] = (I - M C_r)(Ad_r x_hat + Bd_r u) + M y[k+1] - M D_r u
        E = self.K @ self.Nx + self.Nu
        IMC = np.eye(len(self.state)) - self.M @ self.C
        gain_u = IMC @ self.Bd + self.M @ (C @ Bd + D - self.D)  # x_hat[k+1] per u[k]
        Phi = np.block([[Ad, -Bd @ self.K], [self.M @ C @ Ad, IMC @ self.Ad - gain_u @ self.K]])
        return Phi, np.vstack([Bd @ E, gain_u @ E])
