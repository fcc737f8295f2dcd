"""The clipping process (:mod:`wmm_gym.rpa.clipping`) as a numba kernel, one row at a time.

:class:`Clipper` is a :class:`wmm_gym.rpa.clipping.Clipper` whose call computes, per row and in
one compiled loop, what the reference computes with array passes over the batch: the u
interval of each one-interval kind (velocity, acceleration, torque, E/T), the stability windows
of eq. (21) (per-term quadratic sets, the gaps between their bands), their intersection, the
cost polynomial J(T), its least over the windows (T*, J(T*)) and the margins of every
time-scaling kind there. The numbers are the reference's to rounding (the same formulas, in the
same order; sums over the samples are sequential where numpy's matrix products may associate
them otherwise).

Infeasible rows (no admissible T) are graded by the reference itself, on those rows only: the
least-excess search of :mod:`wmm_gym.rpa.grading` (its zooms and prunings) is computed row by
row there, so the rows' violations, T_eval and margins are the reference's exactly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from wmm_gym.rpa import clipping
from wmm_gym.rpa.clipping import BoundReport, ClipResult
from wmm_gym.rpa.constraints import KINDS
from wmm_gym.rpa.excess import Terms
from wmm_gym.tasks.problem import Cost, Limits

__all__ = ["Clipper"]

_INF = np.inf
#: the kinds' order in the kernel's arrays (that of the registry)
_SINGLE = ("velocity", "acceleration", "torque", "et")
#: initial capacity of the window arrays (rows with more windows make the call run again)
_CAPACITY = 4


# ---------------------------------------------------------------------------------------------
# Scalar helpers with numpy's NaN rules (maximum/minimum propagate NaN, fmax/fmin ignore it)


@njit(cache=True, error_model="numpy")
def _nmax(a, b):
    return a if (a >= b or a != a) else b


@njit(cache=True, error_model="numpy")
def _nmin(a, b):
    return a if (a <= b or a != a) else b


@njit(cache=True, error_model="numpy")
def _fmax(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@njit(cache=True, error_model="numpy")
def _fmin(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a <= b else b


@njit(cache=True, error_model="numpy")
def _clean(xl, xh):
    """windows.clean of one interval: intersected with u >= 0, nan ends where empty."""
    xl = _nmax(xl, 0.0)
    if xl <= xh and xh > 0.0:
        return xl, xh
    return np.nan, np.nan


@njit(cache=True, error_model="numpy")
def _ratio(lo, hi, Q, c, use_q):
    """windows.ratio_interval of one row: lo <= c x + Q <= hi for every column (M,)."""
    low, high = -_INF, _INF
    for m in range(c.size):
        nl = lo[m] - Q[m] if use_q else lo[m]
        nh = hi[m] - Q[m] if use_q else hi[m]
        cm = c[m]
        if cm == 0.0:  # 0/0 at an exactly active bound: decided explicitly
            ok = nl <= 0.0 and nh >= 0.0
            lm, hm = (-_INF, _INF) if ok else (_INF, -_INF)
        else:
            rl, rh = nl / cm, nh / cm
            lm, hm = _fmin(rl, rh), _fmax(rl, rh)
        low, high = _nmax(low, lm), _nmin(high, hm)
    return low, high


@njit(cache=True, error_model="numpy")
def _rest(cmax, cmin, lo, hi):
    """windows.rest_interval's upper end of one row: per-joint extremes (n,)."""
    xh = _INF
    for i in range(cmax.size):
        up = hi[i] / cmax[i] if cmax[i] > 0.0 else _INF
        dn = lo[i] / cmin[i] if cmin[i] < 0.0 else _INF
        xh = _nmin(xh, _nmin(up, dn))
    return xh


@njit(cache=True, error_model="numpy")
def _quadratic_set(a, b, c):
    """windows.quadratic_sets of one term: (floor, cap, band_lo, band_hi) of
    {u >= 0 : a u^2 + b u + c >= 0} (band ends nan when there is no band)."""
    disc = b * b - 4.0 * a * c
    q = -0.5 * (b + math.copysign(math.sqrt(max(disc, 0.0)), b))
    ra, rb = q / a, c / q  # IEEE division (error_model="numpy"): inf or nan at zero
    r1, r2 = _fmin(ra, rb), _fmax(ra, rb)
    real = disc >= 0.0
    if a < 0.0:
        return (r1, r2, np.nan, np.nan) if real else (_INF, -_INF, np.nan, np.nan)
    if a > 0.0:
        if disc > 0.0:
            if r1 > 0.0:
                return 0.0, _INF, r1, r2
            return r2, _INF, np.nan, np.nan
        return 0.0, _INF, np.nan, np.nan
    floor, cap = 0.0, _INF  # a == 0: linear
    lin = -c / b
    if b > 0.0:
        floor = lin
    elif b < 0.0:
        cap = lin
    elif c < 0.0:
        floor = _INF
    return floor, cap, np.nan, np.nan


