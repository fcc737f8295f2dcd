"""Reading TOML data files with precise error messages.

Every robot and problem file goes through :class:`Fields`: each accessor names the file,
the dotted field, the offending value and what was expected, and :meth:`Fields.done`
rejects keys nobody asked for (typos). The rest of the package never sees raw TOML.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import tomllib


class FileFormatError(ValueError):
    """A robot or problem file is malformed. The message names file, field, value, expectation."""


def read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot be read: {exc.strerror}") from None


_MISSING = object()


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
            raise FileFormatError(f"{file}: field '{prefix}' is {data!r}; expected a table")
        self.data = data
        self.file = file
        self.prefix = prefix
        self._used: set[str] = set()

    # -- messages ---------------------------------------------------------------------------
    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, value: Any, expected: str) -> FileFormatError:
        return FileFormatError(
            f"{self.file}: field '{self.name(key)}' is {value!r}; expected {expected}"
        )

    # -- access -----------------------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self._used.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise FileFormatError(f"{self.file}: field '{self.name(key)}' is missing")
            return default
        return self.data[key]

    def table(self, key: str, default: Any = _MISSING) -> Fields:
        value = self.raw(key, {} if default is _MISSING else default)
        if value is None:
            return None  # type: ignore[return-value]
        if default is _MISSING and key not in self.data:
            raise FileFormatError(f"{self.file}: table '{self.name(key)}' is missing")
        return Fields(value, self.file, self.name(key))

    def tables(self, key: str) -> list[Fields]:
        value = self.raw(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, value, "an array of tables ([[...]])")
        return [Fields(v, self.file, f"{self.name(key)}[{i}]") for i, v in enumerate(value)]

    def string(self, key: str, default: Any = _MISSING, choices: tuple[str, ...] = ()) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, value, "a string")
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
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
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
    ) -> np.ndarray:
        value = self.raw(key, default)
        if value is None:
            return None  # type: ignore[return-value]
        if not isinstance(value, list) or (n is not None and len(value) != n):
            raise self.error(key, value, f"an array of {n if n is not None else 'some'} numbers")
        for v in value:
            self._check_number(key, v, value, lo, hi, False)
        return np.array(value, dtype=float)

    def matrix(self, key: str, cols: int, default: Any = _MISSING, min_rows: int = 1) -> np.ndarray:
        value = self.raw(key, default)
        ok = (
            isinstance(value, list)
            and len(value) >= min_rows
            and all(
                isinstance(r, list)
                and len(r) == cols
                and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in r
                )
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
            where = f"table '{self.prefix}'" if self.prefix else "the top level"
            raise FileFormatError(
                f"{self.file}: unknown field(s) {', '.join(repr(self.name(k)) for k in unknown)}"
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
        if not path.is_file():
            raise FileNotFoundError(f"{kind} file {text!r} does not exist")
        return path
    available = sorted(p.stem for p in folder.glob("*.toml"))
    raise ValueError(
        f"unknown {kind} {text!r}; available: {', '.join(available)} "
        "(or give the path of a .toml file)"
    )
