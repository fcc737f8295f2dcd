"""Tasks: the benchmark problems (``problems/*.toml``), the immutable
:class:`Problem` they load into, and the validating loader (format: :mod:`.loader`)."""

from wmm_gym.tasks.loader import available_problems, goal_configurations, load_problem
from wmm_gym.tasks.problem import (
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