@njit(cache=True, error_model="numpy")
def _stability_windows(H0, H2, H4, out):
    """windows.stability_windows of one row's terms (M,): the admissible u windows into out
    (M + 1, 2); returns their count."""
    M = H0.size
    fl, cp = -_INF, _INF
    blo = np.empty(M)
    bhi = np.empty(M)
    nb = 0
    for m in range(M):
        f, c, lo, hi = _quadratic_set(H4[m], H2[m], H0[m])
        fl, cp = _nmax(fl, f), _nmin(cp, c)
        if lo == lo:
            blo[nb], bhi[nb] = max(lo, 0.0), hi
            nb += 1
    fl, cp = _clean(fl, cp)
    # windows.gaps: the closed windows outside the open bands, ends before starts at ties
    pos = np.empty(2 * nb)
    wt = np.empty(2 * nb, dtype=np.int64)
    for k in range(nb):
        valid = bhi[k] > blo[k]
        pos[k], wt[k] = (bhi[k], -1) if valid else (_INF, 0)
        pos[nb + k], wt[nb + k] = (blo[k], 1) if valid else (_INF, 0)
    order = np.argsort(pos, kind="mergesort")
    n, count, start = 0, 0, 0.0
    for j in range(2 * nb + 1):
        end = pos[order[j]] if j < 2 * nb else _INF
        if count == 0 and end > 0.0 and start < _INF:
            lo, hi = _nmax(start, fl), _nmin(end, cp)
            if lo <= hi and hi > 0.0:
                out[n, 0], out[n, 1] = lo, hi
                n += 1
        if j < 2 * nb:
            count += wt[order[j]]
            start = end
    return n


@njit(cache=True, error_model="numpy")
def _j_of_u(u, A):
    """cost.j_of_u of one u."""
    if u != u:
        return np.nan
    if u == 0.0:
        return 0.0 if A[0] == 0.0 else _INF
    if u == _INF:
        return _INF if (A[1] != 0.0 or A[2] != 0.0 or A[3] != 0.0) else 0.0
    s = math.sqrt(u)
    return A[0] / s + s * (A[1] + u * (A[2] + u * A[3]))


@njit(cache=True, error_model="numpy")
def _stationary(A, cubic, roots):
    """cost.stationary_u of one row into roots (3,) (nan padding)."""
    a0, a2, a4, a6 = A[0], A[1], A[2], A[3]
    roots[:] = np.nan
    disc = a2 * a2 + 12.0 * a0 * a4
    sq = math.sqrt(disc) if disc >= 0.0 else np.nan
    roots[0] = 2.0 * a0 / (a2 + sq) if a2 >= 0.0 else (sq - a2) / (6.0 * a4)  # eq. (16)
    if cubic and a6 > 0.0:
        k = 5.0 * a6
        comp = np.zeros((3, 3))
        comp[0, 0], comp[0, 1], comp[0, 2] = -3.0 * a4 / k, -a2 / k, a0 / k
        comp[1, 0], comp[2, 1] = 1.0, 1.0
        r = np.linalg.eigvals(comp.astype(np.complex128)).real
        for _ in range(3):  # Newton polish on the cubic
            for i in range(3):
                h = a0 - r[i] * (a2 + r[i] * (3.0 * a4 + r[i] * k))
                dh = -(a2 + r[i] * (6.0 * a4 + 3.0 * r[i] * k))
                step = h / dh if dh != 0.0 else 0.0  # np.where(dh != 0, h / dh, 0)
                r[i] = r[i] - (step if math.isfinite(step) else 0.0)
        roots[0], roots[1], roots[2] = r[0], r[1], r[2]


