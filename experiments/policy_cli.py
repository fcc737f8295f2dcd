"""The command line of :mod:`experiments.policy`: ``wmm-rpa train-policy``, ``eval-policy`` and
``solve-pool`` (registered by :mod:`experiments.cli`; the argument types both use are
:mod:`experiments.arguments`).

Every argument is checked before anything slow is built (a task pool takes minutes): the
mistakes end with one line and exit code 2 (:mod:`experiments.errors`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from experiments import policy
from experiments.arguments import (
    bounded,
    check_pool_arguments,
    positive_float,
    positive_int,
    seed_number,
)
from experiments.errors import UserError, user_input

EVAL_COLUMNS = {
    "tasks": "held-out tasks the policy planned (one deterministic action each)",
    "feasible_rate": "fraction of those plans that are feasible (certified)",
    "median_T_ratio": "median over tasks of the plan's T / the initial guess's T (lower is "
    "better; an infeasible plan counts as infinite)",
    "median_cold_evaluations": "median evaluations cmaes from the initial guess needs to "
    "reach its own final cost",
    "median_warm_evaluations": "median evaluations cmaes from the policy's plan needs to reach "
    "that cost (inf: never within the budget)",
}
"""The lines eval-policy prints, each with what it means (printed first, as a legend)."""


def add_parsers(sub: Any) -> None:
    """Add train-policy, eval-policy and solve-pool to ``wmm-rpa``'s subparsers."""
    fraction = bounded(float, "a number in [0, 1]", lambda v: 0.0 <= v <= 1.0)
    workers = bounded(int, "an integer >= 0", lambda v: v >= 0)
    budget = bounded(int, "an integer >= 0", lambda v: v >= 0)
    warm_sigma = bounded(
        lambda t: "policy" if t == "policy" else float(t),
        "'policy' or a finite number > 0",
        lambda v: v == "policy" or 0 < v < math.inf,
    )
    p = sub.add_parser(
        "train-policy",
        help="train an RL policy over a task family",
        description="Train an SB3 policy over a family's train pool for --steps environment "
        "steps (the same command gives the same weights), reporting as it goes; write "
        "DIR/policy.pt (weights), config.json, log.csv and reward_curve.png.",
    )
    p.add_argument("--family", default="p2", help="family id or file (default p2)")
    p.add_argument("--algo", choices=sorted(policy.ALGO_DEFAULTS), default="ppo")
    p.add_argument(
        "--steps",
        type=positive_int,
        default=policy.DEFAULT_STEPS,
        help=f"environment steps of the training: its budget (default {policy.DEFAULT_STEPS:,})",
    )
    p.add_argument(
        "--minutes",
        type=positive_float,
        default=None,
        help="also stop after this wall time (off by default; the result then depends on the "
        "machine's speed)",
    )
    p.add_argument("--seed", type=seed_number, default=0)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--checkpoint-minutes", type=positive_float, default=1.0)
    p.add_argument("--pool-size", type=positive_int, default=policy.TRAIN_ENV["pool_size"])
    p.add_argument(
        "--residual-scale", type=positive_float, default=policy.TRAIN_ENV["residual_scale"]
    )
    p.add_argument(
        "--sigma0", type=positive_float, default=policy.SIGMA0, help="initial action std"
    )
    p.add_argument(
        "--lr-final",
        type=fraction,
        default=None,
        help="learning rate at the end relative to the start, falling linearly with the steps "
        "(1: constant; default "
        + ", ".join(f"{a} {v:g}" for a, v in policy.LR_FINAL.items())
        + ")",
    )
    p.add_argument(
        "--workers",
        type=workers,
        default=policy.WORKERS,
        help="cores of the evaluations: each batch cut into this many parts, one in the "
        "trainer's process, the others in worker processes (0 or 1: all in the trainer's; "
        f"default {policy.WORKERS})",
    )
    p.add_argument(
        "--sb3",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an SB3 option (JSON value), e.g. learning_rate=1e-3; repeatable",
    )
    p = sub.add_parser("eval-policy", help="score a trained policy on held-out tasks")
    p.add_argument("policy", type=Path, metavar="DIR", help="a train-policy directory")
    p.add_argument("--tasks", type=positive_int, default=40)
    p.add_argument("--seed", type=seed_number, default=0)
    p.add_argument(
        "--budget", type=budget, default=5000, help="cmaes budget of the warm-start test (0: skip)"
    )
    p.add_argument("--warm-tasks", type=positive_int, default=None)
    p.add_argument(
        "--warm-sigma",
        type=warm_sigma,
        default="policy",
        help="initial step of the warm cmaes runs: 'policy' (default: the policy's own spread "
        f"per coordinate; {policy.WARM_SIGMA:g} for a policy without one) or a number; the "
        "cold runs keep cmaes's default 0.3",
    )
    p.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="a solve-pool dataset of cmaes: score on its tasks, warm starts against its runs",
    )
    p.add_argument("--json", type=Path, default=None, help="write the scores to this file")
    p.add_argument(
        "--trust",
        action="store_true",
        help="also load a stable-baselines3 archive (model.zip, checkpoint.zip): it holds "
        "pickled Python objects, which can run code; only for a file from a trusted source",
    )
    p = sub.add_parser("solve-pool", help="reference results of a family's task pool")
    p.add_argument("--family", default="p2")
    p.add_argument("--split", default="test", help="train, test or a pool seed")
    p.add_argument("--tasks", type=positive_int, default=40)
    p.add_argument("--optimiser", default="cmaes")
    p.add_argument("--budget", type=positive_int, default=5000)
    p.add_argument("--seed", type=seed_number, default=0)
    p.add_argument("--out", type=Path, required=True, help="JSONL file (appended)")


