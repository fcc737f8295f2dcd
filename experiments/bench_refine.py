"""Benchmark: search and refinement per problem and seed, and the spread of the refined T.

Run from the repository root::

    python -m experiments.bench_refine [--problems p2,p4,p5a] [--seeds 0-4]
        [--budget-scale 0.5] [--optimiser cmaes] [--no-collocation] [--starts N]
        [--max-seconds S] [--out runs/bench_refine] [--markdown FILE]

For each problem and seed: an RPA search (``--optimiser``, the reproduction's budget times
``--budget-scale``, by default half of it: ``wmm-rpa solve``'s budget; or the candidate ``x``
of ``--from DIR/<problem>/solution.json``), then :func:`optimisers.refine` with its default
budgets (counts of work: the same numbers on any machine, only the seconds depend on it). One
line per run: the RPA T and J, the re-timed T, the collocation T, the accepted stage and T,
J, whether it verified, the seconds of the search and of each refinement stage (wall clock,
one single-threaded process; ``--pin`` pins it to one core), the meshes and the reasons of
stages not accepted. Then one line per problem: the best and worst refined T over the seeds,
their spread (target: within 0.3 % of the best), the target T where one is set, and the median
seconds of a whole solve. Writes ``OUT/bench_refine.md`` and ``OUT/bench_refine.json`` after
every run (a long run keeps what it measured), and with ``--markdown FILE`` the tables headed
by the command, the date, the commit and the machine.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from experiments import bench_report  # noqa: E402
from experiments.bench_dynamics import _pin_one_core  # noqa: E402

PROBLEMS = ("p1", "p2", "p3", "p3-et", "p4", "p4-zmp", "p5a", "p5b", "p6", "p7-carry")
#: refined T (s) every seed should reach (an independent collocation from hand-made routes
#: found p4 at 4.400 s and p2 at 5.127 s)
TARGETS = {"p2": 5.14, "p4": 4.42, "p5a": 4.75}
#: every seed's refined T within this (relative) of the best over the seeds
SPREAD = 3e-3


def _f(v, d=3):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{d}f}"


def bench_one(problem: str, *, budget: int, optimiser: str, seed: int, collocation: bool,
              x: np.ndarray | None = None, refine_opts: dict | None = None) -> dict:
    """Search (unless ``x`` is given), refine, and return the line's numbers."""
    import optimisers
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(problem)
    t0 = time.perf_counter()
    result = x
    if x is None:
        result = optimisers.minimize(optimiser, ev, budget=budget, seed=seed)
        x = result.x
    search_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    from experiments.progress import step_printer

    R = optimisers.refine(ev, result, collocation=collocation,
                          report=step_printer(f"{problem} seed {seed}"), **(refine_opts or {}))
    refine_s = time.perf_counter() - t0
    st = R.stages
    get = lambda k, a: getattr(st[k], a) if k in st else float("nan")  # noqa: E731
    ver = st[R.stage].verify if R.stage in st else None
    return {
        "problem": problem,
        "seed": seed,
        "rpa_T": R.rpa_T,
        "rpa_J": R.rpa_J,
        "retimed_T": get("retimed", "T"),
        "collocation_T": get("collocation", "T"),
        "stage": R.stage,
        "T": R.T,
        "J": R.J,
        "verified": R.stage != "rpa" and bool(ver is not None and ver.ok),
        "forward_deviation": None if ver is None else ver.forward_deviation,
        "feedback_share": None if ver is None else ver.feedback_share,
        "search_s": search_s,
        "retime_s": get("retimed", "seconds"),
        "collocation_s": get("collocation", "seconds"),
        "mesh": [list(m) for m in st["collocation"].mesh] if "collocation" in st else [],
        "refine_s": refine_s,
        "starts": [dict(s) for s in R.starts],
        "target": TARGETS.get(problem),
        "reason": R.reason,
        "x": [float(v) for v in np.asarray(x)],
    }


def _starts(records: list[dict]) -> str:
    """The starts refined, one per entry: label, re-timed and collocation T, accepted or not."""
    if not records:
        return "1"
    out = []
    for r in records:
        mark = "**accepted**" if r.get("accepted") else "not accepted"
        out.append(f"{r['start']}: {_f(r.get('T_retimed'), 4)} / {_f(r.get('T_collocation'), 4)}"
                   f" {mark}")
    return "; ".join(out)


def table(lines: list[dict]) -> str:
    head = (
        "| problem | seed | RPA T (s) | RPA J | re-timed T (s) | collocation T (s) | accepted "
        "| T (s) | J | verified (rollout dev. mm, feedback %) | search (s) | re-time (s) "
        "| collocation (s) | refinement (s) | starts (re-timed / collocation T) | meshes N: T (s) "
        "| reasons |\n"
        + "|---" * 17 + "|\n"
    )
    body = ""
    for r in lines:
        dev = r["forward_deviation"]
        share = r.get("feedback_share")
        ver = ("yes" if r["verified"] else "no (RPA kept)") + (
            f" ({1e3 * dev:.2f}, {1e2 * share:.1f})"
            if r["verified"] and dev is not None and math.isfinite(dev) else ""
        )
        body += (
            f"| {r['problem']} | {r.get('seed', '-')} | {_f(r['rpa_T'])} | {_f(r['rpa_J'])} "
            f"| {_f(r['retimed_T'])} | {_f(r['collocation_T'])} | {r['stage']} | {_f(r['T'], 4)} "
            f"| {_f(r['J'], 4)} | {ver} | {_f(r['search_s'], 1)} | {_f(r['retime_s'], 1)} "
            f"| {_f(r['collocation_s'], 1)} | {_f(r['refine_s'], 1)} "
            f"| {_starts(r.get('starts') or [])} "
            f"| {', '.join(f'{n}: {t:.4f}' for n, t in r.get('mesh', [])) or '-'} "
            f"| {r['reason'] or '-'} |\n"
        )
    return head + body


