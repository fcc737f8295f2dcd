"""Benchmark of policies over a task family: throughput, one-shot plans and warm starts.

``python -m experiments.bench_policy`` (defaults: family p2, PPO then SAC, each trained
train-policy's default steps with its environment's evaluations in 2 worker processes, i.e.
on the machine's two cores; 40 held-out tasks of seed 0, or the tasks of ``--reference``;
warm-start budget 5,000):

1. throughput of ``randomize=True`` vector environments over the family's pool of 256 tasks
   (residual actions, random actions), once the pool is built: per evaluator backend
   (``--backends``, default numpy; each setting in a process of its own, whose evaluators
   the variables ``WMM_GYM_BACKEND`` and ``WMM_GYM_THREADS`` make), ``--num-envs`` copies
   (default 64), in this process and with ``workers=2`` (half of each batch here, half in a
   worker process: 2 cores; ``--throughput-workers``), one copy per task and 4 copies per task
   (``--groups``), and with ``--threads N`` the compiled backend's settings again with N
   threads per evaluator; ``--repeats`` times each (default 3; the settings interleaved, each
   timed ``--seconds``), then a table of the runs' min, median and max and the median CPU
   time of this process per step (less disturbed by other jobs than the wall clock; without
   the worker processes' share) (``--throughput-only`` stops there);
2. ``wmm-rpa train-policy`` per algorithm (``--steps``, ``--workers``), one after the other,
   then ``wmm-rpa eval-policy`` (both at once, one core each);
3. a table: tasks, feasible rate, median T ratio, median evaluations of the cold and the
   warm cmaes runs to reach the cold run's final cost.

``--steps 60000 --tasks 10 --budget 1000`` gives a quick look. The targets of the RL issue:
PPO feasible on >= 90 % of the 40 tasks with median T ratio <= 0.60; warm cmaes reaching the
cold run's final T in at most half the budget (median); >= 1,000 steps/s of a ``randomize=True``
vector env over p2's family on 2 cores. ``--markdown [FILE]`` also writes the tables into
docs/benchmarks.md (:mod:`experiments.bench_report`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def throughput(family: str = "p2", num_envs: int = 64, seconds: float = 10.0, **env) -> dict:
    """Steps per second (wall clock) of a ``randomize=True`` vector env over ``family``'s pool
    (built first and sent to the workers, not timed), with random residual actions of std
    0.3."""
    from experiments.policy import make_env

    kw = {"pool_size": 256, **env}
    venv = make_env(family, num_envs, 0, **kw)
    try:
        venv.hold_pool()  # built, and held by the workers
        d = venv.single_action_space.shape[0]
        rng = np.random.default_rng(0)
        for _ in range(8):  # warm
            venv.step(np.zeros((num_envs, d), dtype=np.float32))
        n, t0, c0 = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - t0 < seconds:
            venv.step(rng.normal(0, 0.3, (num_envs, d)).astype(np.float32))
            n += num_envs
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return {"num_envs": num_envs, "steps_per_s": n / wall, "cpu_us_per_step": 1e6 * cpu / n,
                **kw}  # fmt: skip
    finally:
        venv.close()


def _setting(backend: str, threads: int, seconds: float, family: str, **env) -> dict:
    """:func:`throughput` in a new process whose evaluators have ``backend`` and ``threads``
    (the pool's evaluators are built with the process's variables, and pools are shared
    within a process)."""
    spec = json.dumps({"family": family, "seconds": seconds, **env})
    variables = {**os.environ, "OMP_NUM_THREADS": "1", "WMM_GYM_BACKEND": backend,
                 "WMM_GYM_THREADS": str(threads)}  # fmt: skip
    out = subprocess.run([sys.executable, "-m", "experiments.bench_policy", "--one-setting", spec],
                         env=variables, capture_output=True, text=True, check=True).stdout
    return {"backend": backend, "threads": threads, **json.loads(out.strip().splitlines()[-1])}


def _run(argv: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(log, "w") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", "experiments.cli", *argv], stdout=fh, stderr=fh, env=env
        )


def _throughput_table(args: argparse.Namespace) -> str:
    settings = [(b, 1) for b in args.backends]
    if args.threads is not None:
        settings.append(("compiled", args.threads))
    runs: dict[tuple, list[float]] = {}
    cpu: dict[tuple, list[float]] = {}
    for _ in range(args.repeats):  # the settings interleaved: slow drifts of the host shared
        for backend, threads in settings:
            for n in args.num_envs:
                for workers in args.throughput_workers:
                    for group in args.groups:
                        r = _setting(backend, threads, args.seconds, args.family, num_envs=n,
                                     task_group=group, workers=workers)  # fmt: skip
                        key = (backend, threads, workers, n, group)
                        runs.setdefault(key, []).append(r["steps_per_s"])
                        cpu.setdefault(key, []).append(r["cpu_us_per_step"])
                        print(f"throughput, {args.family} family: {json.dumps(r)} "
                              f"(load {os.getloadavg()[0]:.1f})", flush=True)  # fmt: skip
    lines = ["| backend | threads | workers | copies | copies per task | steps/s: min | median "
             "| max | CPU us per step here: median |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for key, v in runs.items():
        backend, threads, workers, n, group = key
        c = np.median(cpu[key])
        lines.append(f"| {backend} | {threads} | {workers} | {n} | {group} | {min(v):,.0f} | "
                     f"{np.median(v):,.0f} | {max(v):,.0f} | {c:,.0f} |")  # fmt: skip
    return f"{os.cpu_count()} cores\n\n" + "\n".join(lines)


def _policy_table(out: Path, algos: list[str]) -> str:
    lines = [
        "| algo | train seconds | steps | tasks | feasible | median T ratio | "
        "median cold evals | median warm evals | warm / budget |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a in algos:
        s = json.loads((out / f"{a}.json").read_text())
        c = json.loads((out / a / "config.json").read_text())
        cell = lambda k, s=s: "-" if s.get(k) is None else f"{s[k]:.3g}"  # noqa: E731
        lines.append(
            f"| {a} | {c['train_s']:g} | {c['steps']} | {s['tasks']} | "
            f"{s['feasible_rate']:.0%} | {cell('median_T_ratio')} | "
            f"{cell('median_cold_evaluations')} | {cell('median_warm_evaluations')} | "
            f"{cell('median_warm_fraction')} |"
        )
    return "\n".join(lines)


def _evaluate(args: argparse.Namespace, algos: list[str]) -> bool:
    """Trains (unless skipped) and evaluates each algorithm; False when a run failed."""
    if not args.skip_training:
        for a in algos:  # one after the other: each has the workers' cores
            argv = ["train-policy", "--family", args.family, "--algo", a, "--seed", "0",
                    "--workers", str(args.workers), "--out", str(args.out / a),
                    *([] if args.steps is None else ["--steps", str(args.steps)])]  # fmt: skip
            if _run(argv, args.out / f"train-{a}.log").wait():
                print(f"training {a} failed: see {args.out}/train-{a}.log", file=sys.stderr)
                return False
    procs = [
        _run(
            ["eval-policy", str(args.out / a), "--tasks", str(args.tasks), "--seed",
             str(args.seed), "--budget", str(args.budget), "--json", str(args.out / f"{a}.json"),
             *([] if args.reference is None else ["--reference", str(args.reference)]),
             *([] if args.warm_sigma is None else ["--warm-sigma", str(args.warm_sigma)])],
            args.out / f"eval-{a}.log",
        )  # fmt: skip
        for a in algos
    ]
    if any(p.wait() for p in procs):
        print(f"an evaluation failed: see {args.out}/eval-*.log", file=sys.stderr)
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    from experiments import bench_report

    ap = argparse.ArgumentParser(prog="python -m experiments.bench_policy")
    ap.add_argument("--family", default="p2")
    ap.add_argument("--algos", default="ppo,sac")
    ap.add_argument("--steps", type=int, default=None, help="train-policy --steps")
    ap.add_argument("--tasks", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0, help="held-out tasks and cmaes seed")
    ap.add_argument("--budget", type=int, default=5000)
    ap.add_argument("--warm-sigma", default=None, help="eval-policy --warm-sigma (default: policy)")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_policy"))
    ap.add_argument("--workers", type=int, default=2, help="train-policy --workers")
    ap.add_argument("--reference", type=Path, default=None, help="eval-policy --reference")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-training", action="store_true", help="evaluate existing policies")
    ap.add_argument("--throughput-only", action="store_true", help="stop after the throughput")
    ap.add_argument("--repeats", type=int, default=3, help="throughput runs per setting")
    ap.add_argument("--backends", nargs="+", choices=("numpy", "compiled"), default=["numpy"])
    ap.add_argument("--threads", type=int, default=None,
                    help="also the compiled backend with this many threads per evaluator")
    ap.add_argument("--num-envs", nargs="+", type=int, default=[64])
    ap.add_argument("--throughput-workers", nargs="+", type=int, default=[0, 2])
    ap.add_argument("--groups", nargs="+", type=int, default=[1, 4], help="copies per task")
    ap.add_argument("--seconds", type=float, default=10.0, help="timed seconds per run")
    ap.add_argument("--one-setting", metavar="JSON", help=argparse.SUPPRESS)
    bench_report.add_argument(ap)
    args = ap.parse_args(argv)
    if args.one_setting:  # a run of _setting: its result, the last line of the output
        print(json.dumps(throughput(**json.loads(args.one_setting))))
        return 0
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    args.out.mkdir(parents=True, exist_ok=True)
    algos = args.algos.split(",")
    tables = [f"load average {os.getloadavg()[0]:.1f} at the start"]
    if not args.skip_throughput:
        tables.append(_throughput_table(args))
        print(tables[-1])
    if not args.throughput_only:
        if not _evaluate(args, algos):
            return 1
        tables.append(_policy_table(args.out, algos))
        print(tables[-1])
    if args.markdown is not None:
        bench_report.write_section(
            "bench_policy", f"Policies over the {args.family} family: throughput, plans, warm "
            "starts", "\n\n".join(tables), args.markdown,
        )  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
