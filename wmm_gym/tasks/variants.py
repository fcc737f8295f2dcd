"""Problems derived from others: the platform alone (the first step of the paper's two-step
variant of Problem 2, section 6.2)."""

from __future__ import annotations

import dataclasses

import numpy as np

from wmm_gym.model.payload import locked_arm_robot
from wmm_gym.tasks.problem import Cost, Goal, Limits, Problem, Reference


def platform_problem(problem: Problem) -> Problem:
    """``problem`` for the platform alone: the robot's arm locked at its start posture as a
    rigid payload (:func:`wmm_gym.model.payload.locked_arm_robot`), the wheels' rows of the
    limits and cost weights, start and goal poses (x, y, theta). Only a GPP task (a goal
    configuration) has a platform-alone version."""
    if problem.is_mpp:
        raise ValueError(
            f"problem {problem.id!r} has an end-effector goal; the platform-alone variant needs "
            "a goal configuration"
        )
    robot = locked_arm_robot(problem.robot, np.asarray(problem.start[3:], dtype=float))
    lim = problem.limits
    wheels = slice(0, 2)
    limits = Limits(
        qa_min=np.zeros(0),
        qa_max=np.zeros(0),
        v_min=lim.v_min[wheels],
        v_max=lim.v_max[wheels],
        a_min=lim.a_min[wheels],
        a_max=lim.a_max[wheels],
        tau_min=lim.tau_min[wheels],
        tau_max=lim.tau_max[wheels],
        curvature_max=lim.curvature_max,
    )
    cost = Cost(
        alpha=problem.cost.alpha,
        beta=problem.cost.beta,
        w=np.asarray(problem.cost.w)[wheels] if len(problem.cost.w) else problem.cost.w,
        et_max=problem.cost.et_max,
    )
    return dataclasses.replace(
        problem,
        id=f"{problem.id}-platform",
        description=f"{problem.description} (the platform alone, its arm a locked payload)",
        robot=robot,
        start=np.asarray(problem.start[:3], dtype=float),
        goal=Goal(kind="config", q=np.asarray(problem.goal.q[:3], dtype=float)),
        limits=limits,
        cost=cost,
        reference=Reference(note=f"platform-alone step of {problem.id}"),
    )
