"""The registry's checks on the profiles and the dynamics as one numba kernel, fused per row.

:func:`measure` gives the (margin, violation) of the :class:`~wmm_gym.rpa.constraints.Check`
kinds that read the sampled profiles and the torque coefficients (joint bounds, curvature,
reach, rest at the ends), each row in one pass, with the numbers of their ``measure`` methods
(the same formulas; minima and maxima are exact). The checks that only read the collision
report or the clipping's result (collision, floor, duration) stay the registry's own.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from wmm_gym.compiled.clipping import _nmax
from wmm_gym.rpa.constraints import Stages

__all__ = ["COMPILED", "measure"]

#: the checks :func:`measure` computes, in the order of its kernel's columns
COMPILED = ("joint", "curvature", "reach", "rest")


# One explicit signature, any-layout arrays: the profiles' arrays arrive C-, F- or
# non-contiguous by backend and path, and each layout would otherwise be compiled anew.
_A3, _A2, _A1 = types.float64[:, :, :], types.float64[:, :], types.float64[:]
_SIGNATURE = types.void(_A3, _A2, _A2, _A3, types.int64, _A1, _A1, _A1, types.float64, _A1, _A1,
                        _A1, _A2)  # fmt: skip


@njit(_SIGNATURE, cache=True, nogil=True, error_model="numpy")
def _check_rows(q, curvature, residual, Q_tau, S, qa_min, qa_max, span, kmax, tau_min, tau_max,
                tau_ref, out):  # fmt: skip
    """out (B, 4): the margins of joint, curvature, reach and rest of every row."""
    B, Sg, nq = q.shape
    for b in range(B):
        jm = np.inf
        for s in range(Sg):
            for k in range(nq - 3):
                x = q[b, s, 3 + k]
                jm = min(jm, min(x - qa_min[k], qa_max[k] - x) / span[k])
        out[b, 0] = max(jm, 0.0) if jm > -1e-12 else jm  # rounding at the edge
        if math.isfinite(kmax):
            c = 0.0
            for s in range(curvature.shape[1]):
                c = max(c, abs(curvature[b, s]))
            out[b, 1] = (kmax - c) / kmax
        else:
            out[b, 1] = np.inf
        r = 0.0
        for k in range(residual.shape[1]):
            r = max(r, abs(residual[b, k]))
        out[b, 2] = -r
        rest = -np.inf
        for s in (0, S - 1):
            for k in range(Q_tau.shape[2]):
                t = Q_tau[b, s, k]
                rest = _nmax(rest, max(t - tau_max[k], tau_min[k] - t) / tau_ref[k])
        out[b, 3] = -rest


def _limits(lim) -> tuple:
    """(qa_min, qa_max, span, curvature_max, tau_min, tau_max, tau_ref) of the limits, as the
    kernel reads them (kept per limits object: a problem's are frozen)."""
    hit = _LIMITS.get(id(lim))
    if hit is None or hit[0] is not lim:
        qa_min = np.asarray(lim.qa_min, dtype=float)
        qa_max = np.asarray(lim.qa_max, dtype=float)
        tau_min = np.asarray(lim.tau_min, dtype=float)
        tau_max = np.asarray(lim.tau_max, dtype=float)
        span = np.maximum(qa_max - qa_min, 1e-9)
        ref = np.maximum(np.abs(tau_min), np.abs(tau_max))
        if len(_LIMITS) > 64:
            _LIMITS.clear()
        hit = (lim, (qa_min, qa_max, span, float(lim.curvature_max), tau_min, tau_max, ref))
        _LIMITS[id(lim)] = hit
    return hit[1]


_LIMITS: dict[int, tuple] = {}


def measure(st: Stages) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{name: (margin, violation)} (B,) of the checks in :data:`COMPILED`."""
    prof = st.profiles
    out = np.empty((prof.q.shape[0], 4))
    _check_rows(prof.q, prof.curvature, prof.residual, st.dynamics.Q_tau, prof.xi.size,
                *_limits(st.problem.limits), out)  # fmt: skip
    joint, curvature, reach, rest = out.T
    return {
        "joint": (joint, np.maximum(-joint, 0.0)),
        "curvature": (curvature, np.maximum(-curvature, 0.0)),
        "reach": (reach, np.where(-reach > 1e-9, -reach, 0.0)),
        "rest": (rest, np.maximum(-rest, 0.0)),
    }
