"""Writing output files safely: atomically, never through a link planted in the output folder.

An output folder may hold anything by the time a run ends: a symbolic link named like one of
the files about to be written (pointing at a file of someone else's), a file of an earlier
run, or a disk with no room left. Every file the package writes therefore goes through this
module:

- :func:`atomic_write` / :func:`atomic_save`: the data go to a fresh temporary file in the
  target's folder (``mkstemp``: a new name, created exclusively, so no planted link is
  followed), which is flushed, fsynced and renamed over the target. ``rename`` replaces a link
  at the target by the file instead of writing through it, and an interruption or a full disk
  leaves the old file or the new one, never half a file.
- :func:`staged`: a private folder inside the output folder to draw into with any library
  (matplotlib follows links when it opens a path); on success each file drawn is moved over
  its name in the output folder, on failure none is.

A full disk or a file-size limit shows as ``OSError`` (``ENOSPC``, ``EFBIG``, ``EDQUOT``);
:func:`is_disk_full` recognises it. Processes that write should ignore ``SIGXFSZ``
(:func:`ignore_file_size_signal`), or a file-size limit kills them instead of failing the
write.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

DISK_FULL_ERRNOS = frozenset(
    e for e in (errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", None)) if e is not None
)
"""``errno`` values of a write refused for want of room: no space, a file-size limit, a quota."""


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is a write refused for want of room (:data:`DISK_FULL_ERRNOS`)."""
    return isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS


def ignore_file_size_signal() -> None:
    """Ignore ``SIGXFSZ`` (where it exists), so that a write past ``RLIMIT_FSIZE`` fails with
    ``EFBIG`` (an error the program reports) instead of killing the process."""
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (where folders can be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_save(path: Path | str, write: Callable[[Path], object]) -> Path:
    """Create ``path`` by ``write(tmp)``, which writes the whole file at the path ``tmp`` (a
    fresh temporary file beside ``path``); then fsync it and rename it over ``path``.

    A link at ``path`` is replaced, never written through; when ``write`` fails (a full disk,
    Ctrl-C) the temporary file is removed and ``path`` is left as it was. The temporary name
    ends in ``.tmp``: a writer that infers the format from the name must be told it
    (``fig.savefig(tmp, format="png")``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name[:60]}.", suffix=".tmp", dir=path.parent)
    tmp = Path(name)
    try:
        os.close(fd)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a result file is for sharing
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)
    return path


def atomic_write(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_save`)."""

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    return atomic_save(path, write)


def move_into(source: Path, folder: Path) -> Path:
    """Move the file ``source`` over ``folder / source.name`` (a rename: a link there is
    replaced, not followed; a folder there is an error)."""
    target = Path(folder) / source.name
    if target.is_dir() and not target.is_symlink():
        raise IsADirectoryError(errno.EISDIR, "a folder is in the way of an output file",
                                str(target))
    os.replace(source, target)
    return target


@contextlib.contextmanager
def staged(folder: Path | str) -> Iterator[Path]:
    """A private, empty folder inside ``folder`` to write files into; when the body ends
    normally, each regular file written there is moved over its name in ``folder``
    (:func:`move_into`); whatever the body ends with, the private folder is removed.

    Use it for files written by a library that opens paths itself (``savefig``): no link
    planted in ``folder`` is followed, and a failed drawing leaves ``folder`` unchanged.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    private = Path(tempfile.mkdtemp(prefix=".wmm-rpa-staging.", dir=folder))
    try:
        yield private
        for item in sorted(private.iterdir()):
            if item.is_file() and not item.is_symlink():
                move_into(item, folder)
        _fsync_folder(folder)
    finally:
        shutil.rmtree(private, ignore_errors=True)
