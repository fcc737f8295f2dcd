"""The problem loader's geometric checks: the start and goal free of collisions with a margin
to move away, an MPP goal some arm configuration within the bounds reaches, milestones on the
floor and outside the obstacles (:func:`wmm_gym.tasks.loader.parse_problem` runs them once the
fields are read), and the valid goal configurations of a problem (:func:`goal_configurations`).
Mistakes raise :class:`~wmm_gym.fields.FileFormatError` naming the file, field and value.
"""

from __future__ import annotations

import numpy as np

from wmm_gym.fields import Fields
from wmm_gym.geometry.collision import configuration_margin
from wmm_gym.model.kinematics import platform_pose_for_ee
from wmm_gym.tasks.problem import Problem

MIN_CLEARANCE = 0.01
"""Least distance (m) from the start and goal configurations to an obstacle: a path cannot
leave a configuration that touches an obstacle (the collision check between samples grows each
body by its motion), so a touching start would leave no collision-free initial guess."""
_REACH_TOL = 1e-6  # m and rad: an MPP goal is reached when z, pitch, roll match this well


def fmt(v: float) -> str:
    return f"{v:g}"


def _why_not_free(problem: Problem, q: np.ndarray) -> str | None:
    """None when ``q`` (3 + na,) is collision-free and inside the floor, else the reason."""
    m = configuration_margin(problem, q)
    names = m.body_names
    if m.floor < 0:
        W, H = problem.floor
        return (
            f"{names[int(m.floor_body)]} is {-float(m.floor):.3g} m outside the floor "
            f"[0, {fmt(W)}] x [0, {fmt(H)}]"
        )
    if m.obstacle < 0:
        return (
            f"{names[int(m.body)]} penetrates obstacles[{int(m.obstacle_index)}] by "
            f"{-float(m.obstacle):.3g} m"
        )
    if m.obstacle < MIN_CLEARANCE:
        return (
            f"{names[int(m.body)]} touches obstacles[{int(m.obstacle_index)}] (clearance "
            f"{float(m.obstacle):.3g} m, at least {MIN_CLEARANCE:g} m needed to move away)"
        )
    if m.self < 0:
        return f"the arm collides with the robot itself (by {-float(m.self):.3g} m)"
    return None


def check_free(problem: Problem, t: Fields, key: str, q: np.ndarray, value) -> None:
    why = _why_not_free(problem, q)
    if why is not None:
        raise t.error(key, value, f"a configuration free of collisions and inside the floor: {why}")


def goal_configurations(problem: Problem, samples: int = 2048, seed: int = 0) -> np.ndarray:
    """Valid goal configurations: inside the floor, collision-free, within the joint bounds,
    and (MPP) putting the end-effector at the goal.

    GPP: the goal configuration, (1, 3 + na) (or (0, 3 + na) if it is not valid).
    MPP: ``samples`` arm configurations drawn uniformly within the joint bounds (free goal
    components drawn too: x, y over the floor, yaw over a turn), each completed by the platform
    pose of eq. (13) (:func:`~wmm_gym.model.kinematics.platform_pose_for_ee`); when no sample meets
    the target's fixed z, pitch and roll to 1e-6 (m, rad), the 64 closest are refined by
    Gauss-Newton within the bounds. Returns (k, 3 + na) configurations (m, m, rad...), k >= 0.
    """
    if not problem.is_mpp:
        q = problem.goal.q[None, :]
    else:
        qa, ee, _ = _reaching_arms(problem, samples, seed)
        pose, _ = platform_pose_for_ee(problem.robot, ee, qa)
        q = np.concatenate([pose, qa], axis=1)
    if len(q) == 0:
        return q
    return q[~configuration_margin(problem, q).collides]


