"""Random tasks of a problem family, for learning across tasks (``WMMEnv(randomize=True)``).

A *family* is a base problem with everything but the geometry of the task kept: the robot, the
floor, the limits, the cost, the stability setting and the discretisation (so the action
dimension stays the same). A task of the family has its own start, goal and obstacles.

The generator (:meth:`TaskSampler.sample`), all draws from the caller's ``numpy`` Generator:

1. start and goal configurations: platform position uniform in the floor shrunk by the
   footprint's circumradius, heading uniform in [-pi, pi), arm joints uniform in the middle
   ``arm_range`` fraction of the problem's joint bounds; redrawn until the configuration is
   inside the floor with ``clearance`` to spare and free of self-collision
   (:func:`wmm_gym.geometry.collision.configuration_margin`), and the goal is at least
   ``min_distance`` from the start. An MPP family gets the end-effector state of the drawn goal
   configuration as its goal, with the base problem's free components.
2. ``k`` obstacles, ``k`` uniform in ``n_obstacles``: each a circle or a convex polygon (3 to 6
   vertices on a circle, at sorted random angles), of radius uniform in ``obstacle_radius``,
   centred so that it lies inside the floor, as tall as the base problem's tallest obstacle
   (default: taller than the robot); an obstacle is redrawn (up to ``attempts`` times, then
   left out) unless both the start and the goal clear it by ``clearance``.
3. the loader's own checks (:func:`wmm_gym.tasks.goal_configurations`: the goal is valid,
   reachable for MPP; the start is free), and :meth:`TaskSampler.sample_task` builds the
   evaluator, which needs a corridor from start to goal; a task failing either is redrawn.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from wmm_gym.geometry.collision import configuration_margin
from wmm_gym.model.kinematics import ee_state
from wmm_gym.tasks import Goal, Obstacle, Problem, Reference, goal_configurations, load_problem

MAX_ATTEMPTS = 1000
"""Most ``attempts`` of a sampler: its loops nest (tasks, configurations, obstacles), so the
draws of a hopeless family grow with its square."""
MAX_SAMPLED_OBSTACLES = 256
"""Most obstacles of a drawn task (the most a problem file may hold)."""


@dataclass(frozen=True)
class TaskSampler:
    """Draws tasks of the family of ``base`` (see the module docstring for the generator).

    Parameters
    ----------
    base : the family's problem (a ``Problem``, a shipped id or a path).
    n_obstacles : (lo, hi) inclusive range of the number of obstacles; default
        ``(0, max(3, len(base.obstacles)))`` capped at ``max_obstacles``.
    obstacle_radius : (lo, hi) m, the radius of an obstacle's circle (circumscribed for polygons).
    clearance : m, the least clearance of the start and goal to the obstacles and the walls.
    min_distance : m, the least start-goal distance; default a quarter of the floor's diagonal.
    arm_range : fraction in (0, 1] of the joint bounds the arm joints are drawn in.
    max_obstacles : the observation's obstacle slots (the most obstacles a task may have).
    attempts : draws of each configuration, obstacle and task before giving up.
    """

    base: Problem
    n_obstacles: tuple[int, int] | None = None
    obstacle_radius: tuple[float, float] = (0.3, 0.9)
    clearance: float = 0.1
    min_distance: float | None = None
    arm_range: float = 0.8
    max_obstacles: int = 8
    attempts: int = 200

    def __post_init__(self) -> None:
        base = load_problem(self.base)
        object.__setattr__(self, "base", base)
        if self.n_obstacles is None:
            hi = min(max(3, len(base.obstacles)), self.max_obstacles)
            object.__setattr__(self, "n_obstacles", (0, hi))
        lo, hi = self.n_obstacles
        if not (0 <= lo <= hi <= self.max_obstacles):
            raise ValueError(
                f"n_obstacles must be (lo, hi) with 0 <= lo <= hi <= max_obstacles="
                f"{self.max_obstacles}, got {self.n_obstacles}"
            )
        r_lo, r_hi = self.obstacle_radius
        if not (0.0 < r_lo <= r_hi and 2.0 * r_hi < min(base.floor)):
            raise ValueError(
                f"obstacle_radius must be (lo, hi) with 0 < lo <= hi < half the floor's smaller "
                f"side ({min(base.floor) / 2:g} m), got {self.obstacle_radius}"
            )
        if not (0.0 < self.arm_range <= 1.0):
            raise ValueError(f"arm_range must be in (0, 1], got {self.arm_range}")
        if self.clearance < 0.0 or (self.min_distance is not None and self.min_distance < 0.0):
            raise ValueError(
                f"clearance and min_distance must be >= 0, got {self.clearance}, "
                f"{self.min_distance}"
            )
        a = self.attempts
        whole = isinstance(a, (int, np.integer)) and not isinstance(a, bool)
        if not (whole and 1 <= a <= MAX_ATTEMPTS):
            raise ValueError(f"attempts must be an integer in [1, {MAX_ATTEMPTS}], got "
                             f"{self.attempts}")  # fmt: skip
        if not 0 <= self.max_obstacles <= MAX_SAMPLED_OBSTACLES:
            raise ValueError(f"max_obstacles must be in [0, {MAX_SAMPLED_OBSTACLES}], got "
                             f"{self.max_obstacles}")  # fmt: skip
        if type(self) is TaskSampler:  # a subclass checks once its regions are checked
            self.check_reach()

    def check_reach(self) -> None:
        """Refuse a ``min_distance`` no start and goal of their regions can have (the farthest
        corners of the two regions are nearer): every draw would be rejected."""
        (s_lo, s_hi), _, s_where = self._region(None)
        (g_lo, g_hi), _, g_where = self._region(np.zeros(2))
        W, H = self.base.floor
        far = 0.25 * np.hypot(W, H) if self.min_distance is None else self.min_distance
        dx = max(abs(g_hi[0] - s_lo[0]), abs(s_hi[0] - g_lo[0]))
        dy = max(abs(g_hi[1] - s_lo[1]), abs(s_hi[1] - g_lo[1]))
        if np.hypot(dx, dy) < far:
            raise ValueError(
                f"min_distance {far:g} m: no start {s_where} and goal {g_where} are that far "
                f"apart (at most {np.hypot(dx, dy):.3g} m); expected a smaller min_distance"
            )

    # -- configurations -------------------------------------------------------------------------
    def _region(self, near: np.ndarray | None):
        """Where a start (``near`` None) or a goal is drawn: ``(lo, hi)`` of the platform's
        position, ``(h_lo, h_hi)`` of its heading, and the region's words for messages. Here the
        whole floor, kept the platform's radius from the walls, and every heading."""
        W, H = self.base.floor
        r = float(np.max(np.linalg.norm(self.base.robot.footprint, axis=1)))
        return ((r, r), (W - r, H - r)), (-np.pi, np.pi), f"on the {W:g} x {H:g} m floor"

    def _configuration(self, rng: np.random.Generator, near: np.ndarray | None) -> np.ndarray:
        base = self.base
        lim = base.limits
        W, H = base.floor
        (lo, hi), (h_lo, h_hi), where = self._region(near)
        mid, half = (lim.qa_min + lim.qa_max) / 2, self.arm_range * (lim.qa_max - lim.qa_min) / 2
        far = 0.25 * np.hypot(W, H) if self.min_distance is None else self.min_distance
        empty = dataclasses.replace(base, obstacles=())
        for _ in range(self.attempts):
            q = np.concatenate(
                [
                    rng.uniform(lo, hi),
                    [rng.uniform(h_lo, h_hi)],
                    rng.uniform(mid - half, mid + half),
                ]
            )
            if near is not None and np.hypot(*(q[:2] - near[:2])) < far:
                continue
            m = configuration_margin(empty, q)
            if m.floor >= self.clearance and m.self >= 0.0:
                return q
        raise RuntimeError(
            f"{type(self).__name__}: no free configuration in {self.attempts} draws "
            f"{where} of {base.id!r}"
        )

    # -- obstacles -----------------------------------------------------------------------------
    def _obstacle(self, rng: np.random.Generator, z_max: float) -> Obstacle:
        W, H = self.base.floor
        radius = rng.uniform(*self.obstacle_radius)
        centre = rng.uniform((radius, radius), (W - radius, H - radius))
        if rng.random() < 0.5:
            return Obstacle(kind="circle", center=centre, radius=float(radius), z_max=z_max)
        k = int(rng.integers(3, 7))
        ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
        ang = ang[np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]])) > 1e-3]  # distinct
        if len(ang) < 3:
            ang = np.array([0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0]) + ang[0]
        verts = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return Obstacle(kind="polygon", vertices=verts, z_max=z_max)

    # -- tasks ---------------------------------------------------------------------------------
    def sample(self, rng: np.random.Generator) -> Problem:
        """A new task of the family (a validated ``Problem``), drawn with ``rng``."""
        base = self.base
        z_max = max((ob.z_max for ob in base.obstacles), default=float("inf"))
        for _ in range(self.attempts):
            start = self._configuration(rng, None)
            q_goal = self._configuration(rng, start)
            ends = np.stack([start, q_goal])
            obstacles: list[Obstacle] = []
            for _ in range(int(rng.integers(self.n_obstacles[0], self.n_obstacles[1] + 1))):
                for _ in range(self.attempts):
                    ob = self._obstacle(rng, z_max)
                    alone = dataclasses.replace(base, obstacles=(ob,))
                    if np.all(configuration_margin(alone, ends).obstacle >= self.clearance):
                        obstacles.append(ob)
                        break
            if base.is_mpp:
                goal = Goal(kind="ee", ee=ee_state(base.robot, q_goal), free=base.goal.free)
            else:
                goal = Goal(kind="config", q=q_goal)
            task = dataclasses.replace(
                base,
                id=f"{base.id}-task-{int(rng.integers(2**32)):08x}",
                description=f"random task of the family of {base.id!r}",
                obstacles=tuple(obstacles),
                start=start,
                goal=goal,
                milestones=None,
                reference=Reference(note="sampled task: no reference"),
            )
            start_free = not bool(configuration_margin(task, start).collides)
            if start_free and len(goal_configurations(task)) > 0:
                return task
        raise RuntimeError(f"TaskSampler: no valid task of {base.id!r} in {self.attempts} draws")