def _sb3_option(text: str) -> tuple[str, Any]:
    import json

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"--sb3 expects KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        raise ValueError(f"--sb3 {key}: {value!r} is not a JSON value") from None


def _not_a_file(path: Path) -> None:
    """--out naming an existing file: refused at once, before the options' slower checks
    (torch's import among them)."""
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {str(path)!r}: an existing file; expected a directory (new, or "
                        "one train-policy wrote)")  # fmt: skip


def cmd_train_policy(args: Any) -> int:
    from experiments.solution_io import check_writable

    _not_a_file(args.out)
    with user_input("--sb3"):
        sb3 = dict(_sb3_option(o) for o in args.sb3)
    env = {"pool_size": args.pool_size, "residual_scale": args.residual_scale}
    with user_input(f"--family {args.family!r}"):
        policy._family_id(args.family)
    with user_input("train-policy"):  # options, then the rl extra, before the pool is built
        policy.check_training(args.algo, args.steps, args.minutes, policy.NUM_ENVS,
                              {**policy.TRAIN_ENV, **env}, sb3, args.family)  # fmt: skip
        import optimisers.rl  # noqa: F401  (ImportError: how to install the extra)
    check_writable(args.out)
    cfg = policy.train_policy(
        args.family,
        args.algo,
        args.steps,
        args.seed,
        args.out,
        minutes=args.minutes,
        checkpoint_minutes=args.checkpoint_minutes,
        env=env,
        sb3=sb3,
        sigma0=args.sigma0,
        workers=args.workers,
        lr_final=args.lr_final,
    )
    state = {"interrupt": "interrupted, checkpoint kept", "minutes": "stopped by --minutes",
             "steps": "done"}[cfg["stopped_by"]]  # fmt: skip
    print(
        f"{cfg['algo']} on {cfg['family_id']}: {cfg['steps']} steps in {cfg['train_s']} s "
        f"({state}); {args.out}"
    )
    return 130 if cfg["stopped_by"] == "interrupt" else 0  # Ctrl-C: every command's exit code


def cmd_eval_policy(args: Any) -> int:
    from experiments.solution_io import write_json

    with user_input(f"policy directory {str(args.policy)!r}"):
        policy.load_policy(args.policy, trust=args.trust)  # before the tasks are built
    if args.json is not None and args.json.is_dir():
        raise UserError(f"--json {str(args.json)!r}: a directory; expected a file name")
    say = policy.Progress()
    s = policy.eval_policy(
        args.policy,
        args.tasks,
        args.seed,
        budget=args.budget,
        warm_tasks=args.warm_tasks,
        reference=args.reference,
        warm_sigma=args.warm_sigma,
        trust=args.trust,
        say=say,
    )
    print("what the numbers mean:")
    for k, meaning in EVAL_COLUMNS.items():
        if k in s:
            print(f"  {k}: {meaning}")
    for k in EVAL_COLUMNS:
        if k in s:
            print(f"{k}: {s[k]:.4g}" if isinstance(s[k], float) else f"{k}: {s[k]}")
    if args.json is not None:
        write_json(args.json, policy.jsonable(s))
    return 0


def cmd_solve_pool(args: Any) -> int:
    from optimisers import available

    check_pool_arguments(args)
    if args.optimiser not in available():
        raise UserError(
            f"unknown optimiser {args.optimiser!r}; available: {', '.join(available())}"
        )
    if not (args.split.isdigit() or args.split in ("train", "test")):
        raise UserError(f"--split must be train, test or a pool seed, got {args.split!r}")
    if args.out.exists() and not args.out.is_file():
        raise UserError(f"--out {str(args.out)!r}: not a regular file; expected a JSONL file")
    with user_input(f"--family {args.family!r}"):
        policy._family_id(args.family)
    policy.solve_pool(
        args.family, args.split, args.tasks, args.optimiser, args.budget, args.seed, args.out
    )
    return 0


COMMANDS = {
    "train-policy": cmd_train_policy,
    "eval-policy": cmd_eval_policy,
    "solve-pool": cmd_solve_pool,
}
