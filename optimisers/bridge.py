"""A search that drives its own loop (SB3's ``learn()``, scipy's ``differential_evolution``) in
ask/tell form: it runs in a worker thread and hands every batch over to the asking side.

Exactly one side runs at a time: the worker posts a batch of points and waits for its costs;
the main side waits for the next batch. So a run is as deterministic as the search it wraps.
Optionally each side's global random state is saved when it hands over and restored when it
resumes (SB3 draws from the global numpy and torch states).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

import numpy as np


class Stopped(Exception):
    """Raised on the worker side by :meth:`Bridge.exchange` when the run is over."""


_STOP = object()


class Bridge:
    """The hand-over between an optimiser (main side) and a callee-driven search (worker).

    Parameters
    ----------
    name : str
        Names the worker thread and the search in error messages.
    get_state, set_state : callables, optional
        Save and restore the global random state of a side at each switch.
    """

    def __init__(
        self,
        name: str,
        get_state: Callable[[], Any] | None = None,
        set_state: Callable[[Any], None] | None = None,
    ) -> None:
        self.name = name
        self._get_state = get_state
        self._set_state = set_state
        self._to_main: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._to_worker: queue.Queue[Any] = queue.Queue()
        self._main_state: Any = None
        self._worker_state: Any = None
        self.thread: threading.Thread | None = None

    def _save(self) -> Any:
        return None if self._get_state is None else self._get_state()

    def _restore(self, state: Any) -> None:
        if self._set_state is not None:
            self._set_state(state)

    # -- worker side ---------------------------------------------------------------------------
    def exchange(self, points: np.ndarray) -> np.ndarray:
        """Hand ``points`` (N, d) to the main side; return their costs (N,)."""
        self._worker_state = self._save()
        self._to_main.put(("points", np.array(points, dtype=float)))
        message = self._to_worker.get()
        if message is _STOP:
            raise Stopped
        self._restore(self._worker_state)
        return np.asarray(message)

    def _run(self, search: Callable[[Bridge], None]) -> None:
        try:
            search(self)
        except Stopped:
            return
        except BaseException as exc:  # handed to the main side, re-raised there
            self._to_main.put(("error", exc))
            return
        self._to_main.put(("done", None))

    # -- main side -----------------------------------------------------------------------------
    def _receive(self) -> np.ndarray:
        kind, payload = self._to_main.get()
        self._restore(self._main_state)
        if kind == "error":
            raise RuntimeError(f"the {self.name} thread failed: {payload!r}") from payload
        if kind == "done":
            raise RuntimeError(f"{self.name} returned before the budget was spent")
        return np.asarray(payload)

    def start(self, search: Callable[[Bridge], None]) -> np.ndarray:
        """Start the worker running ``search(bridge)``; return its first batch of points.

        ``search`` must not hold a reference to the optimiser, so that the optimiser can be
        garbage-collected (and its finaliser stop the worker)."""
        self._main_state = self._save()
        self.thread = threading.Thread(
            target=self._run, args=(search,), daemon=True, name=self.name
        )
        self.thread.start()
        return self._receive()

    def reply(self, costs: np.ndarray) -> np.ndarray:
        """Give the worker the costs of its batch; return its next batch of points."""
        self._main_state = self._save()
        self._to_worker.put(np.array(costs, dtype=float))
        return self._receive()

    def stop(self) -> None:
        """End the worker (its search unwinds from :meth:`exchange`) and wait for it."""
        if self.thread is not None and self.thread.is_alive():
            self._to_worker.put(_STOP)
            self.thread.join(timeout=60.0)
