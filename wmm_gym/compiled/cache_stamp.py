"""numba's cache, cleared when any kernel module of this package changes.

numba keys a cached kernel on its own source file alone: a kernel that inlines or calls a
function of another module keeps its old machine code when only that other module changes (an
upgrade installed in place, an edited kernel), and would return the old results. So the
package's sources are hashed together, and when that hash differs from the one recorded beside
the cache (``__pycache__/kernel-sources.sha256``), the cached kernels of this package are
deleted before any is loaded: the next use compiles them again. Generated modules
(:mod:`wmm_gym.compiled.codegen`) need nothing of the kind: they import only numba and numpy,
and their names are hashes of their text.

Only the cache beside the sources (numba's default) is checked; a ``NUMBA_CACHE_DIR`` set by the
user is the user's to clear.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from filelock import FileLock

from wmm_gym.files import atomic_write

_HERE = Path(__file__).resolve().parent
_STAMP = "kernel-sources.sha256"


def sources_digest(folder: Path = _HERE) -> str:
    """sha256 over the names and bytes of the package's ``*.py`` files, in name order."""
    h = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _stamped(stamp: Path) -> str:
    try:
        return stamp.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return ""


def ensure_fresh(folder: Path = _HERE) -> bool:
    """Delete numba's cached kernels of ``folder`` (``__pycache__/*.nbi``, ``*.nbc``) unless
    they were compiled from the sources there now; returns whether it deleted any. A folder
    that cannot be written (a read-only install) is left as it is."""
    cache = folder / "__pycache__"
    stamp = cache / _STAMP
    digest = sources_digest(folder)
    if _stamped(stamp) == digest:
        return False
    try:
        cache.mkdir(exist_ok=True)
        # processes starting together (test workers) clear once, not while another compiles
        with FileLock(str(cache / (_STAMP + ".lock")), timeout=600):
            if _stamped(stamp) == digest:
                return False
            stale = [*cache.glob("*.nbi"), *cache.glob("*.nbc")]
            for path in stale:
                path.unlink(missing_ok=True)
            atomic_write(stamp, digest.encode("ascii"))
            return bool(stale)
    except OSError:
        return False
