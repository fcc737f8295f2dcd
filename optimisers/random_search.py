"""Uniform random search: the floor every other method must beat."""

from __future__ import annotations

from typing import Any

import numpy as np

from optimisers.base import Optimiser
from optimisers.registry import register


class RandomSearch(Optimiser):
    """Uniform random search over ``[-1, 1]^d``.

    The first point is ``x0`` (so the method never ends worse than its start); every later one
    is drawn independently and uniformly in the box. Nothing is learnt from the costs.

    Options
    -------
    batch : int, default 32
        Points per ask (evaluator call).
    """

    name = "random"
    defaults = {"batch": 32}

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        self._batch = self._int_option("batch")
        self._started = False

    def _batch_size(self) -> int:
        return self._batch

    def _ask(self, n: int) -> np.ndarray:
        X = self._uniform(n)
        if not self._started:
            X[0] = self.x0
            self._started = True
        return X

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        pass


register(RandomSearch.name, RandomSearch)
