"""A task as the environments see it: the problem, its evaluator and its observation.

The observation is a fixed-size float32 encoding of the task: the problem
(:func:`encode_task`, the same size for every problem of a robot) followed by what the
evaluator made of it (:func:`encode_plan`: the corridor boxes the platform actions are mapped
into and the initial guess), the same size for every task of a family; its fields:
:func:`observation_fields`. :class:`TaskPool` is a seeded, lazily built and cached sequence of
tasks of a family (:mod:`wmm_gym.tasks.families`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wmm_gym.model.robot import RobotModel
from wmm_gym.rpa.evaluator import Evaluator, default_backend
from wmm_gym.rpa.multitask import compatible
from wmm_gym.rpa.threads import default_threads
from wmm_gym.tasks import Problem, load_problem
from wmm_gym.tasks.families import load_family, task_rng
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


def observation_fields(
    robot: RobotModel, max_obstacles: int = MAX_OBSTACLES, nodes: int = 0, dim: int = 0
) -> dict[str, slice]:
    """The observation layout: field name -> slice of the observation vector.

    ``na`` is the robot's number of arm joints, ``M`` = ``max_obstacles``, ``V`` =
    :data:`MAX_VERTICES`; with ``nodes`` (the platform nodes Np) and ``dim`` (d) the fields of
    :func:`encode_plan` follow (``corridor`` 4 Np, ``initial_guess`` d); the table of
    :class:`WMMEnv` describes each field.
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
        ("corridor", 4 * nodes),
        ("initial_guess", dim),
    ]
    out, k = {}, 0
    for name, n in sizes:
        out[name] = slice(k, k + n)
        k += n
    return out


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


