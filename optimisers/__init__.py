"""Search methods over ``wmm_gym``'s evaluator, all peers under one ask/tell contract.

>>> import optimisers
>>> optimisers.available()  # doctest: +SKIP
('cmaes', 'de', 'ppo', 'random', 'sa', 'sac')
>>> result = optimisers.minimize("sa", "p1", budget=2000, seed=0)  # doctest: +SKIP

Every method searches ``[-1, 1]^d``, starts at ``x0`` (default: the evaluator's initial guess)
and spends exactly ``budget`` evaluations of the evaluator; see :mod:`optimisers.base`.
Methods: ``sa`` (the paper's simulated annealing), ``cmaes`` (pycma, IPOP/BIPOP restarts),
``de`` (differential evolution, tuned for the RPA), ``scipy-de`` (scipy's
``differential_evolution`` itself), ``random`` (uniform random search, the floor); ``ppo`` and
``sac`` (reinforcement learning, module ``optimisers.rl``) need the ``rl`` extra.
"""

from optimisers import cmaes, de, random_search, sa, scipy_de  # noqa: F401  (each registers itself)
from optimisers.base import (
    History,
    Optimiser,
    Progress,
    Recorder,
    Result,
    as_evaluator,
    minimize,
)
from optimisers.refine import refine
from optimisers.registry import available, get, register, register_lazy

RL_INSTALL = 'pip install -e ".[rl]"'
for _name in ("ppo", "sac"):
    register_lazy(
        _name, "optimisers.rl", requires=("stable_baselines3", "torch"), install=RL_INSTALL
    )

__all__ = [
    "History",
    "Optimiser",
    "Progress",
    "Recorder",
    "Result",
    "as_evaluator",
    "available",
    "get",
    "minimize",
    "refine",
    "register",
    "register_lazy",
]
