"""The outcome of one batched evaluation (:class:`Evaluation`), shared by the evaluator that
makes it and the certification that refines it (a module of its own, so that neither imports
the other for it)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Evaluation", "concatenate"]


@dataclass(frozen=True)
class Evaluation:
    """The outcome of evaluating B candidates. Every array has shape (B,).

    ``cost`` graded cost (lower is better); ``T`` optimal travel time (s, nan if infeasible);
    ``J`` cost of eq. (7) at T (nan if infeasible); ``feasible``;
    ``margins[name]`` the slack of each constraint (>= 0 when met; units:
    :data:`wmm_gym.rpa.constraints.UNITS`); ``violations[name]`` >= 0, zero when the constraint
    is met. Keys: :data:`CONSTRAINTS`, in the registry's order. ``T_eval`` the travel time the
    margins are given at: T where feasible, the least-violating T of an infeasible candidate
    (nan where even that is undefined).
    """

    cost: np.ndarray
    T: np.ndarray
    J: np.ndarray
    feasible: np.ndarray
    margins: dict[str, np.ndarray]
    violations: dict[str, np.ndarray]
    T_eval: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.cost)

    def failed(self, i: int) -> list[str]:
        """Names of the constraints candidate ``i`` breaks."""
        return [k for k, v in self.violations.items() if v[i] > 0]

    def row(self, i: int) -> dict[str, Any]:
        """Candidate ``i`` as plain Python values (for ``info`` dicts and JSON)."""
        return {
            "cost": float(self.cost[i]),
            "T": float(self.T[i]),
            "J": float(self.J[i]),
            "feasible": bool(self.feasible[i]),
            "failed": self.failed(i),
            "margins": {k: float(v[i]) for k, v in self.margins.items()},
        }


def concatenate(parts: list[Evaluation]) -> Evaluation:
    """One :class:`Evaluation` of the rows of ``parts`` in their order (evaluations of
    consecutive chunks of one batch)."""
    cat = np.concatenate
    first = parts[0]
    T_eval = [p.T_eval for p in parts if p.T_eval is not None]  # all of them, or none kept
    return Evaluation(
        cost=cat([p.cost for p in parts]),
        T=cat([p.T for p in parts]),
        J=cat([p.J for p in parts]),
        feasible=cat([p.feasible for p in parts]),
        margins={k: cat([p.margins[k] for p in parts]) for k in first.margins},
        violations={k: cat([p.violations[k] for p in parts]) for k in first.violations},
        T_eval=cat(T_eval) if len(T_eval) == len(parts) else None,
    )
