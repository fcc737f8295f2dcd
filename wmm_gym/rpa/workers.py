"""Certified evaluation of multi-task batches split between worker processes.

A vector environment over a task family spends its step evaluating and certifying one batch of
candidates of many tasks (:func:`wmm_gym.rpa.multitask.certified_batch`). :class:`Workers`
splits the rows into contiguous chunks, one per process, and merges the results: the same
numbers as one call in this process (the tests check it), on as many cores as there are
workers. An evaluator travels to a worker the first time it is used there (about 0.1 MB
pickled, 5 ms, against 50 ms to build one) and is kept (up to ``CACHE`` of them, then every
cache starts afresh).
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from wmm_gym.rpa.evaluator import Evaluation, Evaluator
from wmm_gym.rpa.multitask import certified_batch, merge_evaluations

CACHE = 4096  # evaluators a worker keeps


def _serve(conn: Connection) -> None:
    """A worker's loop: ``(clear, new, keys, X)`` in, ``("ok", evaluation)`` or
    ``("error", kind, message, traceback)`` out; ``None`` stops it."""
    evaluators: dict[int, Evaluator] = {}
    while True:
        try:
            msg = conn.recv()
        except (EOFError, KeyboardInterrupt):
            return
        if msg is None:
            return
        if msg == "ping":
            conn.send(("ok", None))
            continue
        if msg[0] == "hold":  # evaluators sent ahead of their batches
            evaluators.update(msg[1])
            conn.send(("ok", None))
            continue
        clear, new, keys, X = msg
        try:
            if clear:
                evaluators.clear()
            evaluators.update(new)
            distinct: dict[int, int] = {}
            index = np.array([distinct.setdefault(k, len(distinct)) for k in keys])
            reply: tuple[Any, ...] = (
                "ok", certified_batch([evaluators[k] for k in distinct], index, X))
        except Exception as e:  # noqa: BLE001 - sent back and raised in the caller
            reply = ("error", type(e).__name__, str(e), traceback.format_exc())
        conn.send(reply)


def certified_here(X: np.ndarray, evaluators: Sequence[Evaluator]) -> Evaluation:
    """:func:`certified_batch` of row i by ``evaluators[i]``, the distinct evaluators found."""
    distinct: dict[int, int] = {}
    index = np.array([distinct.setdefault(id(e), len(distinct)) for e in evaluators])
    unique = list({id(e): e for e in evaluators}.values())
    return certified_batch(unique, index, X)


class Workers:
    """``n`` worker processes certifying multi-task batches.

    ``certified(X, evaluators)`` evaluates and certifies row i of ``X`` (B, d) by
    ``evaluators[i]``, exactly as :func:`~wmm_gym.rpa.multitask.certified_batch` in this
    process would. With ``here`` the batch is cut into ``n + 1`` parts, the first evaluated in
    this process while the workers evaluate theirs (this process would otherwise wait): n + 1
    cores. ``close()`` stops the workers (also at exit: they are daemons).
    """

    def __init__(self, n: int, here: bool = False) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"workers must be an integer >= 1, got {n!r}")
        self.here = bool(here)
        # fork where there is one: no re-import of the caller's script (spawn would need its
        # ``if __name__ == "__main__"`` guard) and the workers start in milliseconds
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx: Any = mp.get_context(method)  # typeshed gives no Process on the base context
        self._conns: list[Connection] | None = []
        self._procs: list[Any] = []
        for _ in range(int(n)):
            mine, there = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(there,), daemon=True)
            proc.start()
            there.close()
            self._live().append(mine)
            self._procs.append(proc)
        # per worker, the evaluators it holds, kept alive here so that their ids stay unique
        self._known: list[dict[int, Evaluator]] = [{} for _ in range(int(n))]
        for w in range(len(self._live())):  # each answers before the first batch is sent
            self._post(w, "ping")
            self._receive(w)

    def __len__(self) -> int:
        return len(self._live())

    def certified(self, X: np.ndarray, evaluators: Sequence[Evaluator]) -> Evaluation:
        if self._conns is None:
            raise RuntimeError("the evaluation workers are closed")
        B = len(X)
        if len(evaluators) != B:
            raise ValueError(f"{len(evaluators)} evaluators for {B} candidates")
        h = int(self.here)
        n = min(len(self._conns) + h, B)  # parts: this process's first (with ``here``)
        cuts = np.linspace(0, B, n + 1).astype(int)
        for w in range(n - h):
            a, b = cuts[w + h], cuts[w + h + 1]
            self._send(w, X[a:b], evaluators[a:b])
        parts, error = [], None
        if h:
            try:
                parts.append((certified_here(X[: cuts[1]], evaluators[: cuts[1]]),
                              np.arange(cuts[1])))
            except Exception as e:  # noqa: BLE001 - raised once the workers' replies are read
                error = e
        replies = [self._receive(w) for w in range(n - h)]  # every reply read: pipes in step
        if error is not None:
            raise error
        for w, reply in enumerate(replies):
            if reply[0] != "ok":
                _, kind, message, trace = reply
                raise RuntimeError(f"evaluation worker {w}: {kind}: {message}\n{trace}")
        parts += [(reply[1], np.arange(cuts[w + h], cuts[w + h + 1]))
                  for w, reply in enumerate(replies)]
        return merge_evaluations(parts, B)

    def hold(self, evaluators: Sequence[Evaluator]) -> None:
        """Send ``evaluators`` to every worker ahead of their batches (e.g. a task pool, once it
        is built): a batch then carries only its candidates. At most ``CACHE`` are kept."""
        if self._conns is None:
            raise RuntimeError("the evaluation workers are closed")
        for w, known in enumerate(self._known):
            new = {}
            for e in evaluators:
                if id(e) not in known and len(known) < CACHE:
                    known[id(e)] = new[id(e)] = e
            self._post(w, ("hold", new))
        for w in range(len(self._conns)):
            reply = self._receive(w)
            if reply[0] != "ok":
                raise RuntimeError(f"evaluation worker {w}: {reply[1]}: {reply[2]}")

    def _send(self, w: int, X: np.ndarray, evaluators: Sequence[Evaluator]) -> None:
        known = self._known[w]
        clear = len(known) + len(evaluators) > CACHE
        if clear:
            known.clear()
        keys, new = [], {}
        for e in evaluators:
            k = id(e)
            if k not in known:
                known[k] = new[k] = e
            keys.append(k)
        self._post(w, (clear, new, keys, np.ascontiguousarray(X)))

    def _post(self, w: int, msg: Any) -> None:
        try:
            self._live()[w].send(msg)
        except (BrokenPipeError, OSError):
            self.close()
            raise RuntimeError(f"evaluation worker {w} stopped unexpectedly") from None

    def _receive(self, w: int) -> tuple[Any, ...]:
        try:
            reply: tuple[Any, ...] = self._live()[w].recv()
            return reply
        except (EOFError, OSError):
            self.close()
            raise RuntimeError(f"evaluation worker {w} stopped unexpectedly") from None

    def _live(self) -> list[Connection]:
        if self._conns is None:
            raise RuntimeError("the evaluation workers are closed")
        return self._conns

    def close(self) -> None:
        if self._conns is None:
            return
        for conn in self._conns:
            try:
                conn.send(None)
                conn.close()
            except (OSError, BrokenPipeError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self._conns = None
        self._procs = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit
            pass
