"""The project's robot model on CasADi symbols: inverse dynamics, ZMP terms and kinematics.

The dynamics are not written a second time: :func:`wmm_gym.model.dynamics._physics` (the same
equations the numpy code traces) runs here on CasADi SX scalars with casadi's cos and sin, at
unit time scaling (``u = 1``: the xi-derivatives are the time derivatives), so that
``tau = D_tau + Q_tau`` etc. The kinematics (modified DH chain, MODEL.md) give the world
positions of the capsules' end points, of the footprint's corners and of the end-effector, and
the end-effector's rotation, for the collision, floor and goal constraints of the collocation.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.model.robot import RobotModel

_TRIG = (ca.cos, ca.sin)


def _column(comps) -> ca.SX:
    return ca.vertcat(*[ca.SX(c) if isinstance(c, float) else c for c in comps])


def dynamics_function(robot: RobotModel) -> ca.Function:
    """``f(q, qd, qdd) -> (tau, F, N)`` of one configuration, as a CasADi function.

    Parameters
    ----------
    robot : the robot (any robot file).

    Returns
    -------
    casadi.Function of q, qd, qdd (3 + na,) (m, rad; per s; per s^2), the platform obeying the
    no-lateral-slip constraint (assumed), to the actuator torques tau (2 + na,) (N m, MODEL.md's
    order), the total force F (3,) (N) and the moment N (3,) (N m) about the most stable point,
    both in P's axes (eq. 19).
    """
    n = robot.nq
    q, qd, qdd = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd"))
    parts = dynamics._physics(
        robot,
        [q[i] for i in range(n)],
        [qd[i] for i in range(n)],
        [qdd[i] for i in range(n)],
        trig=_TRIG,
    )
    tau = _column(parts["D_tau"]) + _column(parts["Q_tau"])
    F = _column(parts["D_F"]) + _column(parts["Q_F"])
    N = _column(parts["D_N"]) + _column(parts["Q_N"])
    return ca.Function(
        "wmm_dynamics", [q, qd, qdd], [tau, F, N], ["q", "qd", "qdd"], ["tau", "F", "N"]
    )


def _rot(axis: str, c, s) -> list[list]:
    if axis == "x":
        return [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def _matmul(A, B) -> list[list]:
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _apply(R, p, v) -> list:
    return [p[i] + sum(R[i][k] * float(v[k]) for k in range(3)) for i in range(3)]


def arm_chain(robot: RobotModel, qa) -> tuple[list, list]:
    """Frames of the arm links in P (modified DH): rotations R_j (3x3 nested lists) and origins
    o_j (3-lists), for joint angles ``qa`` (na symbols or floats)."""
    R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    p = [0.0, 0.0, 0.0]
    Rs, ps = [], []
    for j, lk in enumerate(robot.links):
        p = _apply(R, p, (lk.d, 0.0, 0.0))
        R = _matmul(R, _rot("x", float(np.cos(lk.alpha)), float(np.sin(lk.alpha))))
        ang = qa[j] + lk.theta_offset
        R = _matmul(R, _rot("z", ca.cos(ang), ca.sin(ang)))
        p = _apply(R, p, (0.0, 0.0, lk.r))
        Rs.append(R)
        ps.append(p)
    return Rs, ps


def _to_world(q, p) -> ca.SX:
    """A point p (3-list in P) in W for the configuration q."""
    c, s = ca.cos(q[2]), ca.sin(q[2])
    return ca.vertcat(q[0] + c * p[0] - s * p[1], q[1] + s * p[0] + c * p[1], p[2])


def kinematics_function(robot: RobotModel) -> ca.Function:
    """``k(q) -> (caps, corners, ee_pos, ee_rot)`` as a CasADi function of q (3 + na,).

    ``caps`` (3, 2 na): world end points of each link's capsule segment (start, end per link);
    ``corners`` (2, k): world corners of the platform footprint; ``ee_pos`` (3,) and ``ee_rot``
    (3, 3) the end-effector's position and rotation in W (MODEL.md).
    """
    q = ca.SX.sym("q", robot.nq)
    Rs, ps = arm_chain(robot, [q[3 + j] for j in range(robot.na)])
    caps = []
    for R, p, lk in zip(Rs, ps, robot.links, strict=True):
        caps += [
            _to_world(q, _apply(R, p, lk.capsule_start)),
            _to_world(q, _apply(R, p, lk.capsule_end)),
        ]
    c, s = ca.cos(q[2]), ca.sin(q[2])
    corners = [
        ca.vertcat(q[0] + c * u - s * v, q[1] + s * u + c * v)
        for u, v in np.asarray(robot.footprint, dtype=float)
    ]
    ee = _to_world(q, _apply(Rs[-1], ps[-1], robot.ee_offset))
    Rz = _rot("z", c, s)
    R = _matmul(Rz, Rs[-1])
    ee_rot = ca.vertcat(*[ca.horzcat(*row) for row in R])
    return ca.Function(
        "wmm_kinematics",
        [q],
        [ca.horzcat(*caps), ca.horzcat(*corners), ee, ee_rot],
        ["q"],
        ["caps", "corners", "ee", "R"],
    )
