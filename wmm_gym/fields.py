"""Reading TOML data files with precise error messages, within resource limits.

Every robot and problem file goes through :func:`read_toml` and :class:`Fields`: each accessor
names the file, the dotted field, the offending value and what was expected, and
:meth:`Fields.done` rejects keys nobody asked for (typos). The rest of the package never sees
raw TOML.

A file is untrusted input. Before the TOML parser sees it, :func:`read_toml` refuses a file
larger than :data:`MAX_FILE_BYTES`, text that is not UTF-8, and (by a scan of the raw text that
skips strings and comments) arrays or inline tables nested deeper than :data:`MAX_NESTING` and
keys of more than :data:`MAX_KEY_PARTS` dotted parts: the parser recurses on nesting and grows
quadratically with the parts of a dotted key. Arrays read through :class:`Fields` hold at most
:data:`MAX_ARRAY` entries. Strings from a file are echoed with ``repr`` (control characters
escaped) and long values shortened, so no message carries raw terminal codes or megabytes.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import tomllib

MAX_FILE_BYTES = 1 << 20
"""Largest robot or problem file accepted (bytes): 1 MiB."""
MAX_NESTING = 32
"""Deepest nesting of arrays and inline tables accepted in a file."""
MAX_KEY_PARTS = 32
"""Most parts of one dotted key (``a.b.c`` has 3) or table header accepted in a file."""
MAX_ARRAY = 10_000
"""Most entries of an array read by :meth:`Fields.vector` or :meth:`Fields.matrix`."""
MAX_STRING = 1000
"""Longest string read by :meth:`Fields.string` (characters)."""
_SHOWN_CHARS = 200  # longest repr of a value in a message


class FileFormatError(ValueError):
    """A robot or problem file is malformed. The message names file, field, value, expectation."""


def shown(value: Any) -> str:
    """``repr(value)`` for a message: control characters escaped, at most 200 characters."""
    text = repr(value)
    if len(text) > _SHOWN_CHARS:
        text = text[: _SHOWN_CHARS - 30] + f"... ({len(text)} characters)"
    return text


def shown_path(path: Path | str) -> str:
    """A file name for a message: as is when printable, else its ``repr``."""
    text = str(path)
    return text if text.isprintable() else repr(text)


_TOKENS = re.compile(
    r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\''
    r"|#[^\n]*|[\[\]{}=,.\n]|[^\[\]{}=,.\n\"'#]+|.",
    re.S,
)


class _Structure:
    """State of the scan of :func:`_check_structure`: open arrays and inline tables, whether a
    key is being read, the depth of an open table header and the current key's parts."""

    def __init__(self, path: Path | str):
        self.path = path
        self.stack: list[str] = []
        self.key, self.header, self.parts, self.line = True, 0, 1, 1

    def fail(self, what: str, limit: int) -> FileFormatError:
        return FileFormatError(
            f"{shown_path(self.path)}: line {self.line}: {what} {limit}; expected at most {limit}"
        )

    def open(self, tok: str) -> None:
        if tok == "[" and not self.stack and self.key:
            self.header += 1  # a table header [a.b] or [[a.b]]
            return
        self.stack.append(tok)
        self.key, self.parts = tok == "{", 1
        if len(self.stack) > MAX_NESTING:
            raise self.fail("arrays or inline tables nested deeper than", MAX_NESTING)

    def close(self) -> None:
        if self.header:
            self.header -= 1
            self.parts = 1
        elif self.stack:
            self.stack.pop()
            self.key = False

    def step(self, tok: str) -> None:
        if tok in ("[", "{"):
            self.open(tok)
        elif tok in ("]", "}"):
            self.close()
        elif tok == "\n":
            self.line += 1
            if not self.stack and not self.header:
                self.key, self.parts = True, 1
        elif tok == "=":
            self.key, self.parts = False, 1
        elif tok == ",":
            if self.stack and self.stack[-1] == "{":
                self.key, self.parts = True, 1
        elif tok == "." and (self.key or self.header):
            self.parts += 1
            if self.parts > MAX_KEY_PARTS:
                raise self.fail("a dotted key or table header of more parts than", MAX_KEY_PARTS)
        else:
            self.line += tok.count("\n")  # multi-line strings