def encode_plan(problem: Problem, evaluator: Evaluator) -> np.ndarray:
    """The evaluator's plan of the task as float32 in [-1, 1]: ``corridor`` (Np, 4) then
    ``initial_guess`` (d,).

    Row k of ``corridor``: the centre of platform node k's box, ``(c - floor centre) / L``, and
    its half sizes ``/ L`` (``L = max(W, H) / 2``, as :func:`encode_task`). An action's
    platform entries are positions in these boxes, so without them the same action means a
    different path in every task. ``initial_guess``: the evaluator's initial guess x0, already
    in [-1, 1] (the action that the ``residual`` action mode maps 0 to).
    """
    par = evaluator.parametrisation
    W, H = problem.floor
    centre, L = np.array([W, H]) / 2.0, max(W, H) / 2.0
    lo, hi = np.asarray(par.box_lo), np.asarray(par.box_hi)
    boxes = np.concatenate([((lo + hi) / 2.0 - centre) / L, (hi - lo) / 2.0 / L], axis=1)
    out = np.concatenate([boxes.ravel(), evaluator.initial_guess()])
    return np.clip(out, -1.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class Task:
    """One task ready to evaluate: the problem, its evaluator and its observation (float32:
    :func:`encode_task` then :func:`encode_plan`).

    ``reference``: the evaluation of the evaluator's initial guess (``cost``, ``T``, ``J``,
    ``feasible``; T and J inf when infeasible), computed by :meth:`make`; the ``shaped``
    reward and ``T_ratio`` are relative to its J and T.
    """

    problem: Problem
    evaluator: Evaluator
    observation: np.ndarray
    _reference: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def make(cls, problem: Problem | str, max_obstacles: int = MAX_OBSTACLES, *,
             backend: str | None = None, threads: int | None = None) -> Task:  # fmt: skip
        """The task of ``problem``, its evaluator built with ``backend`` and ``threads``
        (:class:`~wmm_gym.rpa.evaluator.Evaluator`'s keywords; None: the process's
        variables)."""
        problem = load_problem(problem)
        evaluator = Evaluator(problem, backend=backend, threads=threads)
        obs = np.concatenate([encode_task(problem, max_obstacles), encode_plan(problem, evaluator)])
        obs.setflags(write=False)
        task = cls(problem, evaluator, obs)
        _ = task.reference  # one evaluation of x0, now: not inside an environment's step
        return task

    @property
    def reference(self) -> dict:
        if not self._reference:
            row = self.evaluator.certify(self.evaluator.initial_guess()[None]).row(0)
            for key in ("T", "J"):
                if math.isnan(row[key]):
                    row[key] = math.inf
            self._reference.update(row)
        return self._reference


def t_ratio(T, T0):
    """T / T0 (arrays or floats): inf for an infeasible candidate (T = inf), 0 for a feasible
    one when the initial guess is infeasible (T0 = inf)."""
    T, T0 = np.asarray(T, dtype=float), np.asarray(T0, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isinf(T), np.inf, T / T0)


def sample_task(
    sampler: TaskSampler,
    rng: np.random.Generator,
    dim: int | None = None,
    max_obstacles=None,
    like: Evaluator | None = None,
    backend: str | None = None,
    threads: int | None = None,
) -> Task:
    """A new :class:`Task` (problem, evaluator, observation), redrawn while the
    evaluator cannot be built (no corridor or no collision-free initial guess), its
    dimension differs from ``dim`` or it cannot share a multi-task batch with ``like``
    (:func:`wmm_gym.rpa.multitask.compatible`); ``backend``, ``threads``: the evaluator's."""
    slots = sampler.max_obstacles if max_obstacles is None else max_obstacles
    for _ in range(sampler.attempts):
        try:
            task = Task.make(sampler.sample(rng), slots, backend=backend, threads=threads)
        except (ValueError, RuntimeError):  # no corridor, no free initial guess
            continue
        if dim is not None and task.evaluator.dim != dim:
            continue
        if like is None or compatible(like, task.evaluator):
            return task
    raise RuntimeError(
        f"TaskSampler: no task of {sampler.base.id!r} with a corridor and dimension {dim} in "
        f"{sampler.attempts} draws"
    )


class TaskPool:
    """The tasks ``0 .. size - 1`` of a family drawn with ``seed``, built on first use and kept.

    Task i is drawn with :func:`wmm_gym.tasks.families.task_rng` ``(seed, i)`` (redrawn with
    the same generator while its evaluator cannot be built or does not match the family's
    ``base`` task), so a pool is reproducible from its seed and any task can be built alone.
    Pools of a shipped or file family are shared within the process (:func:`task_pool`).

    Parameters
    ----------
    family : a :class:`~wmm_gym.tasks.families.Family`, its id or file, or a bare
        :class:`~wmm_gym.tasks.sampler.TaskSampler`.
    seed : the pool's seed, or ``"train"`` / ``"test"`` for the family's own seeds.
    size : the number of tasks.
    max_obstacles : observation slots (default: the sampler's).
    backend, threads : the tasks' evaluators' (:func:`evaluator_options`).
    """

    def __init__(self, family, seed: int | str = "train", size: int = 1024, max_obstacles=None,
                 backend: str | None = None, threads: int | None = None):  # fmt: skip
        if isinstance(family, TaskSampler):
            self.family, self.sampler = None, family
        else:
            self.family = load_family(family)
            self.sampler = self.family.sampler
        if isinstance(seed, str):
            if self.family is None:
                raise ValueError(f"seed {seed!r} needs a family; a bare sampler needs an integer")
            seed = self.family.seed(seed)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"pool seed must be an integer >= 0, 'train' or 'test', got {seed!r}")
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"pool size must be an integer >= 1, got {size!r}")
        self.seed, self.size = int(seed), int(size)
        self.max_obstacles = self.sampler.max_obstacles if max_obstacles is None else max_obstacles
        self.backend, self.threads = evaluator_options(backend, threads)
        self.base = Task.make(self.sampler.base, self.max_obstacles, backend=self.backend,
                              threads=self.threads)  # fmt: skip
        self._tasks: dict[int, Task] = {}

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, i: int) -> Task:
        i = int(i)
        if not 0 <= i < self.size:
            raise IndexError(f"task index {i} out of the pool's range [0, {self.size})")
        task = self._tasks.get(i)
        if task is None:
            task = sample_task(
                self.sampler,
                task_rng(self.seed, i),
                self.base.evaluator.dim,
                self.max_obstacles,
                like=self.base.evaluator,
                backend=self.backend,
                threads=self.threads,
            )
            self._tasks[i] = task
        return task

    def __iter__(self):
        return (self[i] for i in range(self.size))


_POOLS: dict[tuple, TaskPool] = {}


def task_pool(family, seed: int | str = "train", size: int = 1024, max_obstacles=None,
              backend: str | None = None, threads: int | None = None) -> TaskPool:  # fmt: skip
    """The process-wide shared :class:`TaskPool` of a family (by its file), seed, size and
    evaluator options: the evaluators of a pool are built once however many environments
    draw from it."""
    backend, threads = evaluator_options(backend, threads)
    if isinstance(family, TaskSampler):
        return TaskPool(family, seed, size, max_obstacles, backend, threads)
    fam = load_family(family)
    s = fam.seed(seed) if isinstance(seed, str) else seed
    key = (fam.source or fam.id, s, size, max_obstacles, backend, threads)
    pool = _POOLS.get(key)
    if pool is None:
        pool = _POOLS[key] = TaskPool(fam, s, size, max_obstacles, backend, threads)
    return pool


def evaluator_options(backend: str | None, threads: int | None) -> tuple[str, int]:
    """(backend, threads) of evaluators built with these keywords: None resolved as the
    :class:`~wmm_gym.rpa.evaluator.Evaluator` resolves it now (the process's variables), so
    that the tasks of one pool or environment agree whenever they are built."""
    if backend is None:
        backend = default_backend()
    if threads is None:
        threads = default_threads() if backend == "compiled" else 1
    return backend, threads
