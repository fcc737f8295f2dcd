"""Differential evolution, DE/rand/1/bin (Storn & Price 1997), in ask/tell form.

Written in ask/tell rather than wrapped around ``scipy.optimize.differential_evolution``: scipy
drives its own loop, so a wrapper would need a thread or an exception to stop exactly at the
budget. As in scipy: dithered mutation in [0.5, 1), Latin hypercube initialisation,
out-of-box coordinates redrawn uniformly, "deferred" updating as with ``vectorized=True``.

Unlike scipy, the default population is small, the crossover rate high, the population starts
around ``x0``, and half of the trials cross over in the eigenbasis of the population (Guo & Yang
2015, "Enhancing differential evolution utilizing eigenvector-based crossover operator", IEEE
TEVC 19(1)), which lets DE follow the correlated valleys of the RPA's control points (a
platform node moves along the start-goal diagonal, x and y together).

Why the defaults (the measurements behind them are listed in :mod:`experiments.bench_optimisers`):
scipy's population of 15 d over the whole box never improves on ``x0`` within a budget of
tens of thousands of evaluations, so the population is 3 d and starts within ``init_radius``
of ``x0``; ``recombination`` 0.9 is Storn & Price's advice for non-separable functions;
``eigen_crossover`` 0.5, because the RPA's valleys need both rotated moves (to follow a
correlated valley) and axis-aligned ones (every trial rotated fails).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optimisers.base import Optimiser
from optimisers.registry import register


class DifferentialEvolution(Optimiser):
    """DE/rand/1/bin over ``[-1, 1]^d``.

    The points are served in a fixed order: first the initial population (member 0 is ``x0``,
    the others a Latin hypercube sample of the box around ``x0``, or uniform), then,
    generation after generation, one trial per member ``i = 0 .. NP-1``: the mutant
    ``v = x_r1 + F (x_r2 - x_r3)`` (r1, r2, r3 distinct and != i, from the population as it is
    when the trial is asked), binomial crossover with ``x_i`` (each coordinate from ``v`` with
    probability ``CR``, at least one), coordinates outside the box redrawn uniformly. With
    probability ``eigen_crossover`` a trial's crossover is done on the coordinates of ``v`` and
    ``x_i`` in the orthonormal eigenbasis ``B`` of the population's covariance (again as it is
    when the trial is asked): ``u = B cross(B^T v, B^T x_i)``. A trial replaces ``x_i`` when its
    cost is not larger. ``F`` is drawn uniformly in ``mutation`` once
    per generation (dither) when ``mutation`` is a pair. The natural batch is one generation,
    and then the updating is generational; asks of other sizes keep the same order.

    Options
    -------
    popsize : int >= 4 or None, default None
        Population size NP; None: ``max(3 d, 8)``.
    mutation : float or (float, float) in (0, 2], default (0.5, 1.0)
        Differential weight F, or the range it is drawn from per generation.
    recombination : float in [0, 1], default 0.9
        Crossover probability CR.
    eigen_crossover : float in [0, 1], default 0.5
        Probability that a trial crosses over in the population's eigenbasis (0: classic DE).
    init : "latinhypercube" or "random", default "latinhypercube"
        Sampling of the initial population (besides ``x0``).
    init_radius : float > 0 or None, default 0.1
        The initial population fills the box ``[x0 - r, x0 + r]`` (within ``[-1, 1]``), or
        the whole box (None).
    """

    name = "de"
    defaults = {
        "popsize": None,
        "mutation": (0.5, 1.0),
        "recombination": 0.9,
        "eigen_crossover": 0.5,
        "init": "latinhypercube",
        "init_radius": 0.1,
    }

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        if self.options["popsize"] is None:
            self.popsize = max(3 * self.dim, 8)
        else:
            self.popsize = self._int_option("popsize", minimum=4)
        self._mutation = self._check_mutation(self.options["mutation"])
        self._cr = self._float_option("recombination", 0.0, 1.0)
        self._eigen = self._float_option("eigen_crossover", 0.0, 1.0)
        init = self._choice_option("init", ("latinhypercube", "random"))
        low, high = -np.ones(self.dim), np.ones(self.dim)
        if self.options["init_radius"] is not None:
            radius = self._float_option("init_radius", 0.0, open_low=True)
            low, high = np.maximum(low, self.x0 - radius), np.minimum(high, self.x0 + radius)
        m = self.popsize - 1
        if init == "latinhypercube":
            strata = self.rng.permuted(np.tile(np.arange(m), (self.dim, 1)), axis=1).T
            unit = (strata + self.rng.random((m, self.dim))) / m  # (m, d) in [0, 1)
        else:
            unit = self.rng.random((m, self.dim))
        others = low + (high - low) * unit
        self.population = np.vstack([self.x0[None, :], others])  # (NP, d)
        self.population_cost = np.full(self.popsize, math.nan)  # (NP,), nan until told
        self._served = 0  # index of the next point in the fixed order
        self._told = 0
        self._F: dict[int, float] = {}  # generation -> F

    def _check_mutation(self, value: Any) -> tuple[float, float]:
        pair = value if isinstance(value, (tuple, list)) else (value, value)
        try:
            low, high = (float(v) for v in pair)
            ok = 0.0 < low <= high <= 2.0
        except (TypeError, ValueError):
            ok = False
        if not ok or isinstance(value, bool):
            raise ValueError(
                f"option 'mutation' of optimiser {self.name!r} must be a number in (0, 2] or a "
                f"pair (low, high) with 0 < low <= high <= 2, got {value!r}"
            )
        return low, high

    def _batch_size(self) -> int:
        return self.popsize

    def _generation_F(self, generation: int) -> float:
        if generation not in self._F:  # drawn in generation order, hence reproducible
            low, high = self._mutation
            self._F[generation] = low if low == high else float(self.rng.uniform(low, high))
        return self._F[generation]

    def _ask(self, n: int) -> np.ndarray:
        order = np.arange(self._served, self._served + n)
        self._served += n
        X = np.empty((n, self.dim))
        initial = order < self.popsize
        X[initial] = self.population[order[initial]]
        trial = order[~initial] - self.popsize
        if trial.size:
            X[~initial] = self._trials(trial % self.popsize, trial // self.popsize)
        return X

    def _trials(self, targets: np.ndarray, generations: np.ndarray) -> np.ndarray:
        """Trial vectors (m, d) for the members ``targets`` (m,) in ``generations`` (m,)."""
        m, NP, d = len(targets), self.popsize, self.dim
        keys = self.rng.random((m, NP))
        keys[np.arange(m), targets] = 2.0  # never pick the target itself
        r1, r2, r3 = np.argsort(keys, axis=1)[:, :3].T
        gens, which = np.unique(generations, return_inverse=True)
        F = np.array([self._generation_F(int(g)) for g in gens])[which][:, None]
        P = self.population
        mutant = P[r1] + F * (P[r2] - P[r3])
        cross = self.rng.random((m, d)) < self._cr
        cross[np.arange(m), self.rng.integers(0, d, m)] = True
        trial = np.where(cross, mutant, P[targets])
        if self._eigen > 0.0:
            rotated = self.rng.random(m) < self._eigen
            _, B = np.linalg.eigh(np.atleast_2d(np.cov(P, rowvar=False)))  # (d, d), orthonormal
            in_basis = np.where(cross, mutant @ B, P[targets] @ B) @ B.T
            trial = np.where(rotated[:, None], in_basis, trial)
        outside = np.abs(trial) > 1.0
        trial[outside] = self.rng.uniform(-1.0, 1.0, int(outside.sum()))
        return np.asarray(trial)

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        order = np.arange(self._told, self._told + len(costs))
        self._told += len(costs)
        initial = order < self.popsize
        self.population_cost[order[initial]] = costs[initial]
        targets = order[~initial] - self.popsize
        X, costs = X[~initial], costs[~initial]
        for start in range(0, len(targets), self.popsize):  # chunks of distinct members
            t = targets[start : start + self.popsize] % self.popsize
            c = costs[start : start + self.popsize]
            better = c <= self.population_cost[t]
            self.population[t[better]] = X[start : start + self.popsize][better]
            self.population_cost[t[better]] = c[better]


register(DifferentialEvolution.name, DifferentialEvolution)