def _reaching_arms(problem: Problem, samples: int, seed: int):
    """Arm configurations within the bounds whose F(qa) meets the target's fixed z, pitch, roll.

    Returns ``qa`` (k, na), the targets ``ee`` (k, 6) (free components drawn) and the residual
    (fixed components of z, pitch, roll; m, rad) of the closest arm configuration tried.
    """
    robot, lim, goal = problem.robot, problem.limits, problem.goal
    rng = np.random.default_rng(seed)
    qa = rng.uniform(lim.qa_min, lim.qa_max, (samples, robot.na))
    ee = np.tile(goal.ee, (samples, 1))
    W, H = problem.floor
    for i, lo, hi in ((0, 0.0, W), (1, 0.0, H), (3, -np.pi, np.pi)):
        if goal.free[i]:
            ee[:, i] = rng.uniform(lo, hi, samples)
    check = ~goal.free[[2, 4, 5]]  # z, pitch, roll: what the platform cannot adjust
    if not check.any():
        return qa, ee, np.zeros(0)

    def residual(qa_):
        return platform_pose_for_ee(robot, goal.ee, qa_)[1][..., check]

    res = np.abs(residual(qa))
    worst = res.max(axis=1)
    if np.any(worst <= _REACH_TOL):
        keep = worst <= _REACH_TOL
        return qa[keep], ee[keep], res[np.argmin(worst)]
    closest = np.argsort(worst)[:64]
    refined = _gauss_newton(residual, qa[closest], lim.qa_min, lim.qa_max)
    res = np.abs(residual(refined))
    worst = res.max(axis=1)
    keep = worst <= _REACH_TOL
    return refined[keep], ee[closest][keep], res[np.argmin(worst)]


def _gauss_newton(residual, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, iters: int = 40):
    """Batched projected Gauss-Newton for ``residual(x) = 0`` (x (k, n), residual (k, m)),
    with forward-difference Jacobians and minimum-norm steps clipped to [lo, hi]."""
    h = 1e-7
    for _ in range(iters):
        r = residual(x)
        if np.all(np.abs(r) <= 1e-12):
            break
        J = np.stack([(residual(x + h * e) - r) / h for e in np.eye(x.shape[1])], axis=-1)
        step = np.einsum("knm,km->kn", np.linalg.pinv(J, rcond=1e-10), r)
        x = np.clip(x - step, lo, hi)
    return x


def check_reachable(problem: Problem, t: Fields) -> None:
    value = t.data["ee"]
    qa, ee, best = _reaching_arms(problem, 2048, 0)
    if len(qa) == 0:
        fixed = ~problem.goal.free[[2, 4, 5]]
        names = [n for n, f in zip(("z", "pitch", "roll"), fixed, strict=True) if f]
        miss = ", ".join(
            f"{n} by {b:.3g} {'m' if n == 'z' else 'rad'}"
            for n, b in zip(names, best, strict=True)
            if b > _REACH_TOL
        )
        raise t.error(
            "ee",
            value,
            "an end-effector state some arm configuration within the "
            f"joint bounds reaches (the closest of 2048 sampled and refined ones misses "
            f"{miss})",
        )
    pose, _ = platform_pose_for_ee(problem.robot, ee, qa)
    q = np.concatenate([pose, qa], axis=1)
    m = configuration_margin(problem, q)
    if np.all(m.collides):
        k = int(np.argmax(np.minimum(np.minimum(m.obstacle, m.floor), m.self)))
        raise t.error(
            "ee",
            value,
            f"an end-effector state reachable with the robot inside the "
            f"floor and free of collisions: all {len(q)} reaching configurations "
            f"tried fail, the best one because {_why_not_free(problem, q[k])}",
        )


def check_milestones(problem: Problem, t: Fields, milestones: np.ndarray) -> None:
    W, H = problem.floor
    h0, h1 = problem.robot.platform_height
    for i, (x, y) in enumerate(milestones):
        if not (0 <= x <= W and 0 <= y <= H):
            raise t.error(
                "milestones",
                milestones.tolist(),
                f"points inside the floor; point {i} ({fmt(x)}, {fmt(y)}) is not",
            )
        for o, ob in enumerate(problem.obstacles):
            if ob.z_min > h1 or ob.z_max < h0:
                continue  # the platform passes under or over it
            if ob.kind == "circle":
                inside = np.hypot(x - ob.center[0], y - ob.center[1]) < ob.radius
            else:
                v = ob.vertices
                e = np.roll(v, -1, axis=0) - v
                inside = np.all(e[:, 0] * (y - v[:, 1]) - e[:, 1] * (x - v[:, 0]) > 0)
            if inside:
                raise t.error(
                    "milestones",
                    milestones.tolist(),
                    f"points outside the obstacles; "
                    f"point {i} ({fmt(x)}, {fmt(y)}) is inside obstacles[{o}]",
                )
