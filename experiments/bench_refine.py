"""Benchmark: the refinement of the best RPA trajectory per problem (issue 12 targets).

Run from the repository root::

    python -m experiments.bench_refine [--problems p1,p2,p4] [--budget-scale 0.25]
        [--optimiser cmaes] [--seed 0] [--no-collocation] [--out runs/bench_refine]

For each problem: an RPA search (``--optimiser``, seed ``--seed``, the reproduction's budget
times ``--budget-scale``; or the candidate ``x`` of ``--from DIR/<problem>/solution.json``),
then :func:`optimisers.refine` on its best candidate. One line per problem: the RPA T and J,
the re-timed T, the collocation T, the accepted stage and T, J, whether it verified (and the
forward rollout's largest deviation from the plan), the seconds of the search and of each
refinement stage (wall clock, one process pinned to one core with single-threaded BLAS), and
the reasons of stages not accepted. Writes ``OUT/bench_refine.md`` and ``OUT/bench_refine.json``.
Targets (issue 12): refined T on p1 <= 3.112 s, p2 <= 5.18 s, p4 <= 4.45 s; every other problem
feasible, verified and better than its RPA result; one refinement within 60 s for p1-p5.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from experiments.bench_dynamics import _pin_one_core  # noqa: E402

PROBLEMS = ("p1", "p2", "p3", "p3-et", "p4", "p4-zmp", "p5a", "p5b", "p6", "p7-carry")
TARGETS = {"p1": 3.112, "p2": 5.18, "p4": 4.45}


def _f(v, d=3):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{d}f}"


def bench_one(problem: str, *, budget: int, optimiser: str, seed: int, collocation: bool,
              x: np.ndarray | None = None, refine_opts: dict | None = None) -> dict:
    """Search (unless ``x`` is given), refine, and return the line's numbers."""
    import optimisers
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(problem)
    t0 = time.perf_counter()
    if x is None:
        res = optimisers.minimize(optimiser, ev, budget=budget, seed=seed)
        x = res.x
    search_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    R = optimisers.refine(ev, x, collocation=collocation, **(refine_opts or {}))
    refine_s = time.perf_counter() - t0
    st = R.stages
    get = lambda k, a: getattr(st[k], a) if k in st else float("nan")  # noqa: E731
    ver = st[R.stage].verify if R.stage in st else None
    return {
        "problem": problem,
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
        "target": TARGETS.get(problem),
        "reason": R.reason,
        "x": [float(v) for v in x],
    }


def table(lines: list[dict]) -> str:
    head = (
        "| problem | RPA T (s) | RPA J | re-timed T (s) | collocation T (s) | accepted | T (s) "
        "| J | verified (rollout dev. mm, feedback %) | target T | search (s) | re-time (s) "
        "| collocation (s) | refinement (s) | meshes N: T (s) | reasons |\n" + "|---" * 16 + "|\n"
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
            f"| {r['problem']} | {_f(r['rpa_T'])} | {_f(r['rpa_J'])} | {_f(r['retimed_T'])} "
            f"| {_f(r['collocation_T'])} | {r['stage']} | {_f(r['T'])} | {_f(r['J'])} | {ver} "
            f"| {_f(r['target'], 3)} | {_f(r['search_s'], 1)} | {_f(r['retime_s'], 1)} "
            f"| {_f(r['collocation_s'], 1)} | {_f(r['refine_s'], 1)} "
            f"| {', '.join(f'{n}: {t:.4f}' for n, t in r.get('mesh', [])) or '-'} "
            f"| {r['reason'] or '-'} |\n"
        )
    return head + body


def main(argv=None) -> int:
    from experiments.reproduce import DEFAULT_BUDGETS

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--problems", default=",".join(PROBLEMS))
    p.add_argument("--budget-scale", type=float, default=0.25,
                   help="factor on the reproduction's budgets (default 0.25)")
    p.add_argument("--optimiser", default="cmaes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-collocation", action="store_true")
    p.add_argument("--from", dest="source", type=Path,
                   help="take each problem's x from DIR/<problem>/solution.json or from a "
                   "bench_refine.json file (no search)")
    p.add_argument("--collocation-seconds", type=float, default=None,
                   help="the collocation's wall-time budget (s; 0: unbounded; default: refine's "
                   "'auto', 47 s up to an 8 s motion, proportionally more beyond)")
    p.add_argument("--max-nodes", type=int, default=320,
                   help="the collocation's largest mesh (intervals)")
    p.add_argument("--out", type=Path, default=Path("runs/bench_refine"))
    args = p.parse_args(argv)
    _pin_one_core()
    seconds = "auto" if args.collocation_seconds is None else args.collocation_seconds or None
    opts = {"collocation_seconds": seconds, "max_nodes": args.max_nodes}
    lines = []
    saved = {}
    if args.source is not None and args.source.is_file():
        saved = {r["problem"]: r["x"] for r in json.loads(args.source.read_text())}
    for prob in [s for s in args.problems.split(",") if s]:
        x = None
        if prob in saved:
            x = np.asarray(saved[prob], dtype=float)
        elif args.source is not None:
            x = np.asarray(json.loads((args.source / prob / "solution.json").read_text())["x"])
        budget = max(1, int(DEFAULT_BUDGETS.get(prob, 20000) * args.budget_scale))
        line = bench_one(prob, budget=budget, optimiser=args.optimiser, seed=args.seed,
                         collocation=not args.no_collocation, x=x, refine_opts=opts)
        line["budget"] = budget if x is None else None
        lines.append(line)
        print(table([line]).splitlines()[-1], flush=True)
        _write(args.out, lines)  # after every problem: a long run keeps what it measured
    print(table(lines))
    return 0


def _write(out: Path, lines: list[dict]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_refine.md").write_text(table(lines))
    clean = json.loads(json.dumps(lines, default=float).replace("NaN", "null"))
    (out / "bench_refine.json").write_text(json.dumps(clean, indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
