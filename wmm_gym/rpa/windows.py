"""Admissible sets in u = 1 / T^2: intervals and windows of the time-scaling bounds (section 5.5).

Every bound of section 4.1 becomes, under uniform time scaling, a condition on u alone per
sample: linear in ``s = sqrt(u)`` (velocity) or in u (acceleration, torque), quadratic in u
(E/T, stability). These functions turn the coefficient arrays of a batch into u intervals
(one per row) or unions of windows (stability, eq. (21)), and u windows into T windows. Inputs
are trusted (shapes and finiteness are checked where the arrays enter, see
:class:`wmm_gym.rpa.clipping.Clipper`); all work on (B, ...) rows at once.
"""

from __future__ import annotations

import numpy as np


def ratio_interval(
    lo: np.ndarray, hi: np.ndarray, Q: np.ndarray | None, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval of x with lo <= c x + Q <= hi for every column: raw (B,) ends (low, high).

    lo, hi (M,) bounds (lo <= hi), Q (B, M) offsets or None (zero), c (B, M) coefficients. Empty
    when low > high; not yet intersected with x >= 0. (In-place passes: large temporaries are
    costly.)
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        if Q is None:
            rl = np.divide(lo, c)
            rh = np.divide(hi, c)
        else:
            rl = np.subtract(lo, Q)
            rh = np.subtract(hi, Q)
            rl /= c
            rh /= c
    low = np.fmin(rl, rh)  # c > 0: rl <= rh; c < 0: rh <= rl; c = 0: (-inf, inf) or empty
    high = np.fmax(rl, rh, out=rl)
    zero = c == 0.0
    if zero.any():  # 0/0 at an exactly active bound: decide explicitly
        q = 0.0 if Q is None else Q[zero]
        nl = np.broadcast_to(lo, c.shape)[zero] - q
        nh = np.broadcast_to(hi, c.shape)[zero] - q
        ok = (nl <= 0.0) & (nh >= 0.0)
        low[zero] = np.where(ok, -np.inf, np.inf)
        high[zero] = np.where(ok, np.inf, -np.inf)
    return low.max(axis=1), high.min(axis=1)


def rest_interval(
    cmax: np.ndarray, cmin: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval of x >= 0 with lo <= c x <= hi for bounds lo <= 0 <= hi constant per joint, from
    the per-joint extremes cmax, cmin (B, n) of c over the samples: bounded above only."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(cmax > 0.0, hi / cmax, np.inf)
        dn = np.where(cmin < 0.0, lo / cmin, np.inf)
    xh = np.minimum(up, dn).min(axis=1)
    return np.zeros_like(xh), xh


def extremes(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint max and min over the samples of a (B, S, n): two (B, n)."""
    t = np.ascontiguousarray(a.transpose(0, 2, 1))  # reductions over a middle axis are slow
    return t.max(axis=-1), t.min(axis=-1)


def clean(xl: np.ndarray, xh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intersect [xl, xh] with x >= 0; nan ends where empty (only x = 0, i.e. T = inf, is empty)."""
    xl = np.maximum(xl, 0.0)
    ok = (xl <= xh) & (xh > 0.0)
    return np.where(ok, xl, np.nan), np.where(ok, xh, np.nan)


def quadratic_sets(
    a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """{u >= 0 : a u^2 + b u + c >= 0} per element as [floor, cap] minus the open band (lo, hi).

    Returns (floor, cap, band_lo, band_hi) of a's shape: floor = inf or cap < floor when empty;
    band ends nan when there is no band (a band needs a > 0 and two positive roots), or both
    None when no element has one.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = b * b - 4.0 * a * c
        q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))  # stable roots
        ra = q / a
        rb = c / q
        r1 = np.fmin(ra, rb)
        r2 = np.fmax(ra, rb)
    neg = a < 0.0
    real = disc >= 0.0
    if neg.all():  # the usual case (no vertical inertial force): [r1, r2] or empty
        if real.all():
            return r1, r2, None, None
        return np.where(real, r1, np.inf), np.where(real, r2, -np.inf), None, None
    pos = a > 0.0
    # a < 0: [r1, r2] if real, else empty
    floor = np.where(neg, np.where(real, r1, np.inf), 0.0)
    cap = np.where(neg, np.where(real, r2, -np.inf), np.inf)
    # a > 0: (-inf, r1] U [r2, inf) when disc > 0: a floor if r1 <= 0, else a band
    two = pos & (disc > 0.0)
    band = two & (r1 > 0.0)
    floor = np.where(two & ~band, r2, floor)
    band_lo = np.where(band, r1, np.nan)
    band_hi = np.where(band, r2, np.nan)
    # a == 0: linear
    flat = ~(neg | pos)
    if flat.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            lin = -c / b
        floor = np.where(flat & (b > 0.0), lin, floor)
        cap = np.where(flat & (b < 0.0), lin, cap)
        floor = np.where(flat & (b == 0.0) & (c < 0.0), np.inf, floor)
    if not band.any():
        return floor, cap, None, None
    return floor, cap, band_lo, band_hi


def stability_windows(
    floor: np.ndarray, cap: np.ndarray, band_lo: np.ndarray | None, band_hi: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Admissible u windows (B, K, 2) of all samples together, eq. (21), and the (B,) interval
    [floor, cap] (nan when empty) before the bands are taken out."""
    fl, cp = clean(floor.max(axis=1), cap.min(axis=1))
    if band_lo is None:
        return np.stack([fl, cp], -1)[:, None, :], np.stack([fl, cp], -1)
    if band_hi is None:
        raise ValueError("stability_windows: band_lo given without band_hi")
    has = ~np.isnan(band_lo)
    bands = compact(band_lo, band_hi, has)  # (B, Kb, 2)
    free = gaps(bands[..., 0], bands[..., 1])
    lo = np.maximum(free[..., 0], fl[:, None])
    hi = np.minimum(free[..., 1], cp[:, None])
    return compact(lo, hi, (lo <= hi) & (hi > 0.0)), np.stack([fl, cp], -1)


def gaps(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Closed windows of u >= 0 outside the union of the open intervals (lo, hi) per row.

    lo, hi (B, m), nan for absent intervals. Returns (B, K, 2) nan-padded windows sorted by u,
    K >= 1; windows reduced to u = 0 (T = inf) are dropped.
    """
    B, m = lo.shape
    lo = np.maximum(lo, 0.0)
    valid = hi > lo
    pos = np.concatenate([np.where(valid, hi, np.inf), np.where(valid, lo, np.inf)], axis=1)
    weight = np.concatenate([-valid.astype(np.int32), valid.astype(np.int32)], axis=1)
    order = np.argsort(pos, axis=1, kind="stable")  # ends before starts at ties: closed windows
    ps = np.take_along_axis(pos, order, axis=1)
    count = np.cumsum(np.take_along_axis(weight, order, axis=1), axis=1)
    starts = np.concatenate([np.zeros((B, 1)), ps], axis=1)
    ends = np.concatenate([ps, np.full((B, 1), np.inf)], axis=1)
    before = np.concatenate([np.zeros((B, 1), dtype=count.dtype), count], axis=1)
    win = (before == 0) & (ends > 0.0) & (starts < np.inf)
    return compact(starts, ends, win)


def compact(lo: np.ndarray, hi: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(B, K, 2) of the kept (lo, hi) pairs of each row, in their order, nan-padded, K >= 1."""
    B = lo.shape[0]
    n_keep = keep.sum(axis=1)
    K = max(int(n_keep.max(initial=0)), 1)
    out = np.full((B, K, 2), np.nan)
    rows, cols = np.nonzero(keep)
    rank = np.cumsum(keep, axis=1)[rows, cols] - 1
    out[rows, rank, 0] = lo[rows, cols]
    out[rows, rank, 1] = hi[rows, cols]
    return out


def T_windows(win_u: np.ndarray) -> np.ndarray:
    """u windows (B, K, 2) -> T = u^(-1/2) windows (B, K, 2) sorted by T, nan padding last."""
    with np.errstate(divide="ignore"):
        T = np.stack([1.0 / np.sqrt(win_u[..., 1]), 1.0 / np.sqrt(win_u[..., 0])], axis=-1)
    order = np.argsort(T[..., 0], axis=1)  # nan sorts last
    return np.take_along_axis(T, order[..., None], axis=1)


def interval_T(ul: np.ndarray, uh: np.ndarray) -> np.ndarray:
    """(B, 1, 2) T window of the u interval [ul, uh] (nan when empty)."""
    return T_windows(np.stack([ul, uh], axis=-1)[:, None, :])
