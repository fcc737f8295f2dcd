"""The certification's search for peaks between samples, one numba kernel per round.

:class:`Certifier` is :class:`wmm_gym.rpa.certify.Certifier` whose per-round step "every
channel's normalised excess on the samples, then its near-active discrete local maxima"
(:meth:`~wmm_gym.rpa.certify.Certifier.excess` then ``_brackets``) runs fused per row, without
the (rows, samples, channels) arrays: the same formulas in the same order, so the same excess
bits, the same brackets in the same order (rows, then samples in increasing xi, then channels).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from wmm_gym.compiled.clipping import _nmax
from wmm_gym.rpa import certify as ref
from wmm_gym.rpa.constraints import stability_terms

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
            for c in range(3 * n):
                k, j = c // n, c % n
                if k == 0:
                    v = nu[b, i, j] * su
                elif k == 1:
                    v = nuu[b, i, j] * ub
                else:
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
