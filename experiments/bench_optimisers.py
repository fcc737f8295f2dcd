"""Benchmark: every optimiser on the benchmark problems at a fixed evaluation budget.

For each problem and method, several seeds; prints a markdown table of the best feasible T (or J
for weighted costs) per seed, its median, the feasibility rate and the wall time per run, next
to the paper's score (a reference, never a result), and the T of the median run re-evaluated on
a 4x finer xi grid (what the trajectory really needs between the evaluator's samples).

Usage::

    python -m experiments.bench_optimisers                      # defaults below, 2 processes
    python -m experiments.bench_optimisers --problems p1 --methods cmaes,sa --seeds 0,1,2 \
        --budget p1=40000 --workers 2 --out runs/bench_optimisers.jsonl

Each run is pinned to one core (one BLAS thread); finished runs are appended to the JSONL file
and skipped when the same command is run again.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

DEFAULT_PROBLEMS = ("p1", "p2", "p4-zmp", "p7", "p7-carry")
DEFAULT_METHODS = ("cmaes", "sa", "de", "random", "ppo", "sac")
#: evaluations per run; p1's fits in about 60 s on one core for cmaes
DEFAULT_BUDGETS = {"p1": 40000, "p2": 20000, "p4-zmp": 20000, "p7": 10000, "p7-carry": 10000}
RL_BUDGET_SHARE = 0.25  # ppo/sac train slowly: a quarter of the budget (said in the table)


def _one(problem: str, method: str, seed: int, budget: int) -> dict:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import dataclasses

    import numpy as np

    import optimisers
    from wmm_gym.evaluator import Evaluator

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


def table(rows: list[dict], problems, methods) -> str:
    out = [
        "| problem | method | budget | best T or J per seed (s) | median | feasible | "
        "median T on a 4x finer grid | s per run | paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for p in problems:
        for m in methods:
            rs = sorted(
                (r for r in rows if r["problem"] == p and r["method"] == m), key=lambda r: r["seed"]
            )
            if not rs:
                continue
            score = [
                (r["J"] if r["alpha"] > 0 else r["T"]) if r["feasible"] else float("nan")
                for r in rs
            ]
            ok = [s for s in score if s == s]
            med = statistics.median(ok) if ok else float("nan")
            fines = [r["T_fine"] for r in rs if r["feasible"]]
            ref = rs[0]["reference_J"] if rs[0]["alpha"] > 0 else rs[0]["reference_T"]
            out.append(
                f"| {p} | {m} | {rs[0]['budget']} | {', '.join(_fmt(s) for s in score)} | "
                f"{_fmt(med)} | {len(ok)}/{len(rs)} | "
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
        help="PROBLEM=N evaluations (repeatable); defaults: "
        + ", ".join(f"{k}={v}" for k, v in DEFAULT_BUDGETS.items()),
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/bench_optimisers.jsonl")
    a = ap.parse_args(argv)
    problems = [p for p in a.problems.split(",") if p]
    methods = [m for m in a.methods.split(",") if m]
    seeds = [int(s) for s in a.seeds.split(",") if s]
    budgets = dict(DEFAULT_BUDGETS)
    for item in a.budget:
        k, _, v = item.partition("=")
        budgets[k] = int(v)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = _load(out)
    done = {_key(r) for r in rows}
    jobs = []
    for p in problems:
        for m in methods:
            b = budgets.get(p, 20000)
            if m in ("ppo", "sac"):
                b = int(b * RL_BUDGET_SHARE)
            jobs += [(p, m, s, b) for s in seeds if (p, m, s, b) not in done]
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
    print(table(rows, problems, methods))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
