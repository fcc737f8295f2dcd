"""The Gymnasium environment ``RPA-WMM-v0``: one RPA candidate per episode (a contextual bandit).

The task (robot, floor, obstacles, start, goal, limits, cost) is the context, encoded as a
fixed-size observation (:func:`encode_task`); the action is one candidate of the evaluator's
parametrisation; the reward is minus its graded cost. See :class:`WMMEnv`.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from wmm_gym.envs.task import (
    MAX_OBSTACLES,
    Task,
    evaluator_options,
    sample_task,
    t_ratio,
    task_pool,
)
from wmm_gym.rpa.evaluator import INFEASIBLE_COST, Evaluation, Evaluator, Trajectory
from wmm_gym.tasks import Problem, load_problem
from wmm_gym.tasks.families import load_family
from wmm_gym.tasks.sampler import TaskSampler


def check_actions(actions: Any, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Validate actions: ``(clipped float64 array of shape, clipped flags (shape[:-1]))``.

    Actions are real numbers: an array (or nested sequence) of floats or integers. Anything
    else (complex numbers, whose imaginary part a conversion would drop, dates, strings even
    when they read as numbers, booleans, objects) raises ``ValueError`` rather than being
    coerced, as do NaN or inf entries and a wrong shape; entries outside [-1, 1] are clipped
    to the box and flagged.
    """
    try:
        raw = np.asarray(actions)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be a numeric array of shape {shape}: {exc}") from None
    if raw.dtype.kind not in "fiu":
        raise ValueError(
            f"action must be an array of real numbers (floats or integers) of shape {shape}, "
            f"got dtype {raw.dtype} ({_DTYPE_KINDS.get(raw.dtype.kind, 'not a real number')})"
        )
    a = raw.astype(float)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(
            f"action must be finite, got {a[bad][:5].tolist()} at indices "
            f"{np.argwhere(bad)[:5].tolist()}"
        )
    clipped = np.clip(a, -1.0, 1.0)
    return clipped, np.any(clipped != a, axis=-1)


_DTYPE_KINDS = {
    "c": "complex numbers",
    "M": "dates",
    "m": "time spans",
    "U": "strings",
    "S": "bytes",
    "O": "Python objects",
    "b": "booleans",
    "V": "structured records",
}