def _check_structure(text: str, path: Path | str) -> None:
    """Refuse nesting deeper than MAX_NESTING and keys longer than MAX_KEY_PARTS parts.

    A linear scan of the raw text: strings and comments are skipped; ``[`` and ``{`` in a value
    open a level; ``.`` in a key (at the start of a line, in a table header, or after ``{`` or
    ``,`` in an inline table) starts a new key part. Malformed text is left to the parser.
    """
    scan = _Structure(path)
    for m in _TOKENS.finditer(text):
        scan.step(m.group())


def open_regular(path: Path | str, kind: str = "file") -> BinaryIO:
    """``path`` opened for binary reading, only if it is a regular file.

    The file is opened without blocking (``O_NONBLOCK``: a FIFO opens at once) and checked
    on the open descriptor (``fstat``, so without a race with a swap of the name): a folder,
    FIFO, device or socket is refused before anything is read. ``kind`` names the file in
    messages ("problem file", "runs file").

    Raises
    ------
    FileFormatError : not a regular file, or it cannot be opened.
    FileNotFoundError : the file does not exist.
    """
    name = shown_path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileNotFoundError(f"{kind} {name} does not exist") from None
    except IsADirectoryError:
        raise FileFormatError(f"{name}: is a directory; expected a {kind}") from None
    except OSError as exc:
        raise FileFormatError(f"{name}: cannot be read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise FileFormatError(f"{name}: is a directory; expected a {kind}")
        if not stat.S_ISREG(mode):
            what = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
            raise FileFormatError(f"{name}: is {what}, not a regular file; expected a {kind}")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: Path | str, limit: int, kind: str = "file") -> bytes:
    """The bytes of the regular file ``path`` (:func:`open_regular`), at most ``limit``.

    Raises ``FileFormatError`` (not a regular file, larger than ``limit`` bytes, unreadable)
    or ``FileNotFoundError``.
    """
    with open_regular(path, kind) as fh:
        try:
            raw = fh.read(limit + 1)
        except OSError as exc:
            raise FileFormatError(
                f"{shown_path(path)}: cannot be read: {exc.strerror or exc}"
            ) from None
    if len(raw) > limit:
        raise FileFormatError(
            f"{shown_path(path)}: larger than {limit} bytes; expected a smaller {kind}"
        )
    return raw


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file within the limits above (only a regular file: :func:`read_regular`).

    Raises
    ------
    FileFormatError : not a regular file, too large, not UTF-8, too deeply nested, or not
        valid TOML; the message names the file (and the line or the limit).
    FileNotFoundError : the file does not exist.
    """
    name = shown_path(path)
    raw = read_regular(path, MAX_FILE_BYTES, "TOML file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise FileFormatError(
            f"{name}: line {line}: byte {raw[exc.start]:#04x} is not UTF-8; expected UTF-8 text"
        ) from None
    _check_structure(text, name)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(f"{name}: not valid TOML: {exc}") from None
    except RecursionError:  # the scan above should make this unreachable
        raise FileFormatError(f"{name}: nested too deeply for the TOML parser") from None


MAX_INT_DIGITS = 19
"""Most digits of an integer in a JSON file (a 64-bit integer has at most 19): longer ones are
refused before Python converts them (quadratic in the digits, and beyond float's range)."""


MAX_JSON_CONTAINERS = 1_000_000
"""Most arrays and objects in one JSON document (counted as ``[`` and ``{`` bytes before
parsing): each costs Python about 60 bytes, so a small file of ``[[],[],...`` cannot take
gigabytes."""


class _JSONNumberError(ValueError):
    pass


def _json_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _JSONNumberError(
            f"an integer of {len(text.lstrip('-'))} digits ({shown(text)}); expected at most "
            f"{MAX_INT_DIGITS} digits"
        )
    return int(text)


def _json_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _JSONNumberError(f"the number {shown(text)} is beyond float's range")
    return value


def _json_constant(text: str) -> float:
    raise _JSONNumberError(f"{text} is not a JSON number; expected a finite number")


def parse_json(text: str | bytes, name: str, non_finite: bool = False) -> Any:
    """Strict JSON within limits: at most :data:`MAX_JSON_CONTAINERS` arrays and objects, no
    integer of more than :data:`MAX_INT_DIGITS` digits, bytes that are UTF-8, and (unless
    ``non_finite``) no NaN, Infinity or number beyond float's range. With ``non_finite`` those
    become float ``inf`` / ``nan``, for a caller whose schema check then names the field.

    Raises ``FileFormatError`` naming ``name`` (and, for malformed JSON, the line and column).
    """
    raw = text.encode() if isinstance(text, str) else text
    if raw.count(b"[") + raw.count(b"{") > MAX_JSON_CONTAINERS:
        raise FileFormatError(
            f"{name}: more than {MAX_JSON_CONTAINERS} arrays and objects; expected a smaller "
            "JSON document"
        )
    hooks: dict[str, Any] = {"parse_int": _json_int}
    if not non_finite:
        hooks.update(parse_float=_json_float, parse_constant=_json_constant)
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        return json.loads(text, **hooks)
    except UnicodeDecodeError as exc:
        raise FileFormatError(
            f"{name}: not UTF-8 text ({exc.reason} at byte {exc.start}); expected UTF-8 JSON"
        ) from None
    except _JSONNumberError as exc:
        raise FileFormatError(f"{name}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{name}: not a valid JSON file: {exc}") from None
    except RecursionError:
        raise FileFormatError(f"{name}: nested too deeply for a JSON file") from None
    except ValueError as exc:  # Python's own limit on integer digits, and the like
        raise FileFormatError(f"{name}: not a valid JSON file: {exc}") from None


def read_json(
    path: Path | str, limit: int, kind: str = "JSON file", non_finite: bool = False
) -> Any:
    """The JSON document in the regular file ``path`` (:func:`read_regular`,
    :func:`parse_json`): at most ``limit`` bytes."""
    return parse_json(read_regular(path, limit, kind), shown_path(path), non_finite)


_MISSING = object()


def finite_number(value: Any) -> bool:
    """Whether ``value`` is an int or float (not a bool) with a finite float value: an integer
    beyond float's range (``10**400`` in a TOML file) is not one."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


class Fields:
    """A view on one TOML table that remembers which keys were read.

    Parameters
    ----------
    data : the table.
    file : the file it came from (for messages).
    prefix : the dotted path of the table inside the file ("" for the top level).
    """

    def __init__(self, data: dict[str, Any], file: Path | str, prefix: str = ""):
        if not isinstance(data, dict):
            raise FileFormatError(
                f"{shown_path(file)}: field '{prefix}' is {shown(data)}; expected a table"
            )
        self.data = data
        self.file = file
        self.prefix = prefix
        self._used: set[str] = set()

    # -- messages ---------------------------------------------------------------------------
    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, value: Any, expected: str) -> FileFormatError:
        return FileFormatError(
            f"{shown_path(self.file)}: field '{self.name(key)}' is {shown(value)}; "
            f"expected {expected}"
        )

    # -- access -----------------------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self._used.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise FileFormatError(
                    f"{shown_path(self.file)}: field '{self.name(key)}' is missing"
                )
            return default
        return self.data[key]

    def table(self, key: str, default: Any = _MISSING) -> Fields:
        value = self.raw(key, {} if default is _MISSING else default)
        if value is None:
            return None  # type: ignore[return-value]
        if default is _MISSING and key not in self.data:
            raise FileFormatError(f"{shown_path(self.file)}: table '{self.name(key)}' is missing")
        return Fields(value, self.file, self.name(key))

    def tables(self, key: str, max_len: int = MAX_ARRAY) -> list[Fields]:
        value = self.raw(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, value, "an array of tables ([[...]])")
        if len(value) > max_len:
            raise self.error(key, value, f"at most {max_len} tables (got {len(value)})")
        return [Fields(v, self.file, f"{self.name(key)}[{i}]") for i, v in enumerate(value)]

    def string(
        self,
        key: str,
        default: Any = _MISSING,
        choices: tuple[str, ...] = (),
        max_len: int = MAX_STRING,
    ) -> str:
        """A string of at most ``max_len`` printable characters (no control characters: strings
        from files end up on terminals and in figures)."""
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, value, "a string")
        if not value.isprintable():
            raise self.error(key, value, "a string of printable characters (no control characters)")
        if len(value) > max_len:
            raise self.error(key, value, f"a string of at most {max_len} characters")
        if choices and value not in choices:
            raise self.error(key, value, "one of " + ", ".join(repr(c) for c in choices))
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, value, "true or false")
        return value

    def integer(
        self, key: str, default: Any = _MISSING, lo: int | None = None, hi: int | None = None
    ) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, value, "an integer")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.error(key, value, f"an integer in [{lo}, {hi}]")
        return value

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        lo: float = -math.inf,
        hi: float = math.inf,
        lo_open: bool = False,
    ) -> float:
        value = self.raw(key, default)
        return self._check_number(key, value, value, lo, hi, lo_open)

    def _check_number(self, key, value, shown, lo, hi, lo_open) -> float:
        if not finite_number(value):
            raise self.error(key, shown, "a finite number")
        below = value <= lo if lo_open else value < lo
        if below or value > hi:
            lo_s = "(" if lo_open else "["
            raise self.error(key, shown, f"a number in {lo_s}{lo}, {hi}]")
        return float(value)

    def vector(
        self,
        key: str,
        n: int | None = None,
        default: Any = _MISSING,
        lo: float = -math.inf,
        hi: float = math.inf,
        max_len: int = MAX_ARRAY,
    ) -> np.ndarray:
        value = self.raw(key, default)
        if value is None:
            return None  # type: ignore[return-value]
        if not isinstance(value, list) or (n is not None and len(value) != n):
            raise self.error(key, value, f"an array of {n if n is not None else 'some'} numbers")
        if len(value) > max_len:
            raise self.error(key, value, f"an array of at most {max_len} numbers")
        for v in value:
            self._check_number(key, v, value, lo, hi, False)
        return np.array(value, dtype=float)

    def matrix(
        self,
        key: str,
        cols: int,
        default: Any = _MISSING,
        min_rows: int = 1,
        max_rows: int = MAX_ARRAY,
    ) -> np.ndarray:
        value = self.raw(key, default)
        if isinstance(value, list) and len(value) > max_rows:
            raise self.error(
                key, value, f"an array of at most {max_rows} rows of {cols} numbers "
                f"(got {len(value)})"
            )
        ok = (
            isinstance(value, list)
            and len(value) >= min_rows
            and all(
                isinstance(r, list)
                and len(r) == cols
                and all(finite_number(v) for v in r)
                for r in value
            )
        )
        if not ok:
            raise self.error(key, value, f"an array of at least {min_rows} rows of {cols} numbers")
        return np.array(value, dtype=float)

    def done(self) -> None:
        """Raise on keys that were never read: they are typos or unsupported fields."""
        unknown = sorted(set(self.data) - self._used)
        if unknown:
            known = ", ".join(sorted(self._used)) or "none"
            where = f"table {shown(self.prefix)}" if self.prefix else "the top level"
            listed = ", ".join(shown(self.name(k)) for k in unknown[:5])
            more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
            raise FileFormatError(
                f"{shown_path(self.file)}: unknown field(s) {listed}{more}"
                f" in {where}; known fields here: {known}"
            )


def resolve_named_file(name_or_path: str | Path, folder: Path, kind: str) -> Path:
    """A shipped file by name (``folder/NAME.toml``) or a user's file by path."""
    text = str(name_or_path)
    shipped = folder / f"{text}.toml"
    if shipped.is_file():
        return shipped
    path = Path(text).expanduser()
    if path.suffix == ".toml" or path.exists() or "/" in text:
        if path.is_dir():
            raise FileFormatError(f"{kind} file {text!r} is a directory; expected a TOML file")
        if not path.exists():
            raise FileNotFoundError(f"{kind} file {text!r} does not exist")
        if not path.is_file():
            raise FileFormatError(f"{kind} file {text!r} is not a regular file")
        return path
    available = sorted(p.stem for p in folder.glob("*.toml"))
    raise ValueError(
        f"unknown {kind} {text!r}; available: {', '.join(available)} "
        "(or give the path of a .toml file)"
    )
