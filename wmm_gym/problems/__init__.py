"""Benchmark problems (PROBLEMS.md): TOML files beside this module, the immutable
:class:`Problem` they load into, and the validating loader (format: :mod:`.loader`)."""

from wmm_gym.problems.loader import available_problems, goal_configurations, load_problem
from wmm_gym.problems.problem import (
    Cost,
    Discretisation,
    Goal,
    Limits,
    Obstacle,
    Problem,
    Reference,
)

__all__ = [
    "Cost",
    "Discretisation",
    "Goal",
    "Limits",
    "Obstacle",
    "Problem",
    "Reference",
    "available_problems",
    "goal_configurations",
    "load_problem",
]
