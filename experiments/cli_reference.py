"""docs/cli.md, written from the command line's own parser so that the page cannot drift from it.

Run from the repository root::

    python -m experiments.cli_reference          # rewrite docs/cli.md
    python -m experiments.cli_reference --check  # exit 1 if docs/cli.md is out of date
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from experiments.cli import build_parser
from wmm_gym.files import atomic_write

PAGE = Path("docs/cli.md")

INTRO = """# The command line

`wmm-rpa COMMAND --help` prints what this page shows for each command. This page is written from
the parser itself (`python -m experiments.cli_reference`), and a test fails when it is out of date.

**Exit codes**: 0 done; 2 a mistake of the user's (an unknown problem or optimiser, a bad file,
a bad option, a full disk: one line naming the file, the field, the value and what was
expected); 1 an internal error (`--debug` shows its traceback); 130 interrupted by Ctrl-C (the best
result so far is kept under a clear name); 143 stopped by SIGTERM (worker processes stop too).

**Outputs** are written atomically: a planted symbolic link in an output folder is replaced,
never written through, and an interrupted or failed rerun never replaces a complete earlier
solution.
"""


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:  # argparse keeps its subcommands here, and only here
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def page() -> str:
    """The markdown of docs/cli.md."""
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"  # argparse wraps its help to the terminal's width
    try:
        return _page()
    finally:
        if saved is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = saved


def _page() -> str:
    parser = build_parser()
    parser.prog = "wmm-rpa"
    parts = [INTRO, "## wmm-rpa\n\n```text\n" + parser.format_help().rstrip() + "\n```\n"]
    for name, sub in _subparsers(parser).items():
        sub.prog = f"wmm-rpa {name}"
        parts.append(f"## wmm-rpa {name}\n\n```text\n" + sub.format_help().rstrip() + "\n```\n")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare, do not write")
    args = ap.parse_args(argv)
    text = page()
    if args.check:
        current = PAGE.read_text(encoding="utf-8") if PAGE.is_file() else ""
        if current != text:
            print(f"{PAGE} is out of date: run python -m experiments.cli_reference",
                  file=sys.stderr)
            return 1
        return 0
    atomic_write(PAGE, text.encode("utf-8"))
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
