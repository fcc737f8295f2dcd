"""The collocated motion's polynomials on a mesh interval, and the dense motion they give.

On every interval of a mesh the controls are quadratic through their values at the two nodes
and the midpoint, so the rates are cubic and the angles quartic in t (:func:`_quadratic_states`,
exact); x and y follow by quadrature of ``v cos(theta)``, ``v sin(theta)``. The path
constraints hold at the interval's points s = 0, 1/4, 1/2, 3/4, 1 (``_INNER`` inside), their
quartic through the five values bounded by its Bernstein coefficients (``_BERN``). The same
polynomials give the dense motion of a solved mesh (:func:`_dense_motion`) and the warm start's
states at the points (:func:`_states_of_motion`).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.model.robot import RobotModel
from wmm_gym.refine.types import Motion

__all__: list[str] = []  # internal to the collocation


class _Chain(Protocol):
    """What the dense motion needs of the transcription's model (its robot and coordinates),
    named here so that this module, which the transcription imports, imports none of it."""

    nq: int
    robot: RobotModel


_INNER = (0.25, 0.5, 0.75)  # path points inside each interval, besides its ends
_POINTS = 1 + len(_INNER)


def _hermite(sg: float) -> tuple[float, float, float, float]:
    """Cubic Hermite basis (h00, h10, h01, h11) at s in [0, 1]."""
    return (
        2 * sg**3 - 3 * sg**2 + 1,
        sg**3 - 2 * sg**2 + sg,
        -2 * sg**3 + 3 * sg**2,
        sg**3 - sg**2,
    )


def _bernstein_from_values() -> np.ndarray:
    """(5, 5) matrix taking a quartic's values at s = 0, 1/4, 1/2, 3/4, 1 to its Bernstein
    coefficients."""
    sg = np.linspace(0.0, 1.0, 5)
    B = np.stack([math.comb(4, j) * sg**j * (1 - sg) ** (4 - j) for j in range(5)], 1)
    return np.linalg.inv(B)


_BERN = _bernstein_from_values()
_GL5 = tuple(np.asarray(a) / 2 for a in np.polynomial.legendre.leggauss(5))
_GL5 = (_GL5[0] + 0.5, _GL5[1])  # nodes on [0, 1], weights summing to 1


def _lagrange(sg):
    """The quadratic controls' basis on an interval (node k, midpoint, node k + 1) at s, with
    its first and second integrals from 0: (l, I1, I2), three values each."""
    l_ = ((1 - sg) * (1 - 2 * sg), 4 * sg * (1 - sg), sg * (2 * sg - 1))
    i1 = (sg - 1.5 * sg**2 + 2 * sg**3 / 3, 2 * sg**2 - 4 * sg**3 / 3, -(sg**2) / 2 + 2 * sg**3 / 3)
    i2 = (sg**2 / 2 - sg**3 / 2 + sg**4 / 6, 2 * sg**3 / 3 - sg**4 / 3, -(sg**3) / 6 + sg**4 / 6)
    return l_, i1, i2


def _quadratic_states(Zk, Ak, Am, Ak1, h, sg, nq, rows=None):
    """Rates (v, w, qa_dot) and angles (theta, qa) at s of every interval, exact for controls
    quadratic through (Ak, Am, Ak1); ``h`` the intervals' lengths broadcast to the controls'
    rows. ``rows``: only the first so many controls (v_dot, w_dot: 2)."""
    n = Ak.shape[0] if rows is None else rows
    _, i1, i2 = _lagrange(sg)
    r0 = Zk[nq : nq + n, :]
    rates = r0 + h[:n, :] * sum(c * a[:n, :] for c, a in zip(i1, (Ak, Am, Ak1), strict=True))
    ang0 = Zk[2 : 2 + n - 1, :]
    acc2 = sum(c * a[1:n, :] for c, a in zip(i2, (Ak, Am, Ak1), strict=True))
    angles = ang0 + h[1:n, :] * r0[1:, :] * sg + h[1:n, :] ** 2 * acc2
    return rates, angles


def uniform_mesh(N: int) -> np.ndarray:
    """The nodes of N equal intervals as fractions of T (N + 1,)."""
    return np.linspace(0.0, 1.0, int(N) + 1)


def next_points(N: int) -> tuple[np.ndarray, np.ndarray]:
    """(cur, nxt): the index of every point of a mesh of N intervals in the transcription's
    order (nodes 0..N, then the points at 1/4, 1/2, 3/4 of every interval) but the last node,
    and of the point after it in time."""
    k = np.arange(N)
    inner = [N + 1 + i * N + k for i in range(len(_INNER))]
    cur = np.concatenate([k, *inner])
    nxt = np.concatenate([inner[0], *inner[1:], k + 1])
    return cur, nxt



def _states_of_motion(motion: Motion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """State z (nz, len(t)) and control a (nu, len(t)) of a motion, linearly interpolated."""

    def at(arr):
        return np.stack([np.interp(t, motion.t, arr[:, i]) for i in range(arr.shape[1])])

    q, qd, qdd = at(motion.q), at(motion.qd), at(motion.qdd)
    c, s = np.cos(q[2]), np.sin(q[2])
    v = qd[0] * c + qd[1] * s
    vd = qdd[0] * c + qdd[1] * s
    Z = np.vstack([q, v, qd[2], qd[3:]])
    A = np.vstack([vd, qdd[2], qdd[3:]])
    return Z, A



def _dense_motion(model: _Chain, T: float, Z: np.ndarray, A: np.ndarray, per: int,
                  mesh: np.ndarray | None = None, Am: np.ndarray | None = None) -> Motion:
    """The collocated motion on ``per`` uniform samples per interval of the mesh (node
    fractions ``mesh``, None: uniform): controls quadratic through the nodes' ``A`` and the
    midpoints' ``Am`` (None: linear), rates cubic and angles quartic on each interval (exact),
    x and y integrated by 3-point Gauss-Legendre quadrature per sample step."""
    N = Z.shape[1] - 1
    tn = T * (uniform_mesh(N) if mesh is None else np.asarray(mesh, dtype=float))
    tn[-1] = T
    hk = np.diff(tn)
    nq = model.nq

    if Am is None:
        Am = 0.5 * (A[:, :-1] + A[:, 1:])

    def state(tt, k):
        h = hk[k]
        sg = (tt - tn[k]) / h
        l_, i1, i2 = _lagrange(sg)
        ctl = (A[:, k], Am[:, k], A[:, k + 1])
        rate0 = Z[nq:, k]  # v, w, qad at node k
        acc = sum(c * a for c, a in zip(l_, ctl, strict=True))
        rate = rate0 + h * sum(c * a for c, a in zip(i1, ctl, strict=True))
        ang = Z[2:nq, k] + h * rate0[1:] * sg + h**2 * sum(
            c * a[1:] for c, a in zip(i2, ctl, strict=True))
        return ang, rate, acc

    sub = np.arange(per) / per
    t = np.r_[(tn[:-1, None] + hk[:, None] * sub).ravel(), T]
    k = np.r_[np.repeat(np.arange(N), per), N - 1]
    ang, rate, acc = state(t, k)
    gl = np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)])
    wgl = np.array([5.0, 8.0, 5.0]) / 18.0
    dt = np.diff(t)
    tq = (t[:-1, None] + dt[:, None] * (gl + 1.0) / 2).ravel()
    angq, rateq, _ = state(tq, np.repeat(k[:-1], 3))
    vx = (rateq[0] * np.cos(angq[0])).reshape(-1, 3) @ wgl * dt
    vy = (rateq[0] * np.sin(angq[0])).reshape(-1, 3) @ wgl * dt
    x = Z[0, 0] + np.r_[0.0, np.cumsum(vx)]
    y = Z[1, 0] + np.r_[0.0, np.cumsum(vy)]
    c, s = np.cos(ang[0]), np.sin(ang[0])
    v, w = rate[0], rate[1]
    q = np.vstack([x, y, ang]).T
    qd = np.vstack([v * c, v * s, w, rate[2:]]).T
    qdd = np.vstack([acc[0] * c - v * w * s, acc[0] * s + v * w * c, acc[1], acc[2:]]).T
    coef = dynamics.coefficients(model.robot, q[None], qd[None], qdd[None])
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=coef.tau(1.0)[0], T=T)
