"""Refinement after any optimiser: ``optimisers.refine(problem, result)``.

The best RPA candidate of a search (any method: sa, cmaes, de, random, RL) is re-timed
time-optimally along its path, then optimised locally by direct collocation when available,
and every stage is verified before it is accepted (:mod:`wmm_gym.refine.pipeline`). Every
default budget counts work (IPOPT iterations, mesh levels, starts), so the same candidate gives
the same refined motion on any machine and under any load; ``max_seconds`` adds a wall-clock
cap, off by default.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from optimisers.base import Result, as_evaluator

if TYPE_CHECKING:
    from wmm_gym.refine.pipeline import Refined


def refine(
    problem: Any,
    result: Result | np.ndarray,
    *,
    collocation: bool = True,
    grid: int = 1000,
    max_iter: int | None = None,
    total_iter: int | None = None,
    mesh_levels: int | None = None,
    max_nodes: int = 320,
    max_seconds: float | None = None,
    starts: int | None = None,
    samples: int = 1000,
    forward: bool = True,
    report: Any = None,
    keep: Any = None,
) -> Refined:
    """Refine the best candidate of ``result``; returns :class:`wmm_gym.refine.pipeline.Refined`.

    Parameters
    ----------
    problem : the evaluator the search used, a Problem, a problem id or a problem file path
        (an evaluator built on the same problem gives the same candidate meaning).
    result : the search's :class:`~optimisers.base.Result` (its ``x``) or a candidate x (d,).
    collocation : also run the direct collocation stage (when its module is present).
    grid : re-timing grid points.
    max_iter, total_iter, mesh_levels, max_nodes : the collocation's work budget: IPOPT
        iterations per solve (default 500) and per start (default
        :data:`wmm_gym.refine.collocation.TOTAL_ITER`), refined mesh levels (default
        ``MESH_LEVELS``), the largest mesh's intervals.
    max_seconds : a wall-clock cap on the whole refinement (None, the default: none; with one
        the result depends on the machine's load); a collocation cut short by it is verified
        like any candidate.
    starts : candidates collocated at most, the search's best first, then other routes, arm
        branches and distinct members of the search's archive
        (:func:`wmm_gym.refine.starts.candidates`; default
        :data:`wmm_gym.refine.starts.STARTS`; 1: the search's best alone); up to
        :data:`~wmm_gym.refine.starts.SPARE` more are offered in place of those whose path
        admits no timing.
    samples : samples (uniform in t) of the returned motions; ``forward`` run the forward
        simulation in the verification; ``report(text)`` is told every refinement step;
        ``keep(v)`` every stage verified on the way (:class:`wmm_gym.refine.pipeline.Verified`:
        what an interrupted caller can still deliver).

    Returns
    -------
    Refined
        ``stage`` ("collocation", "retimed" or "rpa"), ``T``, ``J``, ``reason`` (why later
        stages were not accepted), ``motion`` (the accepted motion), ``rpa`` (the RPA
        candidate's motion), ``rpa_T``, ``rpa_J``, per-stage reports in ``stages`` and one
        record per start in ``starts``: never worse than, nor less verified than, the RPA
        candidate.
    """
    from wmm_gym.refine import starts as _starts
    from wmm_gym.refine.pipeline import MAX_ITER, Budget
    from wmm_gym.refine.pipeline import refine as _refine

    ev = as_evaluator(problem)
    x = result.x if isinstance(result, Result) else np.asarray(result, dtype=float)
    if x.shape != (ev.dim,):
        raise ValueError(f"the candidate has shape {x.shape}; expected ({ev.dim},)")
    n = _starts.STARTS if starts is None else int(starts)
    if n < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    archive = getattr(result, "archive", ()) if isinstance(result, Result) else ()
    # spare candidates take the place of starts whose path admits no timing (found at once)
    spare = _starts.SPARE if n > 1 else 0
    others = _starts.candidates(ev, x, archive, n - 1 + spare)
    budget = Budget(max_iter=MAX_ITER if max_iter is None else int(max_iter),
                    total_iter=total_iter, mesh_levels=mesh_levels, max_nodes=max_nodes,
                    max_seconds=max_seconds)
    return _refine(ev, x, collocation=collocation, grid=grid, budget=budget, samples=samples,
                   forward=forward, starts=others, report=report, keep=keep, collocated=n)
