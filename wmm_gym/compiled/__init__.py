"""The compiled evaluator: the fitness's hot stages as numba kernels, fused per row.

Each module here mirrors one stage of the reference numpy path (the profiles, the collision test,
the dynamics coefficients, the clipping) and returns the same arrays to rounding, so that
``Evaluator(problem, backend="compiled")`` and ``backend="numpy"`` give the same margins, T, J
and cost; the tests compare the two on every shipped problem. Kernels are compiled with
``cache=True``, so a new process loads them from numba's cache instead of compiling again.
Those called from Python are compiled ``nogil=True``: an evaluator with ``threads`` > 1
(:mod:`wmm_gym.rpa.threads`) runs chunks of a batch's rows on threads of the process.
"""

from wmm_gym.compiled.cache_stamp import ensure_fresh

ensure_fresh()  # before any kernel module loads from numba's cache (see cache_stamp)