def summary(lines: list[dict]) -> str:
    """One line per problem: best and worst refined T over its seeds, the spread, the target,
    the median seconds of a whole solve (search + refinement)."""
    head = ("| problem | seeds | best T (s) | worst T (s) | spread (%) | within 0.3 % "
            "| target T (s) | every seed on target | median solve (s) |\n" + "|---" * 9 + "|\n")
    body = ""
    for prob in dict.fromkeys(r["problem"] for r in lines):
        rows = [r for r in lines if r["problem"] == prob]
        T = np.array([r["T"] for r in rows], dtype=float)
        best, worst = float(np.nanmin(T)), float(np.nanmax(T))
        spread = (worst - best) / best
        target = TARGETS.get(prob)
        on = "-" if target is None else ("yes" if worst <= target else "no")
        solve = float(np.median([r["search_s"] + r["refine_s"] for r in rows]))
        body += (f"| {prob} | {', '.join(str(r.get('seed', '-')) for r in rows)} "
                 f"| {_f(best, 4)} | {_f(worst, 4)} | {100 * spread:.2f} "
                 f"| {'yes' if spread <= SPREAD else 'no'} | {_f(target, 2)} | {on} "
                 f"| {solve:.0f} |\n")
    return head + body


def main(argv=None) -> int:
    from experiments.reproduce import DEFAULT_BUDGETS
    from experiments.runs import parse_seeds

    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--problems", default=",".join(PROBLEMS))
    p.add_argument("--seeds", default="1",
                   help="a count N (seeds 0..N-1, default 1), a list 3,7 or a range 0-4")
    p.add_argument("--budget-scale", type=float, default=0.5,
                   help="factor on the reproduction's budgets (default 0.5: wmm-rpa solve's)")
    p.add_argument("--optimiser", default="cmaes")
    p.add_argument("--no-collocation", action="store_true")
    p.add_argument("--from", dest="source", type=Path,
                   help="take each problem's x from DIR/<problem>/solution.json or from a "
                   "bench_refine.json file (no search)")
    p.add_argument("--starts", type=int, default=None, help="candidates refined at most")
    p.add_argument("--max-seconds", type=float, default=None,
                   help="a wall-clock cap on each refinement (default none)")
    p.add_argument("--max-nodes", type=int, default=320,
                   help="the collocation's largest mesh (intervals)")
    p.add_argument("--pin", action="store_true", help="pin the process to one core")
    p.add_argument("--out", type=Path, default=Path("runs/bench_refine"))
    p.add_argument("--section", default="", metavar="NAME", type=_section_name,
                   help="with --markdown, a section of its own (bench_refine-NAME) beside the "
                        "default one, e.g. for another set of problems")
    bench_report.add_argument(p)
    args = p.parse_args(argv)
    command = "python -m experiments.bench_refine " + " ".join(argv)
    load = f"load average {os.getloadavg()[0]:.1f} at the start\n\n"
    if args.pin:
        _pin_one_core()
    seeds = parse_seeds(args.seeds)
    opts = {"max_seconds": args.max_seconds, "max_nodes": args.max_nodes, "starts": args.starts}
    lines = []
    saved = {}
    if args.source is not None and args.source.is_file():
        saved = {(r["problem"], r.get("seed", 0)): r["x"]
                 for r in json.loads(args.source.read_text())}
    for prob in [s for s in args.problems.split(",") if s]:
        for seed in seeds:
            x = None
            if (prob, seed) in saved:
                x = np.asarray(saved[(prob, seed)], dtype=float)
            elif args.source is not None and not args.source.is_file():
                path = args.source / prob / "solution.json"
                x = np.asarray(json.loads(path.read_text())["x"])
            budget = max(1, int(DEFAULT_BUDGETS.get(prob, 20000) * args.budget_scale))
            line = bench_one(prob, budget=budget, optimiser=args.optimiser, seed=seed,
                             collocation=not args.no_collocation, x=x, refine_opts=opts)
            line["budget"] = budget if x is None else None
            lines.append(line)
            print(table([line]).splitlines()[-1], flush=True)
            _write(args.out, lines)
    print(table(lines))
    print(summary(lines))
    if args.markdown is not None:
        key = f"bench_refine-{args.section}" if args.section else "bench_refine"
        title = "The refinement (search, then re-timing and collocation, per problem and seed)"
        bench_report.write_section(key, title + (f": {args.section}" if args.section else ""),
                                   load + summary(lines) + "\n\n" + table(lines), args.markdown,
                                   command=command)
    return 0


def _section_name(text: str) -> str:
    """A --section NAME checked before the run (not when its table is written at the end)."""
    import argparse
    import re

    if not re.fullmatch(r"[A-Za-z0-9_.-]*", text):
        raise argparse.ArgumentTypeError(
            f"{text!r}: a section name is letters, digits, '.', '_' or '-'")
    return text


def _write(out: Path, lines: list[dict]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_refine.md").write_text(summary(lines) + "\n" + table(lines))
    clean = json.loads(json.dumps(lines, default=float).replace("NaN", "null"))
    (out / "bench_refine.json").write_text(json.dumps(clean, indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
