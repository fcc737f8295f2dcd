"""Benchmark: every optimiser on the benchmark problems at a fixed evaluation budget.

For each problem, method and budget, several seeds; prints a markdown table of the best feasible
T (or J for weighted costs) per seed, its median, the feasibility rate, the median best feasible
T reached within the first 60 s of a run (from its anytime history) and the wall time per run,
next to the paper's score (a reference, never a result), and the T of the median run
re-evaluated on a 4x finer xi grid (what the trajectory really needs between the evaluator's
samples).

Usage::

    python -m experiments.bench_optimisers                      # defaults below, 2 processes
    python -m experiments.bench_optimisers --problems p1 --methods cmaes,sa --seeds 0,1,2 \
        --budget p1=40000 --budget p1:de=40000,200000 --workers 2 --out runs/bench.jsonl

``--budget PROBLEM=N`` sets every method's budget on a problem, ``PROBLEM:METHOD=N[,N...]`` one
method's (several budgets give several rows). Each run is pinned to one core (one BLAS thread);
finished runs are appended to the JSONL file and skipped when the same command is run again.

Tuning measurements behind the defaults of ``sa`` and ``de`` (moved from their docstrings;
runs of earlier versions of this benchmark):

``sa`` (final T in s; four defaults measured on p1, the paper gives none).
``p_adaptive`` (budget 40000, ``n_perturb`` 2, seeds 0-2): 0.5 gives T = 3.177, 3.190,
3.203 s (the benchmark's runs),
against 3.292, 3.231, 3.212 s with 0; in a first version (scale capped at 1, seeds 0, 1):
0.25 3.187, 3.181 s, 0.75 3.173, 3.170 s; memory 5000 instead of 1000 3.205, 3.196 s. On
p2 (20000) 9.36, 8.57, 7.37 s against 9.79, 8.61, 8.18 s; on p4-zmp 11.19, 11.67, 10.41 s
against 9.80, 11.09, 11.27 s. ``n_perturb`` (budget 40000, no correlated moves, seeds
0-4): with 2, final T = 3.292, 3.231, 3.212, 3.199, 3.209 s (median 3.21); with 3,
3.531, 3.476, 3.257 s (seeds 0-2); with 1, 3.38, 3.26 s (seeds 0, 1); on p2 and p4-zmp
(20000, seeds 0, 1) 2 and 3 are alike (9.79, 8.61 against 8.34, 9.27 s; 9.80, 11.09
against 11.20, 7.38 s). A Corana-style step per coordinate did not help (with
``n_perturb`` 2: 3.28, 3.22, 3.22, 3.25, 3.43 s). Budget 20000, seeds 0 and 1, no
correlated moves:
``accept0``: final T = 4.29, 4.42 s with the classic 0.8 (the chain stays hot too long for
such budgets), 3.67, 3.38 s with 0.5, 3.56, 3.28 s with 0.3, 3.37, 3.30 s with 0.1 (all
with ``n_perturb`` 3, ``batch=16``). ``batch``: one evaluator call of 16 candidates costs
little more than one of 1 (about 6 ms), and ``batch=1`` took 90 s per run for T = 3.63,
3.73 s against about 8 s for ``batch=16``.

``de`` on p1 (T in s; one core each, two runs at a time on a 2-core machine):

- budget 20000, seed 0: scipy's defaults (NP = 15 d, CR = 0.7, whole box) never improved on
  ``x0`` (4.71); NP = 40, CR = 0.9 (Storn & Price's advice for non-separable functions),
  ``init_radius`` 0.1: 3.42 (3.48 with seed 1); whole-box initialisation 4.47.
- budget 200000 (about 52 s), seeds 0, 1, axis-aligned crossover only: NP = 2 d 3.194 (seed 0,
  90000 evaluations); current-to-best/1 (faster, but it stalls by 80000 evaluations): NP = 3 d
  3.154, 3.161; NP = 4 d 3.157, 3.175.
- the same with ``eigen_crossover`` 0.5: NP = 3 d 3.151, 3.153 (the default); NP = 2 d 3.165,
  3.168 (seeds 2, 3 with NP = 3 d: 3.150, 3.151). ``eigen_crossover`` 1 (every trial rotated,
  so rotation invariant) fails: 3.51, 3.43 with NP = 2 d, as does CR = 1 for current-to-best/1
  at 80000 evaluations (3.48, 3.58, against 3.155, 3.165 with CR = 0.9): p1 also needs
  axis-aligned moves.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from experiments import bench_report

DEFAULT_PROBLEMS = ("p1", "p2", "p4-zmp", "p7", "p7-carry")
DEFAULT_METHODS = ("cmaes", "sa", "de", "scipy-de", "random", "ppo", "sac")
#: evaluations per run (RL methods: a quarter of it). p1: what cmaes runs in under 60 s on one
#: core (29 s idle, up to 55 s with the other core busy); de and sa are cheaper per evaluation
#: (larger evaluator calls) and also run 200000 and 120000 in about 60 s. p7 is infeasible by
#: construction (README), a small budget shows it.
DEFAULT_BUDGETS: dict[str, tuple[int, ...]] = {
    "p1": (40000,),
    "p1:de": (40000, 200000),
    "p1:sa": (40000, 120000),
    "p2": (20000,),
    "p4-zmp": (20000,),
    "p7": (2000,),
    "p7-carry": (10000,),
}
UNLISTED_BUDGET = 20000
RL_BUDGET_SHARE = 0.25  # ppo/sac train slowly: a quarter of the budget (said in the table)
TIME_LIMIT = 60.0  # s: the "best T within 60 s" column


def parse_budgets(items: list[str], base: dict | None = None) -> dict[str, tuple[int, ...]]:
    """``PROBLEM[:METHOD]=N[,N...]`` items over ``base``; a clear error for a malformed one."""
    budgets = dict(DEFAULT_BUDGETS if base is None else base)
    for item in items:
        key, sep, value = item.partition("=")
        try:
            numbers = tuple(int(v) for v in value.split(","))
            ok = bool(sep and key) and all(n > 0 for n in numbers)
        except ValueError:
            ok = False
        if not ok:
            raise SystemExit(
                f"--budget {item!r}: expected PROBLEM=N or PROBLEM:METHOD=N[,N...] with positive "
                f"integers, e.g. p1=40000 or p1:de=40000,200000"
            )
        budgets[key] = numbers
    return budgets


def budgets_for(budgets: dict[str, tuple[int, ...]], problem: str, method: str) -> tuple[int, ...]:
    """The budgets of one (problem, method): its own entry, else the problem's, else 20000;
    RL methods get ``RL_BUDGET_SHARE`` of a problem-wide budget."""
    if f"{problem}:{method}" in budgets:
        return budgets[f"{problem}:{method}"]
    base = budgets.get(problem, (UNLISTED_BUDGET,))
    if method in ("ppo", "sac"):
        return tuple(int(b * RL_BUDGET_SHARE) for b in base)
    return base


def best_within(history: dict, seconds: float) -> float:
    """Best feasible T of an anytime history (``History.to_dict()``) by ``seconds`` of wall time
    (nan if none by then)."""
    best = math.nan
    for t, T in zip(history["wall_time"], history["best_T"], strict=True):
        if t > seconds:
            break
        if T is not None:
            best = T
    return best


def _one(problem: str, method: str, seed: int, budget: int) -> dict:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import dataclasses

    import numpy as np

    import optimisers
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(problem)
    t0 = time.perf_counter()
    res = optimisers.minimize(method, ev, budget=budget, seed=seed)
    wall = time.perf_counter() - t0
    fine = float("nan")
    if res.feasible:
        p = ev.problem
        disc = dataclasses.replace(p.discretisation, samples=4 * p.discretisation.samples)
        fine_ev = Evaluator(dataclasses.replace(p, discretisation=disc))
        # the same parametrisation (the corridor depends on geometry only), 4x the samples
        fine = float(fine_ev.evaluate(np.asarray(res.x)).T[0])
    return {
        "problem": problem,
        "method": method,
        "seed": seed,
        "budget": budget,
        "T": res.T,
        "J": res.J,
        "feasible": bool(res.feasible),
        "evaluations": res.evaluations,
        "wall_time": wall,
        "T_fine": fine,
        "T_within_limit": best_within(res.history.to_dict(), TIME_LIMIT),
        "alpha": ev.problem.cost.alpha,
        "reference_T": ev.problem.reference.T,
        "reference_J": ev.problem.reference.J,
    }


def _key(row: dict) -> tuple:
    return (row["problem"], row["method"], row["seed"], row["budget"])


def _load(path: Path) -> list[dict]:
    rows = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                pass  # a line cut by an interruption: rerun it
    return rows


def _fmt(v: float | None, nd: int = 3) -> str:
    return "-" if v is None or v != v else f"{v:.{nd}f}"


def table(rows: list[dict], keys: list[tuple] | None = None) -> str:
    """Markdown table of ``rows``, one line per (problem, method, budget), in the order of
    ``keys`` (only the rows whose run key is in ``keys``) or else of first appearance."""
    if keys is not None:
        rank = {k[:2] + k[3:]: i for i, k in reversed(list(enumerate(keys)))}
        wanted = set(keys)
        rows = sorted(
            (r for r in rows if _key(r) in wanted),
            key=lambda r: rank[(r["problem"], r["method"], r["budget"])],
        )
    out = [
        "| problem | method | budget | best T or J per seed (s) | median | feasible | "
        f"median best T within {TIME_LIMIT:.0f} s | median T on a 4x finer grid | s per run | "
        "paper |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["problem"], r["method"], r["budget"]), []).append(r)
    for (p, m, b), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["seed"])
        score = [
            (r["J"] if r["alpha"] > 0 else r["T"]) if r["feasible"] else float("nan") for r in rs
        ]
        ok = [s for s in score if s == s]
        med = statistics.median(ok) if ok else float("nan")
        fines = [r["T_fine"] for r in rs if r["feasible"]]
        within = [r.get("T_within_limit", math.nan) for r in rs]
        within = [w for w in within if w is not None and w == w]
        ref = rs[0]["reference_J"] if rs[0]["alpha"] > 0 else rs[0]["reference_T"]
        out.append(
            f"| {p} | {m} | {b} | {', '.join(_fmt(s) for s in score)} | "
            f"{_fmt(med)} | {len(ok)}/{len(rs)} | "
            f"{_fmt(statistics.median(within)) if len(within) == len(rs) else '-'} | "
            f"{_fmt(statistics.median(fines)) if fines else '-'} | "
            f"{statistics.mean(r['wall_time'] for r in rs):.1f} | {_fmt(ref, 2)} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default=",".join(DEFAULT_PROBLEMS))
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument(
        "--budget",
        action="append",
        default=[],
        help="PROBLEM=N or PROBLEM:METHOD=N[,N...] evaluations (repeatable); defaults: "
        + ", ".join(f"{k}={','.join(map(str, v))}" for k, v in DEFAULT_BUDGETS.items()),
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/bench_optimisers.jsonl")
    bench_report.add_argument(ap)
    a = ap.parse_args(argv)
    problems = [p for p in a.problems.split(",") if p]
    methods = [m for m in a.methods.split(",") if m]
    try:
        seeds = [int(s) for s in a.seeds.split(",") if s]
    except ValueError:
        raise SystemExit(f"--seeds {a.seeds!r}: expected integers separated by commas") from None
    import optimisers
    from wmm_gym.tasks.loader import available_problems

    for given, known, flag in (
        (problems, available_problems(), "--problems"),
        (methods, optimisers.available(), "--methods"),
    ):
        unknown = [g for g in given if g not in known]
        if unknown:
            raise SystemExit(f"{flag}: unknown {unknown}; choose from {', '.join(known)}")
    budgets = parse_budgets(a.budget)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = _load(out)
    done = {_key(r) for r in rows}
    keys = [
        (p, m, s, b)
        for p in problems
        for m in methods
        for b in budgets_for(budgets, p, m)
        for s in seeds
    ]
    jobs = [k for k in keys if k not in done]
    print(f"{len(jobs)} runs to do ({len(done)} already in {out})", file=sys.stderr)
    with ProcessPoolExecutor(max_workers=a.workers) as pool, open(out, "a") as fh:
        futs = {pool.submit(_one, *job): job for job in jobs}
        for k, fut in enumerate(as_completed(futs), 1):
            job = futs[fut]
            try:
                row = fut.result()
            except Exception as exc:  # report and go on: one failing method must not stop all
                print(f"[{k}/{len(jobs)}] {job}: FAILED {exc!r}", file=sys.stderr)
                continue
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            rows.append(row)
            print(
                f"[{k}/{len(jobs)}] {job}: T={row['T']:.4f} J={row['J']:.4f} "
                f"feasible={row['feasible']} {row['wall_time']:.1f}s",
                file=sys.stderr,
            )
    text = table(rows, keys)
    print(text)
    if a.markdown:
        bench_report.write_section("bench_optimisers", "Optimisers (certified T per problem, "
                                   "method and budget)", text, a.markdown)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
