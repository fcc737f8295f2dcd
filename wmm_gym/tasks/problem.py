"""Planning problems as immutable data (docs/problems.md), loaded from TOML files.

The dataclasses here are the contract between the loader, the profiles, the collision test,
the clipping and the evaluator. Angles are radians here (degrees only in the files).
Orders: q columns (x, y, theta, qa...); tau / actuated columns (right wheel, left wheel, qa...).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from wmm_gym.model.robot import RobotModel


@dataclass(frozen=True)
class Obstacle:
    """A vertical prism: a convex polygon (``vertices`` (k, 2), counter-clockwise) or a circle
    (``center`` (2,), ``radius``), occupying heights ``z_min <= z <= z_max`` (default: from the
    floor up, taller than any robot)."""

    kind: str  # "polygon" or "circle"
    vertices: np.ndarray | None = None
    center: np.ndarray | None = None
    radius: float = 0.0
    z_min: float = 0.0
    z_max: float = float("inf")


@dataclass(frozen=True)
class Goal:
    """Either a configuration (GPP: ``kind == "config"``, ``q`` (3 + na,)) or an end-effector
    state (MPP: ``kind == "ee"``, ``ee`` (6,) = (x, y, z, yaw, pitch, roll) in W, with ``free``
    (6,) bool marking the components left free, e.g. the yaw of Problem 5b)."""

    kind: str  # "config" or "ee"
    q: np.ndarray | None = None
    ee: np.ndarray | None = None
    free: np.ndarray | None = None


@dataclass(frozen=True)
class Limits:
    """Bounds on the motion, each asymmetric (``*_min`` <= value <= ``*_max``), inf when absent.

    ``qa_min, qa_max`` (na,) arm joint positions (rad); ``v_min, v_max`` and ``a_min, a_max``
    (2 + na,) velocities and accelerations of the actuated joints in tau order (wheel rates
    phidot_R, phidot_L in rad/s, then arm joint rates); ``tau_min, tau_max`` (2 + na,) torques
    (N m, default +-the robot's); ``curvature_max`` bound on the platform path's curvature (1/m).
    """

    qa_min: np.ndarray
    qa_max: np.ndarray
    v_min: np.ndarray
    v_max: np.ndarray
    a_min: np.ndarray
    a_max: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    curvature_max: float = float("inf")


@dataclass(frozen=True)
class Cost:
    """Eq. (7): J = (1 - alpha) T + alpha ((1 - beta) E + beta P), with weights ``w`` (2 + na,)
    in tau order; ``et_max`` optional bound E/T <= et_max (Problem 3's variant), None when off."""

    alpha: float = 0.0
    beta: float = 0.0
    w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    et_max: float | None = None


@dataclass(frozen=True)
class Discretisation:
    """Free nodes of the motion profile (``nm``), platform path (``platform_nodes``, file key
    ``np``) and arm path (``arm_nodes``, file key ``na``; not the robot's ``na`` arm joints);
    B-spline ``order`` of the arm paths and ``platform_order`` of the platform path (5: the
    heading's second derivative, which needs the path's third, is then continuous, and so are
    the torques; with 4 they jump at every knot, and a sampled check misses the jumps' peaks);
    ``motion_degree`` of the speed spline lambda'(xi); ``samples`` S of the xi grid (the
    bounds are checked there and at the paths' knots); ``collision_stride``: collisions are
    checked on every stride-th sample (and the last), the shapes grown by the motion between
    checked samples, so nothing tunnels;
    ``corridor_half_width`` (m) of the box each platform node searches; ``decimate`` enables
    the paper's adaptive decimation (section 5.6) of ``platform_nodes`` and ``arm_nodes`` down
    to ``platform_nodes_min``, ``arm_nodes_min``."""

    nm: int = 3
    platform_nodes: int = 7
    arm_nodes: int = 5
    order: int = 4
    platform_order: int = 5
    motion_degree: int = 2
    samples: int = 200
    collision_stride: int = 2
    corridor_half_width: float = 1.0
    decimate: bool = False
    platform_nodes_min: int = 3
    arm_nodes_min: int = 2


@dataclass(frozen=True)
class Reference:
    """The paper's score for this problem, for comparison tables only (never returned)."""

    T: float | None = None
    J: float | None = None
    note: str = ""


@dataclass(frozen=True)
class Problem:
    """One point-to-point planning problem. Immutable.

    ``floor`` (W, H): the workspace [0, W] x [0, H]; ``obstacles``; ``start`` (3 + na,);
    ``goal``; ``limits``; ``stability`` (ZMP constraint on or off); ``cost``;
    ``discretisation``; ``milestones`` (k, 2) optional corridor through the free floor
    (start and goal positions excluded), None to compute one; ``collision_tolerance`` (m):
    the most any body point may move between two checked configurations.
    """

    id: str
    description: str
    robot: RobotModel
    floor: tuple[float, float]
    obstacles: tuple[Obstacle, ...]
    start: np.ndarray
    goal: Goal
    limits: Limits
    stability: bool
    cost: Cost
    discretisation: Discretisation
    milestones: np.ndarray | None = None
    collision_tolerance: float = 0.02
    reference: Reference = field(default_factory=Reference)
    source: str = field(default="", compare=False)

    @property
    def is_mpp(self) -> bool:
        return self.goal.kind == "ee"

    @functools.cached_property
    def arm_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(na,), (na,) read-only: the joint ranges the search covers, the problem's limits
        where finite, else the robot's (worked out once; the corridor, the parametrisation
        and the nominal goal read them here)."""
        lim, robot = self.limits, self.robot
        lo = np.where(np.isfinite(lim.qa_min), lim.qa_min, robot.qa_min).astype(float)
        hi = np.where(np.isfinite(lim.qa_max), lim.qa_max, robot.qa_max).astype(float)
        lo.setflags(write=False)
        hi.setflags(write=False)
        return lo, hi

    @property
    def free_goal_components(self) -> tuple[int, ...]:
        """The MPP goal's free end-effector components among those that move the platform (x,
        y, yaw: indices 0, 1, 3 into the six), in that order; () for a GPP task."""
        if not self.is_mpp:
            return ()
        free = np.asarray(self.goal.free, dtype=bool)
        return tuple(i for i in (0, 1, 3) if free[i])
