"""Grading of infeasible candidates: the least over u >= 0 of the largest normalised excess.

Every time-scaling bound has a normalised excess at u (0 when satisfied, see
:mod:`wmm_gym.rpa.constraints`): ``max(v - v_max, v_min - v) / qdot_ref`` (and alike for
accelerations and torques, with each joint's reference bound), ``max(-(H0 + H2 u + H4 u^2)) /
H_scale`` for stability and ``(E/T - et_max) / et_max``. A kind's ``violation`` is the least over
u >= 0 (T -> inf included) of its largest excess, 0 when it admits some T alone; the total
``violation`` is the least over u >= 0 of the largest excess of all kinds, 0 exactly when the
candidate is feasible. :class:`LeastExcess` computes both for the infeasible rows of a batch:
a first level v0, then the set where every excess is <= v0, which holds the least (an interval
for the velocity, acceleration, torque and E/T bounds, cut to the hull of the relaxed stability
windows); there, only the torque lines and stability samples that can be the largest excess are
kept (an exact pruning), the excess is scanned on a log grid plus every window end, and the best
cells are zoomed into with uniform grids, to about 1e-7 of a cell (two starts where stability
binds, as its excess is not quasi-convex in u; the largest excess of the other kinds is, so one
start finds its least).

The search handles the kinds by their ``search`` attribute: any number of ``"grid"`` kinds, one
``"lines"`` kind (torque) and at most one ``"quadratics"`` kind (stability). Inputs are trusted.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from wmm_gym.rpa import excess as ex
from wmm_gym.rpa.constraints import Coefficients, QuadraticSets, TimeScaling
from wmm_gym.rpa.excess import ExcessFn, Terms
from wmm_gym.rpa.windows import quadratic_sets, stability_windows

_GRID = 17  # log-spaced grid points of the violation search
_DENSE = 33  # points of each zoom level of the violation search
_ZOOM_LEVELS = 6  # zoom levels (each divides the range by 16)


def _quiet() -> np.errstate:
    """Floating-point errors ignored: inf and nan are the searches' sentinels."""
    return np.errstate(invalid="ignore", over="ignore", divide="ignore")


def _clipped(fns: dict[str, ExcessFn], u: np.ndarray) -> dict[str, np.ndarray]:
    """{kind: max(f(u), 0)} for the functions of fns at u (R, m)."""
    with _quiet():
        return {k: np.maximum(f(u), 0.0) for k, f in fns.items()}


