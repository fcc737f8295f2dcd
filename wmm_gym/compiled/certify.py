"""The certification's search for peaks between samples, one numba kernel per round.

:class:`Certifier` is :class:`wmm_gym.rpa.certify.Certifier` whose per-round step "every
channel's normalised excess on the samples, then its near-active discrete local maxima"
(:meth:`~wmm_gym.rpa.certify.Certifier.excess` then ``_brackets``) runs fused per row, without
the (rows, samples, channels) arrays: the same formulas in the same order, so the same excess
bits, the same brackets in the same order (rows, then samples in increasing xi, then channels).
Its zoom into each bracket takes, per level, the profiles at the points and the dynamics
kernel's outputs as they come (:func:`wmm_gym.compiled.dynamics.outputs`, no fields built),
then one kernel computes the bracket's channel there, picks the point and narrows the bracket
(:func:`_zoom_level`): the reference's formulas and choice, so the same located peaks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from wmm_gym.compiled import dynamics
from wmm_gym.compiled.clipping import Clipper, _nmax
from wmm_gym.rpa import certify as ref
from wmm_gym.rpa.constraints import stability_terms
from wmm_gym.rpa.profiles import ControlPoints

__all__ = ["Certifier"]

_A3, _A2, _A1 = types.float64[:, :, :], types.float64[:, :], types.float64[:]
_I1 = types.int64[:]
# One explicit signature, any-layout arrays: the coefficients arrive as the dynamics' views,
# row copies or joined arrays by round.
_SIGNATURE = types.int64(_I1, _A2, _A3, _A3, _A3, _A3, _A3, _A3, _A3, types.boolean, _A1, _A1,
                         _A1, _A1, types.float64, types.float64, _A2, _I1, _A1, _A1,
                         _I1)  # fmt: skip


@njit(_SIGNATURE, cache=True, nogil=True, error_model="numpy")
def _peaks(live, xs, nu, nuu, D, Q, H0, H2, H4, stab, u, lo, hi, iref, H_scale, near, E,
           rows, blo, bhi, chan):  # fmt: skip
    """Brackets (rows, blo, bhi, chan) of the near-active discrete local maxima of each live
    row's excess; returns their count (more than the outputs hold: nothing written beyond)."""
    n = nu.shape[2]
    C = E.shape[1]
    N = xs.shape[1]
    cap = rows.size
    count = 0
    for r in range(live.size):
        b = live[r]
        su, ub = math.sqrt(u[b]), u[b]
        order = np.argsort(xs[b], kind="mergesort")
        for t in range(N):
            i = order[t]
            if math.isinf(xs[b, i]):
                for c in range(C):
                    E[t, c] = -np.inf
                continue
            for j in range(n):  # the channels c = k n + j, block by block
                v = nu[b, i, j] * su
                e = _nmax(v - hi[j], lo[j] - v) * iref[j]
                E[t, j] = e if iref[j] > 0.0 else -np.inf
            for j in range(n):
                c = n + j
                v = nuu[b, i, j] * ub
                e = _nmax(v - hi[c], lo[c] - v) * iref[c]
                E[t, c] = e if iref[c] > 0.0 else -np.inf
            for j in range(n):
                c = 2 * n + j
                v = D[b, i, j] * ub + Q[b, i, j]
                e = _nmax(v - hi[c], lo[c] - v) * iref[c]
                E[t, c] = e if iref[c] > 0.0 else -np.inf
            if stab:
                h = -(H0[b, i, 0] + (H2[b, i, 0] + H4[b, i, 0] * ub) * ub) / H_scale
                for e_ in range(1, H0.shape[2]):
                    h = _nmax(h, -(H0[b, i, e_] + (H2[b, i, e_] + H4[b, i, e_] * ub) * ub)
                              / H_scale)
                E[t, C - 1] = h
        for t in range(N):
            for c in range(C):
                e = E[t, c]
                left = E[t - 1, c] if t > 0 else -np.inf
                right = E[t + 1, c] if t < N - 1 else -np.inf
                if e >= left and e > right and e > -near:
                    if count < cap:
                        rows[count] = r
                        blo[count] = xs[b, order[max(t - 1, 0)]]
                        bhi[count] = min(xs[b, order[min(t + 1, N - 1)]], 1.0)
                        chan[count] = c
                    count += 1
    return count


