"""A task as the environments see it: the problem, its evaluator and its observation.

The observation is a fixed-size float32 encoding of the task (:func:`encode_task`; its fields
:func:`observation_fields`), the same for every problem of a robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmm_gym.model.robot import RobotModel
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import Problem, load_problem
from wmm_gym.tasks.sampler import TaskSampler

MAX_OBSTACLES = 8
"""Default number of obstacle slots in the observation."""

MAX_VERTICES = 8
"""Vertex slots per obstacle: convex polygons with more vertices are encoded by their
bounding box, circles by the regular 8-gon inscribed in them."""

FLOOR_SCALE = 20.0
"""m: the floor's width and height are observed divided by this (and clipped to 1)."""

HEIGHT_SCALE = 2.5
"""m: heights (obstacle z range, end-effector z) are observed divided by this, clipped."""

RATE_SCALE = 10.0
"""rad/s and rad/s^2: joint velocity and acceleration bounds are observed as s(v / 10)."""


def squash(v: np.ndarray) -> np.ndarray:
    """``s(v) = v / (1 + |v|)`` in (-1, 1), with ``s(+-inf) = +-1`` (unbounded limits)."""
    v = np.asarray(v, dtype=float)
    with np.errstate(invalid="ignore"):
        out = v / (1.0 + np.abs(v))
    return np.where(np.isinf(v), np.sign(v), out)


def observation_fields(robot: RobotModel, max_obstacles: int = MAX_OBSTACLES) -> dict[str, slice]:
    """The observation layout: field name -> slice of the observation vector.

    ``na`` is the robot's number of arm joints, ``M`` = ``max_obstacles``, ``V`` =
    :data:`MAX_VERTICES`; the table of :class:`WMMEnv` describes each field.
    """
    na = robot.na
    sizes = [
        ("floor", 2),
        ("start_xy", 2),
        ("start_heading", 2),
        ("start_qa", na),
        ("goal_is_ee", 1),
        ("goal_xy", 2),
        ("goal_heading", 2),
        ("goal_qa", na),
        ("goal_ee_z_pitch_roll", 3),
        ("goal_free", 6),
        ("qa_bounds", 2 * na),
        ("velocity_bounds", 2 * (2 + na)),
        ("acceleration_bounds", 2 * (2 + na)),
        ("torque_bounds", 2 * (2 + na)),
        ("curvature_max", 1),
        ("stability", 1),
        ("cost_alpha_beta", 2),
        ("cost_w", 2 + na),
        ("et_max", 2),
        ("obstacles", max_obstacles * (7 + 2 * MAX_VERTICES)),
    ]
    out, k = {}, 0
    for name, n in sizes:
        out[name] = slice(k, k + n)
        k += n
    return out


def observation_size(robot: RobotModel, max_obstacles: int = MAX_OBSTACLES) -> int:
    """Length of the observation vector for ``robot``."""
    return observation_fields(robot, max_obstacles)["obstacles"].stop


def _obstacle_vertices(ob) -> np.ndarray:
    """(MAX_VERTICES, 2) vertices (m, world) describing an obstacle's footprint: a polygon's own
    (padded by repeating the last), its bounding box if it has more than MAX_VERTICES, or the
    regular MAX_VERTICES-gon inscribed in a circle."""
    V = MAX_VERTICES
    if ob.kind == "circle":
        ang = 2.0 * np.pi * np.arange(V) / V
        return np.asarray(ob.center) + ob.radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    v = np.asarray(ob.vertices, dtype=float)
    if len(v) > V:
        lo, hi = v.min(axis=0), v.max(axis=0)
        v = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return np.concatenate([v, np.repeat(v[-1:], V - len(v), axis=0)])


