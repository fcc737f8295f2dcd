"""Vectorised kinematics: link frames, end-effector state (eq. 12) and its inverse for the
platform pose (eq. 13). Pure functions of arrays and a :class:`RobotModel`.

All functions broadcast over leading dimensions ``...`` (typically (B, S)).
"""

from __future__ import annotations

import numpy as np

from wmm_gym.model.robot import RobotModel


def rot_z(theta: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about z."""
    c, s = np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def arm_frames(robot: RobotModel, qa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames of the arm links in the platform frame P.

    Parameters
    ----------
    qa : (..., na) joint coordinates (rad for revolute joints, m for prismatic ones).

    Returns
    -------
    P_R_j : (..., na, 3, 3) rotation of link frame j in P.
    P_p_j : (..., na, 3) origin of link frame j in P (on joint j's axis, which is
        ``P_R_j @ links[j].axis``).
    """
    qa = np.asarray(qa, dtype=float)
    lead = qa.shape[:-1]
    F = np.broadcast_to(np.eye(3), lead + (3, 3))
    p = np.zeros(lead + (3,))
    Rs, ps = [], []
    for j, st in enumerate(robot.joint_steps):
        p = p + F @ st.p
        F = F @ st.R
        if st.revolute:
            F = F @ rot_z(qa[..., j])
        else:
            p = p + F[..., :, 2] * qa[..., j, None]
        Rs.append(F if st.identity else F @ st.C.T)
        ps.append(p)
    if not Rs:  # a robot without arm joints
        return np.zeros(lead + (0, 3, 3)), np.zeros(lead + (0, 3))
    return np.stack(Rs, -3), np.stack(ps, -2)


def world_frames(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames of the arm links in the world frame W.

    q : (..., 3 + na) as (x, y, theta, qa...). Returns (..., na, 3, 3) and (..., na, 3).
    """
    q = np.asarray(q, dtype=float)
    P_R, P_p = arm_frames(robot, q[..., 3:])
    W_R_P = rot_z(q[..., 2])[..., None, :, :]
    origin = np.zeros(q.shape[:-1] + (1, 3))
    origin[..., 0, 0] = q[..., 0]
    origin[..., 0, 1] = q[..., 1]
    W_R = W_R_P @ P_R
    W_p = origin + np.einsum("...ij,...j->...i", W_R_P, P_p)
    return W_R, W_p


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) (yaw, pitch, roll) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 2, 1], R[..., 2, 2]))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([yaw, pitch, roll], -1)


def arm_ee_state(robot: RobotModel, qa: np.ndarray) -> np.ndarray:
    """F(qa) of eq. (12): end-effector state (x, y, z, yaw, pitch, roll) in P, shape (..., 6):
    the frame ``ee_offset``, ``ee_rotation`` fixed in the last link."""
    return _ee_of_frames(robot, *arm_frames(robot, qa), np.shape(qa)[:-1])


def _ee_of_frames(robot: RobotModel, P_R, P_p, lead) -> np.ndarray:
    if robot.na == 0:  # no arm: the end-effector is fixed on the platform (ee_offset in P)
        R_n, p_n = np.broadcast_to(np.eye(3), lead + (3, 3)), np.zeros(lead + (3,))
    else:
        R_n, p_n = P_R[..., -1, :, :], P_p[..., -1, :]
    pos = p_n + R_n @ robot.ee_offset
    R_e = R_n if np.array_equal(robot.ee_rotation, np.eye(3)) else R_n @ robot.ee_rotation
    return np.concatenate([pos, euler_zyx(R_e)], -1)


def ee_state(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """U_e of eq. (12): end-effector state (x, y, z, yaw, pitch, roll) in W, shape (..., 6).

    Yaw is wrapped to (-pi, pi].
    """
    q = np.asarray(q, dtype=float)
    F = arm_ee_state(robot, q[..., 3:])
    c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
    x = q[..., 0] + c * F[..., 0] - s * F[..., 1]
    y = q[..., 1] + s * F[..., 0] + c * F[..., 1]
    yaw = np.angle(np.exp(1j * (q[..., 2] + F[..., 3])))
    return np.stack([x, y, F[..., 2], yaw, F[..., 4], F[..., 5]], -1)


def platform_pose_for_ee(
    robot: RobotModel, ee_goal: np.ndarray, qa: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (13): the platform pose X_p = (x, y, theta) that puts the end-effector at ``ee_goal``.

    Parameters
    ----------
    ee_goal : (6,) or (..., 6) target (x, y, z, yaw, pitch, roll) in W.
    qa : (..., na) arm configuration.

    Returns
    -------
    pose : (..., 3) exact in x, y and yaw (rotations about z commute with the platform's).
    residual : (..., 3) what the platform cannot reach: (z, pitch, roll) of the target minus
        those of F(qa) (angles wrapped). Zero for the planar robots when the target's z is the
        arm height and pitch = roll = 0.
    """
    F = arm_ee_state(robot, qa)
    ee_goal = np.asarray(ee_goal, dtype=float)
    theta = ee_goal[..., 3] - F[..., 3]
    c, s = np.cos(theta), np.sin(theta)
    x = ee_goal[..., 0] - (c * F[..., 0] - s * F[..., 1])
    y = ee_goal[..., 1] - (s * F[..., 0] + c * F[..., 1])
    pose = np.stack(np.broadcast_arrays(x, y, theta), -1)
    wrap = lambda a: np.angle(np.exp(1j * a))  # noqa: E731
    residual = np.stack(
        np.broadcast_arrays(
            ee_goal[..., 2] - F[..., 2],
            wrap(ee_goal[..., 4] - F[..., 4]),
            wrap(ee_goal[..., 5] - F[..., 5]),
        ),
        -1,
    )
    return pose, residual


REACH_ITERATIONS = 12
"""Gauss-Newton steps of :func:`reach_target`: from a fair start it meets the target to
round-off in a handful; those still short are left to the search's residual check."""
_REACH_DONE = 1e-13  # m, rad: a residual this small needs no further step
_REACH_STEP = 0.5  # rad or m: the longest step, so that a singular Jacobian cannot fling qa


def height_pitch_roll_jacobian(robot: RobotModel, qa: np.ndarray) -> tuple[np.ndarray, ...]:
    """F(qa) (..., 6) of :func:`arm_ee_state` and the Jacobian (..., 3, na) of its z, pitch
    and roll: the geometric Jacobian (a revolute joint turns about its axis through its frame's
    origin, a prismatic one slides along it), its angular rows mapped to Z-Y-X Euler rates
    (pitch' = -sin(yaw) w_x + cos(yaw) w_y, roll' = (cos(yaw) w_x + sin(yaw) w_y) / cos(pitch);
    singular at pitch = +-90 deg, like the angles themselves)."""
    qa = np.asarray(qa, dtype=float)
    P_R, P_p = arm_frames(robot, qa)
    F = _ee_of_frames(robot, P_R, P_p, qa.shape[:-1])
    pos = F[..., None, :3]
    axes = np.stack([P_R[..., j, :, :] @ lk.axis for j, lk in enumerate(robot.links)], -2)
    revolute = np.array([lk.is_revolute for lk in robot.links])[:, None]
    w = np.where(revolute, axes, 0.0)  # (..., na, 3)
    v = np.where(revolute, np.cross(axes, pos - P_p), axes)
    yaw, pitch = F[..., 3, None], F[..., 4, None]
    cy, sy = np.cos(yaw), np.sin(yaw)
    d_pitch = -sy * w[..., 0] + cy * w[..., 1]
    d_roll = (cy * w[..., 0] + sy * w[..., 1]) / np.cos(pitch)
    return F, np.stack([v[..., 2], d_pitch, d_roll], -2)


def reach_target(
    robot: RobotModel,
    ee_goal: np.ndarray,
    qa: np.ndarray,
    fixed: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    iters: int = REACH_ITERATIONS,
) -> np.ndarray:
    """Arm configurations near ``qa`` (B, na) that meet the target's fixed (z, pitch, roll)
    (``fixed`` (3,) booleans), which the platform pose of eq. (13) cannot: batched
    Gauss-Newton (:func:`height_pitch_roll_jacobian`), minimum-norm steps of at most
    ``_REACH_STEP`` within [lo, hi], a joint at a bound that the step would push out left out
    of that step. A row already on the target is returned unchanged (exactly); ``ee_goal`` is
    (6,) or (B, 6)."""
    qa = np.array(qa, dtype=float, copy=True)
    fixed = np.asarray(fixed, dtype=bool)
    if not fixed.any() or robot.na == 0 or len(qa) == 0:
        return qa
    ee_goal = np.broadcast_to(np.asarray(ee_goal, dtype=float), qa.shape[:-1] + (6,))
    rows = np.arange(len(qa))
    for _ in range(iters):
        q = qa[rows]
        F, J = height_pitch_roll_jacobian(robot, q)
        r = ee_goal[rows][:, [2, 4, 5]] - F[:, [2, 4, 5]]
        r[:, 1:] = np.angle(np.exp(1j * r[:, 1:]))
        r, J = r[:, fixed], J[:, fixed]
        todo = np.max(np.abs(r), axis=1) > _REACH_DONE
        if not todo.any():
            break
        rows, q, r, J = rows[todo], q[todo], r[todo], J[todo]
        step = np.einsum("knm,km->kn", np.linalg.pinv(J, rcond=1e-10), r)
        out = ((q <= lo) & (step < 0)) | ((q >= hi) & (step > 0))
        if out.any():  # those joints stay at their bounds this step
            step = np.einsum("knm,km->kn", np.linalg.pinv(np.where(out[:, None], 0.0, J),
                                                           rcond=1e-10), r)
        norm = np.max(np.abs(step), axis=1, keepdims=True)
        step *= np.minimum(1.0, _REACH_STEP / np.maximum(norm, 1e-300))
        qa[rows] = np.clip(q + step, lo, hi)
    return qa
