"""The cost J(T) of eq. (7) as a polynomial in u = 1 / T^2, and its least over the windows.

``J(T) = T (A0 + A2 u + A4 u^2 + A6 u^3)`` (coefficients (B, 4), see
:meth:`wmm_gym.rpa.clipping.Clipper.polynomial`). Its stationary points solve
``dJ/dT = A0 - A2 u - 3 A4 u^2 - 5 A6 u^3 = 0``: for beta = 0 the one positive root of a
quadratic, eq. (16); for beta > 0 up to three roots of a cubic (eigenvalues of the batched
companion matrix, polished by Newton). J is evaluated at every window's ends and at every
stationary point clipped into every window, and the least is kept: the exact minimum over the
admissible set.
"""

from __future__ import annotations

import numpy as np


def j_of_u(u: np.ndarray, A: np.ndarray) -> np.ndarray:
    """J = T (A0 + A2 u + A4 u^2 + A6 u^3) with T = u^(-1/2); u (B, ...) >= 0, A (B, 4)."""
    A = A.reshape(A.shape[:1] + (1,) * (u.ndim - 1) + (4,))
    a0, a2, a4, a6 = A[..., 0], A[..., 1], A[..., 2], A[..., 3]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s = np.sqrt(u)
        J = a0 / s + s * (a2 + u * (a4 + u * a6))
    J = np.where(u == 0.0, np.where(a0 == 0.0, 0.0, np.inf), J)
    speedy = np.isinf(u)
    if speedy.any():
        grows = (a2 != 0.0) | (a4 != 0.0) | (a6 != 0.0)
        J = np.where(speedy, np.where(grows, np.inf, 0.0), J)
    return np.where(np.isnan(u), np.nan, J)


