"""The paper's two-step variant of Problem 2 (section 6.2) as a sweep run (variant ``"two-step"``).

Step 1 plans the platform alone: the problem of :func:`wmm_gym.tasks.variants.platform_problem`
(the robot without arm joints, its arm a rigid payload locked at the start posture: the links'
masses and inertias lumped into the platform body; the arm's collision shapes dropped), over the
motion profile and the platform nodes. Step 2 plans the whole robot along step 1's platform path:
:class:`FixedBlocks` holds the platform nodes at step 1's values (the two problems share the
corridor, hence the meaning of those coordinates) and frees the motion profile and the arm
nodes, starting from step 1's motion profile and the initial guess's arm path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from experiments.runs import RunSpec, cached_evaluator, result_row
from experiments.solution_io import json_number

STEP1_SHARE = 0.25
"""Share of the budget spent by step 1 of the two-step variant (the paper: 29 s of 29 + 92 s)."""


# --------------------------------------------------------------------------------------------
# The two-step variant
# --------------------------------------------------------------------------------------------


def _indices(*blocks: slice) -> np.ndarray:
    return np.concatenate([np.arange(b.start, b.stop) for b in blocks]).astype(np.intp)


class FixedBlocks:
    """An evaluator over some coordinates of x, the others held at ``x_fixed``.

    Parameters
    ----------
    evaluator : the evaluator of the whole x (``dim``, ``evaluate``, ``problem``).
    free : (k,) indices of the coordinates searched, into x (d,).
    x_fixed : (d,) in [-1, 1], the values of the other coordinates; ``x_fixed[free]`` is the
        initial guess.

    ``evaluate(Z)`` with ``Z`` (B, k) evaluates ``embed(Z)`` (B, d): the same graded cost, T, J,
    feasibility and margins as the full evaluator at those points.
    """

    def __init__(self, evaluator: Any, free: np.ndarray, x_fixed: np.ndarray):
        self.base = evaluator
        self.problem = evaluator.problem
        self.free = np.asarray(free, dtype=np.intp)
        self.x_fixed = np.clip(np.asarray(x_fixed, dtype=float), -1.0, 1.0)
        if self.x_fixed.shape != (evaluator.dim,):
            raise ValueError(f"x_fixed has shape {self.x_fixed.shape}; expected ({evaluator.dim},)")
        if len(self.free) == 0 or len(set(self.free.tolist())) != len(self.free):
            raise ValueError(f"free must list distinct coordinates, got {self.free.tolist()}")
        self.dim = len(self.free)

    def initial_guess(self) -> np.ndarray:
        return self.x_fixed[self.free].copy()

    def embed(self, Z: np.ndarray) -> np.ndarray:
        """(B, d) points of the whole box for ``Z`` (B, k) (or (k,) -> (d,))."""
        Z = np.asarray(Z, dtype=float)
        X = np.repeat(self.x_fixed[None], len(np.atleast_2d(Z)), axis=0)
        X[:, self.free] = np.atleast_2d(Z)
        return X[0] if Z.ndim == 1 else X

    def evaluate(self, Z: np.ndarray) -> Any:
        return self.base.evaluate(self.embed(Z))


def two_step_blocks(layout: Any) -> tuple[np.ndarray, np.ndarray]:
    """Indices of x searched by step 1 (motion, platform nodes, MPP end-effector variables) and
    step 2 (motion, arm nodes, MPP final arm configuration)."""
    return (
        _indices(layout.motion, layout.platform, layout.goal_ee),
        _indices(layout.motion, layout.arm, layout.goal_arm),
    )


def _step_record(name: str, frees: str, result: Any, x: np.ndarray) -> dict[str, Any]:
    return {
        "step": name,
        "free": frees,
        "T": json_number(result.T),
        "J": json_number(result.J),
        "cost": json_number(result.cost),
        "feasible": bool(result.feasible),
        "evaluations": int(result.evaluations),
        "wall_time": float(result.wall_time),
        "x": [float(v) for v in x],
    }


def platform_evaluator(evaluator: Any) -> Any:
    """The evaluator of ``evaluator``'s problem for the platform alone (step 1)."""
    from wmm_gym.rpa.evaluator import Evaluator
    from wmm_gym.tasks.variants import platform_problem

    platform = Evaluator(platform_problem(evaluator.problem))
    ours, theirs = evaluator.parametrisation, platform.parametrisation
    same = np.allclose(ours.box_lo, theirs.box_lo) and np.allclose(ours.box_hi, theirs.box_hi)
    if not same or ours.layout.platform != theirs.layout.platform:
        raise ValueError(
            f"problem {evaluator.problem.id!r}: the platform-alone corridor differs from the "
            "whole robot's (decimation or an MPP goal?); the two-step variant needs the same one"
        )
    return platform


