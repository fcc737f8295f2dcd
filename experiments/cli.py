"""``wmm-rpa``: solve a problem, show a solution, reproduce the paper, sweep optimisers, plot.

::

    wmm-rpa reproduce [--budget-scale F] [--out DIR] [--workers W]
    wmm-rpa solve PROBLEM [--optimiser NAME] [--budget N] [--seed S] [--out DIR]
    wmm-rpa show DIR
    wmm-rpa sweep --problems p1,p2 --optimisers sa,cmaes,random --seeds 5 --budget N
                  [--workers W | --scheduler ADDRESS] [--out DIR]
    wmm-rpa plot DIR
    wmm-rpa list
    wmm-rpa --version
    wmm-rpa --debug COMMAND ...   (the traceback of an internal error)

Mistakes of the user (an unknown problem or optimiser, a malformed problem or solution file,
a bad option, an unwritable output folder) end with a one-line message on stderr and exit code
2, never a traceback; they are recognised where the input enters (:mod:`experiments.errors`).
Any other error is an internal one: exit code 1, a short message, and the traceback with
``--debug``.
"""

from __future__ import annotations

import os

# one thread for the numerical libraries, set before numpy loads: a result must not depend on
# the thread count (a reduction split differently rounds differently); a user's setting stays
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from experiments import policy_cli, robot_cmd  # noqa: E402
from experiments.arguments import positive_float, positive_int, seed_number  # noqa: E402
from experiments.defaults import DEFAULT_BUDGETS, DEFAULT_OPTIMISER, FALLBACK_BUDGET  # noqa: E402
from experiments.errors import UserError, one_line, user_input  # noqa: E402

EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


