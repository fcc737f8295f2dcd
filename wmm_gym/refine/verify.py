"""Verification of a refined motion before it is accepted.

A :class:`~wmm_gym.refine.types.Motion` sampled densely (at least ``density`` times as many samples
as the mesh or grid it was computed on) is checked with the project's own code, never with the
refinement's own numbers:

- torques recomputed from (q, qd, qdd) by :func:`wmm_gym.model.dynamics.coefficients` within the
  bounds up to ``tau_rtol`` of each joint's reference bound, and equal to the motion's own
  ``tau`` (the torques a controller would be sent) to the same tolerance;
- the stability index Phi >= ``phi_tol`` (when ``problem.stability``), actuated velocities and
  accelerations (:func:`~wmm_gym.model.dynamics.actuated_rates`) and arm joints within bounds;
- the derivatives consistent with the positions (trapezoidal integration of qd and qdd between
  samples) and the platform's lateral velocity zero (rolling without slip);
- no contact: :func:`wmm_gym.geometry.collision.collision_margins` on the samples (obstacles,
  floor, self; rigorous between samples);
- start and goal reached, at rest at both ends ("end_speed"), and gravity's torques there within the
  bounds ("rest", as in the constraint registry); "joint" is the slack to the joint bounds over
  their span, as in the registry;
- a forward simulation of the torques (:func:`~wmm_gym.refine.forward.rollout`), stabilised by
  a joint-space PD of ``FEEDBACK`` rad/s (an open-loop platform drifts with the distance
  travelled, whatever the torques' accuracy), stays within ``forward_tol`` (m or rad) of the
  planned configurations while its feedback torques stay below ``FEEDBACK_SHARE`` of the
  planned torques: the planned torques themselves produce the motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import trapezoid as _trapezoid

from wmm_gym.geometry import collision
from wmm_gym.model import dynamics
from wmm_gym.model.kinematics import ee_state
from wmm_gym.refine.types import Motion
from wmm_gym.tasks.problem import Problem

#: default tolerances (relative to each joint's reference bound for torques, rates, accelerations)
TAU_RTOL = 1e-4
PHI_TOL = -1e-5
FORWARD_TOL = 0.02
FEEDBACK = 10.0  # rad/s, natural frequency of the rollout's joint PD
FEEDBACK_SHARE = 0.025  # largest feedback torque / largest planned torque accepted
DENSITY = 10
#: the collision check resolves the steps it doubts down to this motion (m) at most (finer
#: than a problem's ``collision_tolerance``): its margins, lower bounds, err by at most half
#: of it where the motion passes close to an obstacle, so a motion planned with a millimetre
#: of clearance between its points is not rejected for the check's own growth
COLLISION_RESOLUTION = 2e-4


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify`.

    ``ok``; ``margins`` {check: worst margin}, >= 0 when met (torque, velocity, acceleration:
    relative to the reference bound, minus the tolerance; geometry in m; others as stated);
    ``reason`` one line naming the failed checks (empty when ok); ``samples`` checked;
    ``forward_deviation`` the rollout's largest deviation (m or rad; nan when not run);
    ``feedback_share`` its largest feedback torque relative to the planned ones (nan: not run).
    """

    ok: bool
    margins: dict[str, float]
    reason: str
    samples: int
    forward_deviation: float = float("nan")
    feedback_share: float = float("nan")
    details: dict = field(default_factory=dict)


def motion_cost(problem: Problem, m: Motion) -> tuple[float, float]:
    """(J, E/T) of a motion: eq. (7) with the effort E and power P integrated in time.

    ``J = (1 - alpha) T + alpha ((1 - beta) E + beta P)``, ``E = int sum w (tau / tau_ref)^2 dt``,
    ``P = int sum w (nu tau / (tau_ref nu_ref))^2 dt`` (trapezoid on the samples), with the
    reference bounds of :mod:`wmm_gym.rpa.clipping`; E/T is the Problem 3 variant's quantity.
    """
    c, lim = problem.cost, problem.limits
    n = problem.robot.ntau
    w = np.asarray(c.w, dtype=float) if np.size(c.w) else np.zeros(n)
    t_ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    v_ref = np.maximum(np.abs(lim.v_min), np.abs(lim.v_max))
    with np.errstate(divide="ignore", invalid="ignore"):
        wt = np.where(w > 0, w / t_ref**2, 0.0)
        wv = np.where(w > 0, 1.0 / v_ref**2, 0.0)
    E = float(_trapezoid(m.tau**2 @ wt, m.t))
    T = float(m.T)
    if c.alpha > 0 and c.beta > 0:
        nu = dynamics.actuated_rates(problem.robot, m.q[None], m.qd[None], m.qdd[None])[0][0]
        P = float(_trapezoid((nu * m.tau) ** 2 @ (wt * wv), m.t))
    else:
        P = 0.0
    J = (1 - c.alpha) * T + c.alpha * ((1 - c.beta) * E + c.beta * P)
    return J, E / T


def _rel_margin(v, lo, hi, tol):
    """Worst (min over samples and joints) of the relative slack of lo <= v <= hi, plus tol."""
    ref = np.maximum(np.abs(lo), np.abs(hi))
    ref = np.where(np.isfinite(ref) & (ref > 0), ref, 1.0)
    with np.errstate(invalid="ignore"):
        m = np.minimum(hi - v, v - lo) / ref
    m = np.where(np.isnan(m), np.inf, m)
    return float(np.min(m)) + tol


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _goal_error(problem: Problem, q_end: np.ndarray, goal_q: np.ndarray | None) -> float:
    """Largest error (m, rad) of the final configuration against the goal."""
    if problem.is_mpp:
        ee = ee_state(problem.robot, q_end)
        err = np.abs(ee - np.asarray(problem.goal.ee, dtype=float))
        err[3:] = np.abs(_wrap(ee[3:] - np.asarray(problem.goal.ee, dtype=float)[3:]))
        err = np.where(np.asarray(problem.goal.free, dtype=bool), 0.0, err)
        if goal_q is not None:  # the candidate's own goal configuration
            err = np.r_[err, np.abs(_wrap(q_end - goal_q))]
        return float(np.max(err))
    d = q_end - np.asarray(problem.goal.q, dtype=float)
    d[2] = _wrap(d[2])
    return float(np.max(np.abs(d)))


