"""Refinement after any optimiser: ``optimisers.refine(problem, result)`` (issue 12).

The best RPA candidate of a search (any method: sa, cmaes, de, random, RL) is re-timed
time-optimally along its path, then optimised locally by direct collocation when available,
and every stage is verified before it is accepted (:mod:`wmm_gym.refine.pipeline`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from optimisers.base import Result, as_evaluator


def refine(
    problem: Any,
    result: Result | np.ndarray,
    *,
    collocation: bool = True,
    grid: int = 1000,
    max_iter: int = 500,
    collocation_seconds: float | str | None = "auto",
    samples: int = 1000,
    forward: bool = True,
    max_nodes: int = 320,
):
    """Refine the best candidate of ``result``; returns :class:`wmm_gym.refine.pipeline.Refined`.

    Parameters
    ----------
    problem : the evaluator the search used, a Problem, a problem id or a problem file path
        (an evaluator built on the same problem gives the same candidate meaning).
    result : the search's :class:`~optimisers.base.Result` (its ``x``) or a candidate x (d,).
    collocation : also run the direct collocation stage (when its module is present).
    grid : re-timing grid points; ``max_iter`` the collocation's iteration budget per mesh;
    collocation_seconds : its wall-time budget in seconds (None: unbounded; "auto": 47 s for a
        motion of up to 8 s, proportionally more for longer ones); its last converged mesh is
        verified like any candidate when the budget runs out;
    samples : samples (uniform in t) of the returned motions; ``forward`` run the forward
        simulation in the verification; ``max_nodes`` the collocation's largest mesh.

    The returned ``Refined`` has ``stage`` ("collocation", "retimed" or "rpa"), ``T``, ``J``,
    ``reason`` (why later stages were not accepted), ``motion`` (the accepted motion), ``rpa``
    (the RPA candidate's motion), ``rpa_T``, ``rpa_J`` and per-stage reports in ``stages``:
    never worse than, nor less verified than, the RPA candidate.
    """
    from wmm_gym.refine.pipeline import refine as _refine

    ev = as_evaluator(problem)
    x = result.x if isinstance(result, Result) else np.asarray(result, dtype=float)
    if x.shape != (ev.dim,):
        raise ValueError(f"the candidate has shape {x.shape}; expected ({ev.dim},)")
    return _refine(ev, x, collocation=collocation, grid=grid, max_iter=max_iter,
                   collocation_seconds=collocation_seconds, samples=samples, forward=forward,
                   max_nodes=max_nodes)