def _largest(values: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(np.max(np.stack(list(values.values())), axis=0))


class Restricted:
    """The largest clipped excess of some kinds on R rows, on nested ranges of u.

    ``fixed`` {kind: f(u)} are used as they are; ``terms`` (stability (H0, H2, H4) (R, S'), or
    None) and ``lines`` (torque (Dn, Qh, Ql) (R, K), or None) are pruned at every call to the
    ones that can be the largest on the call's range, and kept so: the zoom's ranges are nested,
    so each call prunes further. Calling it with (a, b) (R,) gives the function of :func:`zoom`.
    """

    def __init__(
        self, fixed: dict[str, ExcessFn], terms: Terms | None = None, lines: Terms | None = None
    ):
        self.fixed, self.terms, self.lines = fixed, terms, lines

    def functions(self, a: np.ndarray, b: np.ndarray) -> dict[str, ExcessFn]:
        """{kind: f(u (R, m)) -> (R, m)} valid on [a, b] (R,)."""
        out = dict(self.fixed)
        if self.terms is not None:
            self.terms = ex.prune_quadratics(*self.terms, a, b)
            out["stability"] = ex.stability_fn(*self.terms)
        if self.lines is not None:
            self.lines = ex.prune_lines(*self.lines, a, b)
            out["torque"] = ex.torque_fn(*self.lines)
        return out

    def __call__(self, a: np.ndarray, b: np.ndarray) -> ExcessFn:
        fns = list(self.functions(a, b).values())

        def largest(u: np.ndarray) -> np.ndarray:
            with _quiet():
                return np.asarray(np.max([np.maximum(f(u), 0.0) for f in fns], axis=0))

        return largest


def _rows_of(arrays: Terms, rows: np.ndarray) -> Terms:
    a, b, c = (x[rows] for x in arrays)
    return a, b, c


def _subset(arrays: Terms | None, rows: np.ndarray) -> Terms | None:
    return None if arrays is None else _rows_of(arrays, rows)


class LeastExcess:
    """Least over u >= 0 of the largest excess, for the infeasible rows (R,) of a batch.

    Parameters
    ----------
    coefs : the batch's :class:`Coefficients`.
    kinds : the time-scaling kinds (the enabled ones take part).
    rows : (R,) indices of the infeasible rows in the batch.
    pts : (R, m) breakpoints of the rows' bounds (window ends; nan/inf/<= 0 ignored).
    lin_lo, lin_hi : (R,) the one-interval kinds' common interval, crossed (lin_lo > lin_hi)
        when they conflict.

    Calling it runs the steps: (1) the grid kinds' excess on a log grid over the breakpoints'
    range (widened 10x) plus u = 0, the stability excess on its level set at u = 0; (2) a first
    level v0: the least of the largest excess at u = 0, at the best points of (1) and in the
    conflict gap (or at the fastest point of the common interval); (3) the set where every
    excess is <= v0, which holds the least, with the torque lines that can matter there; (4) the
    largest excess on a log grid over it plus the breakpoints, refined by zooming (two starts
    where stability binds). A kind that fails alone gets the same search on its own level set
    (the torque's, convex in u, by bisection).
    """

    def __init__(
        self,
        coefs: Coefficients,
        kinds: Sequence[TimeScaling],
        rows: np.ndarray,
        pts: np.ndarray,
        lin_lo: np.ndarray,
        lin_hi: np.ndarray,
    ):
        on = [k for k in kinds if k.enabled(coefs)]
        self.kinds: tuple[TimeScaling, ...] = tuple(kinds)
        self.grid_kinds = [k for k in on if k.search == "grid"]
        self.stable = any(k.search == "quadratics" for k in on)
        self.c, self.rows, self.R = coefs, rows, rows.size
        good = np.isfinite(pts) & (pts > 0.0)
        lo = np.min(np.where(good, pts, np.inf), axis=1)
        hi = np.max(np.where(good, pts, -np.inf), axis=1)
        none = ~np.isfinite(lo)
        self.lo = np.where(none, 1e-6, lo) * 0.1
        self.hi = np.where(none, 1e6, hi) * 10.0
        self.extra = np.where(good, pts, 0.0)
        self.lin_lo, self.lin_hi = lin_lo, lin_hi
        self.terms: Terms | None = None  # the stability terms of the rows, when it is on

    def _stability_terms(self) -> Terms:
        if self.terms is None:
            raise ValueError("LeastExcess: stability terms used with stability off")
        return self.terms

    def _fixed(self, rows: np.ndarray) -> dict[str, ExcessFn]:
        """{kind: f(u)} of the grid kinds on the batch rows ``rows``."""
        return {k.name: k.excess_fn(self.c, rows) for k in self.grid_kinds}

    def __call__(
        self, alone: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
        """(violation (R,), its u (R,), {kind: (rows infeasible for that kind alone, violation)})
        given ``alone`` {kind: (B,) bool, the kind admits some T alone}."""
        firsts = self._wide()
        self._first_level(firsts)
        self._level_set()
        v, u = self._total()
        per_kind: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for kind in self.kinds:
            sub = np.nonzero(~alone[kind.name][self.rows])[0]
            if sub.size:
                vk = self._alone(kind, sub)
                per_kind[kind.name] = (self.rows[sub], np.where(vk > 0.0, vk, np.finfo(float).tiny))
        return v, u, per_kind

    def _wide(self) -> list[np.ndarray]:
        """Step (1): the first points, each (R,)."""
        R, ar = self.R, np.arange(self.R)
        self.grid0 = log_grid(self.lo, self.hi, self.extra)
        self.ex0 = _clipped(self._fixed(self.rows), self.grid0)
        firsts = [np.zeros(R), self.grid0[ar, np.argmin(_largest(self.ex0), axis=1)]]
        self.terms = None
        if self.stable:
            self.terms = terms = self.c.stability_terms(self.rows)
            v_s = np.maximum(-terms[0].min(axis=1), 0.0)  # the excess at u = 0
            self.grid_s, self.ex_s, _ = stability_grid(
                terms, v_s, np.zeros(R), self.lo, self.hi, self.extra
            )
            firsts.append(self.grid_s[ar, np.argmin(self.ex_s, axis=1)])
        return firsts

    def _first_level(self, firsts: list[np.ndarray]) -> None:
        """Step (2): v0, u0 (R,), with the torque excess at the first points."""
        lo, hi, lin_lo, lin_hi = self.lo, self.hi, self.lin_lo, self.lin_hi
        with _quiet():
            gap = np.sqrt(lin_lo * lin_hi)
        u_mid = np.where(np.isfinite(gap) & (gap > 0.0), gap, np.sqrt(lo * hi))
        u_mid = np.where(np.isfinite(lin_hi) & (lin_hi > 0.0) & (lin_lo <= lin_hi), lin_hi, u_mid)
        self.first = first = np.stack([*firsts, u_mid], axis=1)
        self.lines = self.c.torque_lines(self.rows)
        cols = range(first.shape[1])
        self.t_first = np.stack([ex.torque_at(*self.lines, first[:, j]) for j in cols], 1)
        fixed = self._fixed(self.rows)
        if self.stable:
            fixed["stability"] = ex.stability_fn(*self._stability_terms())
        v_first = np.maximum(_largest(_clipped(fixed, first)), np.maximum(self.t_first, 0.0))
        ar, k0 = np.arange(self.R), np.argmin(v_first, axis=1)
        self.v0, self.u0 = v_first[ar, k0], first[ar, k0]

    def _level_set(self) -> None:
        """Step (3): [ua, ub] (R,) where every excess is <= v0, and the torque lines there."""
        v0, u0 = self.v0, self.u0
        ua, ub = ex.torque_range(*self.lines, v0, u0, self.hi)
        for kind in self.grid_kinds:
            rng = kind.level_range(self.c, self.rows, v0, u0)
            if rng is not None:
                ua, ub = np.maximum(ua, rng[0]), np.minimum(ub, rng[1])
        if self.stable:
            sa, sb = stability_range(self._stability_terms(), v0, u0)
            ua, ub = np.maximum(ua, sa), np.minimum(ub, sb)
        self.ua = ua
        self.ub = ub = np.maximum(ub, ua + 1e-12 * self.hi)  # the level set may be u0 alone
        self.kept_lines = ex.prune_lines(*self.lines, ua, ub)

    def _total(self) -> tuple[np.ndarray, np.ndarray]:
        """Step (4): the least of the largest excess of all kinds, and where: (v, u) (R,)."""
        ar = np.arange(self.R)
        grid = range_grid(
            self.lo, self.ua, self.ub, np.concatenate([self.extra, self.u0[:, None]], 1)
        )
        first = Restricted(self._fixed(self.rows), self.terms)
        ex_all = _clipped(first.functions(self.ua, self.ub), grid)
        kept = first.terms
        ex_all["torque"] = _clipped({"t": ex.torque_fn(*self.kept_lines)}, grid)["t"]
        v_tot = _largest(ex_all)
        lines, rows = self.kept_lines, self.rows

        def make(sub: np.ndarray) -> Restricted:
            return Restricted(self._fixed(rows[sub]), _subset(kept, sub), _rows_of(lines, sub))

        binding: np.ndarray | None = None
        if self.stable:  # two starts where stability binds at the best grid point
            kb = np.argmin(v_tot, axis=1)
            binding = ex_all["stability"][ar, kb] >= v_tot[ar, kb]
        return refine(grid, v_tot, make, binding)

    def _alone(self, kind: TimeScaling, sub: np.ndarray) -> np.ndarray:
        """(|sub|,) least of ``kind``'s own excess on the rows ``sub`` (indices into R)."""
        i, rows = np.arange(sub.size), self.rows[sub]
        if kind.search == "lines":  # convex in u: bisection on its level set
            j = np.argmin(self.t_first[sub], axis=1)
            v0t, u0t = np.maximum(self.t_first[sub][i, j], 0.0), self.first[sub][i, j]
            sub_lines = _rows_of(self.lines, sub)
            ta, tb = ex.torque_range(*sub_lines, v0t, u0t, self.hi[sub])
            if np.all((ta >= self.ua[sub]) & (tb <= self.ub[sub])):
                # lines pruned on [ua, ub] serve on any sub-range
                return ex.lines_min(*_rows_of(self.kept_lines, sub), ta, tb)
            return ex.lines_min(*ex.prune_lines(*sub_lines, ta, tb), ta, tb)
        if kind.search == "quadratics":  # on its level set at its best so far
            j = np.argmin(self.ex_s[sub], axis=1)
            v0s, u0s = self.ex_s[sub][i, j], self.grid_s[sub][i, j]
            g_sub, ex_sub, kept = stability_grid(
                _rows_of(self._stability_terms(), sub),
                v0s,
                u0s,
                self.lo[sub],
                self.hi[sub],
                self.extra[sub],
            )

            def make(s: np.ndarray) -> Restricted:
                return Restricted({}, _rows_of(kept, s))

            vk, _ = refine(g_sub, ex_sub, make, np.ones(sub.size, dtype=bool))
            return vk
        g_sub, ex_sub = self.grid0[sub], self.ex0[kind.name][sub]

        def make_grid(s: np.ndarray) -> Restricted:
            return Restricted({kind.name: kind.excess_fn(self.c, rows[s])})

        vk, _ = refine(g_sub, ex_sub, make_grid, np.zeros(sub.size, dtype=bool))
        return vk


def breakpoints(
    raw: dict[str, tuple[np.ndarray, np.ndarray]],
    stab_u: np.ndarray,
    st_sets: QuadraticSets | None,
    bad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the rows bad: (pts (R, m), lin_lo, lin_hi (R,)) of :class:`LeastExcess` from the
    one-interval kinds' raw u intervals {kind: (lo, hi)}, the stability windows (B, K, 2) and
    per-sample sets (or None)."""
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


def log_grid(lo: np.ndarray, hi: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """(R, G) sorted: u = 0, _GRID log-spaced points on [lo, hi] and the extra points (R, m)."""
    t = np.linspace(0.0, 1.0, _GRID)
    logs = np.exp(np.log(lo)[:, None] + np.log(hi / lo)[:, None] * t)
    grid = np.concatenate([np.zeros((lo.size, 1)), logs, extra], axis=1)
    grid.sort(axis=1)
    return grid


def refine(
    grid: np.ndarray,
    values: np.ndarray,
    make_fun: Callable[[np.ndarray], Restricted],
    second: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Refine the least of values (R, G) on grid (R, G): zoom (:func:`zoom`) on the two cells on
    each side of the best grid point, and, for the rows where second (R,) is True, of the best
    other local minimum three cells or more away. make_fun(rows) gives, for those rows, the
    specialiser of :func:`zoom`. Returns (v, u) (R,)."""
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
    u_z, v_z = zoom(make_fun(rr), a, b)
    best_u, best_v = grid[r, k1], values[r, k1]
    for sl in (slice(0, R), slice(R, None)):  # the first starts, then the second ones
        rows, uz, vz = rr[sl], u_z[sl], v_z[sl]
        better = vz < best_v[rows]
        best_u[rows[better]], best_v[rows[better]] = uz[better], vz[better]
    return best_v, best_u


def stability_grid(
    terms: Terms,
    v0: np.ndarray,
    u0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    extra: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, Terms]:
    """(grid (R, G), stability excess on it (R, G), the samples that matter there (R, S'))
    on the hull of the u where the stability excess is <= v0 (R,) (attained at u0), capped at
    hi."""
    sa, sb = stability_range(terms, v0, u0)
    sb = np.maximum(np.minimum(sb, hi), u0)
    sb = np.maximum(sb, sa + 1e-12 * hi)
    grid = range_grid(lo, sa, sb, np.concatenate([extra, u0[:, None]], 1))
    kept = ex.prune_quadratics(*terms, sa, sb)
    with np.errstate(invalid="ignore", over="ignore"):
        values = np.maximum(ex.stability_fn(*kept)(grid), 0.0)
    return grid, values, kept


def range_grid(lo: np.ndarray, ua: np.ndarray, ub: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """(R, G) grid on [ua, ub] (R,): log_grid from max(lo, ua) up, its u = 0 moved to ua, and
    the extra points clipped into the range."""
    pts = np.clip(np.concatenate([extra, ua[:, None]], axis=1), ua[:, None], ub[:, None])
    grid = log_grid(np.clip(lo, ua + 1e-9 * ub, 0.5 * ub), ub, pts)
    grid[:, 0] = ua
    return grid


def stability_range(terms: Terms, v0: np.ndarray, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) (R,): the hull of the u where the stability excess (terms (H0, H2, H4) (R, S),
    normalised) is <= v0 (R,), i.e. the windows of H0 + v0 + H2 u + H4 u^2 >= 0; it holds u0."""
    H0, H2, H4 = terms
    win, _ = stability_windows(*quadratic_sets(H4, H2, H0 + v0[:, None]))
    some = ~np.isnan(win[..., 0])
    a = np.min(np.where(some, win[..., 0], np.inf), axis=1)
    b = np.max(np.where(some, win[..., 1], -np.inf), axis=1)
    return np.minimum(a, u0), np.maximum(b, u0)


def zoom(
    specialise: Callable[[np.ndarray, np.ndarray], ExcessFn], a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Least on [a, b] (R,) of a function of u: _ZOOM_LEVELS times, a uniform grid of _DENSE
    points and the two cells around its best point as the next range (each level divides the
    range by (_DENSE - 1) / 2). specialise(a, b) gives the function ((R, m) -> (R, m)) valid on
    [a, b] (the ranges are nested, so it may prune what it keeps from one call to the next).
    Returns (u, value) (R,) of the best point seen."""
    t = np.linspace(0.0, 1.0, _DENSE)
    i = np.arange(a.size)
    best_u: np.ndarray | None = None
    best_v: np.ndarray | None = None
    for _ in range(_ZOOM_LEVELS):
        g = a[:, None] + (b - a)[:, None] * t
        v = specialise(a, b)(g)
        j = np.argmin(v, axis=1)
        u_j, v_j = g[i, j], v[i, j]
        if best_u is None or best_v is None:
            best_u, best_v = u_j, v_j
        else:
            better = v_j < best_v
            best_u, best_v = np.where(better, u_j, best_u), np.where(better, v_j, best_v)
        a, b = g[i, np.maximum(j - 1, 0)], g[i, np.minimum(j + 1, _DENSE - 1)]
    if best_u is None or best_v is None:
        raise ValueError("zoom: no zoom level (_ZOOM_LEVELS < 1)")
    return best_u, best_v
