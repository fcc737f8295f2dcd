"""Clamped uniform B-splines: knots, Greville abscissae, a batched evaluator with a fixed basis."""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import BSpline, PPoly


def clamped_uniform_knots(n_ctrl: int, order: int) -> np.ndarray:
    """Knot vector (n_ctrl + order,) of a clamped B-spline on [0, 1] with uniform interior knots."""
    inner = np.linspace(0.0, 1.0, n_ctrl - order + 2)[1:-1]
    return np.concatenate([np.zeros(order), inner, np.ones(order)])


def greville(knots: np.ndarray, order: int) -> np.ndarray:
    """Greville abscissae (n_ctrl,): where each control point sits under linear precision."""
    deg = order - 1
    n_ctrl = len(knots) - order
    return np.array([knots[i + 1 : i + 1 + deg].mean() for i in range(n_ctrl)])


def platform_greville(np_: int, order: int) -> np.ndarray:
    """(np_ + 4,) Greville abscissae of the platform spline (order capped at np_ + 4).

    Control points placed at these fractions of a straight line's length give that line with a
    uniform parametrisation (linear precision): the corridor puts its node centres there and
    P_1, P_{n-1} at the first and last interior ones.
    """
    k = min(order, np_ + 4)
    return greville(clamped_uniform_knots(np_ + 4, k), k)


class UniformBSpline:
    """A clamped uniform B-spline basis evaluated for many control polygons at many parameters.

    The knots are fixed, so each span's polynomial coefficients are a fixed linear map of the
    control points (taken from ``scipy.interpolate.PPoly.from_spline``): evaluation is one
    matrix product, one gather of the span of each parameter and a Horner scheme.

    Parameters
    ----------
    n_ctrl : number of control points.
    order : B-spline order (degree + 1), 2 <= order <= n_ctrl.
    n_der : highest derivative returned by :meth:`evaluate`.
    """

    def __init__(self, n_ctrl: int, order: int, n_der: int):
        if not 2 <= order <= n_ctrl:
            raise ValueError(
                f"B-spline order is {order}; expected 2 <= order <= {n_ctrl} (controls)"
            )
        self.n_ctrl, self.order, self.n_der = n_ctrl, order, n_der
        self.knots = clamped_uniform_knots(n_ctrl, order)
        self.greville = greville(self.knots, order)
        self.n_spans = n_ctrl - order + 1
        deg = order - 1
        # M[j, p, m, i]: coefficient of r^p in the m-th derivative of basis i on span j,
        # r = u - j / n_spans (powers outermost, so Horner's steps read contiguous blocks)
        M = np.zeros((self.n_spans, order, n_der + 1, n_ctrl))
        for i in range(n_ctrl):
            c = np.zeros(n_ctrl)
            c[i] = 1.0
            pp = PPoly.from_spline(BSpline(self.knots, c, deg))
            base = pp.c[::-1, deg : deg + self.n_spans].T  # (n_spans, order), ascending powers
            for m in range(min(n_der, deg) + 1):
                for p in range(order - m):
                    M[:, p, m, i] = base[:, p + m] * math.perm(p + m, m)
        self._M = M.reshape(-1, n_ctrl)

    def derivatives(self, ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Values and derivatives of the splines with control points ``ctrl`` at parameters ``u``.

        Parameters
        ----------
        ctrl : (B, n_ctrl, D) control points of B splines in D dimensions.
        u : (B, S) parameters in [0, 1] (clipped).

        Returns
        -------
        (n_der + 1, D, B, S): ``[m, d]`` is the m-th derivative of coordinate d with respect to u
        (samples innermost, so each ``[m, d]`` block is contiguous).
        """
        B, S = u.shape
        D = ctrl.shape[-1]
        F = (self.n_der + 1) * D
        coef = (self._M @ ctrl).reshape(B * self.n_spans, self.order, F)
        coef = np.ascontiguousarray(coef.transpose(1, 2, 0))  # (order, F, B J)
        scaled = np.clip(u, 0.0, 1.0).ravel() * self.n_spans
        span = np.minimum(scaled.astype(np.intp), self.n_spans - 1)
        r = (scaled - span) / self.n_spans
        span += np.repeat(np.arange(B) * self.n_spans, S)
        G = np.take(coef, span, axis=2)  # (order, F, B S)
        out = G[-1] * r
        for p in range(self.order - 2, 0, -1):
            out += G[p]
            out *= r
        out += G[0]
        return np.asarray(out).reshape(self.n_der + 1, D, B, S)
