"""Forward dynamics and an open-loop rollout of a motion's torques.

The state is the configuration q = (x, y, theta, qa...) and the independent speeds
nu = (phidot_R, phidot_L, qadot) of MODEL.md (Kane's equations). The platform's velocity follows
from the wheel rates by the rolling constraints, ``v = rw (phidot_R + phidot_L) / 2``,
``thetadot = rw (phidot_R - phidot_L) / (2 Lw)``, ``xdot = v cos(theta)``, ``ydot = v sin(theta)``,
so the rollout keeps the nonholonomic constraint exactly. The accelerations solve
``M(q) nudot + h(q, nu) = tau``: ``h`` is the inverse dynamics of
:func:`wmm_gym.model.dynamics.coefficients` at nudot = 0 (velocity products and gravity) and
column j of the mass matrix M is its value at nudot = e_j minus h (the inverse dynamics are
linear in the accelerations), all in one batched call of n + 1 samples.

The rollout is feedback-free: the planned torques, linearly interpolated between the motion's
samples, drive the model from the planned initial state, and the deviation from the planned
configurations is measured. It validates that the torques produce the motion (not only that a
motion's torques are within bounds); as any open-loop rollout it drifts, slowly for a dense
and exact plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.model.robot import RobotModel
from wmm_gym.refine.types import Motion


def _platform_rates(robot: RobotModel, nu):
    rw, lw = robot.wheel_radius, robot.half_track
    v = rw * (nu[0] + nu[1]) / 2.0
    thd = rw * (nu[0] - nu[1]) / (2.0 * lw)
    return v, thd


def qdot_of(robot: RobotModel, q: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """(3 + na,) configuration rates of speeds nu (2 + na,) at q (rolling without slip)."""
    v, thd = _platform_rates(robot, nu)
    return np.r_[v * np.cos(q[2]), v * np.sin(q[2]), thd, nu[2:]]


def nu_of(robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """(..., 2 + na) independent speeds of configuration rates qd (..., 3 + na) at q."""
    rw, lw = robot.wheel_radius, robot.half_track
    v = qd[..., 0] * np.cos(q[..., 2]) + qd[..., 1] * np.sin(q[..., 2])
    thd = qd[..., 2]
    return np.concatenate(
        [((v + lw * thd) / rw)[..., None], ((v - lw * thd) / rw)[..., None], qd[..., 3:]], -1
    )


def _qdd_of(robot: RobotModel, q, nu, nud):
    """(k, 3 + na) configuration accelerations of speeds nu and rates nud (k, 2 + na)."""
    v, thd = _platform_rates(robot, nu)
    rw, lw = robot.wheel_radius, robot.half_track
    vd = rw * (nud[:, 0] + nud[:, 1]) / 2.0
    thdd = rw * (nud[:, 0] - nud[:, 1]) / (2.0 * lw)
    c, s = np.cos(q[2]), np.sin(q[2])
    return np.c_[vd * c - v * thd * s, vd * s + v * thd * c, thdd, nud[:, 2:]]


def mass_matrix_and_bias(robot: RobotModel, q: np.ndarray, nu: np.ndarray):
    """(M (n, n), h (n,)) with ``tau = M nudot + h`` at state (q, nu); n = 2 + na."""
    n = robot.ntau
    nud = np.vstack([np.zeros(n), np.eye(n)])
    qd = qdot_of(robot, q, nu)
    qdd = _qdd_of(robot, q, nu, nud)
    k = n + 1
    coef = dynamics.coefficients(
        robot, np.broadcast_to(q, (1, k, q.size)), np.broadcast_to(qd, (1, k, q.size)), qdd[None]
    )
    tau = coef.D_tau[0] + coef.Q_tau[0]
    h = tau[0]
    return (tau[1:] - h).T, h


@dataclass(frozen=True)
class Rollout:
    """A rollout: ``t`` (M,), ``q`` (M, 3 + na) simulated, ``deviation`` (M,) the largest
    |q_sim - q_plan| component (m or rad), ``max_deviation`` its maximum; ``feedback`` the
    PD natural frequency (rad/s; 0: feedback-free) and ``feedback_share`` the largest feedback
    torque over the samples relative to each joint's largest planned torque (0 without it);
    ``success`` of the integrator, ``message``."""

    t: np.ndarray
    q: np.ndarray
    deviation: np.ndarray
    max_deviation: float
    feedback: float
    feedback_share: float
    success: bool
    message: str


def _planned_joints(robot: RobotModel, motion: Motion):
    """Planned joint angles (wheels from their integrated rates, arm joints) and rates (N, n)."""
    from scipy.integrate import cumulative_trapezoid

    nu = nu_of(robot, motion.q, motion.qd)
    ang = cumulative_trapezoid(nu, motion.t, axis=0, initial=0.0)
    ang[:, 2:] = motion.q[:, 3:]
    return ang, nu


def rollout(
    robot: RobotModel,
    motion: Motion,
    *,
    feedback: float = 0.0,
    rtol: float = 1e-6,
    atol: float = 1e-8,
) -> Rollout:
    """Integrate the forward dynamics under ``motion.tau`` with scipy's ``solve_ivp`` (RK45);
    compare with ``motion.q`` at the motion's sample times.

    ``feedback`` = w > 0 adds a joint-space PD stabilisation (a servo on the wheel angles and
    the arm joints, computed-torque gains ``M (w^2 e + 2 w de/dt)``, critically damped): the
    open-loop rollout of a platform drifts with every small heading error, which then grows
    with the distance travelled; with feedback, the feedback torque the plan needs
    (``feedback_share``) measures how far its torques are from producing it.
    The deviation includes the integrator's own error (``rtol``, ``atol``): with the default
    tolerances it is a check at the millimetre level, not a precise measurement; tighter ones
    cost many more steps (the interpolated torques have a kink at every sample).
    """
    from scipy.integrate import solve_ivp

    n, nq = robot.ntau, robot.nq
    t, tau = motion.t, motion.tau
    ang_p, nu_p = _planned_joints(robot, motion)
    w = float(feedback)

    def planned(time):
        return (np.array([np.interp(time, t, a[:, j]) for j in range(n)])
                for a in (tau, ang_p, nu_p))

    def rhs(time, y):
        q, nu, ang = y[:nq], y[nq : nq + n], y[nq + n :]
        tq, a_p, v_p = planned(time)
        M, h = mass_matrix_and_bias(robot, q, nu)
        a_cur = np.r_[ang[:2], q[3:]]
        nud = np.linalg.solve(M, tq - h)
        if w > 0:
            nud = nud + w * w * (a_p - a_cur) + 2.0 * w * (v_p - nu)
        return np.r_[qdot_of(robot, q, nu), nud, nu[:2]]

    y0 = np.r_[motion.q[0], nu_p[0], 0.0, 0.0]
    step = max(motion.T / 400.0, float(np.min(np.diff(t))))
    sol = solve_ivp(rhs, (0.0, motion.T), y0, t_eval=t, rtol=rtol, atol=atol, max_step=step)
    if not sol.success or sol.y.shape[1] != t.size:
        return Rollout(t, motion.q, np.full(t.size, np.inf), np.inf, w, np.inf, False,
                       str(sol.message))
    q = sol.y[:nq].T
    dev = np.max(np.abs(q - motion.q), axis=1)
    share = 0.0
    if w > 0:  # the feedback torques M (w^2 e + 2 w de/dt) on about 200 of the samples
        ref = np.maximum(np.abs(motion.tau).max(axis=0), 1e-9)
        for k in np.unique(np.linspace(0, t.size - 1, 200).astype(int)):
            y = sol.y[:, k]
            M, _ = mass_matrix_and_bias(robot, y[:nq], y[nq : nq + n])
            e = ang_p[k] - np.r_[y[nq + n :], y[3:nq]]
            fb = M @ (w * w * e + 2.0 * w * (nu_p[k] - y[nq : nq + n]))
            share = max(share, float(np.max(np.abs(fb) / ref)))
    return Rollout(t, q, dev, float(dev.max()), w, share, True, str(sol.message))
