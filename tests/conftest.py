"""Shared fixtures and settings of the test suite.

Fixtures (session-scoped: built once per process, so once per worker under ``-n 2``):

- ``evaluator(problem_id)``: the shared :class:`wmm_gym.Evaluator` of a shipped problem. An
  evaluator is not changed by evaluating, so tests may share one; a test that monkeypatches an
  evaluator or its problem builds its own.
- ``shipped_problems``: every problem id that ships with the package.
- ``p1_solution``: the folder of one real ``wmm-rpa solve p1`` run (cmaes, 60 evaluations,
  seed 1, with its figures), shared by the command-line tests; tests copy what they change.

Hypothesis: the ``wmm`` profile (loaded here, before any test module is imported, so every
``@settings`` inherits it) has no per-example deadline, since a loaded CI machine would
otherwise fail examples on time alone; the example counts are set per test. Select another
profile with ``HYPOTHESIS_PROFILE=default``.

Markers: long runs carry ``@pytest.mark.slow`` and are left out of the default
``python -m pytest -q`` (``addopts`` in pyproject.toml); run them with ``-m slow``, or
everything with ``-m ''``. Run in parallel with ``python -m pytest -q -n 2`` (pytest-xdist).
"""

from __future__ import annotations

import functools
import os

import pytest
from hypothesis import settings

import wmm_gym

settings.register_profile("wmm", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "wmm"))


@functools.cache
def shared_evaluator(problem: str) -> wmm_gym.Evaluator:
    """The process-wide Evaluator of the shipped problem ``problem`` (built on first use)."""
    return wmm_gym.Evaluator(problem)


@pytest.fixture(scope="session")
def evaluator():
    """``evaluator(problem_id)``: the shared Evaluator of a shipped problem."""
    return shared_evaluator


@pytest.fixture(scope="session")
def shipped_problems() -> tuple[str, ...]:
    return tuple(wmm_gym.available_problems())


@pytest.fixture(scope="session")
def p1_solution(tmp_path_factory):
    """Folder of a real solved run of p1: ``solution.json`` and the four figures."""
    from experiments import cli

    out = tmp_path_factory.mktemp("solve") / "p1-run"
    # re-timed, not collocated: the outputs are the same kinds, in a fraction of the time
    code = cli.main(["solve", "p1", "--budget", "60", "--seed", "1", "--no-collocation",
                     "--out", str(out)])
    assert code == 0
    return out
