"""Largest normalised excess of the time-scaling bounds as functions of u (the grading's parts).

The excess of a bound at u is how far it is broken, divided by its reference bound (negative:
the slack, so that minus the largest excess is the margin). For the grading search
(:mod:`wmm_gym.rpa.grading`) each kind's largest excess over its samples and joints is built as a
callable ``f(u (R, m)) -> (R, m)`` on R rows, with pruning helpers that drop the terms (torque
lines, stability samples) that cannot be the largest on a range of u. Inputs are trusted.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wmm_gym.rpa.windows import ratio_interval

ExcessFn = Callable[[np.ndarray], np.ndarray]
"""f(u (R, m)) -> (R, m): a largest excess as a function of u."""
Terms = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Three arrays of one shape: stability terms (H0, H2, H4) or torque lines (Dn, Qh, Ql)."""

_SHORT = 8  # up to this many terms, excess functions loop over them


def joint_excess(
    x: np.ndarray,
    cmax: np.ndarray,
    cmin: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    ref: np.ndarray,
) -> np.ndarray:
    """(R, m) largest excess max((cmax x - hi) / ref, (lo - cmin x) / ref) over the joints, at
    x (R, m), from the per-joint extremes cmax, cmin (R, n) of the coefficient (a loop over the
    few joints keeps the arrays' last axis long: broadcasting over a short one is slow)."""
    out: np.ndarray | None = None
    for i in range(cmax.shape[1]):
        e = np.maximum(cmax[:, i, None] * x - hi[i], lo[i] - cmin[:, i, None] * x) / ref[i]
        out = e if out is None else np.maximum(out, e)
    if out is None:
        raise ValueError("joint_excess: no joints (cmax has no columns)")
    return out


def stability_fn(H0: np.ndarray, H2: np.ndarray, H4: np.ndarray) -> ExcessFn:
    """f(u (R, m)) -> (R, m) largest stability excess -(H0 + H2 u + H4 u^2) over (R, S)
    (padding: H0 = inf)."""

    def few(h0: np.ndarray, h2: np.ndarray, h4: np.ndarray, u: np.ndarray) -> np.ndarray:
        out: np.ndarray | None = None  # a loop over the few samples (see joint_excess)
        for k in range(h0.shape[1]):
            p = h0[:, k, None] + u * (h2[:, k, None] + u * h4[:, k, None])
            out = p if out is None else np.minimum(out, p)
        if out is None:
            raise ValueError("stability_fn: no samples (H0 has no columns)")
        return -out

    def many(h0: np.ndarray, h2: np.ndarray, h4: np.ndarray, u: np.ndarray) -> np.ndarray:
        uu = u[..., None]
        return np.asarray(
            -(h0[:, None, :] + uu * (h2[:, None, :] + uu * h4[:, None, :])).min(axis=-1)
        )

    return by_count(few, many, np.isfinite(H0), H0, H2, H4)


def by_count(
    few: Callable[..., np.ndarray],
    many: Callable[..., np.ndarray],
    real: np.ndarray,
    *arrays: np.ndarray,
) -> ExcessFn:
    """f(u (R, m)) -> (R, m): few(*arrays, u) on the rows with at most _SHORT real columns
    (left-justified; only those columns), many(*arrays, u) on the others."""
    K = real.shape[1]
    if K <= _SHORT:
        return lambda u: few(*arrays, u)
    small = real.sum(axis=1) <= _SHORT
    if small.all():
        cut = [x[:, :_SHORT] for x in arrays]
        return lambda u: few(*cut, u)
    if not small.any():
        return lambda u: many(*arrays, u)
    i_few, i_many = np.nonzero(small)[0], np.nonzero(~small)[0]
    a_few = [x[i_few, :_SHORT] for x in arrays]
    a_many = [x[i_many] for x in arrays]

    def fun(u: np.ndarray) -> np.ndarray:
        out = np.empty(u.shape)
        out[i_few] = few(*a_few, u[i_few])
        out[i_many] = many(*a_many, u[i_many])
        return out

    return fun


def prune_quadratics(
    H0: np.ndarray, H2: np.ndarray, H4: np.ndarray, a: np.ndarray, b: np.ndarray
) -> Terms:
    """The samples (R, S') whose excess -(H0 + H2 u + H4 u^2) can be the largest somewhere in
    [a, b] (R,), as in :func:`prune_lines` (the extremes of a quadratic on an interval are at
    its ends or at its vertex); padded with samples that never are (H0 = inf)."""
    A, Bb = a[:, None], b[:, None]
    fa = -(H0 + A * (H2 + A * H4))
    fb = -(H0 + Bb * (H2 + Bb * H4))
    with np.errstate(divide="ignore", invalid="ignore"):
        v = -H2 / (2.0 * H4)
        inside = (v > A) & (v < Bb)
        fv = np.where(inside, -(H0 + v * (H2 + v * H4)), fa)
    lo = np.minimum(np.minimum(fa, fb), fv)
    hi = np.maximum(np.maximum(fa, fb), fv)
    LB = np.maximum(lo.max(axis=1, keepdims=True), 0.0)
    keep = hi >= LB
    h0, h2, h4 = gather(keep, (H0, np.inf), (H2, 0.0), (H4, 0.0))
    return h0, h2, h4