def bounded_int(name: str, value: Any, lo: int, hi: int, why: str = "") -> int:
    """``value`` as an int in [lo, hi], else ``ValueError`` naming the keyword (and why the
    bound)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer >= {lo} and <= {hi}{why}, got {value!r}")
    return int(value)


def _render_size(value: Any) -> tuple[int, int]:
    try:
        w, h = value
    except (TypeError, ValueError):
        raise ValueError(f"render_size must be (width, height) in pixels, got {value!r}") from None
    return (
        bounded_int("render_size width", w, 16, MAX_RENDER_SIDE),
        bounded_int("render_size height", h, 16, MAX_RENDER_SIDE),
    )


def evaluation_info(ev: Evaluation, i: int, action_clipped: bool) -> dict[str, Any]:
    """The ``info`` of candidate ``i`` of an evaluation (keys: see :class:`WMMEnv`); ``T`` and
    ``J`` are ``inf`` (not the evaluator's ``nan``) for an infeasible candidate."""
    info = ev.row(i)
    for key in ("T", "J"):  # inf, not nan, when infeasible: infos compare equal (env_checker)
        if math.isnan(info[key]):
            info[key] = math.inf
    info["violations"] = {k: float(v[i]) for k, v in ev.violations.items()}
    info["action_clipped"] = bool(action_clipped)
    info["is_success"] = info["feasible"]
    return info


def single_spaces(task: Task) -> tuple[spaces.Box, spaces.Box]:
    """The action space Box(-1, 1, (d,)) and observation space Box(-1, 1, (n,)) of a task."""
    d, n = task.evaluator.dim, task.observation.shape[0]
    return (
        spaces.Box(-1.0, 1.0, (d,), dtype=np.float32),
        spaces.Box(-1.0, 1.0, (n,), dtype=np.float32),
    )


ACTION_MODES = ("absolute", "residual")
MAX_POOL_SIZE = 4096
"""Most tasks of a pool: as many as an evaluation worker keeps (each task holds an evaluator)."""
MAX_RENDER_SIDE = 4096
"""Largest width or height (pixels) of a rendered image."""
MAX_RENDER_INSTANTS = 100
"""Most robot postures drawn along a rendered path."""
REWARD_MODES = ("cost", "shaped")
DEFAULT_POOL_SIZE = 1024
"""Tasks in a family's pool when ``family`` is given without ``pool_size``."""


def init_tasks(
    env,
    problem,
    *,
    family=None,
    randomize=None,
    sampler=None,
    pool="train",
    pool_size=None,
    max_obstacles=MAX_OBSTACLES,
    action_mode="absolute",
    residual_scale=1.0,
    reward="cost",
    render_mode=None,
    render_size=(640, 560),
    render_instants=8,
    backend=None,
    threads=None,
) -> None:
    """The set-up :class:`WMMEnv` and the vector environment share (keywords: the table of
    :class:`WMMEnv`): render settings (checked against ``env.metadata``), the ``base`` task,
    ``randomize``, and where random tasks come from: ``env.pool`` (a
    :class:`~wmm_gym.envs.task.TaskPool`) or ``env.sampler`` (fresh draws)."""
    modes = env.metadata["render_modes"]
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be one of {modes} or None, got {render_mode!r}")
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
    if reward not in REWARD_MODES:
        raise ValueError(f"reward must be one of {REWARD_MODES}, got {reward!r}")
    if not (isinstance(residual_scale, (int, float)) and 0 < residual_scale <= 2):
        raise ValueError(f"residual_scale must be a number in (0, 2], got {residual_scale!r}")
    from wmm_gym.tasks.loader import MAX_OBSTACLES as MOST_OBSTACLES

    env.render_mode = render_mode
    env.render_size = _render_size(render_size)
    env.render_instants = bounded_int("render_instants", render_instants, 0, MAX_RENDER_INSTANTS)
    env.max_obstacles = bounded_int(
        "max_obstacles", max_obstacles, 0, MOST_OBSTACLES, " (a problem's most obstacles)"
    )
    if pool_size is not None:
        bounded_int("pool_size", pool_size, 0, MAX_POOL_SIZE, " (an evaluation worker's cache)")
    env.action_mode, env.residual_scale, env.reward_mode = (
        action_mode,
        float(residual_scale),
        reward,
    )
    # every task's evaluator alike, whenever it is built (None: the process's variables)
    env.backend, env.threads = evaluator_options(backend, threads)
    options = {"backend": env.backend, "threads": env.threads}
    env.family = None if family is None else load_family(family)
    from_family = problem is None and env.family is not None
    if problem is None:
        problem = "p2" if env.family is None else env.family.problem
    env.randomize = (env.family is not None) if randomize is None else bool(randomize)
    if env.family is not None and sampler is None:
        sampler = env.family.sampler
    if env.randomize and sampler is None:
        sampler = TaskSampler(load_problem(problem), max_obstacles=env.max_obstacles)
    if pool_size is None and env.family is not None:
        pool_size = DEFAULT_POOL_SIZE
    env.pool = None
    if env.randomize and pool_size:
        src = env.family if env.family is not None and sampler is env.family.sampler else sampler
        env.pool = task_pool(src, pool, pool_size, env.max_obstacles, **options)
    env.sampler = sampler if env.randomize else None
    if from_family and env.pool is not None:
        env.base = env.pool.base
    else:
        env.base = Task.make(problem, env.max_obstacles, **options)


def to_candidates(env, actions: np.ndarray, tasks) -> np.ndarray:
    """Candidates x (B, d) of clipped actions (B, d): the actions themselves
    (``absolute``), or ``clip(x0 + residual_scale * a, -1, 1)`` with x0 each task's initial
    guess (``residual``: the zero action is the initial guess in every task)."""
    if env.action_mode == "absolute":
        return actions
    x0 = np.stack([t.evaluator._x0 for t in tasks])
    return np.clip(x0 + env.residual_scale * actions, -1.0, 1.0)


def rewards(env, ev: Evaluation, tasks) -> np.ndarray:
    """Rewards (B,) of an evaluation: ``-cost`` (``reward="cost"``), or ``shaped``:
    ``-log(J / J0)`` for a feasible candidate (J0 the task's initial-guess J, 1 s if that is
    infeasible), ``-2 - log(1 + cost - 1000)`` for an infeasible one (its graded violations)."""
    if env.reward_mode == "cost":
        return -np.asarray(ev.cost, dtype=float)
    J0 = np.array([t.reference["J"] for t in tasks], dtype=float)
    J0 = np.where(np.isfinite(J0) & (J0 > 0), J0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        good = -np.log(np.where(ev.feasible, ev.J, 1.0) / J0)
    bad = -2.0 - np.log1p(np.maximum(np.asarray(ev.cost) - INFEASIBLE_COST, 0.0))
    return np.where(ev.feasible, good, bad)


def resolve_task(env, spec) -> Task:
    """The task of ``reset(options={"task": spec})``: a :class:`Task`, a ``Problem``, a problem
    id or file, or an index into the environment's pool. It must have the action dimension."""
    if isinstance(spec, Task):
        task = spec
    elif isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        if env.pool is None:
            raise ValueError(f"options['task'] = {spec} is a pool index but the env has no pool")
        task = env.pool[int(spec)]
    elif isinstance(spec, (str, Problem)):
        task = Task.make(spec, env.max_obstacles, backend=env.backend, threads=env.threads)
    else:
        raise ValueError(
            f"options['task'] must be a Task, a Problem, a problem id or path or a pool index, "
            f"got {type(spec).__name__}"
        )
    d, n = env.base.evaluator.dim, env.base.observation.shape
    if task.evaluator.dim != d or task.observation.shape != n:
        raise ValueError(
            f"options['task'] {task.problem.id!r} has action dimension {task.evaluator.dim} "
            f"and observation {task.observation.shape}; this env has {d} and {n}"
        )
    return task


class WMMEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Random-Profile trajectory planning (Haddad et al. 2009) of a wheeled mobile manipulator as a
    one-step episode: the agent sees the task and proposes one candidate (the control points of
    the motion profile, the platform path and the arm paths); the candidate is evaluated
    (profiles, collision, dynamics, time-scaling clipping) and the episode ends. It is a
    contextual bandit: one policy can serve many tasks (``randomize=True``).

    ## Action Space

    ``Box(-1, 1, (d,), float32)``: the evaluator's parametrisation
    (:class:`wmm_gym.rpa.evaluator.Evaluator`, ``d = evaluator.dim``): motion-profile nodes,
    platform nodes in their corridor boxes, arm nodes (and the free goal variables of an MPP
    task), each mapped from [-1, 1]. Actions outside the box are clipped (``info
    ["action_clipped"]`` is True); NaN or inf actions raise ``ValueError``.

    ## Observation Space

    ``Box(-1, 1, (n,), float32)``, constant for a fixed problem. With ``na`` arm joints,
    ``M = max_obstacles`` (default 8) and ``V = 8`` vertex slots, positions are
    ``(p - floor centre) / L`` with ``L = max(W, H) / 2``, lengths are ``/ L``, heights
    ``/ 2.5 m``, ``s(v) = v / (1 + |v|)`` (``s(inf) = 1``):

    | Num                | Observation                                              | Min | Max |
    |--------------------|----------------------------------------------------------|-----|-----|
    | 0, 1               | floor W, H / 20 m                                        | 0   | 1   |
    | 2, 3               | start x, y (normalised)                                  | -1  | 1   |
    | 4, 5               | start cos theta, sin theta                               | -1  | 1   |
    | 6 .. 5+na          | start qa, over the robot's joint range                   | -1  | 1   |
    | 6+na               | goal is an end-effector state (MPP): 1, else 0           | 0   | 1   |
    | 7+na, 8+na         | goal x, y (config, or end-effector; 0 when free)         | -1  | 1   |
    | 9+na, 10+na        | goal cos, sin of heading (theta, or end-effector yaw)    | -1  | 1   |
    | 11+na .. 10+2na    | goal qa (GPP; 0 for MPP)                                 | -1  | 1   |
    | 11+2na .. 13+2na   | MPP goal z / 2.5 m, pitch / pi, roll / pi (0 when free)  | -1  | 1   |
    | 14+2na .. 19+2na   | MPP free mask (x, y, z, yaw, pitch, roll)                | 0   | 1   |
    | then 2na           | joint bounds qa_min, qa_max (normalised as qa)           | -1  | 1   |
    | then 2(2+na)       | velocity bounds v_min, v_max: s(v / 10 rad/s)            | -1  | 1   |
    | then 2(2+na)       | acceleration bounds a_min, a_max: s(a / 10 rad/s^2)      | -1  | 1   |
    | then 2(2+na)       | torque bounds tau_min, tau_max / the robot's tau_max     | -1  | 1   |
    | then 1             | s(curvature_max * 1 m)                                   | 0   | 1   |
    | then 1             | stability constraint on: 1                               | 0   | 1   |
    | then 2             | cost alpha, beta (eq. 7)                                 | 0   | 1   |
    | then 2+na          | cost weights s(w)                                        | 0   | 1   |
    | then 2             | E/T bound on: 1, s(et_max)                               | 0   | 1   |
    | then M x (7 + 2V)  | per obstacle: present, is circle, centre x, y, bounding  | -1  | 1   |
    |                    | radius, z_min, min(z_max, 2.5 m) (heights / 2.5 m), then |     |     |
    |                    | V vertices (x, y): the polygon's own (padded by its last |     |     |
    |                    | vertex; its bounding box beyond V), or for a circle the  |     |     |
    |                    | regular V-gon inscribed in it                            |     |     |

    | then 4 Np          | corridor box of platform node k: centre x, y             | -1  | 1   |
    |                    | (normalised as positions), half width, half height / L   |     |     |
    | then d             | the initial guess x0 (the evaluator's, in [-1, 1])       | -1  | 1   |

    Absent obstacles are zero rows; every value is clipped to [-1, 1] (an obstacle's vertices
    to the square [-1, 1]^2 around the floor). :func:`observation_fields` gives the slices
    (``observation_fields(robot, max_obstacles, nodes=Np, dim=d)``); Np and d are the same for
    every task of a family.

    ## Action modes

    ``action_mode="absolute"`` (default): the action is the candidate x. ``"residual"``: the
    candidate is ``clip(x0 + residual_scale * a, -1, 1)`` with x0 the task's initial guess, so
    the zero action is the initial guess in every task and an action means the same offset
    whatever the task. ``info["x"]`` is the candidate evaluated.

    ## Rewards

    ``reward="cost"`` (default): ``-cost``, minus the evaluator's graded cost, certified
    (``Evaluator.certify``: every bound checked between samples too). A feasible
    candidate costs J(T*) (seconds; T* for minimum time); an infeasible one
    ``INFEASIBLE_COST`` (1000) plus its normalised violations, so feasible candidates always
    score higher. ``reward="shaped"``: ``-log(J / J0)`` for a feasible candidate (J0: the
    task's initial guess's J; 0 at the initial guess, positive when faster), and
    ``-2 - log(1 + violations)`` for an infeasible one (``violations = cost - 1000``): no cliff
    of 1000, still decreasing towards feasibility.

    ## Starting State

    The task: the fixed ``problem``; with ``randomize=True`` a task drawn at every ``reset``
    with ``self.np_random``: from the ``pool`` (``pool_size`` tasks of the family, built once
    and cached) or, without a pool, freshly by the ``sampler`` (a
    :class:`~wmm_gym.tasks.sampler.TaskSampler`, one evaluator built per reset: slow).
    ``family=`` (an id of :func:`wmm_gym.tasks.families.available_families` or a family file)
    implies ``randomize=True`` and a pool of 1024 tasks. ``reset(options={"task": t})`` sets
    the task: a pool index, a :class:`~wmm_gym.envs.task.Task`, a ``Problem``, a problem id
    or file (of the same action and observation sizes).

    ## Episode End

    Every step terminates the episode (``terminated=True``, ``truncated=False``); the
    registered specs have ``max_episode_steps=1``.

    ## Info

    ``step``: ``cost``, ``T`` (s, inf if infeasible), ``J`` (inf if infeasible), ``feasible``
    and ``is_success`` (the same), ``T_ratio`` (T over the initial guess's T), ``failed``
    (names of the broken constraints), ``margins`` and ``violations`` (one float per
    constraint), ``action_clipped``, ``x``. ``reset``: ``problem_id``.

    ## Arguments

    | keyword | default | meaning |
    |---|---|---|
    | ``problem`` | ``"p2"`` (with ``family``: its problem) | id, problem file or ``Problem`` |
    | ``family`` | None | family id or file: tasks drawn from its pool |
    | ``randomize`` | True with ``family``, else False | a new task at every reset |
    | ``sampler`` | the family's, else ``TaskSampler(problem)`` | where new tasks come from |
    | ``pool`` | ``"train"`` | the pool's seed: ``"train"``, ``"test"`` or an integer |
    | ``pool_size`` | 1024 with ``family``, else None (fresh draws) | tasks in the pool |
    | ``max_obstacles`` | 8 | obstacle slots of the observation |
    | ``action_mode`` | ``"absolute"`` | or ``"residual"`` |
    | ``residual_scale`` | 1.0 | residual actions: x = x0 + scale * a, in (0, 2] |
    | ``reward`` | ``"cost"`` | or ``"shaped"`` |
    | ``render_mode`` | None | ``"rgb_array"`` (an (H, W, 3) uint8 image) or ``"human"`` |
    | ``render_size`` | (640, 560) | pixels (width, height) |
    | ``render_instants`` | 8 | robot postures drawn along the path |
    | ``backend``, ``threads`` | None | the tasks' evaluators' (``Evaluator``'s keywords) |
    | ``num_envs`` | 1 (vector env) | copies |
    | ``task_group`` | 1 (vector env) | copies in groups of this size share a task |

    ```python
    >>> import gymnasium as gym, wmm_gym
    >>> env = gym.make("RPA-WMM-v0", problem="p2")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    ```
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 1}

    def __init__(
        self,
        problem: Problem | str | None = None,
        *,
        family: Any = None,
        randomize: bool | None = None,
        sampler: Any = None,
        pool: int | str = "train",
        pool_size: int | None = None,
        max_obstacles: int = MAX_OBSTACLES,
        action_mode: str = "absolute",
        residual_scale: float = 1.0,
        reward: str = "cost",
        render_mode: str | None = None,
        render_size: tuple[int, int] = (640, 560),
        render_instants: int = 8,
        backend: str | None = None,
        threads: int | None = None,
    ):
        init_tasks(
            self,
            problem,
            family=family,
            randomize=randomize,
            sampler=sampler,
            pool=pool,
            pool_size=pool_size,
            max_obstacles=max_obstacles,
            action_mode=action_mode,
            residual_scale=residual_scale,
            reward=reward,
            render_mode=render_mode,
            render_size=render_size,
            render_instants=render_instants,
            backend=backend,
            threads=threads,
        )
        self.task = self.base
        self.action_space, self.observation_space = single_spaces(self.base)
        self._last_x: np.ndarray | None = None
        self._last_trajectory: Trajectory | None = None
        self._figure = None

    # -- Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"task"}
        if unknown:
            raise ValueError(f"reset() options: unknown keys {sorted(unknown)}; expected 'task'")
        if "task" in options:
            self.task = resolve_task(self, options["task"])
        elif self.pool is not None:
            self.task = self.pool[int(self.np_random.integers(len(self.pool)))]
        elif self.randomize:
            self.task = sample_task(
                self.sampler, self.np_random, self.base.evaluator.dim, self.max_obstacles,
                backend=self.backend, threads=self.threads,
            )
        self._last_x = None
        self._last_trajectory = None
        if self.render_mode == "human":
            self.render()
        return self.task.observation.copy(), {"problem_id": self.task.problem.id}

    def step(self, action):
        a, clipped = check_actions(action, self.action_space.shape)
        x = to_candidates(self, a[None, :], [self.task])[0]
        ev = self.task.evaluator.certify(x[None, :])  # T, J checked between samples
        self._last_x = x
        self._last_trajectory = None
        info = evaluation_info(ev, 0, bool(clipped))
        info["x"] = x.copy()
        info["T_ratio"] = float(t_ratio(info["T"], self.task.reference["T"]))
        if self.render_mode == "human":
            self.render()
        reward = float(rewards(self, ev, [self.task])[0])
        return self.task.observation.copy(), reward, True, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'You can specify the render_mode at initialization, e.g. gym.make("RPA-WMM-v0", '
                'render_mode="rgb_array")'
            )
            return None
        from wmm_gym.envs import render

        traj = self.last_trajectory()
        if self.render_mode == "rgb_array":
            return render.render_rgb(
                self.task.problem, traj, size=self.render_size, instants=self.render_instants
            )
        self._figure = render.show(
            self.task.problem, traj, figure=self._figure, instants=self.render_instants
        )
        return None

    def animate(self, x, path, **kwargs):
        """Animate candidate ``x`` (d,) of the current task (a step's ``info["x"]``) replayed at
        its T into the GIF ``path`` (and an mp4 beside it where ffmpeg is installed); keywords
        of :func:`wmm_gym.envs.motion_figures.animate`. Returns the paths written."""
        from wmm_gym.envs import motion_figures

        return motion_figures.animate_candidate(self.task.evaluator, x, path, **kwargs)

    def close(self):
        if self._figure is not None:
            from wmm_gym.envs import render

            render.close(self._figure)
            self._figure = None

    # -- helpers -------------------------------------------------------------------------------
    @property
    def problem(self) -> Problem:
        """The current task's problem."""
        return self.task.problem

    @property
    def evaluator(self) -> Evaluator:
        """The current task's evaluator."""
        return self.task.evaluator

    def last_trajectory(self) -> Trajectory | None:
        """The last stepped candidate replayed at its T (None before the first step)."""
        if self._last_x is not None and self._last_trajectory is None:
            self._last_trajectory = self.task.evaluator.trajectory(self._last_x)
        return self._last_trajectory
