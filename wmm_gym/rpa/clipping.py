"""The clipping process (section 5.5): admissible travel times and the optimal one per candidate.

Under uniform time scaling q(t) = Q(t / T) every bound of section 4.1 becomes a condition on the
travel time T alone. With ``u = 1 / T^2`` (and ``s = 1 / T = sqrt(u)``) they are, per sample of
the xi grid and per actuated joint (tau order: right wheel, left wheel, arm joints):

- velocity, eq. (18a): ``v_min <= nu_xi s <= v_max`` (linear in s, one interval);
- acceleration, eq. (18b): ``a_min <= nu_xixi u <= a_max`` (linear in u, one interval);
- torque, eqs. (14), (18c): ``tau_min <= D_tau u + Q_tau <= tau_max`` (linear in u, one interval,
  possibly empty or bounded above in T when gravity and inertia interact);
- E/T tolerance (Problem 3's variant): ``E/T = e0 + e2 u + e4 u^2 <= et_max`` with ``e4 >= 0``
  (one interval in u);
- stability, eqs. (20), (21): ``H0 + H2 u + H4 u^2 >= 0`` per sample, a union of at most two
  intervals of u; intersected over the samples, a union of k windows.

All intervals are intersected in u (``u > 0``; ``u -> 0`` is ``T -> inf``): one interval for the
kinodynamic and E/T bounds. For stability, each sample's admissible set is ``[floor, cap]``
minus at most one open band (a band needs H4 > 0 and two positive roots: ``[0, r1] U [r2,
inf)``); the floors and caps of all samples reduce to one interval, and the bands (none when the
vertical force has no inertial part, as for planar robots) are taken out by a sweep over their
sorted ends (one ``argsort`` and one ``cumsum`` per candidate row, O(S log S)), which leaves the
k windows of eq. (21). The windows are exact up to floating point (closed, isolated admissible
points included).

Cost, eq. (7): with ``tau_ref = max(|tau_min|, |tau_max|)`` and ``qdot_ref = max(|v_min|,
|v_max|)`` per joint, both E and P are polynomials in u times T:

``J(T) = T (A0 + A2 u + A4 u^2 + A6 u^3)``, with
``A0 = (1 - alpha) + alpha (1 - beta) e0``, ``A2 = alpha (1 - beta) e2 + alpha beta p2``,
``A4 = alpha (1 - beta) e4 + alpha beta p4``, ``A6 = alpha beta p6``,

where ``e0, e2, e4`` are the integrals of eq. (15) (``C0 = A0, C2 = A2, C4 = A4`` when beta = 0)
and ``p2 = int sum w (nu~ Q~)^2``, ``p4 = 2 int sum w nu~^2 D~ Q~``, ``p6 = int sum w (nu~ D~)^2``
(tildes: divided by the joint's reference bound). Its stationary points solve
``dJ/dT = A0 - A2 u - 3 A4 u^2 - 5 A6 u^3 = 0``. For beta = 0 this is a quadratic with exactly one
positive root, eq. (16) (the product of its roots is ``-A0 / (3 A4) < 0`` whatever the sign of
C2), and J decreases before it and increases after it, so the optimum over the windows is Tm if
admissible, else the window end nearest to it on either side (the paper's argument, which holds
for C2 < 0 too). For beta > 0 the cubic may have up to three positive roots (A4 may be negative),
so the roots are computed for every candidate (eigenvalues of the batched companion matrix, a few
microseconds per candidate, no scalar minimiser). In both cases J is evaluated at every window's
ends and at every stationary point clipped into every window, and the least is kept: this is
the exact minimum over the admissible set. Minimum time (alpha = 0) reduces to the smallest
admissible T.

Grading of infeasible candidates: every bound has a normalised excess at u (0 when satisfied):
``max(v - v_max, v_min - v) / qdot_ref`` (and alike for accelerations and torques, with each
joint's reference bound), ``max(-(H0 + H2 u + H4 u^2)) / H_scale`` for stability (H_scale, e.g.
``a^2 b^2 (M g)^2`` so that this reads as ``-Phi`` for a planar robot; by default the
candidate's largest ``|H0|``) and ``(E/T - et_max) / et_max``. A kind's ``violation`` is the
least over u >= 0 (T -> inf included) of its largest excess, 0 when it admits some T alone; the
total ``violation`` is the least over u >= 0 of the largest excess of all kinds, 0 exactly when
the candidate is feasible (a positive floor stands in when only the limit T -> inf is
admissible). It is computed for the infeasible rows only (see :func:`_least_excess`): a first
level v0, then the set where every excess is <= v0, which holds the least (an interval for the
velocity, acceleration, torque and E/T bounds, cut to the hull of the relaxed stability
windows); there, only the torque lines and stability samples that can be the largest excess are
kept (an exact pruning), the excess is scanned on a log grid plus every window end, and the best
cells are zoomed into with uniform grids, to about 1e-7 of a cell (two starts where stability
binds, as its excess is not quasi-convex in u; the largest excess of the other kinds is, so one
start finds its least). The margins (minus the excess: negative when violated) are reported at
the optimal T of feasible rows and at the least-violating T (``T_eval``) of infeasible ones.

Cost (B = 256, S = 100, n = 4, one core): about 3 ms per feasible batch without stability and
4 ms with it (measured on a quiet machine); beta > 0 adds up to about 15 us per candidate; the
grading search of infeasible rows adds 0.1 to 0.25 ms per row on a loaded machine (where numpy
runs 3 to 5 times slower than on a quiet one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wmm_gym.tasks.problem import Cost, Limits

KINDS = ("velocity", "acceleration", "torque", "stability", "et")

_GRID = 17  # log-spaced grid points of the violation search
_DENSE = 33  # points of each zoom level of the violation search
_ZOOM_LEVELS = 6  # zoom levels (each divides the range by 16)
_SHORT = 8  # up to this many terms, excess functions loop over them


@dataclass(frozen=True)
class BoundReport:
    """What one kind of bound says about a batch of candidates.

    Attributes
    ----------
    windows : (B, K, 2) travel-time windows (s) admitted by this kind alone, sorted, nan-padded,
        an upper end may be inf; K = 1 for every kind but stability. All-nan rows: none.
    violation : (B,) >= 0, least over T of this kind's largest normalised excess; 0 when this kind
        alone admits some T.
    margin : (B,) least normalised slack of this kind's bounds at ``ClipResult.T_eval``
        (negative when violated, inf when the kind is off or has no finite bound).
    """

    windows: np.ndarray
    violation: np.ndarray
    margin: np.ndarray

    @property
    def T_lower(self) -> np.ndarray:
        """(B,) smallest travel time this kind admits (s), nan when none."""
        return self.windows[:, 0, 0]

    @property
    def T_upper(self) -> np.ndarray:
        """(B,) largest travel time this kind admits (s, may be inf), nan when none."""
        hi = self.windows[:, :, 1]
        out = np.full(hi.shape[0], np.nan)
        ok = ~np.all(np.isnan(hi), axis=1)
        out[ok] = np.nanmax(hi[ok], axis=1)
        return out


@dataclass(frozen=True)
class ClipResult:
    """Outcome of the clipping process for a batch of B candidates.

    Attributes
    ----------
    T : (B,) optimal travel time (s), nan where the admissible set is empty.
    J : (B,) cost eq. (7) at T (s), nan where the admissible set is empty.
    feasible : (B,) bool, the admissible set is not empty.
    windows : (B, K, 2) admissible travel-time windows (s), sorted, nan-padded (K >= 1), closed
        (an upper end may be inf, meaning T -> inf).
    violation : (B,) >= 0, 0 exactly where feasible; else the least over T of the largest
        normalised excess of all bounds (see the module docstring).
    T_eval : (B,) travel time at which the margins are given: T where feasible, the least-violating
        T elsewhere (inf when that is the limit T -> inf).
    velocity, acceleration, torque, stability, et : :class:`BoundReport` per kind of bound.
    """

    T: np.ndarray
    J: np.ndarray
    feasible: np.ndarray
    windows: np.ndarray
    violation: np.ndarray
    T_eval: np.ndarray
    velocity: BoundReport
    acceleration: BoundReport
    torque: BoundReport
    stability: BoundReport
    et: BoundReport

    def bound(self, kind: str) -> BoundReport:
        """The :class:`BoundReport` of ``kind`` (one of :data:`KINDS`)."""
        if kind not in KINDS:
            raise ValueError(f"unknown bound kind {kind!r}; expected one of {KINDS}")
        return getattr(self, kind)

    @property
    def violations(self) -> dict[str, np.ndarray]:
        """{kind: (B,) violation} for every kind of :data:`KINDS`."""
        return {k: getattr(self, k).violation for k in KINDS}

    @property
    def margins(self) -> dict[str, np.ndarray]:
        """{kind: (B,) margin at T_eval} for every kind of :data:`KINDS`."""
        return {k: getattr(self, k).margin for k in KINDS}


# ---------------------------------------------------------------------------------------------
# Validation


def _vector(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one per actuated joint), got {a.shape}")
    if np.isnan(a).any():
        raise ValueError(f"{name} contains NaN: {a}")
    return a


def _bound_pair(name: str, lo, hi, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked (lo, hi, ref) of one kind: ref = max(|lo|, |hi|) over finite ends, else 1."""
    lo = _vector(f"limits.{name}_min", lo, n)
    hi = _vector(f"limits.{name}_max", hi, n)
    bad = lo > hi
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"limits.{name}_min[{i}] = {lo[i]} exceeds limits.{name}_max[{i}] = {hi[i]}"
        )
    mag = np.maximum(
        np.where(np.isfinite(lo), np.abs(lo), 0.0), np.where(np.isfinite(hi), np.abs(hi), 0.0)
    )
    ref = np.where(mag > 0.0, mag, 1.0)
    return lo, hi, ref