def default_budget(problem_id: str) -> int:
    """Evaluations of ``solve`` when ``--budget`` is not given: half the reproduction's budget
    of a shipped problem (about a minute with cmaes on p2), :data:`FALLBACK_BUDGET` otherwise."""
    if problem_id in DEFAULT_BUDGETS:
        return max(1, DEFAULT_BUDGETS[problem_id] // 2)
    return FALLBACK_BUDGET


# --------------------------------------------------------------------------------------------
# Arguments
# --------------------------------------------------------------------------------------------


def _option(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` with VALUE read as JSON when it parses (numbers, true, null, lists),
    within :func:`wmm_gym.fields.parse_json`'s limits (no NaN or Infinity, no integer of
    more than 19 digits, no deep nesting); otherwise VALUE is the string itself."""
    import json

    from wmm_gym.fields import FileFormatError, parse_json

    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {one_line(text, 80)!r}")
    try:
        json.loads(value, parse_int=str, parse_float=str, parse_constant=str)
    except json.JSONDecodeError:
        return name.strip(), value  # not JSON: the text itself (the optimiser checks it)
    except RecursionError:
        raise argparse.ArgumentTypeError(f"--option {name.strip()}: nested too deeply") from None
    try:
        parsed = parse_json(value, f"--option {name.strip()}")
    except FileFormatError as exc:
        raise argparse.ArgumentTypeError(one_line(exc, 200)) from None
    return name.strip(), parsed


def _add_parallel_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        metavar="W",
        help="parallel local processes (default 2; 1 runs in this process)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on this Dask scheduler (tcp://host:8786) instead of local processes",
    )


def _add_out_argument(p: argparse.ArgumentParser, default: Path) -> None:
    p.add_argument(
        "--out",
        type=Path,
        default=default,
        metavar="DIR",
        help=f"output directory (default {default})",
    )


def _add_option_argument(p: argparse.ArgumentParser, help: str) -> None:
    p.add_argument(
        "--option", type=_option, action="append", default=[], metavar="NAME=VALUE", help=help
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wmm-rpa`` (one subparser per command)."""
    parser = argparse.ArgumentParser(
        prog="wmm-rpa",
        description=(
            "Time-optimal trajectories of wheeled mobile manipulators by the Random-Profile "
            "Approach: solve the benchmark problems, reproduce the paper, compare optimisers."
        ),
    )
    from wmm_gym import __version__

    parser.add_argument("--version", action="version", version=f"wmm-rpa {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an internal error"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in (_add_reproduce, _add_solve, _add_show, _add_sweep, _add_plot, _add_list):
        add(sub)
    policy_cli.add_parsers(sub)  # train-policy, eval-policy, solve-pool
    robot_cmd.add_parsers(sub)  # robot
    return parser


def _add_reproduce(sub: Any) -> None:
    """The ``reproduce`` command's arguments."""
    p = sub.add_parser(
        "reproduce",
        help="run the paper's problems and write a report beside its scores",
        description=(
            "Run the paper's problems (p1, p2, p3, p3-et, p4, p4-zmp, p5a, p5b, p6, p7), the "
            "two-step variant of p2 and p7-carry (a feasible variant of p7), then write "
            "DIR/report.md (scores beside the paper's, every figure), DIR/table.md and "
            "DIR/table.csv. Resumable: problems already in "
            "DIR/runs.jsonl are not rerun."
        ),
    )
    p.add_argument(
        "--budget-scale",
        type=positive_float,
        default=1.0,
        metavar="F",
        help="multiply every problem's default budget by F (default 1)",
    )
    _add_out_argument(p, Path("runs/reproduce"))
    _add_parallel_arguments(p)
    p.add_argument(
        "--problems",
        metavar="IDS",
        help="comma-separated subset of the paper's problems (default: all)",
    )
    p.add_argument(
        "--optimiser",
        default=DEFAULT_OPTIMISER,
        metavar="NAME",
        help=f"search method (default {DEFAULT_OPTIMISER})",
    )
    p.add_argument("--seed", type=seed_number, default=0, help="seed of every run (default 0)")
    p.add_argument("--no-figures", action="store_true", help="skip the solution figures")
    _add_max_seconds_argument(p, "each problem's refinement")


def _add_solve(sub: Any) -> None:
    """The ``solve`` command's arguments."""
    p = sub.add_parser(
        "solve",
        help="solve one problem and write its solution and figures",
        description=(
            "Solve one problem, showing a progress bar, then write DIR/solution.json and the "
            "figures. Ctrl-C stops the search and saves the best solution found so far."
        ),
    )
    p.add_argument(
        "problem",
        metavar="PROBLEM",
        help="a shipped problem id (see 'wmm-rpa list') or the path of a problem file",
    )
    p.add_argument(
        "--optimiser",
        default=DEFAULT_OPTIMISER,
        metavar="NAME",
        help=f"search method (default {DEFAULT_OPTIMISER}; see 'wmm-rpa list')",
    )
    p.add_argument(
        "--budget",
        type=positive_int,
        metavar="N",
        help="evaluations (default: half the reproduction's budget of the problem, about a "
        f"minute with cmaes on p2; {FALLBACK_BUDGET} for other problem files)",
    )
    p.add_argument("--seed", type=seed_number, default=0, help="seed (default 0)")
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output directory (default runs/PROBLEM-OPTIMISER-sSEED, unsafe characters of "
        "the id replaced by _)",
    )
    _add_option_argument(p, "an option of the optimiser (repeatable), e.g. --option sigma0=0.2")
    p.add_argument("--no-figures", action="store_true", help="write solution.json only")
    _add_animation_argument(p)
    p.add_argument(
        "--no-refine",
        action="store_true",
        help="the paper's method alone: skip the re-timing and collocation of the best path",
    )
    p.add_argument(
        "--no-collocation",
        action="store_true",
        help="refine by time-optimal re-timing only (seconds), not by collocation (minutes)",
    )
    _add_max_seconds_argument(p, "the refinement")


def _add_max_seconds_argument(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--max-seconds",
        type=positive_float,
        metavar="S",
        help=f"a wall-clock cap on {what} (default: none; the budgets count IPOPT iterations, "
        "mesh levels and starts, so the same command gives the same result on any machine; "
        "with a cap the result depends on the machine's load)",
    )


def _add_show(sub: Any) -> None:
    """The ``show`` command's arguments."""
    p = sub.add_parser(
        "show",
        help="re-render the figures of a solution",
        description="Rebuild the problem's evaluator, replay DIR/solution.json's x and redraw "
        "the figures into DIR (or --out).",
    )
    p.add_argument(
        "directory", type=Path, metavar="DIR", help="a directory written by 'wmm-rpa solve'"
    )
    p.add_argument("--out", type=Path, metavar="OUT", help="where to draw (default DIR)")
    _add_animation_argument(p)


def _add_animation_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-animation",
        action="store_true",
        help="skip motion.gif, the animation of the delivered motion (and motion.mp4)",
    )


def _add_sweep(sub: Any) -> None:
    """The ``sweep`` command's arguments."""
    p = sub.add_parser(
        "sweep",
        help="run problems x optimisers x seeds in parallel (resumable)",
        description=(
            "Run the grid problems x optimisers x seeds; each finished run appends one JSON "
            "line to DIR/runs.jsonl. Rerunning the same command skips the finished runs."
        ),
    )
    p.add_argument(
        "--problems", required=True, metavar="IDS", help="comma-separated problem ids or files"
    )
    p.add_argument(
        "--optimisers", required=True, metavar="NAMES", help="comma-separated search methods"
    )
    p.add_argument(
        "--seeds",
        default="5",
        metavar="N|LIST",
        help="N (seeds 0..N-1), a list '3,7' or a range '10-14' (default 5)",
    )
    p.add_argument(
        "--budget", type=positive_int, required=True, metavar="N", help="evaluations per run"
    )
    _add_parallel_arguments(p)
    _add_out_argument(p, Path("runs/sweep"))
    _add_option_argument(p, "an option given to every optimiser (repeatable)")


def _add_plot(sub: Any) -> None:
    """The ``plot`` command's arguments."""
    p = sub.add_parser(
        "plot",
        help="plot a sweep's reward curves and score table",
        description="From DIR/runs.jsonl write DIR/curves_evaluations.png, DIR/curves_time.png "
        "and DIR/scores.md.",
    )
    p.add_argument(
        "directory",
        type=Path,
        metavar="DIR",
        help="a directory written by 'wmm-rpa sweep' (or reproduce)",
    )


def _add_list(sub: Any) -> None:
    """The ``list`` command (no arguments)."""
    sub.add_parser(
        "list",
        help="list the shipped problems and the optimisers",
        description="List the shipped problems and the optimisers.",
    )


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


class _StopFlag:
    """Ctrl-C while a search runs: the first sets the flag (the search stops at the next
    evaluator call and its best is saved); a second one interrupts at once. Once ``refining``
    (set by :func:`solve` after the search), the first interrupts at once too, and asks a
    collocation under way to stop at its next IPOPT iteration (IPOPT's C code would not see
    the ``KeyboardInterrupt``)."""

    def __init__(self) -> None:
        self.stopped = False
        self.refining = False
        self._previous: Any = None

    def __call__(self) -> bool:
        return self.stopped

    def __enter__(self) -> _StopFlag:
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        signal.signal(signal.SIGINT, self._previous)

    def _handle(self, signum: int, frame: Any) -> None:
        if self.stopped or self.refining:
            from wmm_gym.refine import nlp

            self.stopped = True
            nlp.interrupt()
            raise KeyboardInterrupt
        self.stopped = True


def solve(
    problem_spec: str,
    *,
    optimiser: str = DEFAULT_OPTIMISER,
    budget: int | None = None,
    seed: int = 0,
    out: Path | None = None,
    options: dict[str, Any] | None = None,
    figures: bool = True,
    animation: bool = True,
    progress: bool = True,
    stop: Any = None,
    refine: bool = True,
    collocation: bool = True,
    max_seconds: float | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Solve one problem; write ``out/solution.json``, ``out/trajectory.csv`` and the figures.

    ``refine``: refine the best feasible candidate (``optimisers.refine``: time-optimal
    re-timing, collocation unless ``collocation`` is False, verification); the record keeps
    both scores (``rpa``, ``refined``) and the accepted ``trajectory``; ``max_seconds`` a
    wall-clock cap on the refinement (None: its work budgets alone). With ``progress``, a
    line per refinement step goes to stderr. ``figures`` draw the delivered motion;
    ``animation`` adds ``motion.gif``.

    ``budget``: evaluations (default :func:`default_budget`). ``stop``: a callable polled
    after every evaluator call; True stops the search (as Ctrl-C does) and the best point so
    far is saved with ``"interrupted": true``. Returns the folder written and the record: ``out``,
    or ``out/interrupted`` for an interrupted run when ``out`` holds a complete solution
    (:func:`experiments.solution_io.write_run`: a rerun never replaces a complete solution by
    an interrupted one, and a complete rerun moves the earlier run's files to ``out/previous``).
    """
    from tqdm.auto import tqdm

    import optimisers
    from experiments import solution_io
    from experiments.progress import search_printer
    from wmm_gym.rpa.evaluator import Evaluator

    with user_input(f"--optimiser {optimiser!r}"):
        optimisers.get(optimiser)  # unknown names fail before the (slower) evaluator is built
    with user_input(f"problem {str(problem_spec)!r}"):
        problem = solution_io.load_problem(problem_spec)
    budget = default_budget(str(problem.id)) if budget is None else int(budget)
    if out is None:
        out = Path("runs") / solution_io.safe_name(f"{problem.id}-{optimiser}-s{seed}")
    evaluator = Evaluator(problem)
    with user_input("--option"):  # names, batch memory and values, before the search
        optimisers.base.prepare(
            optimiser, evaluator, budget=budget, seed=seed, options=options
        ).close()
    out = solution_io.check_writable(out)  # before the search, not after it
    with tqdm(
        total=budget,
        unit="eval",
        desc=one_line(f"{problem.id} {optimiser}"),
        disable=not progress or None,
        dynamic_ncols=True,
    ) as bar:
        say = search_printer("search", budget) if progress else (lambda k, summary: None)

        def report(p: Any) -> bool:
            bar.update(p.evaluations - bar.n)
            if p.best_T == p.best_T:  # not nan: a feasible candidate is known
                summary = f"best J={p.best_cost:.4g} T={p.best_T:.4g}s"
            else:
                summary = f"infeasible, cost={p.best_cost:.5g}"
            bar.set_postfix_str(summary, refresh=False)
            say(p.evaluations, summary)  # a line now and then where no bar is drawn
            return bool(stop is not None and stop())

        result = optimisers.minimize(
            optimiser, evaluator, budget=budget, seed=seed, callback=report, **(options or {})
        )
    interrupted = result.evaluations < budget
    record = solution_io.solution_record(
        problem, evaluator, result.to_dict(), budget=budget, interrupted=interrupted
    )
    if hasattr(stop, "refining"):
        stop.refining = True  # a Ctrl-C now stops the refinement at once (_StopFlag)
    verified: list[Any] = []  # the stages verified on the way: what an interruption keeps
    try:
        record.update(_refinement(evaluator, result, refine and not interrupted, collocation,
                                  max_seconds=max_seconds, progress=progress,
                                  keep=verified.append))
    except KeyboardInterrupt:  # Ctrl-C in the refinement: the best verified so far
        from wmm_gym.refine import nlp
        from wmm_gym.refine.pipeline import rpa_motion

        nlp.clear_interrupt()
        record["interrupted"] = True
        record.update(solution_io.interrupted_record(
            rpa_motion(evaluator, result.x), result.T, result.J, verified))
    record["replay"] = solution_io.replay_record(problem, record)
    import numpy as np

    from wmm_gym.refine.types import Motion

    motion = Motion(**{k: np.asarray(v) for k, v in record["trajectory"].items()},
                    T=record["trajectory"]["t"][-1])

    def draw(folder: Path) -> None:
        solution_io.render_solution(problem, evaluator, record, folder, animation=animation,
                                    progress=_drawing)  # fmt: skip

    csv = solution_io.trajectory_csv(motion, problem.robot.joint_names)
    out = solution_io.write_run(out, record, csv, draw if figures else None)
    return out, record


def _refinement(evaluator: Any, result: Any, refine: bool, collocation: bool, *,
                max_seconds: float | None = None, progress: bool = True,
                keep: Any = None) -> dict[str, Any]:
    """The ``rpa``, ``refined`` and ``trajectory`` keys of a solve's record; ``keep`` is told
    every stage verified on the way (``optimisers.refine``)."""
    import optimisers
    from experiments import solution_io
    from experiments.progress import step_printer
    from wmm_gym.refine.pipeline import rpa_motion

    if refine and result.feasible:
        refined = optimisers.refine(evaluator, result, collocation=collocation,
                                    max_seconds=max_seconds, keep=keep,
                                    report=step_printer("refine") if progress else None)
        return solution_io.refinement_record(refined)
    why = "not refined (--no-refine)" if not refine and result.feasible else (
        "not refined: no feasible candidate" if not result.feasible else "not refined"
    )
    return solution_io.unrefined_record(rpa_motion(evaluator, result.x), result.T, result.J, why)


def _describe(record: dict[str, Any]) -> str:
    if not record["feasible"]:
        from wmm_gym.rpa.constraints import LABELS

        names = record["evaluation"]["failed"]
        failed = ", ".join(f"{n} ({LABELS.get(n, n)})" for n in names) or "?"
        return f"no feasible trajectory found (cost {record['cost']:.5g}; violated: {failed})"
    ref = record.get("reference") or {}
    paper = f" (paper: T = {ref['T']:.2f} s)" if ref.get("T") is not None else ""
    text = f"T = {record['T']:.4f} s, J = {record['J']:.4f}{paper}"
    refined = record.get("refined") or {}
    if refined.get("stage", "rpa") != "rpa":
        text += f"; refined ({refined['stage']}): T = {refined['T']:.4f} s, J = {refined['J']:.4f}"
    if refined.get("reason"):
        text += f" [{refined['reason']}]"
    return text


def cmd_solve(args: argparse.Namespace) -> int:
    from experiments import solution_io

    with _StopFlag() as flag:
        out, record = solve(
            args.problem,
            optimiser=args.optimiser,
            budget=args.budget,
            seed=args.seed,
            out=args.out,
            options=dict(args.option),
            figures=not args.no_figures,
            animation=not args.no_animation,
            stop=flag,
            refine=not args.no_refine,
            collocation=not args.no_collocation,
            max_seconds=args.max_seconds,
        )
    print(one_line(f"{record['problem']} with {record['optimiser']}: {_describe(record)}"))
    if record["interrupted"]:
        kept = (
            f" (the complete earlier solution in {out.parent} is kept)"
            if out.name == solution_io.INTERRUPTED_DIR and out != args.out else ""
        )
        when = (f"after {record['evaluations']} of {record['budget']} evaluations"
                if record["evaluations"] < record["budget"] else "during the refinement")
        print(f"interrupted {when}: saved the best solution so far to {out}{kept}")
        return EXIT_INTERRUPTED
    figures = "" if args.no_figures else f" and the figures in {out}"
    print(record["replay"]["summary"])
    print(f"wrote {out / 'solution.json'}{figures}")
    return 0


def show(directory: Path, out: Path | None = None, *, animation: bool = True) -> list[Path]:
    """Re-render every figure of ``directory/solution.json`` into ``out`` (default: there), of
    the delivered motion (``solution_io.render_solution``); ``animation``: ``motion.gif``
    too."""
    from experiments import solution_io

    record = solution_io.read_solution(directory)
    problem, evaluator, _ = solution_io.replay(record, samples=2)
    note = solution_io.replay_mismatch(
        record, solution_io.evaluation_record(evaluator, record["x"])
    )
    if note:
        print(
            f"wmm-rpa show: warning: {note} (the library changed since the run, or the file "
            "was edited)",
            file=sys.stderr,
        )
    there = out is not None and (Path(out).exists() or Path(out).is_symlink())
    if there and not Path(out).is_dir():
        raise UserError(
            one_line(f"--out {str(out)!r} is a file, not a folder; expected the folder to draw in")
        )
    target = Path(out) if out is not None else Path(directory)
    if target.is_file():  # DIR given as the solution file itself: draw in its folder
        target = target.parent
    solution_io.check_writable(target, "--out" if out is not None else "DIR")
    # stdout lists the files written; the replay's verdict goes beside the warnings
    print(solution_io.replay_record(problem, record, evaluator)["summary"], file=sys.stderr)
    return solution_io.render_solution(problem, evaluator, record, target, animation=animation,
                                       progress=_drawing)  # fmt: skip


def _drawing(what: str) -> None:
    """A progress line on stderr before each slow part of drawing a solution."""
    print(f"drawing: {what}", file=sys.stderr, flush=True)


def cmd_show(args: argparse.Namespace) -> int:
    paths = show(args.directory, args.out, animation=not args.no_animation)
    print("\n".join(str(p) for p in paths))
    return 0


def _interrupted(directory: Path, exc: KeyboardInterrupt) -> int:
    from experiments.errors import Terminated
    from experiments.sweep import RUNS_FILE

    print(
        f"\ninterrupted: the finished runs are in {directory / RUNS_FILE}; "
        "rerun the same command to resume",
        file=sys.stderr,
    )
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def _summary_line(summary: Any) -> str:
    parts = [f"{summary.ran} runs done", f"{summary.skipped} already there"]
    if getattr(summary, "elsewhere", ()):
        parts.append(f"{len(summary.elsewhere)} being run by another sweep")
    if summary.dropped:
        problems = getattr(summary, "problems", ())
        why = f" ({'; '.join(problems)})" if problems else ""
        parts.append(f"{summary.dropped} corrupt lines dropped{why}, kept in runs.rejected.jsonl")
    if getattr(summary, "duplicates", 0):
        parts.append(f"{summary.duplicates} duplicate rows dropped")
    if summary.failed:
        parts.append(f"{len(summary.failed)} failed")
    return f"{', '.join(parts)}; results in {summary.path}"


def _dropped_line(found: Any) -> str:
    """What reading a runs file skipped: the count and the first problems."""
    why = f": {'; '.join(found.problems)}" if found.problems else ""
    return one_line(f"{found.path}: skipped {found.corrupt} malformed lines{why}")


def cmd_sweep(args: argparse.Namespace) -> int:
    from experiments import solution_io, sweep

    with user_input("--problems, --optimisers or --seeds"):
        specs = sweep.grid(
            sweep.parse_names(args.problems, "--problems"),
            sweep.parse_names(args.optimisers, "--optimisers"),
            sweep.parse_seeds(args.seeds),
            args.budget,
            options=dict(args.option),
        )
    sweep.validate(specs)  # raises UserError
    solution_io.check_writable(args.out)
    try:
        summary = sweep.run_sweep(specs, args.out, workers=args.workers, scheduler=args.scheduler)
    except KeyboardInterrupt as exc:
        return _interrupted(args.out, exc)
    print(_summary_line(summary))
    return 1 if summary.failed else 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from experiments import reproduce, solution_io, sweep

    with user_input("--problems"):
        problems = (
            sweep.parse_names(args.problems, "--problems")
            if args.problems
            else reproduce.REPRODUCED_PROBLEMS
        )
    solution_io.check_writable(args.out)
    start = time.perf_counter()
    try:
        result = reproduce.reproduce(
            args.out,
            problems=problems,
            budget_scale=args.budget_scale,
            optimiser=args.optimiser,
            seed=args.seed,
            workers=args.workers,
            scheduler=args.scheduler,
            figures=not args.no_figures,
            max_seconds=args.max_seconds,
        )
    except KeyboardInterrupt as exc:
        return _interrupted(args.out, exc)
    print(_summary_line(result.summary))
    print(result.table_md.read_text(), end="")
    print(f"report: {result.report} ({time.perf_counter() - start:.0f} s)")
    return 1 if result.summary.failed else 0


def cmd_plot(args: argparse.Namespace) -> int:
    from experiments import plots, sweep

    runs = Path(args.directory) / sweep.RUNS_FILE
    if not runs.is_file():
        raise UserError(f"no sweep results {str(runs)!r} (run 'wmm-rpa sweep' first)")
    found = sweep.read_runs(runs, repair=False)
    if found.corrupt:
        print(f"wmm-rpa plot: warning: {_dropped_line(found)}", file=sys.stderr)
    if not found.rows:
        raise UserError(f"{runs}: no finished runs to plot")
    for path in plots.plot_sweep(args.directory):
        print(path)
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    import optimisers
    from experiments.solution_io import load_problem
    from wmm_gym.tasks import available_problems

    print("problems:")
    for pid in available_problems():
        print(f"  {pid:8s} {load_problem(pid).description}")
    print("optimisers: " + ", ".join(optimisers.available()))
    return 0


COMMANDS = {
    "reproduce": cmd_reproduce,
    "solve": cmd_solve,
    "show": cmd_show,
    "sweep": cmd_sweep,
    "plot": cmd_plot,
    "list": cmd_list,
    **policy_cli.COMMANDS,
    **robot_cmd.COMMANDS,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``wmm-rpa``; returns the exit code: 0, 2 for a mistake of the user
    (:class:`~experiments.errors.UserError`, or ``FileFormatError``: a malformed file of the
    user's) or a write refused for want of room (a full disk, a file-size limit), 1 for an
    internal error (its traceback with ``--debug``), 130 when interrupted (Ctrl-C), 143 on
    ``SIGTERM`` (worker processes stopped first)."""
    from experiments.errors import Terminated, disk_full_message, signals_handled
    from wmm_gym.fields import FileFormatError
    from wmm_gym.files import is_disk_full

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with signals_handled():
            return COMMANDS[args.command](args)
    except (UserError, FileFormatError) as exc:
        print(f"wmm-rpa {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except Terminated:
        print(f"\nwmm-rpa {args.command}: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print(f"\nwmm-rpa {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (wmm-rpa list | head): not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (no flush error at exit)
        return 0
    except Exception as exc:  # noqa: BLE001  (an internal error: short message, exit 1)
        if isinstance(exc, OSError) and is_disk_full(exc):
            print(f"wmm-rpa {args.command}: error: {disk_full_message(exc)}", file=sys.stderr)
            return EXIT_USAGE
        if args.debug:
            import traceback

            traceback.print_exc()
        message = one_line(f"{type(exc).__name__}: {exc}")
        print(
            f"wmm-rpa {args.command}: internal error: {message} (a bug: rerun with --debug "
            "for the traceback and report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
