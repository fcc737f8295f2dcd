"""Argument checks shared by ``wmm-rpa``'s commands (:mod:`experiments.cli`) and its policy
commands (:mod:`experiments.policy_cli`): argparse types that name what they expect, and
solve-pool's bounds, checked before anything is built."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from experiments.errors import UserError, one_line

MAX_POOL_TASKS = 100_000
"""Most tasks of one ``solve-pool`` run."""


def bounded(convert: Any, what: str, ok: Any) -> Any:
    """An argparse ``type``: ``convert(text)``, rejected unless ``ok(value)``."""

    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


positive_int = bounded(int, "an integer >= 1", lambda v: v >= 1)
seed_number = bounded(int, "an integer >= 0", lambda v: v >= 0)
positive_float = bounded(float, "a finite number > 0", lambda v: 0 < v < float("inf"))


def check_pool_arguments(args: argparse.Namespace) -> None:
    """solve-pool's numbers within bounds and its --out a regular file (or none yet), before
    the pool is built; ``UserError`` naming the argument."""
    from experiments.runs import MAX_SEED

    if args.split.isdigit() and (len(args.split) > 19 or int(args.split) > MAX_SEED):
        raise UserError(one_line(f"--split {args.split[:40]!r}: a pool seed in [0, {MAX_SEED}]"))
    if not 0 <= args.seed <= MAX_SEED:
        raise UserError(f"--seed {args.seed}: expected an integer in [0, {MAX_SEED}]")
    if args.tasks > MAX_POOL_TASKS:
        raise UserError(f"--tasks {args.tasks}: expected at most {MAX_POOL_TASKS} tasks")
    out = Path(args.out)
    if (out.exists() or out.is_symlink()) and not out.is_file():
        raise UserError(one_line(f"--out {str(out)!r}: not a regular file; expected the "
                                 "JSON-lines file to append the records to"))
