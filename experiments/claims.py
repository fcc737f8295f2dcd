"""Claims on the runs of a sweep folder, so that concurrent sweeps share the work.

Two sweeps started on one folder (on one machine, or on several machines of a Dask cluster
sharing it) would otherwise each run every run of the grid. Before a sweep starts a run it
claims it: it takes an exclusive, non-blocking lock on ``DIR/claims/<hash>.lock``
(``filelock``; an OS file lock, ``flock``), holds it while the run goes on and, after the run's
row is in ``runs.jsonl``, writes ``<hash>.done`` and releases the lock. A sweep that cannot take
a claim leaves the run to the sweep holding it; one that takes a claim whose ``.done`` marker
exists (the run finished after this sweep read ``runs.jsonl``) skips it.

Markers are written atomically (:func:`wmm_gym.files.atomic_write`): a link planted in
``claims/`` is replaced, never written through.

A claim cannot go stale: the operating system releases the lock of a process that dies (killed,
crashed, its machine rebooted), so the next sweep takes the run over. ``<hash>.owner`` records
who holds a claim (host, process id, start time), for the messages only.

``runs.jsonl`` itself is guarded by ``DIR/runs.jsonl.lock``: appending a row and reading the
file with repair (which rewrites it) hold that lock, so a repair by one sweep never loses a row
another sweep appends meanwhile.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from filelock import FileLock, Timeout

from wmm_gym.files import atomic_write

CLAIMS_DIR = "claims"
"""Folder of the claim files inside a sweep folder."""

FILE_LOCK_TIMEOUT = 60.0
"""Seconds to wait for the lock of ``runs.jsonl`` (held for one append or one repair)."""


def claim_name(key: str) -> str:
    """The file stem of the claim on the run of identity ``key`` (``RunSpec.key()``)."""
    return hashlib.sha256(key.encode()).hexdigest()[:32]


@contextlib.contextmanager
def file_lock(path: Path | str) -> Iterator[None]:
    """Hold the lock of ``path`` (``<path>.lock``) while the body runs: appends and repairs
    of ``runs.jsonl`` happen under it."""
    with FileLock(f"{path}.lock", timeout=FILE_LOCK_TIMEOUT):
        yield


class Claim:
    """A held claim on one run; :meth:`finish` after its row is written, :meth:`release` if
    the run failed (then another sweep may try it again)."""

    def __init__(self, folder: Path, stem: str, lock: FileLock) -> None:
        self._folder, self._stem, self._lock = folder, stem, lock

    def finish(self) -> None:
        """Mark the run done (``<hash>.done``), then release the claim."""
        atomic_write(self._folder / f"{self._stem}.done", b"")
        self.release()

    def release(self) -> None:
        """Give the claim up (idempotent)."""
        (self._folder / f"{self._stem}.owner").unlink(missing_ok=True)
        self._lock.release(force=True)


class Claims:
    """The claims of the sweep folder ``out_dir`` (their folder is created)."""

    def __init__(self, out_dir: Path | str) -> None:
        self.folder = Path(out_dir) / CLAIMS_DIR
        self.folder.mkdir(parents=True, exist_ok=True)

    def take(self, key: str) -> Claim | None:
        """Claim the run ``key``: the :class:`Claim`, or None when another live sweep holds it.

        A claim on a run whose ``.done`` marker exists is taken too; the caller checks
        :meth:`done` and skips the run (see the module docstring).
        """
        stem = claim_name(key)
        lock = FileLock(self.folder / f"{stem}.lock", timeout=0)
        try:
            lock.acquire(timeout=0)
        except Timeout:
            return None
        owner = f"{socket.gethostname()} {os.getpid()} {time.time():.0f}\n"
        atomic_write(self.folder / f"{stem}.owner", owner.encode())
        return Claim(self.folder, stem, lock)

    def done(self, key: str) -> bool:
        """Whether a sweep marked the run ``key`` done (its row was appended)."""
        return (self.folder / f"{claim_name(key)}.done").exists()

    def forget(self, key: str) -> None:
        """Remove the ``.done`` marker of ``key`` (its row is no longer in ``runs.jsonl``)."""
        (self.folder / f"{claim_name(key)}.done").unlink(missing_ok=True)

    def owner(self, key: str) -> str:
        """``"host pid"`` of the sweep holding the claim on ``key``, ``""`` if unknown."""
        try:
            return " ".join((self.folder / f"{claim_name(key)}.owner").read_text().split()[:2])
        except OSError:
            return ""
