"""IPOP restarts cannot grow the population without bound (a hostile ``incpopsize`` would
exhaust memory): each restart's population is at most the cap."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

import optimisers
from optimisers.cmaes import CMAES


class _Flat:
    """A flat cost: every run stops at once (no progress), so restarts follow one another."""

    dim = 3
    problem = SimpleNamespace(id="flat")

    def __init__(self):
        self.calls: list[int] = []

    def initial_guess(self):
        return np.zeros(3)

    def evaluate(self, X):
        n = len(X)
        self.calls.append(n)
        return SimpleNamespace(
            cost=np.ones(n), T=np.ones(n), J=np.ones(n), feasible=np.ones(n, bool)
        )


def test_restart_populations_stay_within_the_cap_and_the_budget():
    ev = _Flat()
    res = optimisers.minimize("cmaes", ev, budget=6000, seed=0, incpopsize=1000.0)
    assert res.evaluations == 6000
    assert len(ev.calls) > 2  # it restarted
    assert max(ev.calls) <= CMAES.MAX_RESTART_POPSIZE


def test_a_larger_first_population_is_kept():
    assert CMAES(3, x0=np.zeros(3), seed=0, popsize=3000)._popsize_cap() == 3000
    assert CMAES(3, x0=np.zeros(3), seed=0)._popsize_cap() == CMAES.MAX_RESTART_POPSIZE
