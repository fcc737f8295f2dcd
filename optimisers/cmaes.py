"""CMA-ES (pycma) with IPOP or BIPOP restarts, in ask/tell form."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optimisers.base import Optimiser
from optimisers.registry import register

# Options of pycma that this class sets itself.
_RESERVED = frozenset(
    {
        "bounds",
        "BoundaryHandler",
        "seed",
        "randn",
        "popsize",
        "maxfevals",
        "verbose",
        "verb_log",
        "verb_disp",
    }
)


class CMAES(Optimiser):
    """CMA-ES (Hansen & Ostermeier 2001) through pycma, with restarts.

    One run is a ``cma.CMAEvolutionStrategy`` with bounds ``[-1, 1]`` handled by pycma's
    ``BoundTransform`` (every sampled point is in the box), its random numbers drawn from this
    optimiser's generator (pycma's ``randn`` option), so a seed reproduces the run whatever the
    global ``numpy.random`` state. The first run starts at ``x0`` with step ``sigma0`` and
    evaluates ``x0`` first (in place of the first sample of the first generation: to pycma a
    sample at the mean; pycma's ``inject`` would move an ``x0`` on a bound inside). When
    pycma's ``stop()`` triggers (tolfun, tolx, stagnation, flat fitness, ...), a new run starts:

    - ``"ipop"`` (Auger & Hansen 2005): population size times ``incpopsize`` at each restart.
    - ``"bipop"`` (Hansen 2009): two regimes, the one that has used fewer evaluations so far
      runs next (the first run counts as large). Large: popsize ``lambda_def * incpopsize^k``
      at the k-th large restart, step ``sigma0``. Small: popsize
      ``floor(lambda_def * (lambda_large / (2 lambda_def))^(U^2))``, step
      ``sigma0 * 10^(-2 U)``, ``U ~ U(0, 1)``, ``lambda_large`` the last large popsize.
    - ``"none"``: no restart, the converged strategy keeps sampling.

    A restarted run is centred on ``restart_from``: the best point so far (``"best"``),
    ``x0`` or a uniform random point of the box (``"random"``, the original IPOP). ``runs``
    lists every run (popsize, sigma0, evaluations, stop reasons).

    Options
    -------
    sigma0 : float > 0, default 0.3
        Initial step (box half-width 1).
    popsize : int >= 2 or None, default None
        Population of the first run; None: pycma's ``4 + floor(3 ln d)``.
    restarts : "ipop", "bipop" or "none", default "ipop"
    incpopsize : float > 1, default 2
        Population growth factor of the large restarts.
    restart_from : "best", "x0" or "random", default "best"
    max_restarts : int >= 0 or None, default None
        At most this many restarts; None: unlimited (within the budget).
    cma_options : dict or None, default None
        Further pycma options (e.g. ``{"tolfun": 1e-9}``); those set here are refused:
        bounds, BoundaryHandler, seed, randn, popsize, maxfevals, verbose, verb_log, verb_disp.
    """

    name = "cmaes"
    defaults = {
        "sigma0": 0.3,
        "popsize": None,
        "restarts": "ipop",
        "incpopsize": 2,
        "restart_from": "best",
        "max_restarts": None,
        "cma_options": None,
    }

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        import cma  # lazy: only when this method is used

        self._cma = cma
        self.sigma0 = self._float_option("sigma0", 0.0, open_low=True)
        self._restarts = self._choice_option("restarts", ("ipop", "bipop", "none"))
        self._incpopsize = self._float_option("incpopsize", 1.0, open_low=True)
        self._restart_from = self._choice_option("restart_from", ("best", "x0", "random"))
        self._max_restarts = (
            None
            if self.options["max_restarts"] is None
            else self._int_option("max_restarts", minimum=0)
        )
        self._extra = self._check_cma_options(self.options["cma_options"])
        if self.options["popsize"] is None:
            self.default_popsize = 4 + int(3 * math.log(self.dim))
        else:
            self.default_popsize = self._int_option("popsize", minimum=2)
        self.runs: list[dict[str, Any]] = []
        self._large_popsize = self.default_popsize
        self._large_restarts = 0
        self._start_run(
            self.x0, self.default_popsize, self.sigma0, regime="large", evaluate_mean=True
        )

    def _check_cma_options(self, value: Any) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise ValueError(
                f"option 'cma_options' of optimiser {self.name!r} must be a dict or None, "
                f"got {value!r}"
            )
        known = self._cma.CMAOptions()
        for key in value:
            if key in _RESERVED:
                raise ValueError(
                    f"cma_options of optimiser {self.name!r} may not set {key!r}: it is set by "
                    f"the optimiser (reserved: {', '.join(sorted(_RESERVED))})"
                )
            if key not in known:
                raise ValueError(f"cma_options: {key!r} is not a pycma option")
        return dict(value)

    def _start_run(
        self,
        mean: np.ndarray,
        popsize: int,
        sigma: float,
        *,
        regime: str,
        evaluate_mean: bool = False,
    ) -> None:
        rng = self.rng
        opts = {
            **self._extra,
            "bounds": [-1.0, 1.0],
            "BoundaryHandler": "BoundTransform",
            "popsize": int(popsize),
            "seed": math.nan,  # pycma's "do nothing": it must not reseed numpy's global state
            "randn": lambda *shape: rng.standard_normal(shape),
            "maxfevals": math.inf,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        self._es = self._cma.CMAEvolutionStrategy(np.array(mean, dtype=float), sigma, opts)
        self._mean_first = np.array(mean, dtype=float) if evaluate_mean else None
        self._generation: np.ndarray | None = None  # (popsize, d) asked by pycma
        self._served = 0
        self._costs: list[np.ndarray] = []
        self.runs.append(
            {
                "popsize": int(popsize),
                "sigma0": float(sigma),
                "regime": regime,
                "evaluations": 0,
                "stop": {},
            }
        )

    # -- core -------------------------------------------------------------------------------

    def _batch_size(self) -> int:
        return int(self.runs[-1]["popsize"]) - self._served

    def _max_ask(self) -> int:
        return self._batch_size()

    def _ask(self, n: int) -> np.ndarray:
        if self._generation is None:
            self._generation = np.array(self._es.ask(), dtype=float)
            if self._mean_first is not None:  # x0 replaces the first sample: a zero step
                self._generation[0] = self._mean_first
                self._mean_first = None
        X = self._generation[self._served : self._served + n]
        self._served += n
        return X

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        self._costs.append(costs)
        self.runs[-1]["evaluations"] += len(costs)
        if self._generation is None:
            raise RuntimeError(f"{self.name}: tell() without a generation asked")
        if self._served < len(self._generation):
            return
        self._es.tell(list(self._generation), np.concatenate(self._costs).tolist())
        self._generation, self._served, self._costs = None, 0, []
        stop = {k: v for k, v in self._es.stop().items() if k != "callback"}
        if stop and self._restarts != "none":
            if self._max_restarts is None or len(self.runs) <= self._max_restarts:
                self.runs[-1]["stop"] = {k: _plain(v) for k, v in stop.items()}
                self._restart(self._best_including(X, costs))

    def _restart(self, best: np.ndarray) -> None:
        if self._restart_from == "best":
            mean = best
        elif self._restart_from == "x0":
            mean = self.x0
        else:
            mean = self._uniform(1)[0]
        used = {"large": 0, "small": 0}
        for run in self.runs:
            used[run["regime"]] += run["evaluations"]
        if self._restarts == "bipop" and used["small"] < used["large"]:
            u = float(self.rng.random())
            ratio = self._large_popsize / (2.0 * self.default_popsize)
            popsize = max(2, int(self.default_popsize * ratio ** (u**2)))
            self._start_run(mean, popsize, self.sigma0 * 10.0 ** (-2.0 * u), regime="small")
        else:
            self._large_restarts += 1
            grown = int(round(self.default_popsize * self._incpopsize**self._large_restarts))
            self._large_popsize = min(grown, self._popsize_cap())
            self._start_run(mean, self._large_popsize, self.sigma0, regime="large")

    MAX_RESTART_POPSIZE = 2048
    """Largest population an IPOP restart grows to (unless the first one was larger): with
    the shipped problems' ~0.3 MB per candidate, one generation's evaluation stays well under
    the memory limit of ``optimisers.base.MEMORY_LIMIT``."""

    def _popsize_cap(self) -> int:
        """A restart's largest population: :data:`MAX_RESTART_POPSIZE`, or the first run's
        if that was larger (the user's popsize, checked against memory when it was set)."""
        return max(self.MAX_RESTART_POPSIZE, self.default_popsize)

    def _best_including(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray:
        """Best point told so far, counting the batch ``X``, ``costs`` being told now."""
        i = int(np.argmin(costs))
        if self.best_x is not None and self.best_cost <= costs[i]:
            return self.best_x
        return np.asarray(X[i])


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


register(CMAES.name, CMAES)
