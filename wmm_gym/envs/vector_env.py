"""The batched form of ``RPA-WMM-v0``: N one-step episodes evaluated in one evaluator call.

``gym.make_vec("RPA-WMM-v0", num_envs=N, problem="p2")`` builds :class:`WMMVectorEnv` (the
registered vector entry point). Episodes last one step, so autoreset happens in the same step
(Gymnasium's ``AutoresetMode.SAME_STEP``): every ``step`` ends all N episodes, returns the
observations of the next episodes, and puts the finished episodes' observations and infos in
``info["final_obs"]`` and ``info["final_info"]``, exactly as ``SyncVectorEnv`` does in that
mode. No step is spent on resets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from wmm_gym.envs.env import (
    bounded_int,
    check_actions,
    init_tasks,
    resolve_task,
    rewards,
    single_spaces,
    to_candidates,
)
from wmm_gym.envs.task import MAX_OBSTACLES, Task, sample_task, t_ratio
from wmm_gym.rpa.constraints import NAMES as CONSTRAINTS
from wmm_gym.rpa.evaluator import Evaluation
from wmm_gym.rpa.workers import Workers, certified_here
from wmm_gym.tasks import Problem

MAX_NUM_ENVS = 4096
"""Most copies of a vector environment (each step evaluates them all at once)."""
MAX_WORKERS = 64
"""Most evaluation processes of a vector environment."""


class WMMVectorEnv(VectorEnv):
    """N copies of :class:`wmm_gym.envs.env.WMMEnv` stepped together.

    With a fixed problem all copies share one evaluator and ``step`` calls
    ``evaluator.evaluate`` once on the (N, d) batch. With ``randomize=True`` copy i draws its own
    task at every reset with its own generator (seeded ``seed + i`` by ``reset(seed=seed)``, as
    Gymnasium's vector environments do), so copy i sees the same tasks as a ``WMMEnv`` reset
    with ``seed + i`` and then after every step; copies with different tasks are evaluated by
    their own evaluators (one call per distinct task).

    Parameters are those of :class:`wmm_gym.envs.env.WMMEnv`, plus ``num_envs``, ``task_group``
    (copies i // task_group share a task) and ``workers``: 0 or 1 evaluates in this process,
    k > 1 cuts every step's batch into k parts, one evaluated here and k - 1 in worker
    processes (:class:`wmm_gym.rpa.workers.Workers`: the same numbers, on k cores; ``close()``
    stops them). ``render_mode``
    ``"rgb_array"``: ``render()`` returns a tuple of N images of the last candidates.

    ``step`` returns ``info["final_info"]`` with arrays (N,) ``cost``, ``T``, ``J`` (inf when
    infeasible),
    ``feasible``, ``action_clipped``, an object array ``failed`` (lists of names), dicts
    ``margins`` and ``violations`` of arrays (N,), one per constraint of
    :data:`wmm_gym.rpa.constraints.NAMES` (as the single env's), each with its ``_key`` mask;
    the top-level ``info`` is the next episodes' reset info (``problem_id``).
    """

    metadata = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 1,
    }

    def __init__(
        self,
        num_envs: int = 1,
        problem: Problem | str | None = None,
        *,
        task_group: int = 1,
        workers: int = 0,
        **kwargs: Any,
    ):
        self.num_envs = bounded_int("num_envs", num_envs, 1, MAX_NUM_ENVS, " (copies)")
        self.task_group = bounded_int("task_group", task_group, 1, self.num_envs)
        if self.num_envs % self.task_group:
            raise ValueError(
                f"task_group must divide num_envs={num_envs} (1 <= task_group), got {task_group}"
            )
        bounded_int("workers", workers, 0, MAX_WORKERS, " (processes)")
        self._workers: Workers | None = None
        # gym.make_vec passes the spec's max_episode_steps (1): episodes last one step anyway
        steps = kwargs.pop("max_episode_steps", None)
        if steps is not None and steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, got {steps!r}")
        kwargs.setdefault("max_obstacles", MAX_OBSTACLES)
        init_tasks(self, problem, **kwargs)
        self.tasks: list[Task] = [self.base] * self.num_envs
        self._generators: list[np.random.Generator | None] = [None] * self.num_envs
        self.single_action_space, self.single_observation_space = single_spaces(self.base)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._last_x: np.ndarray | None = None
        if workers > 1:  # last: a bad keyword above fails before any process starts
            self._workers = Workers(int(workers) - 1, here=True)

    # -- Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every copy. ``seed``: an int (copy i gets ``seed + i``), a list of N seeds
        or None (fresh entropy for copies never seeded)."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset() got {len(seeds)} seeds for {self.num_envs} envs")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        for i, s in enumerate(seeds):
            if s is not None or self._generators[i] is None:
                self._generators[i], _ = seeding.np_random(s)
        options = options or {}
        unknown = set(options) - {"task", "tasks"}
        if unknown:
            raise ValueError(
                f"reset() options: unknown keys {sorted(unknown)}; expected 'task' or 'tasks'"
            )
        if "task" in options or "tasks" in options:
            specs = options["tasks"] if "tasks" in options else [options["task"]] * self.num_envs
            if len(specs) != self.num_envs:
                raise ValueError(
                    f"options['tasks'] has {len(specs)} tasks for {self.num_envs} envs"
                )
            made: dict[int, Task] = {}  # one Task per distinct spec
            self.tasks = [made.setdefault(id(t), resolve_task(self, t)) for t in specs]
        else:
            self._new_tasks()
        self._last_x = None
        return self._observations(), self._reset_info()

    def step(self, actions):
        A, clipped = check_actions(actions, self.action_space.shape)
        X = to_candidates(self, A, self.tasks)
        n = self.num_envs
        ev = self._certified(X)  # T, J certified between samples
        cost, feasible = ev.cost, ev.feasible
        T = np.where(ev.feasible, ev.T, np.inf)  # as WMMEnv's info: inf, not nan
        J = np.where(ev.feasible, ev.J, np.inf)
        margins = {k: ev.margins[k] for k in CONSTRAINTS}
        violations = {k: ev.violations[k] for k in CONSTRAINTS}
        failed = np.empty(n, dtype=object)
        for i in range(n):
            failed[i] = ev.failed(i)
        reward = rewards(self, ev, self.tasks)
        final_obs = np.empty(n, dtype=object)
        for i in range(n):
            final_obs[i] = self.tasks[i].observation.copy()
        mask = np.ones(n, dtype=bool)
        final_info: dict[str, Any] = {
            "cost": cost,
            "T": T,
            "J": J,
            "feasible": feasible,
            "is_success": feasible.copy(),
            "T_ratio": t_ratio(T, [t.reference["T"] for t in self.tasks]),
            "x": X,
            "failed": failed,
            "action_clipped": clipped,
            "margins": {**margins, **{f"_{k}": mask.copy() for k in CONSTRAINTS}},
            "violations": {**violations, **{f"_{k}": mask.copy() for k in CONSTRAINTS}},
        }
        for key in (
            "cost",
            "T",
            "J",
            "feasible",
            "is_success",
            "T_ratio",
            "x",
            "failed",
            "action_clipped",
            "margins",
            "violations",
        ):
            final_info[f"_{key}"] = mask.copy()
        self._last_x = X
        if self.randomize:
            self._new_tasks()  # same-step autoreset: the next episodes' tasks
        info = self._reset_info()
        info.update(
            final_obs=final_obs,
            _final_obs=mask.copy(),
            final_info=final_info,
            _final_info=mask.copy(),
        )
        return self._observations(), reward, np.ones(n, dtype=bool), np.zeros(n, dtype=bool), info

    def render(self):
        if self.render_mode is None:
            return None
        from wmm_gym.envs import render

        frames = []
        for i, task in enumerate(self.tasks):
            traj = None if self._last_x is None else task.evaluator.trajectory(self._last_x[i])
            frames.append(
                render.render_rgb(
                    task.problem, traj, size=self.render_size, instants=self.render_instants
                )
            )
        return tuple(frames)

    def hold_pool(self, progress: Any = None) -> None:
        """Build every task of the pool (if any) and, with ``workers`` > 1, send their
        evaluators to the worker processes now, so that no step waits on sending one: call it
        before timing or training. ``progress(done, total)`` is called after each task built
        (building a large pool takes minutes)."""
        if self.pool is None:
            return
        evaluators = []
        for i in range(len(self.pool)):
            evaluators.append(self.pool[i].evaluator)
            if progress is not None:
                progress(i + 1, len(self.pool))
        if self._workers is not None:
            self._workers.hold(evaluators)

    def close_extras(self, **kwargs: Any) -> None:
        """Stops the evaluation workers (``workers`` > 1)."""
        if self._workers is not None:
            self._workers.close()
            self._workers = None

    # -- internals -----------------------------------------------------------------------------
    def _new_tasks(self) -> None:
        if self.pool is not None:  # copies i // task_group share copy (i // task_group) * k's
            k = self.task_group
            drawn = [self.pool[int(rng.integers(len(self.pool)))] for rng in self._generators[::k]]
            self.tasks = [drawn[i // k] for i in range(self.num_envs)]
        elif self.randomize:
            d = self.base.evaluator.dim
            self.tasks = [
                sample_task(self.sampler, rng, d, self.max_obstacles, backend=self.backend,
                            threads=self.threads)
                for rng in self._generators
            ]  # fmt: skip

    def _certified(self, X: np.ndarray) -> Evaluation:
        """The batch's evaluation with T, J and cost of its feasible rows certified between
        samples (:func:`wmm_gym.rpa.multitask.certified_batch`), in this process or split
        between the ``workers`` processes."""
        evaluators = [t.evaluator for t in self.tasks]
        if self._workers is not None:
            return self._workers.certified(X, evaluators)
        return certified_here(X, evaluators)

    def _observations(self) -> np.ndarray:
        return np.stack([task.observation for task in self.tasks]).astype(np.float32)

    def _reset_info(self) -> dict[str, Any]:
        ids = np.empty(self.num_envs, dtype=object)
        for i, task in enumerate(self.tasks):
            ids[i] = task.problem.id
        return {"problem_id": ids, "_problem_id": np.ones(self.num_envs, dtype=bool)}