@njit(cache=True, nogil=True, error_model="numpy")
def _zoom_level(res, o_nu, o_nuu, o_D, o_Q, o_H0, o_H2, o_H4, edges, u, chan, n, lo_b, hi_b,
                iref, H_scale, t, pts, lo, hi, best_x, best_e):  # fmt: skip
    """One zoom level of every bracket m (its channel chan[m], u[m]) from the dynamics
    outputs ``res`` at its points pts[m] (:func:`wmm_gym.compiled.dynamics.outputs`; field
    starts o_*, ``o_H4`` -1 for a polygon region's zero, ``edges`` its edges, 0 for the
    ellipse): the channel's excess as ``Certifier.channel_excess``, its first largest
    (np.argmax) into best_x, best_e, the bracket of its neighbours into lo, hi and the next
    level's points into pts, in place."""
    M, P = pts.shape
    for m in range(M):
        c = chan[m]
        k, j = c // n, c % n
        ub = u[m]
        su = math.sqrt(ub)
        jb, eb = 0, -np.inf
        for p in range(P):
            col = m * P + p
            if k < 3:
                if k == 0:
                    v = res[o_nu + j, col] * su
                elif k == 1:
                    v = res[o_nuu + j, col] * ub
                else:
                    v = res[o_D + j, col] * ub + res[o_Q + j, col]
                e = _nmax(v - hi_b[c], lo_b[c] - v) * iref[c]
                if not iref[c] > 0.0:
                    e = -np.inf
            elif edges == 0:
                e = -(res[o_H0, col] + (res[o_H2, col] + res[o_H4, col] * ub) * ub) / H_scale
            else:
                e = -np.inf
                for g in range(edges):
                    h4 = 0.0 if o_H4 < 0 else res[o_H4 + g, col]
                    h = -(res[o_H0 + g, col] + (res[o_H2 + g, col] + h4 * ub) * ub) / H_scale
                    e = h if g == 0 else _nmax(e, h)
            if p == 0 or (eb == eb and (e > eb or e != e)):  # np.argmax: the first NaN wins
                jb, eb = p, e
        best_x[m], best_e[m] = pts[m, jb], eb
        lo[m] = pts[m, max(jb - 1, 0)]
        hi[m] = pts[m, min(jb + 1, P - 1)]
        for p in range(P):
            pts[m, p] = lo[m] + (hi[m] - lo[m]) * t[p]


def _three(h: np.ndarray) -> np.ndarray:
    """A stability term as (B, S, edges) (the ellipse's one edge), writeable (a polygon's H4 is
    a broadcast zero; the kernel's one signature takes writeable arrays)."""
    h = np.asarray(h, dtype=float)
    if not h.flags.writeable:
        h = h.copy()
    return h[..., None] if h.ndim == 2 else h