def _grid(xi) -> np.ndarray:
    xi = np.asarray(xi, dtype=float)
    if xi.ndim != 1 or xi.size < 2:
        raise ValueError(f"xi must have shape (S,) with S >= 2, got {xi.shape}")
    if not np.isfinite(xi).all():
        raise ValueError("xi contains NaN or inf; expected a finite grid on [0, 1]")
    if np.any(np.diff(xi) <= 0.0):
        raise ValueError("xi must be strictly increasing")
    if abs(xi[0]) > 1e-9 or abs(xi[-1] - 1.0) > 1e-9:
        raise ValueError(f"xi must run from 0 to 1, got [{xi[0]}, {xi[-1]}]")
    return xi


def _trapezoid_weights(xi: np.ndarray) -> np.ndarray:
    """(S,) weights of the trapezoid rule on the grid xi."""
    d = np.diff(xi)
    w = np.zeros(xi.size)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def _batch(name: str, value, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {what} = {shape}, got {a.shape}")
    if not np.isfinite(a.sum()):  # one fast pass; the exact test only when it fails
        bad = ~np.isfinite(a)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"{name} contains NaN or inf at index {idx}; expected finite values of shape "
                f"{what} = {shape}"
            )
    return a


# ---------------------------------------------------------------------------------------------
# Intervals and windows in u


def _ratio_interval(lo, hi, Q: np.ndarray | None, c: np.ndarray):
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