def gather(keep: np.ndarray, *arrays: tuple[np.ndarray, float]) -> list[np.ndarray]:
    """Left-justify the kept columns of each (array, pad value) (R, M) -> (R, K), K >= 1."""
    R = keep.shape[0]
    K = max(int(keep.sum(axis=1).max(initial=0)), 1)
    rows, cols = np.nonzero(keep)
    rank = np.cumsum(keep, axis=1)[rows, cols] - 1
    out = []
    for arr, pad in arrays:
        o = np.full((R, K), pad)
        o[rows, rank] = arr[rows, cols]
        out.append(o)
    return out


def torque_fn(Dn: np.ndarray, Qh: np.ndarray, Ql: np.ndarray) -> ExcessFn:
    """f(u (R, m)) -> (R, m) largest torque excess over the lines (R, K) (padding: -inf)."""

    def few(dn: np.ndarray, qh: np.ndarray, ql: np.ndarray, u: np.ndarray) -> np.ndarray:
        out: np.ndarray | None = None  # a loop over the few lines (see joint_excess)
        for k in range(dn.shape[1]):
            t = dn[:, k, None] * u
            e = np.maximum(t + qh[:, k, None], ql[:, k, None] - t)
            out = e if out is None else np.maximum(out, e)
        if out is None:
            raise ValueError("torque_fn: no torque lines (Dn has no columns)")
        return out

    def many(dn: np.ndarray, qh: np.ndarray, ql: np.ndarray, u: np.ndarray) -> np.ndarray:
        t = dn[:, None, :] * u[:, :, None]
        return np.asarray(np.maximum(t + qh[:, None, :], ql[:, None, :] - t).max(axis=2))

    return by_count(few, many, np.isfinite(Qh) | np.isfinite(Ql), Dn, Qh, Ql)


def torque_at(Dn: np.ndarray, Qh: np.ndarray, Ql: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(R,) largest torque excess over the lines (R, M) at u (R,) (in-place (R, M) passes)."""
    t = np.multiply(Dn, u[:, None])
    e = np.add(t, Qh)
    np.subtract(Ql, t, out=t)
    np.maximum(e, t, out=e)
    return np.asarray(e.max(axis=1))


def lines_min(
    Dn: np.ndarray,
    Qh: np.ndarray,
    Ql: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    iters: int = 30,
) -> np.ndarray:
    """(R,) least on [a, b] (R,) of the largest excess over the torque lines (R, K): the
    function is convex and piecewise linear in u, so bisection on the sign of its slope brackets
    the least, and the crossing of the lines active at the bracket's ends gives it."""
    r = np.arange(Dn.shape[0])
    S2 = np.concatenate([Dn, -Dn], axis=1)  # slopes and intercepts of all lines
    B2 = np.concatenate([Qh, Ql], axis=1)
    for _ in range(iters):
        m = 0.5 * (a + b)
        slope = S2[r, np.argmax(S2 * m[:, None] + B2, axis=1)]
        a = np.where(slope <= 0.0, m, a)
        b = np.where(slope >= 0.0, m, b)
    ka = np.argmax(S2 * a[:, None] + B2, axis=1)
    kb = np.argmax(S2 * b[:, None] + B2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (B2[r, ka] - B2[r, kb]) / (S2[r, kb] - S2[r, ka])
    x = np.where(np.isfinite(x), np.clip(x, a, b), a)
    pts = np.stack([a, b, x], axis=1)
    return np.asarray(np.maximum(torque_fn(Dn, Qh, Ql)(pts).min(axis=1), 0.0))


def torque_range(
    Dn: np.ndarray,
    Qh: np.ndarray,
    Ql: np.ndarray,
    v0: np.ndarray,
    u0: np.ndarray,
    cap: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) (R,): the u in [0, cap] where the torque excess over the lines (R, M) is <= v0
    (R,) (an interval), widened to hold u0 (where v0 is attained)."""
    a, b = ratio_interval(Ql - v0[:, None], v0[:, None] - Qh, None, Dn)
    return np.minimum(np.maximum(a, 0.0), u0), np.maximum(np.minimum(b, cap), u0)


def prune_lines(
    Dn: np.ndarray, Qh: np.ndarray, Ql: np.ndarray, ua: np.ndarray, ub: np.ndarray
) -> Terms:
    """The torque lines (R, K') that can be the largest excess somewhere in [ua, ub] (R,).

    A line whose largest value on the range is below LB, the largest over all lines of their
    least value there (and below 0), never is; the others are kept, padded with -inf lines.
    """
    ta, tb = Dn * ua[:, None], Dn * ub[:, None]  # the slope term at both ends (0 <= ua <= ub)
    mn = np.minimum(ta, tb)
    mx = np.maximum(ta, tb, out=ta)
    least = np.maximum(Qh + mn, Ql - mx)  # each line's least on the range, per column
    LB = np.maximum(least.max(axis=1, keepdims=True), 0.0)
    np.add(Qh, mx, out=least)
    np.subtract(Ql, mn, out=mn)
    keep = np.maximum(least, mn, out=least) >= LB  # each column's largest vs LB
    dn, qh, ql = gather(keep, (Dn, 0.0), (Qh, -np.inf), (Ql, -np.inf))
    return dn, qh, ql
