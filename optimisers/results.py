"""The result types every search method reports alike: :class:`History` (the anytime record of
a run), :class:`Result` (the best candidate with its certified T and J) and :class:`Progress`
(what a callback sees)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _json_float(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _float_or_nan(value: float | None) -> float:
    return math.nan if value is None else float(value)


def _frozen(array: Any, dtype: Any) -> np.ndarray:
    out = np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class History:
    """Anytime curve of a run, one row per evaluator call (per ask), shapes (K,).

    ``evaluations`` (int) cumulative evaluations after the call; ``wall_time`` (s) since the
    start of the run; ``best_cost`` lowest cost so far; ``best_T`` (s) travel time of the best
    feasible candidate so far (lowest cost among the feasible ones), ``nan`` until one is found.
    """

    evaluations: np.ndarray
    wall_time: np.ndarray
    best_cost: np.ndarray
    best_T: np.ndarray

    def __post_init__(self) -> None:
        for name, dtype in (
            ("evaluations", np.int64),
            ("wall_time", float),
            ("best_cost", float),
            ("best_T", float),
        ):
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype))
        lengths = {getattr(self, name).shape for name in ("wall_time", "best_cost", "best_T")}
        if lengths != {self.evaluations.shape} or self.evaluations.ndim != 1:
            raise ValueError(
                f"History arrays must all have shape (K,), got evaluations "
                f"{self.evaluations.shape} and {sorted(lengths)}"
            )

    def __len__(self) -> int:
        return int(self.evaluations.shape[0])

    def to_dict(self) -> dict[str, list[float | int | None]]:
        """JSON-serialisable lists (``nan`` -> ``None``)."""
        return {
            "evaluations": [int(v) for v in self.evaluations],
            "wall_time": [float(v) for v in self.wall_time],
            "best_cost": [_json_float(v) for v in self.best_cost],
            "best_T": [_json_float(v) for v in self.best_T],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, list[Any]]) -> History:
        """Inverse of :meth:`to_dict`."""
        return cls(
            evaluations=np.asarray(data["evaluations"]),
            wall_time=np.asarray(data["wall_time"], dtype=float),
            best_cost=np.array([_float_or_nan(v) for v in data["best_cost"]]),
            best_T=np.array([_float_or_nan(v) for v in data["best_T"]]),
        )


@dataclass(frozen=True)
class Result:
    """Outcome of one run.

    ``x`` (d,) in [-1, 1]: the best candidate: the feasible one of lowest cost if any was
    found, else the one of lowest cost; ``cost``, ``T`` (s), ``J``, ``feasible``: its
    evaluation (certified between samples when the evaluator has ``certify``, see
    :class:`Recorder`); ``evaluations``: evaluator evaluations used (== the budget unless the
    callback stopped the run); ``wall_time`` (s): duration of the search loop; ``history``: the
    anytime curve; ``optimiser``: the method's name; ``seed``: the seed that reproduces the run;
    ``problem_id``: ``evaluator.problem.id`` (None if the evaluator has none); ``options``:
    every option of the method, defaults included; ``archive``: the feasible incumbents in
    the order found, (x, T, J) each (distinct candidates for the refinement; not saved by
    :meth:`to_dict`).
    """

    x: np.ndarray
    cost: float
    T: float
    J: float
    feasible: bool
    evaluations: int
    wall_time: float
    history: History
    optimiser: str
    seed: int | None
    problem_id: str | None
    options: dict[str, Any] = field(default_factory=dict)
    archive: tuple[Any, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _frozen(self.x, float))

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (``json.dumps(..., allow_nan=False)`` works)."""
        return {
            "optimiser": self.optimiser,
            "problem_id": self.problem_id,
            "seed": self.seed,
            "options": _json_options(self.options),
            "x": [float(v) for v in self.x],
            "cost": _json_float(self.cost),
            "T": _json_float(self.T),
            "J": _json_float(self.J),
            "feasible": bool(self.feasible),
            "evaluations": int(self.evaluations),
            "wall_time": float(self.wall_time),
            "history": self.history.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Result:
        """Inverse of :meth:`to_dict`."""
        return cls(
            x=data["x"],
            cost=_float_or_nan(data["cost"]),
            T=_float_or_nan(data["T"]),
            J=_float_or_nan(data["J"]),
            feasible=bool(data["feasible"]),
            evaluations=int(data["evaluations"]),
            wall_time=float(data["wall_time"]),
            history=History.from_dict(data["history"]),
            optimiser=data["optimiser"],
            seed=data["seed"],
            problem_id=data["problem_id"],
            options=dict(data["options"]),
        )


def _json_options(options: Mapping[str, Any]) -> dict[str, Any]:
    def convert(value: Any) -> Any:
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float):
            return _json_float(value)
        if isinstance(value, Mapping):
            return {str(k): convert(v) for k, v in value.items()}
        if isinstance(value, (list, tuple, np.ndarray)):
            return [convert(v) for v in value]
        if value is None or isinstance(value, (bool, int, str)):
            return value
        return repr(value)

    return {str(k): convert(v) for k, v in options.items()}


@dataclass(frozen=True)
class Progress:
    """What a ``callback`` receives after each evaluator call.

    ``evaluations`` used so far of ``budget``; ``wall_time`` (s); ``best_cost`` lowest cost so
    far; ``best_T`` (s) travel time of the best feasible candidate (``nan`` if none yet).
    """

    evaluations: int
    budget: int
    wall_time: float
    best_cost: float
    best_T: float
