"""The project's robot model on CasADi symbols: inverse dynamics, ZMP terms and kinematics.

The dynamics are not written a second time: :func:`wmm_gym.model.dynamics._physics` (the same
equations the numpy code traces) runs here on CasADi SX scalars with casadi's cos and sin, at
unit time scaling (``u = 1``: the xi-derivatives are the time derivatives), so that
``tau = D_tau + Q_tau`` etc. The kinematics (the chain of general joints, MODEL.md) give the world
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


def _rot_z(c, s) -> list[list]:
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def _const_matrix(a: np.ndarray) -> list[list]:
    """A constant matrix as nested floats, round-off about 0 and +-1 snapped (SX then drops
    the zero products)."""
    return [list(row) for row in dynamics._consts(a)]


def _matmul(A, B) -> list[list]:
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _apply(R, p, v) -> list:
    return [p[i] + sum(R[i][k] * float(v[k]) for k in range(3)) for i in range(3)]


def arm_chain(robot: RobotModel, qa) -> tuple[list, list]:
    """Frames of the arm links in P: rotations R_j (3x3 nested lists) and origins o_j
    (3-lists), for joint coordinates ``qa`` (na symbols or floats), walked in the z-aligned
    frames of :attr:`~wmm_gym.model.robot.RobotModel.joint_steps` as the numpy chains are."""
    F = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    p = [0.0, 0.0, 0.0]
    Rs, ps = [], []
    for j, st in enumerate(robot.joint_steps):
        p = _apply(F, p, dynamics._consts(st.p))
        F = _matmul(F, _const_matrix(st.R))
        if st.revolute:
            F = _matmul(F, _rot_z(ca.cos(qa[j]), ca.sin(qa[j])))
        else:
            p = [p[i] + F[i][2] * qa[j] for i in range(3)]
        Rs.append(F if st.identity else _matmul(F, _const_matrix(st.C.T)))
        ps.append(p)
    return Rs, ps


def _to_world(q, p) -> ca.SX:
    """A point p (3-list in P) in W for the configuration q."""
    c, s = ca.cos(q[2]), ca.sin(q[2])
    return ca.vertcat(q[0] + c * p[0] - s * p[1], q[1] + s * p[0] + c * p[1], p[2])


def kinematics_function(robot: RobotModel) -> ca.Function:
    """``k(q) -> (caps, corners, ee_pos, ee_rot)`` as a CasADi function of q (3 + na,).

    ``caps`` (3, 2 nb): world end points (start, end) of every collision body of the arm, link
    by link and in each link's ``bodies`` order (columns 2 j, 2 j + 1 are link j's capsule when
    every link has one); ``corners`` (2, k): world corners of the platform footprint; ``ee_pos``
    (3,) and ``ee_rot`` (3, 3) the end-effector frame's position and rotation in W (MODEL.md).
    """
    q = ca.SX.sym("q", robot.nq)
    Rs, ps = arm_chain(robot, [q[3 + j] for j in range(robot.na)])
    caps = []
    for R, p, lk in zip(Rs, ps, robot.links, strict=True):
        for body in lk.bodies:
            caps += [_to_world(q, _apply(R, p, body.start)), _to_world(q, _apply(R, p, body.end))]
    c, s = ca.cos(q[2]), ca.sin(q[2])
    corners = [
        ca.vertcat(q[0] + c * u - s * v, q[1] + s * u + c * v)
        for u, v in np.asarray(robot.footprint, dtype=float)
    ]
    eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    R_n, p_n = (Rs[-1], ps[-1]) if robot.na else (eye, [0.0, 0.0, 0.0])
    ee = _to_world(q, _apply(R_n, p_n, robot.ee_offset))
    if not np.array_equal(robot.ee_rotation, np.eye(3)):
        R_n = _matmul(R_n, _const_matrix(robot.ee_rotation))
    R = _matmul(_rot_z(c, s), R_n)
    ee_rot = ca.vertcat(*[ca.horzcat(*row) for row in R])
    return ca.Function(
        "wmm_kinematics",
        [q],
        [ca.horzcat(*caps), ca.horzcat(*corners), ee, ee_rot],
        ["q"],
        ["caps", "corners", "ee", "R"],
    )
