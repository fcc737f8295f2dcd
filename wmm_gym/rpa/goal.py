"""The task's end: the nominal final configuration, and the map of the search's goal variables.

Worked out once per problem and handed down: the corridor's route ends at the nominal goal's
platform position, and the parametrisation's first and last platform control points, its
encoding and its default goal variables follow from the same :class:`NominalGoal`.

- :func:`nominal_at`: the goal's configuration (GPP), or for an MPP task (goal kind ``ee``) a
  given final arm configuration (default mid-range) moved onto the target's fixed components and
  the platform pose of eq. (13).
- :func:`nominal_goal`: the MPP task's deterministic nominal end (section 5.3), the first of a
  grid of arm configurations that a collision oracle accepts.
- :class:`GoalMap`: the decoding of the goal variables of x (MPP), and its inverse.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wmm_gym.model.kinematics import ee_state, platform_pose_for_ee, reach_target
from wmm_gym.tasks.problem import Problem

ConfigFree = Callable[[np.ndarray], np.ndarray]

#: end-effector components (z, pitch, roll) only the arm can reach (the residual of eq. (13))
_EE_ARM_COMPONENTS = (2, 4, 5)

_GOAL_GRID = 5**6
"""Most grid points of :func:`nominal_goal` (the paper's 5 levels for up to 6 joints)."""
_GOAL_CHUNK = 4096
"""Candidates checked for collisions at once by :func:`nominal_goal`."""


@dataclass(frozen=True)
class NominalGoal:
    """The nominal end of a task: ``qa`` (na,) final arm configuration, ``ee`` (6,) the
    end-effector state there (an MPP task's target with its free components chosen), ``q``
    (3 + na,) the final configuration (eq. (13) for an MPP task)."""

    qa: np.ndarray
    ee: np.ndarray
    q: np.ndarray

    @property
    def xy(self) -> np.ndarray:
        """(2,) the platform's final position."""
        return np.asarray(self.q[:2], dtype=float)


def _fixed_arm_components(problem: Problem) -> np.ndarray:
    """(3,) bool: which of the target's (z, pitch, roll) the arm must meet."""
    free = np.asarray(problem.goal.free, dtype=bool)
    return ~np.array([free[i] for i in _EE_ARM_COMPONENTS])


def nominal_at(
    problem: Problem, goal_arm: np.ndarray | None = None, goal_ee: np.ndarray | None = None
) -> NominalGoal:
    """The nominal end of ``problem``: its goal configuration (GPP), or (MPP) the final arm
    configuration ``goal_arm`` (na,) (default the middle of the joint ranges) moved onto the
    fixed components of the target (:func:`~wmm_gym.model.kinematics.reach_target`), with the
    free ones of ``goal_ee`` (6,) (default the problem's ``goal.ee``), and eq. (13)'s pose."""
    robot, na = problem.robot, problem.robot.na
    if not problem.is_mpp:
        if problem.goal.q is None:
            raise ValueError(f"problem {problem.id!r}: the goal has no configuration 'q'")
        q = np.asarray(problem.goal.q, dtype=float)
        return NominalGoal(qa=q[3:], ee=ee_state(robot, q), q=q)
    if problem.goal.ee is None:
        raise ValueError(f"problem {problem.id!r}: the MPP goal has no end-effector target 'ee'")
    lo, hi = problem.arm_range
    qa_g = 0.5 * (lo + hi) if goal_arm is None else np.asarray(goal_arm, float)
    ee_g = np.asarray(problem.goal.ee if goal_ee is None else goal_ee, dtype=float)
    if qa_g.shape != (na,) or ee_g.shape != (6,):
        raise ValueError(
            f"goal_arm has shape {qa_g.shape}, goal_ee {ee_g.shape}; expected ({na},), (6,)"
        )
    free_vars = list(problem.free_goal_components)
    ee_n = np.asarray(problem.goal.ee, dtype=float).copy()
    ee_n[free_vars] = ee_g[free_vars]
    qa_g = reach_target(robot, ee_n, qa_g[None], _fixed_arm_components(problem), lo, hi)[0]
    pose, _ = platform_pose_for_ee(robot, ee_n, qa_g)
    return NominalGoal(qa=qa_g, ee=ee_n, q=np.concatenate([pose, qa_g]))


def _goal_grid(problem: Problem, levels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qa (n, na), ee (n, 6), q (n, 3 + na)): the candidates of :func:`nominal_goal`, in its
    order."""
    if not problem.is_mpp:
        raise ValueError(f"problem {problem.id!r} is not an MPP task (goal kind 'ee')")
    lo, hi = problem.arm_range
    if levels ** len(lo) > _GOAL_GRID:  # a long arm: fewer levels, at least 3 (ends, middle)
        levels = max(3, int(_GOAL_GRID ** (1.0 / len(lo))))
    axes = [np.linspace(a, b, levels) for a, b in zip(lo, hi, strict=True)]
    qa = np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(lo))
    ee0 = np.asarray(problem.goal.ee, dtype=float)
    yaws = [ee0[3]]
    if 3 in problem.free_goal_components:
        yaws += list(np.linspace(-np.pi, np.pi, 8, endpoint=False))
    qa_all = np.repeat(qa, len(yaws), axis=0)
    ee = np.repeat(ee0[None], len(qa_all), axis=0)
    ee[:, 3] = np.tile(yaws, len(qa))
    fixed = _fixed_arm_components(problem)
    qa_all = reach_target(problem.robot, ee, qa_all, fixed, lo, hi)  # as decoded: on the target
    pose, residual = platform_pose_for_ee(problem.robot, ee, qa_all)
    res = np.round(np.linalg.norm(np.where(fixed, residual, 0.0), axis=1), 6)
    dist = np.linalg.norm(qa_all - problem.start[3:], axis=1)
    order = np.lexsort((np.arange(len(dist)), dist, res))
    q = np.concatenate([pose, qa_all], axis=1)[order]
    return qa_all[order], ee[order], q


def nominal_goal(problem: Problem, config_free: ConfigFree, *, levels: int = 5) -> NominalGoal:
    """Deterministic nominal end of an MPP task (section 5.3).

    Candidates: a grid of ``levels`` values per joint over the joint ranges (fewer, but at
    least 3, when the grid would exceed 5^6 points: an arm of more than 6 joints), and for a
    free yaw the target's yaw followed by 8 headings; the free x, y keep the target's values;
    each moved onto the target's fixed z, pitch and roll
    (:func:`~wmm_gym.model.kinematics.reach_target`, as :class:`GoalMap` decodes it). They
    are ordered by the residual of eq. (13) (rounded to 1e-6), then by the distance of the arm
    configuration from the start's; the first whose eq. (13) configuration ``config_free``
    (``q (..., 3 + na) -> (...) bool``) accepts is taken (if none, the first of the order).
    """
    qa, ee, q = _goal_grid(problem, levels)
    k = (_accepted(q, config_free, 1) or [0])[0]
    return NominalGoal(qa=qa[k], ee=ee[k], q=q[k])


def nominal_goals(problem: Problem, accept: ConfigFree, n: int, *, levels: int = 5
                  ) -> list[NominalGoal]:  # fmt: skip
    """The first ``n`` candidates of :func:`nominal_goal`'s grid, in its order, that
    ``accept`` takes: distinct final arm configurations (arm branches) an MPP task may end in
    (for instance collision-free ones the robot can stand still in: a goal where it tips over
    at rest admits no travel time under the stability constraint)."""
    qa, ee, q = _goal_grid(problem, levels)
    return [NominalGoal(qa=qa[k], ee=ee[k], q=q[k]) for k in _accepted(q, accept, n)]


def _accepted(q: np.ndarray, accept: ConfigFree, n: int) -> list[int]:
    """Indices of the first ``n`` rows of ``q`` (m, 3 + na) that ``accept`` takes, in order."""
    out: list[int] = []
    for s in range(0, len(q), _GOAL_CHUNK):  # in order, so the n-th accepted ends the checks
        ok = np.flatnonzero(np.asarray(accept(q[s : s + _GOAL_CHUNK]), dtype=bool))
        out += [s + int(i) for i in ok[: n - len(out)]]
        if len(out) >= n:
            break
    return out


class GoalMap:
    """The final configuration of the candidates: fixed (GPP) or from the x variables (MPP).

    For an MPP task (section 5.3) the final arm configuration is searched over the problem's
    joint ranges (:attr:`Problem.arm_range`) and the free end-effector components among
    (x, y, yaw) over the floor and [-pi, pi]; the decoded arm configuration is moved onto the
    fixed (z, pitch, roll) components (:func:`~wmm_gym.model.kinematics.reach_target`), the
    final platform pose follows from eq. (13), and ``residual`` is what is still missed of those.

    Attributes: ``is_mpp``; ``free_vars`` (indices of the free end-effector components, in x
    order); ``nominal`` (:class:`NominalGoal`) the nominal final configuration.
    """

    def __init__(self, problem: Problem, nominal: NominalGoal) -> None:
        self.robot = problem.robot
        self.qa_lo, self.qa_hi = problem.arm_range
        self.is_mpp = problem.is_mpp
        self.free_vars = problem.free_goal_components
        self.nominal = nominal
        if not self.is_mpp:
            return
        self._free_residual = ~_fixed_arm_components(problem)
        W, H = problem.floor
        ranges = {0: (0.0, W), 1: (0.0, H), 3: (-np.pi, np.pi)}
        self._ee_lo = np.array([ranges[i][0] for i in self.free_vars])
        self._ee_hi = np.array([ranges[i][1] for i in self.free_vars])

    def decode(self, x_arm: np.ndarray, x_ee: np.ndarray) -> tuple[np.ndarray, ...]:
        """``goal_q`` (B, 3 + na), ``ee_goal`` (B, 6), ``residual`` (B, 3) of the goal variables
        ``x_arm`` (B, na) and ``x_ee`` (B, len(free_vars)) in [-1, 1] (empty for GPP tasks)."""
        B = len(x_arm)
        ee_goal = np.repeat(self.nominal.ee[None], B, axis=0)
        if not self.is_mpp:
            return np.repeat(self.nominal.q[None], B, axis=0), ee_goal, np.zeros((B, 3))
        qa_g = self.qa_lo + 0.5 * (x_arm + 1.0) * (self.qa_hi - self.qa_lo)  # eq. (13)
        ee_goal[:, list(self.free_vars)] = self._ee_lo + 0.5 * (x_ee + 1.0) * (
            self._ee_hi - self._ee_lo
        )
        qa_g = reach_target(self.robot, ee_goal, qa_g, ~self._free_residual, self.qa_lo,
                            self.qa_hi)
        pose, residual = platform_pose_for_ee(self.robot, ee_goal, qa_g)
        residual = np.where(self._free_residual, 0.0, residual)
        return np.concatenate([pose, qa_g], axis=1), ee_goal, residual

    def encode(self, goal_q: np.ndarray, ee_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The inverse of :meth:`decode` (MPP tasks): ``x_arm``, ``x_ee`` (exact for a goal
        configuration on the target, which the decode's projection leaves as it is)."""
        span = self.qa_hi - self.qa_lo
        x_arm = 2.0 * (np.asarray(goal_q)[:, 3:] - self.qa_lo) / span - 1.0
        ee = np.asarray(ee_goal, dtype=float)[:, list(self.free_vars)]
        return x_arm, 2.0 * (ee - self._ee_lo) / (self._ee_hi - self._ee_lo) - 1.0
