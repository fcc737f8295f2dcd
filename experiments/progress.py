"""Progress of long jobs (sweeps, the reproduction): a bar on a terminal, a line per finished
run otherwise (a log file, CI), both with the overall count, the elapsed time and an estimate
of the time left; a line per step of a refinement (:func:`step_printer`); and a search's line
now and then off a terminal (:func:`search_printer`)."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class Progress:
    """Report ``total`` runs finishing one by one.

    Parameters
    ----------
    total : number of runs.
    enabled : False prints nothing.
    stream : where to write (default stderr); a terminal gets a tqdm bar, anything else one
        line per finished run: ``[k/n] label: score (elapsed 12 s, about 30 s left)``.
    """

    def __init__(self, total: int, *, enabled: bool = True, stream: TextIO | None = None):
        self.total = int(total)
        self.count = 0
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(enabled) and self.total > 0
        self.start = time.perf_counter()
        self._bar: Any = None
        if self.enabled and _is_terminal(self.stream):
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, unit="run", file=self.stream, leave=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._bar is not None:
            self._bar.close()

    def done(self, label: str, score: str) -> None:
        """One run finished with ``score`` (e.g. ``"J=3.153"`` or ``"infeasible"``)."""
        self.count += 1
        if self._bar is not None:
            self._bar.set_postfix_str(f"{label}: {score}", refresh=False)
            self._bar.update(1)
        elif self.enabled:
            self._line(f"{label}: {score}")

    def failed(self, label: str, error: str) -> None:
        """One run failed with ``error``."""
        self.count += 1
        if self._bar is not None:
            self._bar.write(f"run {label} failed: {error}")
            self._bar.update(1)
        elif self.enabled:
            self._line(f"{label} failed: {error}")

    def _line(self, text: str) -> None:
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.count * (self.total - self.count)
        tail = f"about {left:.0f} s left" if self.count < self.total else "done"
        print(
            f"[{self.count}/{self.total}] {text} (elapsed {elapsed:.0f} s, {tail})",
            file=self.stream,
            flush=True,
        )


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def step_printer(prefix: str, stream: TextIO | None = None):
    """A ``report(text)`` for :func:`optimisers.refine`: one flushed line per step,
    ``prefix: text``, on a terminal and in a pipe alike (default stream: stderr)."""

    def report(text: str) -> None:
        print(f"{prefix}: {text}", file=sys.stderr if stream is None else stream, flush=True)

    return report


PIPED_EVERY = 5.0
"""Seconds between the search's progress lines when stderr is not a terminal (a log file, a
pipe, CI), where no bar is drawn. Only what is printed depends on the clock, never a result."""


def search_printer(prefix: str, total: int, stream: TextIO | None = None):
    """A ``say(evaluations, summary)`` for a search: where ``stream`` (default stderr) is not a
    terminal, a flushed line ``prefix: k/total evaluations, summary (elapsed s)`` at most every
    :data:`PIPED_EVERY` seconds; on a terminal nothing (the bar shows it)."""
    out = sys.stderr if stream is None else stream
    start = last = time.perf_counter()
    piped = not _is_terminal(out)

    def say(evaluations: int, summary: str) -> None:
        nonlocal last
        now = time.perf_counter()
        if piped and now - last >= PIPED_EVERY:
            last = now
            print(f"{prefix}: {evaluations}/{total} evaluations, {summary} "
                  f"(elapsed {now - start:.0f} s)", file=out, flush=True)  # fmt: skip

    return say

