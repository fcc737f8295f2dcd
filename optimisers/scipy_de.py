"""scipy's ``differential_evolution`` itself, in ask/tell form through a counting wrapper.

scipy drives its own loop and calls the objective; here it runs in a worker thread
(:class:`~optimisers.bridge.Bridge`) whose objective (``vectorized=True``, so one call per
generation) hands the ``(S, d)`` batch to :meth:`ask` and waits for :meth:`tell`'s costs. The
hand-over is synchronous, so a run is as deterministic as scipy's. An ask never spans two
scipy calls (``_max_ask``), so the budget is exact: the driver truncates the last ask, and the
worker is stopped when the budget is told or the run ends.

``de`` (:mod:`optimisers.de`) is our own DE tuned for the RPA; this one is the textbook
baseline a reader can check against scipy's documentation.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from optimisers.base import Optimiser
from optimisers.bridge import Bridge
from optimisers.registry import register


@dataclass
class _Search:
    """scipy's DE run again and again (restarts from the best point) until stopped; holds no
    reference to the optimiser, so that it can be collected."""

    dim: int
    x0: np.ndarray
    seed: int | None
    kwargs: dict[str, Any]
    restarts: int = 0
    _bridge: Bridge | None = None
    _start: np.ndarray | None = None  # x0 of the scipy run, until its first call

    def __call__(self, bridge: Bridge) -> None:
        from scipy.optimize import differential_evolution

        seeds = np.random.SeedSequence(self.seed)
        start = np.array(self.x0, dtype=float)
        while True:  # scipy converged or reached maxiter before the budget: restart
            self._bridge, self._start = bridge, start
            result = differential_evolution(
                self._objective,
                [(-1.0, 1.0)] * self.dim,
                x0=start,
                rng=np.random.default_rng(seeds.spawn(1)[0]),
                vectorized=True,
                updating="deferred",
                **self.kwargs,
            )
            self.restarts += 1
            start = np.clip(result.x, -1.0, 1.0)  # the run's best (DE's selection is elitist)

    def _objective(self, x: np.ndarray) -> np.ndarray:
        X = np.array(np.atleast_2d(np.asarray(x, dtype=float).T))  # scipy's (d, S) -> (S, d)
        if self._start is not None:  # scipy's member 0 is x0 up to its [0, 1] scaling (1 ulp)
            if np.allclose(X[0], self._start, rtol=0.0, atol=1e-12):
                X[0] = self._start  # so x0 itself is evaluated
            self._start = None
        if self._bridge is None:
            raise RuntimeError("scipy-de: the objective was called outside a run")
        return self._bridge.exchange(X)


class ScipyDifferentialEvolution(Optimiser):
    """``scipy.optimize.differential_evolution`` with ``vectorized=True``.

    The first generation is scipy's initial population (its first member ``x0``), then one
    generation per scipy call. When scipy stops (its convergence test ``std(costs) <= atol +
    tol |mean(costs)|``, or ``maxiter``) before the budget, it is run again from the best point
    found, with the next seed of a ``SeedSequence(seed)``; :attr:`restarts` counts them.

    Options (passed to scipy; see its documentation)
    -------
    strategy : str, default "best1bin"
    popsize : int >= 1, default 15
        Population size multiplier: ``popsize * d`` members.
    mutation : float or (float, float), default (0.5, 1.0)
    recombination : float in [0, 1], default 0.7
    init : str, default "latinhypercube"
    tol : float >= 0, default 0.01
    maxiter : int >= 1, default 1000
    polish : bool, default False
        scipy's default is True (an L-BFGS-B finish with finite differences, one point per
        call); False here since the clipped cost is not smooth.
    """

    name = "scipy-de"
    defaults = {
        "strategy": "best1bin",
        "popsize": 15,
        "mutation": (0.5, 1.0),
        "recombination": 0.7,
        "init": "latinhypercube",
        "tol": 0.01,
        "maxiter": 1000,
        "polish": False,
    }

    @classmethod
    def candidates_per_ask(cls, dim: int, options: Any) -> int:
        """scipy's population: ``popsize`` per dimension (at least 5 members)."""
        return max(5, super().candidates_per_ask(dim, options) * int(dim))

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        o = self.options
        self._kwargs = {
            "strategy": o["strategy"],
            "popsize": self._int_option("popsize"),
            "mutation": o["mutation"],
            "recombination": self._float_option("recombination", 0.0, 1.0),
            "init": o["init"],
            "tol": self._float_option("tol", 0.0),
            "maxiter": self._int_option("maxiter"),
            "polish": bool(o["polish"]),
        }
        self._check_with_scipy()
        self._search = _Search(self.dim, np.array(self.x0), self.seed, self._kwargs)
        self._bridge: Bridge | None = None
        self._batch: np.ndarray | None = None  # (S, d): the batch of the pending scipy call
        self._served = 0
        self._costs: list[np.ndarray] = []

    @property
    def restarts(self) -> int:
        """Times scipy stopped on its own and was run again."""
        return self._search.restarts

    def _check_with_scipy(self) -> None:
        """Let scipy validate the options now, on a dummy objective (two generations of zeros),
        so a bad strategy, mutation or init is an error at construction with scipy's words."""
        from scipy.optimize import differential_evolution

        kwargs = {k: v for k, v in self._kwargs.items() if k not in ("maxiter", "polish")}
        try:
            differential_evolution(
                lambda x: np.zeros(np.shape(x)[-1]),
                [(-1.0, 1.0)] * self.dim,
                maxiter=1,
                polish=False,
                rng=0,
                vectorized=True,
                updating="deferred",
                **kwargs,
            )
        except (ValueError, TypeError) as exc:
            raise ValueError(f"bad option for optimiser {self.name!r}: {exc}") from None

    def close(self) -> None:
        """Stop the worker thread (also done at the budget and at garbage collection)."""
        if self._bridge is not None:
            self._bridge.stop()

    def _started(self) -> Bridge:
        if self._bridge is None:
            raise RuntimeError(f"{self.name}: the scipy run was not started")
        return self._bridge

    def _current(self) -> np.ndarray:
        if self._batch is None:  # the first ask starts scipy
            self._bridge = Bridge(f"{self.name}-worker")
            weakref.finalize(self, self._bridge.stop)
            self._batch = self._bridge.start(self._search)
        return self._batch

    def _batch_size(self) -> int:
        return len(self._current()) - self._served

    def _max_ask(self) -> int | None:
        return self._batch_size()

    def _ask(self, n: int) -> np.ndarray:
        X = self._current()[self._served : self._served + n]
        self._served += n
        return X

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        self._costs.append(costs)
        if self.budget is not None and self.evaluations + len(costs) >= self.budget:
            self._started().stop()  # the run is over: scipy unwinds
            return
        if self._served == len(self._current()):
            self._batch = self._started().reply(np.concatenate(self._costs))
            self._served, self._costs = 0, []


register(ScipyDifferentialEvolution.name, ScipyDifferentialEvolution)
