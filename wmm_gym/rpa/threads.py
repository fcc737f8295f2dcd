"""Rows of one batch evaluated by several threads of this process.

Every stage of an evaluation computes each row on its own (the certification pads rows so
that a row's T does not depend on the others), so a batch cut into contiguous chunks evaluated
apart gives the same bits as the whole batch, whatever the number of chunks: the tests check
it. The threads run concurrently only where the work releases the GIL: the compiled kernels
(:mod:`wmm_gym.compiled`, ``nogil=True``) and numpy's larger array operations; the Python
around them runs one thread at a time. So threads pay off with the compiled backend.

The pool is shared by the process (one per process: a forked worker builds its own) and a
task running in one of its threads runs its own chunks serially, so nested calls never wait
on the pool they occupy.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np

__all__ = ["MAX_THREADS", "MIN_ROWS", "THREADS_VARIABLE", "check_threads", "chunks",
           "default_threads", "run"]  # fmt: skip

#: The environment variable giving the threads of evaluators built without ``threads``.
THREADS_VARIABLE = "WMM_GYM_THREADS"
#: Most threads of an evaluator.
MAX_THREADS = 64
#: Fewest rows of a chunk: a smaller batch is cut into fewer chunks (a chunk's fixed cost, the
#: Python of every stage, would outweigh what another thread saves).
MIN_ROWS = 8

T = TypeVar("T")
R = TypeVar("R")


def check_threads(threads: object, what: str = "threads") -> int:
    """``threads`` as an int in [1, MAX_THREADS] (ValueError otherwise)."""
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
        raise ValueError(f"{what} must be an integer in [1, {MAX_THREADS}], got {threads!r}")
    if not 1 <= int(threads) <= MAX_THREADS:
        raise ValueError(f"{what} must be an integer in [1, {MAX_THREADS}], got {threads!r}")
    return int(threads)


def default_threads() -> int:
    """The threads of an evaluator built without ``threads``: :data:`THREADS_VARIABLE`'s value,
    else 1."""
    value = os.environ.get(THREADS_VARIABLE, "").strip()
    if not value:
        return 1
    try:
        n = int(value)
    except ValueError:
        n = -1
    if not 1 <= n <= MAX_THREADS:
        raise ValueError(
            f"environment variable {THREADS_VARIABLE}={value!r}; expected an integer in "
            f"[1, {MAX_THREADS}] (or unset: 1)"
        )
    return n


def chunks(B: int, threads: int) -> list[slice]:
    """Contiguous slices covering rows 0 .. B - 1: ``threads`` of them, fewer when a chunk
    would hold fewer than :data:`MIN_ROWS` rows (one for a small batch), sizes differing by
    at most one."""
    n = max(1, min(int(threads), B // MIN_ROWS))
    if n == 1:  # the common case, without an array
        return [slice(0, B)]
    cuts = np.linspace(0, B, n + 1).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


_LOCAL = threading.local()  # ``inside``: this thread runs a task of the pool
_POOL: list[tuple[int, int, ThreadPoolExecutor]] = []  # (pid, size, pool)
_POOL_LOCK = threading.Lock()


def _pool(size: int) -> ThreadPoolExecutor:
    """The process's pool of at least ``size`` threads (a new one after a fork, or to grow)."""
    with _POOL_LOCK:
        pid = os.getpid()
        if _POOL and _POOL[0][0] == pid and _POOL[0][1] >= size:
            return _POOL[0][2]
        if _POOL and _POOL[0][0] == pid:
            _POOL[0][2].shutdown(wait=False)
        pool = ThreadPoolExecutor(max_workers=size, thread_name_prefix="wmm-gym",
                                  initializer=_mark)  # fmt: skip
        _POOL[:] = [(pid, size, pool)]
        return pool


def _mark() -> None:
    _LOCAL.inside = True


def run(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
    """``[fn(item) for item in items]``, the items in the process's pool of threads (all but
    the first; the first in this thread, which would otherwise wait), or one after the other
    in this thread when there is one item or this is a thread of the pool. The results in
    the items' order; the first exception raised is raised here (after every item ran)."""
    if len(items) <= 1 or getattr(_LOCAL, "inside", False):
        return [fn(item) for item in items]
    futures = [_pool(len(items) - 1).submit(fn, item) for item in items[1:]]
    first: list[R] = []
    error: BaseException | None = None
    _LOCAL.inside = True  # nested calls of this item run serially too
    try:
        first.append(fn(items[0]))
    except BaseException as e:  # noqa: BLE001 - raised once the others have finished
        error = e
    finally:
        _LOCAL.inside = False
    rest = []
    for f in futures:
        try:
            rest.append(f.result())
        except BaseException as e:  # noqa: BLE001
            error = e if error is None else error
    if error is not None:
        raise error
    return first + rest