def _consistency(m: Motion) -> float:
    """Largest trapezoid residual of q from qd and qd from qdd, relative to each signal's range."""
    dt = np.diff(m.t)[:, None]
    out = 0.0
    for x, xd in ((m.q, m.qd), (m.qd, m.qdd)):
        res = np.diff(x, axis=0) - 0.5 * dt * (xd[1:] + xd[:-1])
        scale = np.maximum(np.ptp(x, axis=0), 1e-3)
        out = max(out, float(np.max(np.abs(res) / scale)))
    return out


def contact_margins(problem: Problem, m: Motion) -> collision.CollisionReport:
    """Certified clearances of the motion's samples (one path), their doubtful steps resolved
    down to :data:`COLLISION_RESOLUTION` of motion: what :func:`verify` checks."""
    fine = min(float(problem.collision_tolerance), COLLISION_RESOLUTION)
    return collision.collision_margins(replace(problem, collision_tolerance=fine), m.q[None])


def verify(
    problem: Problem,
    motion: Motion,
    *,
    mesh_points: int,
    goal_q: np.ndarray | None = None,
    density: int = DENSITY,
    tau_rtol: float = TAU_RTOL,
    phi_tol: float = PHI_TOL,
    forward_tol: float = FORWARD_TOL,
    forward: bool = True,
) -> VerifyReport:
    """Check ``motion`` against ``problem`` (see the module).

    Parameters
    ----------
    problem : the problem (robot, limits, obstacles, start, goal, stability).
    motion : the motion, sampled at least ``density * mesh_points`` times.
    mesh_points : points of the mesh or grid the motion was computed on.
    goal_q : (3 + na,) MPP only: the final configuration the candidate chose (checked too).
    forward : run the forward simulation (a few seconds).
    """
    robot, lim = problem.robot, problem.limits
    m = motion
    marg: dict[str, float] = {}
    need = density * int(mesh_points)
    marg["density"] = float(len(m) - need)
    q, qd, qdd = m.q[None], m.qd[None], m.qdd[None]
    coef = dynamics.coefficients(robot, q, qd, qdd)
    tau = coef.D_tau[0] + coef.Q_tau[0]
    marg["torque"] = _rel_margin(tau, lim.tau_min, lim.tau_max, tau_rtol)
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    marg["torque_consistency"] = tau_rtol - float(np.max(np.abs(tau - m.tau) / ref))
    nu, nud = coef.nu_xi[0], coef.nu_xixi[0]
    marg["velocity"] = _rel_margin(nu, lim.v_min, lim.v_max, tau_rtol)
    marg["acceleration"] = _rel_margin(nud, lim.a_min, lim.a_max, tau_rtol)
    if problem.stability:
        marg["stability"] = float(np.min(coef.phi(1.0)[0])) - phi_tol
    qa = m.q[:, 3:]
    # the registry's meaning: the least slack to the joint bounds over the range's span
    span = np.maximum(lim.qa_max - lim.qa_min, 1e-9)
    slack = np.minimum(qa - lim.qa_min, lim.qa_max - qa) / span
    marg["joint"] = float(np.min(slack, initial=np.inf)) + 1e-9
    lateral = -m.qd[:, 0] * np.sin(m.q[:, 2]) + m.qd[:, 1] * np.cos(m.q[:, 2])
    marg["nonholonomic"] = 1e-4 - float(np.max(np.abs(lateral)))
    marg["consistency"] = 1e-3 - _consistency(m)
    rep = contact_margins(problem, m)
    marg["collision"] = float(min(rep.obstacle_margin[0], rep.self_margin[0]))
    marg["floor"] = float(rep.floor_margin[0])
    d0 = m.q[0] - np.asarray(problem.start, dtype=float)
    d0[2] = _wrap(d0[2])
    marg["start"] = 1e-6 - float(np.max(np.abs(d0)))
    marg["goal"] = 1e-6 - _goal_error(problem, m.q[-1], goal_q)
    marg["end_speed"] = 1e-6 - float(max(np.max(np.abs(m.qd[0])), np.max(np.abs(m.qd[-1]))))
    grav = dynamics.static_torques(robot, m.q[[0, -1]])
    marg["rest"] = _rel_margin(grav, lim.tau_min, lim.tau_max, 0.0)  # as the registry's "rest"
    if problem.cost.et_max is not None:
        marg["et"] = 1.0 - motion_cost(problem, m)[1] / problem.cost.et_max
    dev = share = float("nan")
    failed = [k for k, v in marg.items() if not v >= 0]
    if forward and not failed:  # the rollout costs seconds: only for otherwise valid motions
        from wmm_gym.refine.forward import rollout

        ro = rollout(robot, m, feedback=FEEDBACK)
        dev, share = ro.max_deviation, ro.feedback_share
        marg["forward"] = forward_tol - dev
        marg["feedback"] = FEEDBACK_SHARE - share
        failed = [k for k, v in marg.items() if not v >= 0]
    reason = ""
    if failed:
        reason = "fails " + ", ".join(f"{k} (margin {marg[k]:.3g})" for k in failed)
    return VerifyReport(ok=not failed, margins=marg, reason=reason, samples=len(m),
                        forward_deviation=dev, feedback_share=share)