class Certifier(ref.Certifier):
    """:class:`wmm_gym.rpa.certify.Certifier` with its peaks found by :func:`_peaks` (the
    module docstring): same constructor, methods and results."""

    _capacity = 64  # brackets per live row the outputs hold at first

    def _peaks(self, coef: ref.Coefficients, u: np.ndarray, xs: np.ndarray, live: np.ndarray,
               near: float) -> tuple[np.ndarray, ...]:  # fmt: skip
        B, N = xs.shape
        if self.stability:
            H0, H2, H4 = (_three(h) for h in stability_terms(coef))
        else:
            H0 = H2 = H4 = np.zeros((B, N, 0))
        E = np.empty((N, 3 * self.n + self.stability))
        live = np.ascontiguousarray(live, dtype=np.int64)
        args = (live, np.asarray(xs, dtype=float), coef.nu_xi, coef.nu_xixi, coef.D_tau,
                coef.Q_tau, H0, H2, H4, bool(self.stability), np.asarray(u, dtype=float),
                self._lo, self._hi, self._inv_ref, self.H_scale, float(near), E)  # fmt: skip
        while True:
            M = max(self._capacity * live.size, 1)
            out = (np.empty(M, dtype=np.int64), np.empty(M), np.empty(M),
                   np.empty(M, dtype=np.int64))  # fmt: skip
            count = _peaks(*args, *out)
            if count <= M:
                break
            self._capacity = -(-count // max(live.size, 1))
        rows, lo, hi, chan = (a[:count] for a in out)
        return rows, lo, hi, chan

    def _zoom(self, cp: ControlPoints, u: np.ndarray, rows: np.ndarray, lo: np.ndarray,
              hi: np.ndarray, channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """As the reference's (the same located peaks), each level's excess, choice and next
        bracket by :func:`_zoom_level` on the dynamics kernel's outputs."""
        if rows.size == 0 or self.dynamics is not dynamics.coefficients:
            out: tuple[np.ndarray, np.ndarray] = super()._zoom(cp, u, rows, lo, hi, channels)
            return out
        owner = getattr(self._at_xi, "__self__", None)  # the compiled profiles, if they are
        into = getattr(owner, "at_xi_into", None)
        if into is not None:  # each candidate's paths prepared once for all its brackets
            hit = self._spans_of  # (cp, its spans): the rounds of one certification share cp
            if hit is None or hit[0] is not cp:
                hit = (cp, owner.spans(cp.platform, cp.arm))
                self._spans_of = hit  # a thread's entry may replace another's: then recomputed
            spans, motion, idx = hit[1], cp.motion, rows
        else:
            sub = ref.take_rows(cp, rows)
        t = _ZOOM_T
        pts = lo[:, None] + (hi - lo)[:, None] * t
        lo, hi = lo.copy(), hi.copy()
        M, P = pts.shape
        best_x, best_e = np.empty(M), np.empty(M)
        # the profiles' arrays, C-contiguous as the dynamics kernel reads them
        nq = self.robot.nq
        prof = (*(np.empty((M, P)) for _ in range(3)), *(np.empty((M, P, nq)) for _ in range(3)),
                np.empty((M, P)))  # fmt: skip
        nan = np.full((M, P), np.nan)
        chan = np.asarray(channels, dtype=np.int64)
        rob = dynamics.compiled_robot(self.robot)
        res = np.empty((rob.code.outputs.size, M * P))
        flat = tuple(a.reshape(M * P, nq) for a in prof[3:6])
        for _ in range(ref.ZOOM_LEVELS):
            if into is not None:
                into(motion, spans, idx, pts, nan, prof)
                start = dynamics.outputs_into(rob, self.robot, flat, res)
            else:
                p = self._at_xi(sub, pts)
                res, start = dynamics.outputs(self.robot, p.q, p.q_xi, p.q_xixi)
            if self._fields is None:
                self._fields = _field_rows(start, self.robot)
            _zoom_level(res, *self._fields, u[rows], chan, self.n, self._lo, self._hi,
                        self._inv_ref, self.H_scale, t, pts, lo, hi, best_x, best_e)  # fmt: skip
        return best_x, best_e

    def _times(self, coef: ref.Coefficients) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As the reference's, by the compiled clipper's :meth:`~.clipping.Clipper.times`
        (the rounds read T, J and feasible only)."""
        clipper = self._clipper(coef.D_tau.shape[1] - self.par.xi.size)
        if not isinstance(clipper, Clipper):
            return super()._times(coef)
        H = stability_terms(coef) if self.stability else None
        return clipper.times(coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H,
                             H_scale=self.H_scale)  # fmt: skip

    _fields: tuple[int, ...] | None = None
    _spans_of: tuple[ControlPoints, tuple[np.ndarray, np.ndarray]] | None = None


_ZOOM_T = np.linspace(0.0, 1.0, ref.ZOOM_POINTS)  # a bracket's points, as the reference's


def _field_rows(start: dict[str, int], robot) -> tuple[int, ...]:
    """(nu_xi, nu_xixi, D_tau, Q_tau, H0, H2, H4, edges) of :func:`_zoom_level`: the first
    output rows of the fields the excess reads (a polygon region's G0, G2 and no H4)."""
    rob = dynamics._compiled(robot)
    if "G0" not in start:
        return (start["nu_xi"], start["nu_xixi"], start["D_tau"], start["Q_tau"], start["H0"],
                start["H2"], start["H4"], 0)  # fmt: skip
    return (start["nu_xi"], start["nu_xixi"], start["D_tau"], start["Q_tau"], start["G0"],
            start["G2"], -1, int(rob.widths[rob.names.index("G0")]))  # fmt: skip