def encode_task(problem: Problem, max_obstacles: int = MAX_OBSTACLES) -> np.ndarray:
    """The task as a float32 observation in [-1, 1] (layout: :func:`observation_fields`).

    Positions are taken relative to the floor's centre ``c`` and divided by ``L = max(W, H) / 2``
    (lengths by ``L`` too), so the floor spans [-1, 1] along its longer side. Raises
    ``ValueError`` when the problem has more than ``max_obstacles`` obstacles.
    """
    robot, lim, goal = problem.robot, problem.limits, problem.goal
    if len(problem.obstacles) > max_obstacles:
        raise ValueError(
            f"problem {problem.id!r} has {len(problem.obstacles)} obstacles but the observation "
            f"holds at most max_obstacles={max_obstacles}; pass a larger max_obstacles"
        )
    f = observation_fields(robot, max_obstacles)
    obs = np.zeros(f["obstacles"].stop)
    W, H = problem.floor
    centre, L = np.array([W, H]) / 2.0, max(W, H) / 2.0
    qa_lo, qa_hi = robot.qa_min, robot.qa_max

    def qa_norm(qa):
        return 2.0 * (np.asarray(qa) - qa_lo) / (qa_hi - qa_lo) - 1.0

    def xy(p):
        return (np.asarray(p, dtype=float) - centre) / L

    obs[f["floor"]] = np.array([W, H]) / FLOOR_SCALE
    obs[f["start_xy"]] = xy(problem.start[:2])
    obs[f["start_heading"]] = np.cos(problem.start[2]), np.sin(problem.start[2])
    obs[f["start_qa"]] = qa_norm(problem.start[3:])
    if goal.kind == "config":
        obs[f["goal_xy"]] = xy(goal.q[:2])
        obs[f["goal_heading"]] = np.cos(goal.q[2]), np.sin(goal.q[2])
        obs[f["goal_qa"]] = qa_norm(goal.q[3:])
    else:
        free = np.asarray(goal.free, dtype=bool)
        ee = np.asarray(goal.ee, dtype=float)
        obs[f["goal_is_ee"]] = 1.0
        obs[f["goal_xy"]] = np.where(free[:2], 0.0, xy(ee[:2]))
        obs[f["goal_heading"]] = (0.0, 0.0) if free[3] else (np.cos(ee[3]), np.sin(ee[3]))
        zpr = np.array([ee[2] / HEIGHT_SCALE, ee[4] / np.pi, ee[5] / np.pi])
        obs[f["goal_ee_z_pitch_roll"]] = np.where(free[[2, 4, 5]], 0.0, zpr)
        obs[f["goal_free"]] = free
    obs[f["qa_bounds"]] = np.concatenate([qa_norm(lim.qa_min), qa_norm(lim.qa_max)])
    obs[f["velocity_bounds"]] = squash(np.concatenate([lim.v_min, lim.v_max]) / RATE_SCALE)
    obs[f["acceleration_bounds"]] = squash(np.concatenate([lim.a_min, lim.a_max]) / RATE_SCALE)
    tau_ref = np.tile(robot.tau_max, 2)
    obs[f["torque_bounds"]] = np.concatenate([lim.tau_min, lim.tau_max]) / tau_ref
    obs[f["curvature_max"]] = squash(lim.curvature_max)
    obs[f["stability"]] = float(problem.stability)
    obs[f["cost_alpha_beta"]] = problem.cost.alpha, problem.cost.beta
    w = np.asarray(problem.cost.w, dtype=float)
    obs[f["cost_w"]] = squash(w) if w.size else 0.0
    if problem.cost.et_max is not None:
        obs[f["et_max"]] = 1.0, squash(problem.cost.et_max)
    slots = obs[f["obstacles"]].reshape(max_obstacles, 7 + 2 * MAX_VERTICES)
    for k, ob in enumerate(problem.obstacles):
        verts = _obstacle_vertices(ob)
        if ob.kind == "circle":
            c, r = np.asarray(ob.center, dtype=float), ob.radius
        else:
            v = np.asarray(ob.vertices, dtype=float)
            c = v.mean(axis=0)
            r = float(np.max(np.linalg.norm(v - c, axis=1)))
        slots[k, 0] = 1.0
        slots[k, 1] = float(ob.kind == "circle")
        slots[k, 2:4] = xy(c)
        slots[k, 4] = r / L
        slots[k, 5] = ob.z_min / HEIGHT_SCALE
        slots[k, 6] = min(ob.z_max, HEIGHT_SCALE) / HEIGHT_SCALE
        slots[k, 7:] = xy(verts).ravel()
    return np.clip(obs, -1.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class Task:
    """One task ready to evaluate: the problem, its evaluator and its observation (float32)."""

    problem: Problem
    evaluator: Evaluator
    observation: np.ndarray

    @classmethod
    def make(cls, problem: Problem | str, max_obstacles: int = MAX_OBSTACLES) -> Task:
        problem = load_problem(problem)
        obs = encode_task(problem, max_obstacles)
        obs.setflags(write=False)
        return cls(problem, Evaluator(problem), obs)


def sample_task(
    sampler: TaskSampler, rng: np.random.Generator, dim: int | None = None, max_obstacles=None
) -> Task:
    """A new :class:`Task` (problem, evaluator, observation), redrawn while the
    evaluator cannot be built (no corridor or no collision-free initial guess) or its
    dimension differs from ``dim``."""
    slots = sampler.max_obstacles if max_obstacles is None else max_obstacles
    for _ in range(sampler.attempts):
        try:
            task = Task.make(sampler.sample(rng), slots)
        except (ValueError, RuntimeError):  # no corridor, no free initial guess
            continue
        if dim is None or task.evaluator.dim == dim:
            return task
    raise RuntimeError(
        f"TaskSampler: no task of {sampler.base.id!r} with a corridor and dimension {dim} in "
        f"{sampler.attempts} draws"
    )