@njit(cache=True, error_model="numpy")
def _optimum(win, n, A, cubic):
    """cost.optimum of one row's n windows (win (>= n, 2)): (u*, J*), nan when none."""
    if n == 0:
        return np.nan, np.nan
    roots = np.empty(3)
    _stationary(A, cubic, roots)
    best_u, best_J, best_f = np.nan, np.nan, _INF
    first = True
    for w in range(n):
        lo, hi = win[w, 0], win[w, 1]
        for j in range(5):
            if j < 2:
                u = lo if j == 0 else hi
            else:
                r = roots[j - 2]
                u = r if r != r else min(max(r, lo), hi)
            J = _j_of_u(u, A)
            f = _INF if J != J else J
            if first or f < best_f:
                best_u, best_J, best_f, first = u, J, f, False
    return best_u, best_J


@njit(cache=True, error_model="numpy")
def _joint_margin(x, cmax, cmin, lo, hi, ref):
    """Minus excess.joint_excess at x of one row's per-joint extremes (n,)."""
    out = np.nan
    for i in range(cmax.size):
        e = _nmax(cmax[i] * x - hi[i], lo[i] - cmin[i] * x) / ref[i]
        out = e if i == 0 else _nmax(out, e)
    return -out


@njit(cache=True, error_model="numpy")
def _row_extremes(a, cmax, cmin):
    """Per-joint max and min over the samples of one row a (S, n)."""
    for i in range(a.shape[1]):
        mx, mn = a[0, i], a[0, i]
        for s in range(1, a.shape[0]):
            mx, mn = _nmax(mx, a[s, i]), _nmin(mn, a[s, i])
        cmax[i], cmin[i] = mx, mn


@njit(cache=True, error_model="numpy")
def _cost_row(nu2, D2, Q2, cE, cP, flags, E, A):
    """E/T = e0 + e2 u + e4 u^2 (E (3,)) and J's polynomial (A (4,)) of one row
    (:class:`~wmm_gym.rpa.cost.CostPolynomial`; sums over the samples in order)."""
    need_E, need_P, alpha, beta = flags[3], flags[4], flags[6], flags[7]
    if need_E:
        e0, e2, e4 = 0.0, 0.0, 0.0
        for m in range(D2.size):
            e4 += D2[m] * D2[m] * cE[m]
            e2 += D2[m] * Q2[m] * cE[m]
            e0 += Q2[m] * Q2[m] * cE[m]
        E[0], E[1], E[2] = e0, 2.0 * e2, e4
    A[0], A[1], A[2], A[3] = 1.0 - alpha, 0.0, 0.0, 0.0
    if alpha > 0.0 and beta < 1.0:
        for k in range(3):
            A[k] += alpha * (1.0 - beta) * E[k]
    if need_P:
        p2, p4, p6 = 0.0, 0.0, 0.0
        for m in range(D2.size):
            mm, nn = nu2[m] * D2[m], nu2[m] * Q2[m]
            p6 += mm * mm * cP[m]
            p4 += mm * nn * cP[m]
            p2 += nn * nn * cP[m]
        A[1] += alpha * beta * p2
        A[2] += alpha * beta * (2.0 * p4)
        A[3] += alpha * beta * p6


@njit(cache=True, error_model="numpy")
def _single_row(ext, nu2, nuu2, D2, Q2, E, lims, lo_f, hi_f, flags, out):
    """The cleaned u intervals (out (4, 2)) of velocity, acceleration, torque and E/T of one
    row (constraints.Velocity, Acceleration, Torque, EnergyPerTime .interval, then clean);
    ext (4, n): the per-joint max and min of nu_xi, then of nu_xixi."""
    if flags[0]:  # velocity bounds hold at rest: only a cap on u
        sh = _rest(ext[0], ext[1], lims[0], lims[1])
        lo, hi = 0.0, sh * abs(sh)
    else:
        sl, sh = _ratio(lo_f[0], hi_f[0], Q2, nu2, False)
        sl = _nmax(sl, 0.0)
        lo, hi = sl * sl, sh * abs(sh)
    out[0, 0], out[0, 1] = _clean(lo, hi)
    if flags[1]:
        lo, hi = 0.0, _rest(ext[2], ext[3], lims[3], lims[4])
    else:
        lo, hi = _ratio(lo_f[1], hi_f[1], Q2, nuu2, False)
    out[1, 0], out[1, 1] = _clean(lo, hi)
    out[2, 0], out[2, 1] = _clean(*_ratio(lo_f[2], hi_f[2], Q2, D2, True))
    if flags[2]:
        f, c, _, _ = _quadratic_set(-E[2], -E[1], flags[5] - E[0])
        out[3, 0], out[3, 1] = _clean(f, c)
    else:
        out[3, 0], out[3, 1] = _clean(0.0, _INF)


