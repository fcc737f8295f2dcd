"""Benchmark tables for docs/benchmarks.md, each headed by its command, date, commit, machine.

Every benchmark script prints its table and, with ``--markdown FILE``, puts it into FILE under a
section of its own (keyed by the script's name), replacing that script's previous section and
keeping every other one, so the file always describes the software as the last run of each
script measured it. Writes are atomic: an interrupted run leaves the previous file whole.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

from wmm_gym.files import atomic_write

DEFAULT_FILE = Path("docs/benchmarks.md")
_TITLE = "# Benchmarks\n\nWritten by the benchmark scripts under `experiments/` (`--markdown`).\n"
_SECTION = re.compile(r"^<!-- bench:([A-Za-z0-9_.-]+) -->$", re.M)


def cpu_model() -> str:
    """The processor's model name (Linux's /proc/cpuinfo, else the platform's word)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def commit() -> str:
    """The checkout's commit (short hash, ``+dirty`` with uncommitted changes), or ``unknown``."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=here,
                             capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def header(command: str | None = None) -> str:
    """The lines that head a table: command, date (UTC), commit, machine."""
    if command is None:
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        module = spec.name if spec is not None else Path(sys.argv[0]).stem
        command = f"python -m {module} " + " ".join(sys.argv[1:])
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    machine = f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    return (f"- command: `{command.strip()}`\n- date: {now}\n- commit: `{commit()}`\n"
            f"- machine: {machine}\n")


def write_section(key: str, title: str, body: str, path: str | Path = DEFAULT_FILE,
                  command: str | None = None) -> Path:
    """Put ``body`` (markdown) into ``path`` as the section ``key``, headed by ``title`` and
    :func:`header`; the file's other sections are kept. Returns the path written."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", key):
        raise ValueError(f"section key must be letters, digits, '.', '_' or '-', got {key!r}")
    path = Path(path)
    old = path.read_text(encoding="utf-8") if path.is_file() else _TITLE
    sections = _split(old)
    sections[key] = f"<!-- bench:{key} -->\n## {title}\n\n{header(command)}\n{body.strip()}\n"
    text = _TITLE + "".join("\n" + s for _, s in sorted(sections.items()))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, text.encode("utf-8"))  # a link at the target is replaced, not followed
    return path


def _split(text: str) -> dict[str, str]:
    marks = list(_SECTION.finditer(text))
    out = {}
    for i, m in enumerate(marks):
        end = marks[i + 1].start() if i + 1 < len(marks) else len(text)
        out[m.group(1)] = text[m.start():end].strip() + "\n"
    return out


def add_argument(parser) -> None:
    """The ``--markdown [FILE]`` option every benchmark script takes."""
    parser.add_argument(
        "--markdown", nargs="?", const=str(DEFAULT_FILE), default=None, metavar="FILE",
        help=f"also write the table into FILE's section of this script (default {DEFAULT_FILE})",
    )