def full_x(evaluator: Any, platform: Any, x_platform: np.ndarray) -> np.ndarray:
    """The whole robot's x (d,): the platform-alone ``x_platform``'s motion profile and
    platform nodes, the initial guess's arm path."""
    x = evaluator.initial_guess()
    lay, lay1 = evaluator.parametrisation.layout, platform.parametrisation.layout
    x[lay.motion] = x_platform[lay1.motion]
    x[lay.platform] = x_platform[lay1.platform]
    return x


def run_two_step(spec: RunSpec) -> dict[str, Any]:
    """Section 6.2's two-step variant as one sweep run (variant ``"two-step"``).

    Step 1 spends ``round(STEP1_SHARE * budget)`` evaluations on the platform alone (motion
    profile and platform path, see the module's docstring); step 2 the rest on the whole robot's
    motion profile and arm path along step 1's platform path. The row's result is step 2's (x
    the whole vector), its history the two steps end to end; ``steps`` holds each step's record
    (step 1's T is the platform alone's).
    """
    import optimisers

    evaluator = cached_evaluator(spec.problem)
    budget1 = min(max(1, round(STEP1_SHARE * spec.budget)), spec.budget - 1)
    if budget1 < 1:
        raise ValueError(f"the two-step variant needs a budget >= 2, got {spec.budget}")
    platform = platform_evaluator(evaluator)
    options = dict(spec.options)
    result1 = optimisers.minimize(
        spec.optimiser, platform, budget=budget1, seed=spec.seed, **options
    )
    x1 = full_x(evaluator, platform, result1.x)
    _, free2 = two_step_blocks(evaluator.parametrisation.layout)
    step2 = FixedBlocks(evaluator, free2, x1)
    result2 = optimisers.minimize(
        spec.optimiser, step2, budget=spec.budget - budget1, seed=spec.seed, **options
    )
    x2 = step2.embed(result2.x)
    h1, h2 = result1.history, result2.history
    history = optimisers.History(
        evaluations=np.concatenate([h1.evaluations, h2.evaluations + result1.evaluations]),
        wall_time=np.concatenate([h1.wall_time, h2.wall_time + result1.wall_time]),
        best_cost=np.minimum.accumulate(np.concatenate([h1.best_cost, h2.best_cost])),
        best_T=np.concatenate([h1.best_T, h2.best_T]),
    )
    combined = optimisers.Result(
        x=x2,
        cost=result2.cost,
        T=result2.T,
        J=result2.J,
        feasible=result2.feasible,
        evaluations=result1.evaluations + result2.evaluations,
        wall_time=result1.wall_time + result2.wall_time,
        history=history,
        optimiser=spec.optimiser,
        seed=spec.seed,
        problem_id=result2.problem_id,
        options=result2.options,
    )
    steps = [
        _step_record("platform", "platform alone: motion + platform nodes", result1, x1),
        _step_record("arms", "motion + arm nodes", result2, x2),
    ]
    return result_row(spec, combined, steps=steps)
