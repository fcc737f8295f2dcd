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


class Terminated(KeyboardInterrupt):
    """``SIGTERM`` arrived. A ``KeyboardInterrupt``, so every clean-up written for Ctrl-C (a
    sweep stopping its worker processes, a search saving its best point) runs for it too."""


@contextlib.contextmanager
def signals_handled() -> Iterator[None]:
    """While the body runs: ``SIGTERM`` raises :class:`Terminated` in the main thread, and
    ``SIGXFSZ`` is ignored, so a write beyond a file-size limit (``ulimit -f``) fails with
    ``EFBIG``, which is reported, instead of killing the process. The previous handlers come
    back afterwards. Outside the main thread (where handlers cannot be set) nothing changes."""
    import signal

    def terminate(signum: int, frame: object) -> None:
        raise Terminated()

    wanted = {signal.SIGTERM: terminate}
    if hasattr(signal, "SIGXFSZ"):
        wanted[signal.SIGXFSZ] = signal.SIG_IGN
    previous = {}
    try:
        for signum, handler in wanted.items():
            previous[signum] = signal.signal(signum, handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def disk_full_message(exc: OSError) -> str:
    """One line for a write refused for want of room (``ENOSPC``, ``EFBIG``, ``EDQUOT``)."""
    where = f" writing {exc.filename!r}" if exc.filename else ""
    return one_line(
        f"no room{where}: {exc.strerror or exc} (the disk is full or a file-size limit was "
        "reached); files written before are kept: free some space and run the command again"
    )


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
    option values), ``OSError`` (the input cannot be read: missing, a folder, no permission,
    a name too long), ``ImportError`` (an optional dependency of the chosen method is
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
    except OSError as exc:  # the input cannot be read: missing, a folder, too long a name, ...
        raise UserError(one_line(f"{what}: {exc.strerror or exc}")) from exc
    except RecursionError:
        raise UserError(f"{what}: nested too deeply to read") from None