def _rest_interval(cmax: np.ndarray, cmin: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Interval of x >= 0 with lo <= c x <= hi for bounds lo <= 0 <= hi constant per joint, from
    the per-joint extremes cmax, cmin (B, n) of c over the samples: bounded above only."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(cmax > 0.0, hi / cmax, np.inf)
        dn = np.where(cmin < 0.0, lo / cmin, np.inf)
    xh = np.minimum(up, dn).min(axis=1)
    return np.zeros_like(xh), xh


def _extremes(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint max and min over the samples of a (B, S, n): two (B, n)."""
    t = np.ascontiguousarray(a.transpose(0, 2, 1))  # reductions over a middle axis are slow
    return t.max(axis=-1), t.min(axis=-1)


def _clean(xl: np.ndarray, xh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intersect [xl, xh] with x >= 0; nan ends where empty (only x = 0, i.e. T = inf, is empty)."""
    xl = np.maximum(xl, 0.0)
    ok = (xl <= xh) & (xh > 0.0)
    return np.where(ok, xl, np.nan), np.where(ok, xh, np.nan)


def _quadratic_sets(a: np.ndarray, b: np.ndarray, c: np.ndarray):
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


def _stability_windows(floor, cap, band_lo, band_hi) -> tuple[np.ndarray, np.ndarray]:
    """Admissible u windows (B, K, 2) of all samples together, eq. (21), and the (B,) interval
    [floor, cap] (nan when empty) before the bands are taken out."""
    fl, cp = _clean(floor.max(axis=1), cap.min(axis=1))
    if band_lo is None:
        return np.stack([fl, cp], -1)[:, None, :], np.stack([fl, cp], -1)
    has = ~np.isnan(band_lo)
    bands = _compact(band_lo, band_hi, has)  # (B, Kb, 2)
    gaps = _gaps(bands[..., 0], bands[..., 1])
    lo = np.maximum(gaps[..., 0], fl[:, None])
    hi = np.minimum(gaps[..., 1], cp[:, None])
    return _compact(lo, hi, (lo <= hi) & (hi > 0.0)), np.stack([fl, cp], -1)


def _gaps(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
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
    return _compact(starts, ends, win)


def _compact(lo: np.ndarray, hi: np.ndarray, keep: np.ndarray) -> np.ndarray:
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


def _T_windows(win_u: np.ndarray) -> np.ndarray:
    """u windows (B, K, 2) -> T = u^(-1/2) windows (B, K, 2) sorted by T, nan padding last."""
    with np.errstate(divide="ignore"):
        T = np.stack([1.0 / np.sqrt(win_u[..., 1]), 1.0 / np.sqrt(win_u[..., 0])], axis=-1)
    order = np.argsort(T[..., 0], axis=1)  # nan sorts last
    return np.take_along_axis(T, order[..., None], axis=1)


def _interval_T(ul: np.ndarray, uh: np.ndarray) -> np.ndarray:
    """(B, 1, 2) T window of the u interval [ul, uh] (nan when empty)."""
    return _T_windows(np.stack([ul, uh], axis=-1)[:, None, :])


# ---------------------------------------------------------------------------------------------
# Cost


def _j_of_u(u: np.ndarray, A: np.ndarray) -> np.ndarray:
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


def _stationary_u(A: np.ndarray, cubic: bool) -> np.ndarray:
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


def _optimum(win_u: np.ndarray, A: np.ndarray, cubic: bool):
    """Least J over the u windows (B, K, 2): (u*, J*) (B,), nan where no window."""
    roots = _stationary_u(A, cubic)  # (B, 3)
    lo = win_u[..., 0:1]
    hi = win_u[..., 1:2]
    inner = np.clip(roots[:, None, :], lo, hi)  # nan roots stay nan
    cand = np.concatenate([win_u, inner], axis=-1).reshape(win_u.shape[0], -1)
    J = _j_of_u(cand, A)
    Jf = np.where(np.isnan(J), np.inf, J)
    k = np.argmin(Jf, axis=1)
    rows = np.arange(cand.shape[0])
    u_best = cand[rows, k]
    J_best = J[rows, k]
    none = np.all(np.isnan(win_u[..., 0]), axis=1)
    return np.where(none, np.nan, u_best), np.where(none, np.nan, J_best)


# ---------------------------------------------------------------------------------------------
# The clipper


class Clipper:
    """The clipping process for one problem's limits and cost on a fixed xi grid.

    Checks ``limits`` and ``cost`` once (ValueError on bad input) and precomputes the trapezoid
    weights and the normalisations; calling it clips a batch (see :meth:`__call__`).

    Parameters
    ----------
    xi : (S,) strictly increasing grid from 0 to 1 (integrals over xi use the trapezoid rule).
    limits : :class:`Limits`; its v/a/tau bounds fix n = 2 + na.
    cost : :class:`Cost`; ``w`` of shape (n,) (or empty: all zero).
    checks : number of extra check-only samples that follow the grid's S in every array of a
        call (so arrays have S + checks samples): every bound holds there too, but they carry no
        weight in the integrals (the evaluator puts the paths' knots there, where torques have
        kinks).
    """

    def __init__(self, xi, limits: Limits, cost: Cost, checks: int = 0):
        self.xi = _grid(xi)
        if isinstance(checks, bool) or not isinstance(checks, (int, np.integer)) or checks < 0:
            raise ValueError(f"checks must be an integer >= 0, got {checks!r}")
        self.checks = int(checks)
        self.S = self.xi.size + self.checks
        self.wx = np.concatenate([_trapezoid_weights(self.xi), np.zeros(self.checks)])
        if np.ndim(limits.tau_max) != 1 or np.size(limits.tau_max) < 1:
            raise ValueError(f"limits.tau_max must have shape (n,), got {np.shape(limits.tau_max)}")
        n = int(np.size(limits.tau_max))
        S = self.S
        self.n = n
        self.v_lo, self.v_hi, self.v_ref = _bound_pair("v", limits.v_min, limits.v_max, n)
        self.a_lo, self.a_hi, self.a_ref = _bound_pair("a", limits.a_min, limits.a_max, n)
        self.t_lo, self.t_hi, self.t_ref = _bound_pair("tau", limits.tau_min, limits.tau_max, n)
        self.v_rest = bool(np.all(self.v_lo <= 0.0) and np.all(self.v_hi >= 0.0))
        self.a_rest = bool(np.all(self.a_lo <= 0.0) and np.all(self.a_hi >= 0.0))

        alpha, beta = float(cost.alpha), float(cost.beta)
        for name, val in (("cost.alpha", alpha), ("cost.beta", beta)):
            if not 0.0 <= val <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {val}")
        w = np.asarray(cost.w, dtype=float)
        w = _vector("cost.w", np.zeros(n) if w.size == 0 else w, n)
        if np.any(w < 0.0) or not np.isfinite(w).all():
            raise ValueError(f"cost.w must be finite and >= 0, got {w}")
        et_max = cost.et_max
        if et_max is not None:
            et_max = float(et_max)
            if not (np.isfinite(et_max) and et_max > 0.0):
                raise ValueError(f"cost.et_max must be a finite number > 0 or None, got {et_max}")
        self.alpha, self.beta, self.w, self.et_max = alpha, beta, w, et_max
        self.need_E = (alpha > 0.0 and beta < 1.0) or et_max is not None
        self.need_P = alpha > 0.0 and beta > 0.0
        weighted = w > 0.0
        t_mag = np.maximum(np.abs(self.t_lo), np.abs(self.t_hi))  # tau_max_i of eq. (7)
        v_mag = np.maximum(np.abs(self.v_lo), np.abs(self.v_hi))  # qdot_max_i of eq. (7)
        checks = (
            (self.need_E or self.need_P, t_mag, "torque", "effort E", "tau", self.t_lo, self.t_hi),
            (self.need_P, v_mag, "velocity", "power P", "v", self.v_lo, self.v_hi),
        )
        for needed, mag, bound, term, sym, lo, hi in checks:
            bad = weighted & ~(np.isfinite(mag) & (mag > 0.0)) if needed else weighted & False
            if bad.any():
                i = int(np.argmax(bad))
                raise ValueError(
                    f"cost.w[{i}] = {w[i]} > 0 (alpha = {alpha}, beta = {beta}) needs a finite "
                    f"nonzero {bound} bound for the normalised {term} (eq. 7), got {sym}_min = "
                    f"{lo[i]}, {sym}_max = {hi[i]}"
                )
        # per (sample, joint) column of the flattened (B, S * n) arrays
        with np.errstate(divide="ignore", invalid="ignore"):
            wt = np.where(weighted, w / t_mag**2, 0.0)
            wv = np.where(weighted, 1.0 / v_mag**2, 0.0)
        self._cE = np.repeat(self.wx, n) * np.tile(wt, S)  # E/T integrand weights
        self._cP = self._cE * np.tile(wv, S)  # P/T integrand weights (times nu_xi^2)
        self._t_lo_f = np.tile(self.t_lo, S)
        self._t_hi_f = np.tile(self.t_hi, S)
        self._t_iref_f = np.tile(1.0 / self.t_ref, S)

    # -- cost ----------------------------------------------------------------------------------

    def effort_coefficients(self, D_tau: np.ndarray, Q_tau: np.ndarray) -> np.ndarray:
        """(B, 3) [e0, e2, e4] with E / T = e0 + e2 u + e4 u^2 (the integrals of eq. (15)).

        D_tau, Q_tau (B, S, n) or flattened (B, S * n).
        """
        B = D_tau.shape[0]
        D2, Q2 = D_tau.reshape(B, -1), Q_tau.reshape(B, -1)
        e4 = (D2 * D2) @ self._cE
        e2 = 2.0 * ((D2 * Q2) @ self._cE)
        e0 = (Q2 * Q2) @ self._cE
        return np.stack([e0, e2, e4], axis=1)

    def power_coefficients(self, nu_xi, D_tau, Q_tau) -> np.ndarray:
        """(B, 3) [p2, p4, p6] with P / T = p2 u + p4 u^2 + p6 u^3."""
        B = D_tau.shape[0]
        V2 = nu_xi.reshape(B, -1)
        M = V2 * D_tau.reshape(B, -1)
        N = V2 * Q_tau.reshape(B, -1)
        p6 = (M * M) @ self._cP
        p4 = 2.0 * ((M * N) @ self._cP)
        p2 = (N * N) @ self._cP
        return np.stack([p2, p4, p6], axis=1)

    def polynomial(self, nu_xi, D_tau, Q_tau, E=None) -> np.ndarray:
        """(B, 4) [A0, A2, A4, A6] with J(T) = T (A0 + A2 u + A4 u^2 + A6 u^3), u = 1 / T^2."""
        B = D_tau.shape[0]
        a, b = self.alpha, self.beta
        A = np.zeros((B, 4))
        A[:, 0] = 1.0 - a
        if a > 0.0 and b < 1.0:
            E = self.effort_coefficients(D_tau, Q_tau) if E is None else E
            A[:, :3] += a * (1.0 - b) * E
        if self.need_P:
            A[:, 1:] += a * b * self.power_coefficients(nu_xi, D_tau, Q_tau)
        return A

    # -- clipping ------------------------------------------------------------------------------

    def _check(self, nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale):
        D_tau = np.asarray(D_tau, dtype=float)
        S, n = self.S, self.n
        if D_tau.ndim != 3 or D_tau.shape[1:] != (S, n):
            raise ValueError(
                f"D_tau must have shape (B, S, n) = (B, {S}, {n}) (S from xi, n from limits), "
                f"got {D_tau.shape}"
            )
        shape = D_tau.shape
        what = "(B, S, n)"
        D_tau = _batch("D_tau", D_tau, shape, what)
        Q_tau = _batch("Q_tau", Q_tau, shape, what)
        nu_xi = _batch("nu_xi", nu_xi, shape, what)
        nu_xixi = _batch("nu_xixi", nu_xixi, shape, what)
        if H is not None:
            if len(H) != 3:
                raise ValueError(f"H must be (H0, H2, H4) or None, got {len(H)} arrays")
            names = ("H0", "H2", "H4")
            H = tuple(_batch(k, h, shape[:2], "(B, S)") for k, h in zip(names, H, strict=True))
            if H_scale is None:
                m = np.abs(H[0]).max(axis=1, keepdims=True)
                H_scale = np.broadcast_to(np.where(m > 0.0, m, 1.0), shape[:2])
            else:
                hs = np.asarray(H_scale, dtype=float)
                if hs.ndim == 1:
                    hs = hs[:, None]
                try:
                    hs = np.broadcast_to(hs, shape[:2])
                except ValueError:
                    raise ValueError(
                        f"H_scale must be a scalar, (B,) or (B, S) = {shape[:2]}, got "
                        f"{np.shape(H_scale)}"
                    ) from None
                if not (np.isfinite(hs).all() and np.all(hs > 0.0)):
                    raise ValueError("H_scale must be finite and > 0")
                H_scale = hs
        return nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale

    def __call__(self, nu_xi, nu_xixi, D_tau, Q_tau, H=None, *, H_scale=None) -> ClipResult:
        """Clip a batch of B candidates.

        Parameters
        ----------
        nu_xi, nu_xixi : (B, S, n) xi-derivatives of the actuated joint positions (rad), so that
            velocities are nu_xi / T and accelerations nu_xixi / T^2.
        D_tau, Q_tau : (B, S, n) torque coefficients (N m), tau = D_tau / T^2 + Q_tau, eq. (14).
        H : (H0, H2, H4), each (B, S), stability H0 + H2 / T^2 + H4 / T^4 >= 0, eq. (20); None
            when stability is off.
        H_scale : scalar, (B,) or (B, S) > 0, normaliser of the stability excess and margin
            (e.g. a^2 b^2 Q_Fz^2, so that they read as Phi); default the candidate's max |H0|.

        Returns
        -------
        ClipResult
        """
        nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale = self._check(
            nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale
        )
        B = D_tau.shape[0]
        D2, Q2 = D_tau.reshape(B, -1), Q_tau.reshape(B, -1)
        vmax, vmin = _extremes(nu_xi)
        amax, amin = _extremes(nu_xixi)
        E = self.effort_coefficients(D2, Q2) if self.need_E else None
        raw = self._intervals(nu_xi, nu_xixi, vmax, vmin, amax, amin, D2, Q2, E)
        kinds = {k: _clean(*v) for k, v in raw.items()}  # u intervals, nan where empty
        uL = np.maximum.reduce([v[0] for v in kinds.values()])
        uU = np.minimum.reduce([v[1] for v in kinds.values()])
        uL, uU = _clean(uL, uU)
        # stability, eqs. (20), (21): per sample at most two admissible intervals of u
        if H is not None:
            st_sets = _quadratic_sets(H[2], H[1], H[0])
            stab_u, _ = _stability_windows(*st_sets)
            lo = np.maximum(stab_u[..., 0], uL[:, None])
            hi = np.minimum(stab_u[..., 1], uU[:, None])
            win_u = _compact(lo, hi, (lo <= hi) & (hi > 0.0))
        else:
            st_sets = None
            stab_u = np.stack([np.zeros(B), np.full(B, np.inf)], -1)[:, None, :]
            win_u = np.stack([uL, uU], axis=-1)[:, None, :]
        feasible = ~np.all(np.isnan(win_u[..., 0]), axis=1)

        A = self.polynomial(nu_xi, D2, Q2, E=E)
        u_opt, J = _optimum(win_u, A, cubic=self.need_P)

        # grading of the infeasible rows, margins
        alone = {k: ~np.isnan(v[0]) for k, v in kinds.items()}
        alone["stability"] = ~np.all(np.isnan(stab_u[..., 0]), axis=1)
        data = _ExcessData(self, vmax, vmin, amax, amin, D2, Q2, E, H, H_scale)
        violation = {k: np.zeros(B) for k in KINDS}
        total = np.zeros(B)
        u_eval = u_opt.copy()
        bad = np.nonzero(~feasible)[0]
        if bad.size:
            v_b, u_b, per_kind = _least_excess(
                data, bad, *_breakpoints(raw, stab_u, st_sets, bad), alone
            )
            total[bad] = np.where(v_b > 0.0, v_b, np.finfo(float).tiny)  # 0 only if feasible
            u_eval[bad] = u_b
            for k, (rows, val) in per_kind.items():
                violation[k][rows] = val
        margins = data.margins(u_eval)
        with np.errstate(divide="ignore"):
            T_eval = 1.0 / np.sqrt(u_eval)
            T = np.where(feasible, 1.0 / np.sqrt(u_opt), np.nan)
        win_T = {k: _interval_T(*v) for k, v in kinds.items()}
        win_T["stability"] = _T_windows(stab_u)
        reports = {k: BoundReport(win_T[k], violation[k], margins[k]) for k in KINDS}
        return ClipResult(
            T=T,
            J=np.where(feasible, J, np.nan),
            feasible=feasible,
            windows=_T_windows(win_u),
            violation=total,
            T_eval=T_eval,
            **reports,
        )

    def _intervals(self, nu_xi, nu_xixi, vmax, vmin, amax, amin, D2, Q2, E):
        """{kind: raw (lo, hi) (B,) u interval} of the velocity, acceleration, torque and E/T
        bounds (raw: crossed or <= 0 when empty)."""
        B, S = D2.shape[0], self.S
        # velocity, eq. (18a), in s = 1/T
        if self.v_rest:
            sh = _rest_interval(vmax, vmin, self.v_lo, self.v_hi)[1]
            vel = (np.zeros(B), sh * np.abs(sh))
        else:
            sl, sh = _ratio_interval(
                np.tile(self.v_lo, S), np.tile(self.v_hi, S), None, nu_xi.reshape(B, -1)
            )
            vel = (np.maximum(sl, 0.0) ** 2, sh * np.abs(sh))
        # acceleration, eq. (18b), in u
        if self.a_rest:
            acc = _rest_interval(amax, amin, self.a_lo, self.a_hi)
        else:
            acc = _ratio_interval(
                np.tile(self.a_lo, S), np.tile(self.a_hi, S), None, nu_xixi.reshape(B, -1)
            )
        # torque, eq. (18c)
        tor = _ratio_interval(self._t_lo_f, self._t_hi_f, Q2, D2)
        # E/T tolerance (Problem 3's variant): e0 + e2 u + e4 u^2 <= et_max, one interval
        if self.et_max is not None:
            fl, cp, _, _ = _quadratic_sets(-E[:, 2], -E[:, 1], self.et_max - E[:, 0])
            et = (fl, cp)
        else:
            et = (np.zeros(B), np.full(B, np.inf))
        return {"velocity": vel, "acceleration": acc, "torque": tor, "et": et}


class _ExcessData:
    """Largest normalised excess of every kind of bound as a function of u (raw: unclipped, so
    that minus it is the margin), for the rows of a batch."""

    def __init__(self, clipper, vmax, vmin, amax, amin, D2, Q2, E, H, H_scale):
        self.c = clipper
        self.vmax, self.vmin, self.amax, self.amin = vmax, vmin, amax, amin
        self.D2, self.Q2 = D2, Q2
        self.E = E
        self.H = H
        self.H_scale = H_scale

    def torque_lines(self, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Dn, Qh, Ql) (R, M): the torque excess of column k is max(Dn u + Qh, Ql - Dn u)."""
        c = self.c
        Q = self.Q2[rows]
        return (
            self.D2[rows] * c._t_iref_f,
            (Q - c._t_hi_f) * c._t_iref_f,
            (c._t_lo_f - Q) * c._t_iref_f,
        )

    def level_cap(self, rows, v0: np.ndarray) -> np.ndarray:
        """(R,) largest u at which the velocity and acceleration excess are <= v0 (R,) (inf when
        their bounds do not have lo <= 0 <= hi)."""
        c = self.c
        cap = np.full(rows.size, np.inf)
        lv = v0[:, None]
        if c.v_rest:
            sh = _rest_interval(
                self.vmax[rows], self.vmin[rows], c.v_lo - lv * c.v_ref, c.v_hi + lv * c.v_ref
            )[1]
            cap = np.minimum(cap, sh * sh)
        if c.a_rest:
            ah = _rest_interval(
                self.amax[rows], self.amin[rows], c.a_lo - lv * c.a_ref, c.a_hi + lv * c.a_ref
            )[1]
            cap = np.minimum(cap, ah)
        return cap

    def cheap(self, rows=None, stability=True) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
        """{kind: f(u (R, m)) -> (R, m) raw excess} of every kind but torque, for the rows (R,)
        (None: all, no copy)."""
        c = self.c
        r = slice(None) if rows is None else rows
        out = {}
        vmax, vmin = self.vmax[r], self.vmin[r]
        amax, amin = self.amax[r], self.amin[r]

        def vel(u):
            return _joint_excess(np.sqrt(u), vmax, vmin, c.v_lo, c.v_hi, c.v_ref)

        def acc(u):
            return _joint_excess(u, amax, amin, c.a_lo, c.a_hi, c.a_ref)

        out["velocity"], out["acceleration"] = vel, acc
        if c.et_max is not None:
            e0, e2, e4 = (self.E[r][:, k, None] for k in range(3))
            out["et"] = lambda u: (e0 + u * (e2 + u * e4) - c.et_max) / c.et_max
        if self.H is not None and stability:
            out["stability"] = _stability_fn(*self.stability_terms(r))
        return out

    def stability_terms(self, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(H0, H2, H4) / H_scale (R, S): the stability excess of sample s is -(H0 + H2 u +
        H4 u^2)."""
        return tuple(h[rows] / self.H_scale[rows] for h in self.H)

    def bracket_fns(self, rows, a, b, state=None) -> dict[str, Callable]:
        """As :meth:`cheap`, with only the stability samples and the torque lines that can
        matter on [a, b] (R,). state: {"terms": stability (H0, H2, H4) (R, S') or None (all
        samples), "lines": torque (Dn, Qh, Ql) (R, K) or absent (no torque)}; the kept ones are
        written back, so that nested ranges prune further (and the other kinds' functions are
        kept under "cheap")."""
        state = {} if state is None else state
        if "cheap" not in state:  # independent of the range: made once per state
            state["cheap"] = self.cheap(rows, stability=False)
        out = dict(state["cheap"])
        if self.H is not None:
            terms = state.get("terms")
            terms = self.stability_terms(rows) if terms is None else terms
            state["terms"] = _prune_quadratics(*terms, a, b)
            out["stability"] = _stability_fn(*state["terms"])
        if state.get("lines") is not None:
            state["lines"] = _prune_lines(*state["lines"], a, b)
            out["torque"] = _torque_fn(*state["lines"])
        return out

    def margins(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """{kind: (B,) margin = -raw excess at u (B,)}; inf for kinds that are off."""
        B = u.shape[0]
        c = self.c
        f = self.cheap()
        out = {}
        with np.errstate(invalid="ignore", over="ignore"):
            for k in KINDS:
                out[k] = -f[k](u[:, None])[:, 0] if k in f else np.full(B, np.inf)
            t = np.multiply(self.D2, u[:, None])  # torque: (B, M) passes, in place
            t += self.Q2
            e = np.subtract(t, c._t_hi_f)
            np.subtract(c._t_lo_f, t, out=t)
            np.fmax(e, t, out=e)
            e *= c._t_iref_f
            out["torque"] = -e.max(axis=1)
        return out


def _joint_excess(x, cmax, cmin, lo, hi, ref):
    """(R, m) largest excess max((cmax x - hi) / ref, (lo - cmin x) / ref) over the joints, at
    x (R, m), from the per-joint extremes cmax, cmin (R, n) of the coefficient (a loop over the
    few joints keeps the arrays' last axis long: broadcasting over a short one is slow)."""
    out = None
    for i in range(cmax.shape[1]):
        e = np.maximum(cmax[:, i, None] * x - hi[i], lo[i] - cmin[:, i, None] * x) / ref[i]
        out = e if out is None else np.maximum(out, e)
    return out


def _stability_fn(H0: np.ndarray, H2: np.ndarray, H4: np.ndarray):
    """f(u (R, m)) -> (R, m) largest stability excess -(H0 + H2 u + H4 u^2) over (R, S)
    (padding: H0 = inf)."""

    def few(h0, h2, h4, u):  # a loop over the few samples (see _joint_excess)
        out = None
        for k in range(h0.shape[1]):
            p = h0[:, k, None] + u * (h2[:, k, None] + u * h4[:, k, None])
            out = p if out is None else np.minimum(out, p)
        return -out

    def many(h0, h2, h4, u):
        uu = u[..., None]
        return -(h0[:, None, :] + uu * (h2[:, None, :] + uu * h4[:, None, :])).min(axis=-1)

    return _by_count(few, many, np.isfinite(H0), H0, H2, H4)


def _by_count(few, many, real, *arrays):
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

    def fun(u):
        out = np.empty(u.shape)
        out[i_few] = few(*a_few, u[i_few])
        out[i_many] = many(*a_many, u[i_many])
        return out

    return fun


def _prune_quadratics(H0, H2, H4, a, b):
    """The samples (R, S') whose excess -(H0 + H2 u + H4 u^2) can be the largest somewhere in
    [a, b] (R,), as in :func:`_prune_lines` (the extremes of a quadratic on an interval are at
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
    return _gather(keep, (H0, np.inf), (H2, 0.0), (H4, 0.0))


def _gather(keep: np.ndarray, *arrays):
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


def _torque_fn(Dn: np.ndarray, Qh: np.ndarray, Ql: np.ndarray):
    """f(u (R, m)) -> (R, m) largest torque excess over the lines (R, K) (padding: -inf)."""

    def few(dn, qh, ql, u):  # a loop over the few lines (see _joint_excess)
        out = None
        for k in range(dn.shape[1]):
            t = dn[:, k, None] * u
            e = np.maximum(t + qh[:, k, None], ql[:, k, None] - t)
            out = e if out is None else np.maximum(out, e)
        return out

    def many(dn, qh, ql, u):
        t = dn[:, None, :] * u[:, :, None]
        return np.maximum(t + qh[:, None, :], ql[:, None, :] - t).max(axis=2)

    return _by_count(few, many, np.isfinite(Qh) | np.isfinite(Ql), Dn, Qh, Ql)


def _torque_at(Dn, Qh, Ql, u):
    """(R,) largest torque excess over the lines (R, M) at u (R,) (in-place (R, M) passes)."""
    t = np.multiply(Dn, u[:, None])
    e = np.add(t, Qh)
    np.subtract(Ql, t, out=t)
    np.maximum(e, t, out=e)
    return e.max(axis=1)


def _lines_min(Dn, Qh, Ql, a, b, iters=30):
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
    return np.maximum(_torque_fn(Dn, Qh, Ql)(pts).min(axis=1), 0.0)


def _torque_range(Dn, Qh, Ql, v0, u0, cap):
    """(a, b) (R,): the u in [0, cap] where the torque excess over the lines (R, M) is <= v0
    (R,) (an interval), widened to hold u0 (where v0 is attained)."""
    a, b = _ratio_interval(Ql - v0[:, None], v0[:, None] - Qh, None, Dn)
    return np.minimum(np.maximum(a, 0.0), u0), np.maximum(np.minimum(b, cap), u0)


def _prune_lines(Dn, Qh, Ql, ua, ub):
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
    return _gather(keep, (Dn, 0.0), (Qh, -np.inf), (Ql, -np.inf))


def _log_grid(lo: np.ndarray, hi: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """(R, G) sorted: u = 0, _GRID log-spaced points on [lo, hi] and the extra points (R, m)."""
    t = np.linspace(0.0, 1.0, _GRID)
    logs = np.exp(np.log(lo)[:, None] + np.log(hi / lo)[:, None] * t)
    grid = np.concatenate([np.zeros((lo.size, 1)), logs, extra], axis=1)
    grid.sort(axis=1)
    return grid


def _refine(grid, values, make_fun, second=None):
    """Refine the least of values (R, G) on grid (R, G): zoom (:func:`_zoom`) on the two cells on
    each side of the best grid point, and, for the rows where second (R,) is True, of the best
    other local minimum three cells or more away. make_fun(rows) gives, for those rows, the
    specialiser of :func:`_zoom`. Returns (v, u) (R,)."""
    R, G = values.shape
    r = np.arange(R)
    k1 = np.argmin(values, axis=1)
    rr, k = r, k1
    if second is not None and second.any():
        pad = np.pad(values, ((0, 0), (1, 1)), constant_values=np.inf)
        local = (values <= pad[:, :-2]) & (values <= pad[:, 2:])
        far = np.abs(np.arange(G)[None, :] - k1[:, None]) >= 3
        other = np.where(local & far, values, np.inf)
        k2 = np.argmin(other, axis=1)
        two = second & np.isfinite(other[r, k2])
        rr, k = np.concatenate([r, r[two]]), np.concatenate([k1, k2[two]])
    g, gk = grid[rr], grid[rr, k][:, None]  # two distinct grid values on each side of gk
    below = np.where(g < gk, g, -np.inf)
    above = np.where(g > gk, g, np.inf)
    a1 = below.max(axis=1, keepdims=True)
    b1 = above.min(axis=1, keepdims=True)
    a = np.where(below < a1, below, -np.inf).max(axis=1)
    b = np.where(above > b1, above, np.inf).min(axis=1)
    a = np.where(np.isfinite(a), a, np.where(np.isfinite(a1[:, 0]), a1[:, 0], gk[:, 0]))
    b = np.where(np.isfinite(b), b, np.where(np.isfinite(b1[:, 0]), b1[:, 0], gk[:, 0]))
    u_z, v_z = _zoom(make_fun(rr), a, b)
    best_u, best_v = grid[r, k1], values[r, k1]
    for sl in (slice(0, R), slice(R, None)):  # the first starts, then the second ones
        rows, uz, vz = rr[sl], u_z[sl], v_z[sl]
        better = vz < best_v[rows]
        best_u[rows[better]], best_v[rows[better]] = uz[better], vz[better]
    return best_v, best_u


def _breakpoints(raw: dict, stab_u, st_sets, bad):
    """For the rows bad: (pts (R, m), lin_lo, lin_hi (R,)) of :func:`_least_excess` from the
    kinds' raw u intervals, the stability windows (B, K, 2) and per-sample sets (or None)."""
    pts = [
        np.stack([x for v in raw.values() for x in v], 1)[bad],
        stab_u.reshape(len(stab_u), -1)[bad],
    ]
    if st_sets is not None:  # the range of the per-sample stability breakpoints
        ends = np.concatenate([x[bad] for x in st_sets if x is not None], axis=1)
        some = np.isfinite(ends) & (ends > 0.0)
        rng = [
            np.min(np.where(some, ends, np.inf), axis=1),
            np.max(np.where(some, ends, -np.inf), axis=1),
        ]
        pts.append(np.stack(rng, 1))
    lin_lo = np.maximum.reduce([v[0] for v in raw.values()])[bad]
    lin_hi = np.minimum.reduce([v[1] for v in raw.values()])[bad]
    return np.concatenate(pts, 1), lin_lo, lin_hi


def _stability_grid(terms, v0, u0, lo, hi, extra):
    """(grid (R, G), stability excess on it (R, G), the samples that matter there (R, S'))
    on the hull of the u where the stability excess is <= v0 (R,) (attained at u0), capped at
    hi."""
    sa, sb = _stability_range(terms, v0, u0)
    sb = np.maximum(np.minimum(sb, hi), u0)
    sb = np.maximum(sb, sa + 1e-12 * hi)
    grid = _range_grid(lo, sa, sb, np.concatenate([extra, u0[:, None]], 1))
    kept = _prune_quadratics(*terms, sa, sb)
    with np.errstate(invalid="ignore", over="ignore"):
        ex = np.maximum(_stability_fn(*kept)(grid), 0.0)
    return grid, ex, kept


def _range_grid(lo, ua, ub, extra):
    """(R, G) grid on [ua, ub] (R,): _log_grid from max(lo, ua) up, its u = 0 moved to ua, and
    the extra points clipped into the range."""
    pts = np.clip(np.concatenate([extra, ua[:, None]], axis=1), ua[:, None], ub[:, None])
    grid = _log_grid(np.clip(lo, ua + 1e-9 * ub, 0.5 * ub), ub, pts)
    grid[:, 0] = ua
    return grid


def _stability_range(terms, v0, u0):
    """(a, b) (R,): the hull of the u where the stability excess (terms (H0, H2, H4) (R, S),
    normalised) is <= v0 (R,), i.e. the windows of H0 + v0 + H2 u + H4 u^2 >= 0; it holds u0."""
    H0, H2, H4 = terms
    win, _ = _stability_windows(*_quadratic_sets(H4, H2, H0 + v0[:, None]))
    some = ~np.isnan(win[..., 0])
    a = np.min(np.where(some, win[..., 0], np.inf), axis=1)
    b = np.max(np.where(some, win[..., 1], -np.inf), axis=1)
    return np.minimum(a, u0), np.maximum(b, u0)


def _least_excess(data, rows, pts, lin_lo, lin_hi, alone):
    """Least over u >= 0 of the largest excess, for the infeasible rows (R,).

    pts (R, m): breakpoints of the rows' bounds (window ends; nan/inf/<= 0 ignored); lin_lo,
    lin_hi (R,): the velocity, acceleration, torque and E/T bounds' common interval, crossed
    (lin_lo > lin_hi) when they conflict. Steps: (1) the velocity, acceleration and E/T excess
    on a log grid over the breakpoints' range (widened 10x) plus u = 0, the stability excess on
    its level set at u = 0; (2) a first level v0: the least of the largest excess at u = 0, at
    the best points of (1) and in the conflict gap (or at the fastest point of the common
    interval); (3) the set where every excess is <= v0, which holds the least: an interval for
    the torque, velocity, acceleration and E/T bounds (cut to the hull of the relaxed stability
    windows), with the torque lines that can matter there; (4) the largest excess on a log grid
    over it plus the breakpoints, refined by zooming (two starts where stability binds: its
    excess is not quasi-convex in u). A kind that fails alone gets the same search on its own
    level set (the torque's, convex in u, by bisection). Returns (violation (R,), its u (R,),
    {kind: (rows of that kind infeasible alone, violation)}).
    """
    R = rows.size
    good = np.isfinite(pts) & (pts > 0.0)
    lo = np.min(np.where(good, pts, np.inf), axis=1)
    hi = np.max(np.where(good, pts, -np.inf), axis=1)
    none = ~np.isfinite(lo)
    lo = np.where(none, 1e-6, lo) * 0.1
    hi = np.where(none, 1e6, hi) * 10.0
    extra = np.where(good, pts, 0.0)
    errs = dict(invalid="ignore", over="ignore", divide="ignore")

    def clipped(fs, u):
        with np.errstate(**errs):
            return {k: np.maximum(g(u), 0.0) for k, g in fs.items()}

    # (1) the cheap kinds on the wide grid, stability on its level set at u = 0
    cheap = data.cheap(rows, stability=False)
    grid0 = _log_grid(lo, hi, extra)
    ex0 = clipped(cheap, grid0)
    v_cheap = np.max(np.stack(list(ex0.values())), axis=0)
    firsts = [np.zeros(R), grid0[np.arange(R), np.argmin(v_cheap, axis=1)]]
    if data.H is not None:
        terms = data.stability_terms(rows)
        v_s = np.maximum(-terms[0].min(axis=1), 0.0)  # the excess at u = 0
        grid_s, ex_s, _ = _stability_grid(terms, v_s, np.zeros(R), lo, hi, extra)
        j = np.argmin(ex_s, axis=1)
        firsts.append(grid_s[np.arange(R), j])
    # (2) a first level
    with np.errstate(**errs):
        gap = np.sqrt(lin_lo * lin_hi)
    u_mid = np.where(np.isfinite(gap) & (gap > 0.0), gap, np.sqrt(lo * hi))
    u_mid = np.where(np.isfinite(lin_hi) & (lin_hi > 0.0) & (lin_lo <= lin_hi), lin_hi, u_mid)
    first = np.stack([*firsts, u_mid], axis=1)
    Dn, Qh, Ql = data.torque_lines(rows)
    t_first = np.stack([_torque_at(Dn, Qh, Ql, first[:, j]) for j in range(first.shape[1])], 1)
    v_first = np.maximum(
        np.max(np.stack(list(clipped(data.cheap(rows), first).values())), axis=0),
        np.maximum(t_first, 0.0),
    )
    k0 = np.argmin(v_first, axis=1)
    v0 = v_first[np.arange(R), k0]
    u0 = first[np.arange(R), k0]
    # (3) where the torque (and velocity, acceleration, E/T) excess is <= v0
    ua, ub = _torque_range(Dn, Qh, Ql, v0, u0, np.minimum(hi, data.level_cap(rows, v0)))
    if data.c.et_max is not None:
        e0, e2, e4 = data.E[rows].T
        fl, cp, _, _ = _quadratic_sets(-e4, -e2, data.c.et_max * (1.0 + v0) - e0)
        ua, ub = np.maximum(ua, np.minimum(fl, u0)), np.minimum(ub, np.maximum(cp, u0))
    if data.H is not None:  # and the stability excess
        sa, sb = _stability_range(terms, v0, u0)
        ua, ub = np.maximum(ua, sa), np.minimum(ub, sb)
    ub = np.maximum(ub, ua + 1e-12 * hi)  # the level set may be the point u0 alone
    lines = _prune_lines(Dn, Qh, Ql, ua, ub)
    # (4) everything on a grid over [ua, ub], refined
    grid = _range_grid(lo, ua, ub, np.concatenate([extra, u0[:, None]], axis=1))
    st = {"terms": terms if data.H is not None else None}
    ex = clipped(data.bracket_fns(rows, ua, ub, state=st), grid)
    kept = st["terms"]
    ex["torque"] = clipped({"t": _torque_fn(*lines)}, grid)["t"]
    v_tot = np.max(np.stack(list(ex.values())), axis=0)

    def make_total(sub):
        state = {
            "lines": [x[sub] for x in lines],
            "terms": None if kept is None else [x[sub] for x in kept],
        }

        def specialise(a, b):
            fs = data.bracket_fns(rows[sub], a, b, state=state)

            def fun(u):
                with np.errstate(**errs):
                    return np.max([np.maximum(g(u), 0.0) for g in fs.values()], axis=0)

            return fun

        return specialise

    binding = None
    if data.H is not None:  # two starts where stability binds at the best grid point
        kb = np.argmin(v_tot, axis=1)
        binding = ex["stability"][np.arange(R), kb] >= v_tot[np.arange(R), kb]
    v, u = _refine(grid, v_tot, make_total, binding)
    per_kind = {}
    for kind in KINDS:
        sub = np.nonzero(~alone[kind][rows])[0]
        if sub.size == 0:
            continue
        kept_s = None
        if kind == "torque":  # convex in u: bisection on its level set
            i = np.arange(sub.size)
            j = np.argmin(t_first[sub], axis=1)
            v0t, u0t = np.maximum(t_first[sub][i, j], 0.0), first[sub][i, j]
            sub_lines = (Dn[sub], Qh[sub], Ql[sub])
            ta, tb = _torque_range(*sub_lines, v0t, u0t, hi[sub])
            inside = (ta >= ua[sub]) & (tb <= ub[sub])
            if inside.all():  # lines pruned on [ua, ub] serve on any sub-range
                vk = _lines_min(*(x[sub] for x in lines), ta, tb)
            else:
                vk = _lines_min(*_prune_lines(*sub_lines, ta, tb), ta, tb)
            per_kind[kind] = (rows[sub], np.where(vk > 0.0, vk, np.finfo(float).tiny))
            continue
        elif kind == "stability":  # on the stability excess's level set at its best so far
            i = np.arange(sub.size)
            j = np.argmin(ex_s[sub], axis=1)
            v0s, u0s = ex_s[sub][i, j], grid_s[sub][i, j]
            t_sub = tuple(x[sub] for x in terms)
            g_sub, ex_sub, kept_s = _stability_grid(t_sub, v0s, u0s, lo[sub], hi[sub], extra[sub])
        else:
            g_sub, ex_sub = grid0[sub], ex0[kind][sub]

        def make(s, sub=sub, kind=kind, kept_s=kept_s):
            state = {"terms": [x[s] for x in kept_s] if kind == "stability" else None}

            def specialise(a, b):
                g = data.bracket_fns(rows[sub][s], a, b, state=state)[kind]

                def fun(uu):
                    with np.errstate(**errs):
                        return np.maximum(g(uu), 0.0)

                return fun

            return specialise

        vk, _ = _refine(g_sub, ex_sub, make, np.full(sub.size, kind == "stability"))
        per_kind[kind] = (rows[sub], np.where(vk > 0.0, vk, np.finfo(float).tiny))
    return v, u, per_kind


def _zoom(specialise, a: np.ndarray, b: np.ndarray):
    """Least on [a, b] (R,) of a function of u: _ZOOM_LEVELS times, a uniform grid of _DENSE
    points and the two cells around its best point as the next range (each level divides the
    range by (_DENSE - 1) / 2). specialise(a, b) gives the function ((R, m) -> (R, m)) valid on
    [a, b] (the ranges are nested, so it may prune what it keeps from one call to the next).
    Returns (u, value) (R,) of the best point seen."""
    t = np.linspace(0.0, 1.0, _DENSE)
    i = np.arange(a.size)
    best_u = best_v = None
    for _ in range(_ZOOM_LEVELS):
        g = a[:, None] + (b - a)[:, None] * t
        v = specialise(a, b)(g)
        j = np.argmin(v, axis=1)
        u_j, v_j = g[i, j], v[i, j]
        if best_v is None:
            best_u, best_v = u_j, v_j
        else:
            better = v_j < best_v
            best_u, best_v = np.where(better, u_j, best_u), np.where(better, v_j, best_v)
        a, b = g[i, np.maximum(j - 1, 0)], g[i, np.minimum(j + 1, _DENSE - 1)]
    return best_u, best_v


# ---------------------------------------------------------------------------------------------
# Public functions


def clip(
    xi, nu_xi, nu_xixi, D_tau, Q_tau, limits: Limits, cost: Cost, H=None, *, H_scale=None
) -> ClipResult:
    """Clip a batch of candidates: admissible T windows, optimal T and J (section 5.5).

    Shorthand for ``Clipper(xi, limits, cost)(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=...)``;
    see :class:`Clipper` and :meth:`Clipper.__call__` for the shapes.
    """
    return Clipper(xi, limits, cost)(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=H_scale)


def cost_coefficients(xi, D_tau, Q_tau, cost: Cost, limits: Limits):
    """Coefficients (C0, C2, C4), each (B,), of eq. (15): J = T (C0 + C2 / T^2 + C4 / T^4).

    Valid for beta = 0 only (ValueError otherwise; see :func:`cost_polynomial`). D_tau, Q_tau
    (B, S, n) as for :func:`clip`; normalisation by max(|tau_min|, |tau_max|) per joint.
    """
    if float(cost.beta) != 0.0:
        raise ValueError(
            f"eq. (15) holds for cost.beta = 0, got {cost.beta}; use cost_polynomial for beta > 0"
        )
    A = cost_polynomial(xi, np.zeros_like(np.asarray(D_tau, float)), D_tau, Q_tau, cost, limits)
    return A[:, 0], A[:, 1], A[:, 2]


def cost_polynomial(xi, nu_xi, D_tau, Q_tau, cost: Cost, limits: Limits) -> np.ndarray:
    """(B, 4) [A0, A2, A4, A6] with J(T) = A0 T + A2 / T + A4 / T^3 + A6 / T^5, eq. (7)."""
    c = Clipper(xi, limits, cost)
    D_tau = np.asarray(D_tau, dtype=float)
    shape = D_tau.shape
    if D_tau.ndim != 3 or shape[1:] != (c.S, c.n):
        raise ValueError(f"D_tau must have shape (B, S, n) = (B, {c.S}, {c.n}), got {shape}")
    D_tau = _batch("D_tau", D_tau, shape, "(B, S, n)")
    Q_tau = _batch("Q_tau", Q_tau, shape, "(B, S, n)")
    nu_xi = _batch("nu_xi", nu_xi, shape, "(B, S, n)")
    return c.polynomial(nu_xi, D_tau, Q_tau)


def j_of_T(T, xi, nu_xi, D_tau, Q_tau, cost: Cost, limits: Limits) -> np.ndarray:
    """Cost J, eq. (7), at travel times T ((B,) or (B, m), s) of the B candidates; same shape."""
    A = cost_polynomial(xi, nu_xi, D_tau, Q_tau, cost, limits)
    T = np.asarray(T, dtype=float)
    if T.ndim not in (1, 2) or T.shape[0] != A.shape[0]:
        raise ValueError(f"T must have shape (B,) or (B, m) with B = {A.shape[0]}, got {T.shape}")
    if np.any(T < 0.0):
        raise ValueError(f"travel times T must be >= 0 s (nan allowed), got min {np.nanmin(T)}")
    with np.errstate(divide="ignore"):
        u = 1.0 / (T * T)
    return _j_of_u(u, A)