@njit(cache=True, error_model="numpy")
def _margins_row(u, ext, D2, Q2, E, H0, H2, H4, HS, stab, lims, lo_f, hi_f, iref_f, flags,
                 out):  # fmt: skip
    """Each time-scaling kind's margin at u of one row into out (5,) (TimeScaling.margin)."""
    out[0] = _joint_margin(math.sqrt(u), ext[0], ext[1], lims[0], lims[1], lims[2])
    out[1] = _joint_margin(u, ext[2], ext[3], lims[3], lims[4], lims[5])
    e = np.nan
    for m in range(D2.size):
        t = D2[m] * u + Q2[m]
        em = _fmax(t - hi_f[2, m], lo_f[2, m] - t) * iref_f[m]
        e = em if m == 0 else _nmax(e, em)
    out[2] = -e
    out[3] = _INF
    if stab:
        for m in range(H0.size):
            hs = HS[m]
            pm = H0[m] / hs + u * (H2[m] / hs + u * (H4[m] / hs))
            out[3] = pm if m == 0 else _nmin(out[3], pm)
    et_max = flags[5]
    out[4] = -((E[0] + u * (E[1] + u * E[2]) - et_max) / et_max) if flags[2] else _INF


@njit(cache=True, error_model="numpy")
def _to_T(win_u, n, out):
    """windows.T_windows of one row's n sorted disjoint u windows (win_u (>= n, 2)) into out
    (>= n, 2): T = u^(-1/2), so the order reverses."""
    for k in range(n):
        lo, hi = win_u[n - 1 - k, 0], win_u[n - 1 - k, 1]
        out[k, 0], out[k, 1] = 1.0 / math.sqrt(hi), 1.0 / math.sqrt(lo)


@njit(cache=True, nogil=True, error_model="numpy")
def _clip_rows(nu, nuu, D, Q, H0, H2, H4, HS, stab, lims, lo_f, hi_f, iref_f, cE, cP, flags,
               win, stab_win, single, counts, scalars):  # fmt: skip
    """Every row's clipping, as T windows (windows.T_windows): ``single`` (B, 4, 1, 2) the
    one-interval kinds', ``stab_win`` (B, C, 2) the stability windows, ``win`` (B, C, 2) the
    admissible windows (nan-padded), ``counts`` (B, 2) the numbers of the last two (beyond C:
    not stored), ``scalars`` (B, 8): u*, J*, the margins of velocity, acceleration, torque,
    stability and E/T at u* (rows with a window), T* (nan where none)."""
    B, S, n, C = nu.shape[0], nu.shape[1], nu.shape[2], win.shape[1]
    ext = np.empty((4, n))
    A, E = np.empty(4), np.zeros(3)
    swin = np.empty((H0.shape[1] + 1, 2))
    uwin = np.empty((4, 2))
    # each row's coefficients copied (S, n) C-contiguous: the arrays may come in any layout
    # (the dynamics' coordinate-major fields), a row's copy is in cache
    rows = np.empty((4, S, n))
    nu_b, nuu_b, D_b, Q_b = rows[0], rows[1], rows[2], rows[3]
    nu2, nuu2, D2, Q2 = (nu_b.reshape(-1), nuu_b.reshape(-1), D_b.reshape(-1),
                         Q_b.reshape(-1))  # fmt: skip
    for b in range(B):
        for j in range(n):
            for i in range(S):
                nu_b[i, j], nuu_b[i, j] = nu[b, i, j], nuu[b, i, j]
                D_b[i, j], Q_b[i, j] = D[b, i, j], Q[b, i, j]
        _row_extremes(nu_b, ext[0], ext[1])
        _row_extremes(nuu_b, ext[2], ext[3])
        _cost_row(nu2, D2, Q2, cE, cP, flags, E, A)
        _single_row(ext, nu2, nuu2, D2, Q2, E, lims, lo_f, hi_f, flags, uwin)
        _to_T(uwin, 1, single[b, 0])
        _to_T(uwin[1:], 1, single[b, 1])
        _to_T(uwin[2:], 1, single[b, 2])
        _to_T(uwin[3:], 1, single[b, 3])
        uL, uU = uwin[0, 0], uwin[0, 1]
        for k in range(1, 4):
            uL, uU = _nmax(uL, uwin[k, 0]), _nmin(uU, uwin[k, 1])
        uL, uU = _clean(uL, uU)
        # the stability windows, intersected with the common interval
        if stab:
            ns = _stability_windows(H0[b], H2[b], H4[b], swin)
        else:  # no bound: u >= 0, all T
            swin[0, 0], swin[0, 1], ns = 0.0, _INF, 1
        if ns <= C:
            _to_T(swin, ns, stab_win[b])
        nw = 0
        for k in range(ns):
            lo, hi = _nmax(swin[k, 0], uL), _nmin(swin[k, 1], uU)
            if lo <= hi and hi > 0.0:
                swin[nw, 0], swin[nw, 1] = lo, hi  # in place: nw <= k
                nw += 1
        counts[b, 0], counts[b, 1] = nw, ns
        if nw <= C:
            _to_T(swin, nw, win[b])
        u, J = _optimum(swin, nw, A, flags[4])
        scalars[b, 0], scalars[b, 1] = u, J
        if nw > 0:
            scalars[b, 7] = 1.0 / math.sqrt(u)
            _margins_row(u, ext, D2, Q2, E, H0[b], H2[b], H4[b], HS[b], stab, lims, lo_f, hi_f,
                         iref_f, flags, scalars[b, 2:])  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The stage


