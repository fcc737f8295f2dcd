"""Shared fixtures of the test suite.

Building an evaluator (corridor, initial guess, decimation) takes up to a second for the larger
problems, so tests share one per problem and process: ``evaluator("p2")`` (session-scoped cache;
evaluators are immutable after construction, so sharing is safe). ``shipped_problems`` lists
every problem id that ships with the package.

Run the suite in parallel with ``python -m pytest -q -n 2`` (pytest-xdist); slow runs carry the
``slow`` marker and run only with ``-m slow``.
"""

from __future__ import annotations

import functools

import pytest

import wmm_gym


@functools.lru_cache(maxsize=None)
def _evaluator(problem: str):
    return wmm_gym.Evaluator(problem)


@pytest.fixture(scope="session")
def evaluator():
    """``evaluator(problem_id)``: the shared Evaluator of a shipped problem."""
    return _evaluator


@pytest.fixture(scope="session")
def shipped_problems() -> tuple[str, ...]:
    return tuple(wmm_gym.available_problems())
