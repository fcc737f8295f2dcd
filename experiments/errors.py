"""Errors by kind at the command line's boundary: the user's mistakes versus the program's faults.

``wmm-rpa`` exits 2 with one line for a mistake of the user (an unknown problem or optimiser, a
malformed file, a bad option, an unwritable output folder) and 1 with a short message for an
internal error (``--debug`` shows its traceback). Catching every ``ValueError`` around a whole
command would report a bug deep in the library as a user mistake, so user errors are marked
where the input enters instead: code that checks the user's input raises :class:`UserError`,
and the calls that read the user's input (loading a problem file, looking up an optimiser,
building it from the user's options) run inside :func:`user_input`, which turns the errors those
calls raise about their input into :class:`UserError`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from wmm_gym.fields import FileFormatError

MESSAGE_LIMIT = 400
"""Characters of a message shown on the terminal (a message quoting a hostile file is cut)."""


class UserError(ValueError):
    """A mistake in the user's input; its message is one line naming the input and what was
    expected. A ``ValueError``, so library callers that catch those keep working."""


def one_line(message: object, limit: int = MESSAGE_LIMIT) -> str:
    """``message`` on one line, control characters shown escaped, at most ``limit`` chars."""
    text = " ".join(str(message).split())
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@contextlib.contextmanager
def user_input(what: str) -> Iterator[None]:
    """Run a call that reads the user's input ``what`` (e.g. ``"problem 'p9'"``); the errors it
    raises about that input become :class:`UserError`.

    Mapped: ``ValueError`` (``FileFormatError`` included: unknown names, malformed files, bad
    option values), ``FileNotFoundError`` / ``IsADirectoryError`` / ``PermissionError`` (the
    input cannot be read), ``ImportError`` (an optional dependency of the chosen method is
    missing; the message says how to install it), ``RecursionError`` (a file nested too deeply
    to parse) and ``UnicodeDecodeError`` (a file that is not UTF-8 text). Anything else is an
    internal error and propagates unchanged.
    """
    try:
        yield
    except UserError:
        raise
    except UnicodeDecodeError as exc:
        raise UserError(f"{what}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (ValueError, FileFormatError, ImportError) as exc:
        raise UserError(one_line(exc)) from exc
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        raise UserError(f"{what}: {exc.strerror or exc}") from exc
    except RecursionError:
        raise UserError(f"{what}: nested too deeply to read") from None