class Clipper(clipping.Clipper):
    """:class:`wmm_gym.rpa.clipping.Clipper` with its call compiled (same parameters, same
    :class:`ClipResult`); arrays of another number of samples go to the reference."""

    def __init__(self, xi: ArrayLike, limits: Limits, cost: Cost, checks: int = 0) -> None:
        super().__init__(xi, limits, cost, checks=checks)
        b, S = self.bounds, self.S
        self._lims = np.stack([b.v_lo, b.v_hi, b.v_ref, b.a_lo, b.a_hi, b.a_ref])
        self._lo_f = np.stack([np.tile(b.v_lo, S), np.tile(b.a_lo, S), b.t_lo_f])
        self._hi_f = np.stack([np.tile(b.v_hi, S), np.tile(b.a_hi, S), b.t_hi_f])
        self._iref_f = np.ascontiguousarray(b.t_iref_f, dtype=float)
        cm = self.cost
        et = b.et_max
        # v_rest, a_rest, et on, need_E, need_P, et_max (1 when off), alpha, beta
        flags = [b.v_rest, b.a_rest, et is not None, cm.need_E, cm.need_P,
                 1.0 if et is None else et, cm.alpha, cm.beta]  # fmt: skip
        self._flags = np.array(flags, dtype=float)
        self._cE = np.ascontiguousarray(cm._cE, dtype=float)
        self._cP = np.ascontiguousarray(cm._cP, dtype=float)
        self._capacity = _CAPACITY

    def __call__(
        self,
        nu_xi: np.ndarray,
        nu_xixi: np.ndarray,
        D_tau: np.ndarray,
        Q_tau: np.ndarray,
        H: Terms | None = None,
        *,
        H_scale: ArrayLike | None = None,
    ) -> ClipResult:
        """Clip a batch of B candidates, as :meth:`wmm_gym.rpa.clipping.Clipper.__call__`."""
        if D_tau.shape[1] != self.S:
            return super().__call__(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=H_scale)
        counts, win, stab_win, single, sc = self._kernel(nu_xi, nu_xixi, D_tau, Q_tau, H,
                                                         H_scale)  # fmt: skip
        return self._result(counts, win, stab_win, single, sc,
                            (nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale))  # fmt: skip

    def times(self, nu_xi: np.ndarray, nu_xixi: np.ndarray, D_tau: np.ndarray,
              Q_tau: np.ndarray, H: Terms | None = None, *, H_scale: ArrayLike | None = None,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """(T, J, feasible) of :meth:`__call__`'s result (the same arguments), without the rest
        of it (windows, reports, and the grading of the rows without an admissible T)."""
        if D_tau.shape[1] != self.S:
            r = super().__call__(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=H_scale)
            return r.T, r.J, r.feasible
        counts, _, _, _, sc = self._kernel(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale)
        return sc[:, 7], sc[:, 1], counts[:, 0] > 0

    def _kernel(self, nu_xi: np.ndarray, nu_xixi: np.ndarray, D_tau: np.ndarray,
                Q_tau: np.ndarray, H: Terms | None,
                H_scale: ArrayLike | None) -> tuple[np.ndarray, ...]:  # fmt: skip
        """:func:`_clip_rows`' outputs (counts, win, stab_win, single, scalars), with room for
        every row's windows."""
        B = D_tau.shape[0]
        f = np.asarray  # any layout: the kernel copies each row
        arrays = (f(nu_xi, dtype=float), f(nu_xixi, dtype=float), f(D_tau, dtype=float),
                  f(Q_tau, dtype=float), *_stability_arrays(H, H_scale, B))  # fmt: skip
        while True:
            C = self._capacity
            win, stab_win = np.full((B, C, 2), np.nan), np.full((B, C, 2), np.nan)
            single = np.empty((B, 4, 1, 2))
            counts = np.zeros((B, 2), dtype=np.int64)
            sc = np.full((B, 8), np.nan)
            _clip_rows(*arrays, H is not None, self._lims, self._lo_f, self._hi_f,
                       self._iref_f, self._cE, self._cP, self._flags, win, stab_win, single,
                       counts, sc)  # fmt: skip
            need = int(counts.max(initial=0))
            if need <= C:
                return counts, win, stab_win, single, sc
            self._capacity = need

    def _result(self, counts: np.ndarray, win: np.ndarray, stab_win: np.ndarray,
                single: np.ndarray, sc: np.ndarray, args: tuple[Any, ...]) -> ClipResult:
        """The ClipResult of the kernel's arrays, the infeasible rows graded by the
        reference (``args``: the call's arrays)."""
        B = counts.shape[0]
        feasible = counts[:, 0] > 0
        K, Ks = (max(int(k), 1) for k in counts.max(axis=0, initial=0))
        T, J = sc[:, 7], sc[:, 1]
        margins = {k: sc[:, 2 + i] for i, k in enumerate(KINDS)}
        violation = {k: np.zeros(B) for k in KINDS}
        total = np.zeros(B)
        T_eval = T.copy()
        bad = np.nonzero(~feasible)[0]
        if bad.size:  # the grading search: the reference's, on the infeasible rows
            ref = super().__call__(*_rows(args, bad), H_scale=_scale_rows(args[5], bad))
            total[bad], T_eval[bad] = ref.violation, ref.T_eval
            for k in KINDS:
                violation[k][bad] = ref.reports[k].violation
                margins[k][bad] = ref.reports[k].margin
        own = {k: single[:, i] for i, k in enumerate(_SINGLE)}
        own["stability"] = stab_win[:, :Ks]
        reports = {k: BoundReport(own[k], violation[k], margins[k]) for k in KINDS}
        return ClipResult(T=T, J=J, feasible=feasible, windows=win[:, :K], violation=total,
                          T_eval=T_eval, reports=reports)  # fmt: skip


def _stability_arrays(H: Terms | None, H_scale: ArrayLike | None,
                      B: int) -> tuple[np.ndarray, ...]:  # fmt: skip
    """(H0, H2, H4, H_scale) flattened to (B, M) (empty when stability is off)."""
    if H is None:
        e = np.zeros((B, 0))
        return e, e, e, e
    hs = clipping._stability_scale(H, H_scale)
    return tuple(np.ascontiguousarray(np.reshape(h, (B, -1)), dtype=float) for h in (*H, hs))


def _rows(args: tuple[Any, ...], rows: np.ndarray) -> tuple[Any, ...]:
    """The call's arrays (nu_xi, nu_xixi, D_tau, Q_tau, H) of the batch rows ``rows``."""
    nu_xi, nu_xixi, D_tau, Q_tau, H, _ = args
    Hr = None if H is None else tuple(np.broadcast_to(h, np.shape(H[0]))[rows] for h in H)
    return nu_xi[rows], nu_xixi[rows], D_tau[rows], Q_tau[rows], Hr


def _scale_rows(H_scale: ArrayLike | None, rows: np.ndarray) -> ArrayLike | None:
    """H_scale of the rows ``rows``: a scalar as it is, a per-row array cut."""
    if H_scale is None or np.ndim(H_scale) == 0:
        return H_scale
    return np.asarray(H_scale)[rows]