def stationary_u(A: np.ndarray, cubic: bool) -> np.ndarray:
    """(B, 3) roots u of dJ/dT = A0 - A2 u - 3 A4 u^2 - 5 A6 u^3 (real parts; nan padding).

    For A6 = 0 the one positive root of the quadratic is eq. (16): u = 1 / Tm^2.
    """
    a0, a2, a4, a6 = A.T
    out = np.full((A.shape[0], 3), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(a2 * a2 + 12.0 * a0 * a4)
        out[:, 0] = np.where(a2 >= 0.0, 2.0 * a0 / (a2 + sq), (sq - a2) / (6.0 * a4))  # eq. (16)
    if cubic:
        rows = np.nonzero(a6 > 0.0)[0]
        if rows.size:
            k = 5.0 * a6[rows]
            comp = np.zeros((rows.size, 3, 3))
            comp[:, 0, 0] = -3.0 * a4[rows] / k
            comp[:, 0, 1] = -a2[rows] / k
            comp[:, 0, 2] = a0[rows] / k
            comp[:, 1, 0] = 1.0
            comp[:, 2, 1] = 1.0
            r = np.linalg.eigvals(comp).real
            for _ in range(3):  # Newton polish on the cubic
                h = a0[rows, None] - r * (
                    a2[rows, None] + r * (3.0 * a4[rows, None] + r * k[:, None])
                )
                dh = -(a2[rows, None] + r * (6.0 * a4[rows, None] + 3.0 * r * k[:, None]))
                with np.errstate(divide="ignore", invalid="ignore"):
                    step = np.where(dh != 0.0, h / dh, 0.0)
                r = r - np.where(np.isfinite(step), step, 0.0)
            out[rows] = r
    return out


def optimum(win_u: np.ndarray, A: np.ndarray, cubic: bool) -> tuple[np.ndarray, np.ndarray]:
    """Least J over the u windows (B, K, 2): (u*, J*) (B,), nan where no window."""
    roots = stationary_u(A, cubic)  # (B, 3)
    lo = win_u[..., 0:1]
    hi = win_u[..., 1:2]
    inner = np.clip(roots[:, None, :], lo, hi)  # nan roots stay nan
    cand = np.concatenate([win_u, inner], axis=-1).reshape(win_u.shape[0], -1)
    J = j_of_u(cand, A)
    Jf = np.where(np.isnan(J), np.inf, J)
    k = np.argmin(Jf, axis=1)
    rows = np.arange(cand.shape[0])
    u_best = cand[rows, k]
    J_best = J[rows, k]
    none = np.all(np.isnan(win_u[..., 0]), axis=1)
    return np.where(none, np.nan, u_best), np.where(none, np.nan, J_best)


class CostPolynomial:
    """The coefficients of J(T), eq. (7), for one problem's cost on a fixed grid.

    With ``tau_ref = max(|tau_min|, |tau_max|)`` and ``qdot_ref = max(|v_min|, |v_max|)`` per
    joint, both E and P are polynomials in u times T: ``J(T) = T (A0 + A2 u + A4 u^2 + A6 u^3)``
    with ``A0 = (1 - alpha) + alpha (1 - beta) e0``, ``A2 = alpha (1 - beta) e2 + alpha beta p2``,
    ``A4 = alpha (1 - beta) e4 + alpha beta p4``, ``A6 = alpha beta p6``, where ``e0, e2, e4`` are
    the integrals of eq. (15) and ``p2 = int sum w (nu~ Q~)^2``, ``p4 = 2 int sum w nu~^2 D~ Q~``,
    ``p6 = int sum w (nu~ D~)^2`` (tildes: divided by the joint's reference bound).

    Parameters
    ----------
    wx : (S,) quadrature weights of the samples (trapezoid on the grid, 0 on check samples).
    alpha, beta : cost weights in [0, 1]; w (n,) >= 0 per joint; t_mag, v_mag (n,) the
        reference bounds (finite and > 0 where w > 0, checked by the caller).
    """

    def __init__(self, wx: np.ndarray, alpha: float, beta: float, w: np.ndarray,
                 t_mag: np.ndarray, v_mag: np.ndarray, et_max: float | None = None) -> None:
        self.alpha, self.beta, self.w, self.et_max = alpha, beta, w, et_max
        self.need_E = (alpha > 0.0 and beta < 1.0) or et_max is not None
        self.need_P = alpha > 0.0 and beta > 0.0
        weighted = w > 0.0
        S = wx.size
        with np.errstate(divide="ignore", invalid="ignore"):
            wt = np.where(weighted, w / t_mag**2, 0.0)
            wv = np.where(weighted, 1.0 / v_mag**2, 0.0)
        n = w.size
        self._cE = np.repeat(wx, n) * np.tile(wt, S)  # E/T integrand weights
        self._cP = self._cE * np.tile(wv, S)  # P/T integrand weights (times nu_xi^2)

    def effort(self, D_tau: np.ndarray, Q_tau: np.ndarray) -> np.ndarray:
        """(B, 3) [e0, e2, e4] with E / T = e0 + e2 u + e4 u^2 (the integrals of eq. (15)).

        D_tau, Q_tau (B, S, n) or flattened (B, S * n).
        """
        B = D_tau.shape[0]
        D2, Q2 = D_tau.reshape(B, -1), Q_tau.reshape(B, -1)
        e4 = (D2 * D2) @ self._cE
        e2 = 2.0 * ((D2 * Q2) @ self._cE)
        e0 = (Q2 * Q2) @ self._cE
        return np.stack([e0, e2, e4], axis=1)

    def power(self, nu_xi: np.ndarray, D_tau: np.ndarray, Q_tau: np.ndarray) -> np.ndarray:
        """(B, 3) [p2, p4, p6] with P / T = p2 u + p4 u^2 + p6 u^3."""
        B = D_tau.shape[0]
        V2 = nu_xi.reshape(B, -1)
        M = V2 * D_tau.reshape(B, -1)
        N = V2 * Q_tau.reshape(B, -1)
        p6 = (M * M) @ self._cP
        p4 = 2.0 * ((M * N) @ self._cP)
        p2 = (N * N) @ self._cP
        return np.stack([p2, p4, p6], axis=1)

    def __call__(self, nu_xi: np.ndarray, D_tau: np.ndarray, Q_tau: np.ndarray,
                 E: np.ndarray | None = None) -> np.ndarray:
        """(B, 4) [A0, A2, A4, A6] with J(T) = T (A0 + A2 u + A4 u^2 + A6 u^3), u = 1 / T^2."""
        B = D_tau.shape[0]
        a, b = self.alpha, self.beta
        A = np.zeros((B, 4))
        A[:, 0] = 1.0 - a
        if a > 0.0 and b < 1.0:
            E = self.effort(D_tau, Q_tau) if E is None else E
            A[:, :3] += a * (1.0 - b) * E
        if self.need_P:
            A[:, 1:] += a * b * self.power(nu_xi, D_tau, Q_tau)
        return A
