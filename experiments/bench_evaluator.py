"""Benchmark: evaluations per second of the RPA fitness on one core, with the share of each stage.

Run from the repository root::

    python -m experiments.bench_evaluator [--problems p2 p4-zmp p7] [--batches 1 256]
        [--repeats 7] [--profile p2] [--profile-batch 256]

For each problem and batch size B it times ``Evaluator.evaluate`` on a fixed workload (B = 1:
64 candidates evaluated one at a time; larger B: one batch of B candidates): the corridor's
initial guess perturbed by N(0, 0.2^2) per coordinate and clipped to the box, a mix of feasible
and infeasible candidates like a search population. Each call is timed ``--repeats`` times and
its best time kept (on a machine shared with other jobs the best is the least disturbed).
Then the same calls are repeated with the evaluator's own stage calls wrapped in timers
(:func:`timed_stages`): ``parametrisation.profiles``, ``collision_model.margins``,
``dynamics.coefficients`` and the evaluator's clipper; "rest" is the rest of the call (input
checks, joint and curvature bounds, the graded cost). Threads are limited to one (BLAS) and the
process is pinned to one core where the OS allows.

The certification columns time ``Evaluator.certify`` given each call's evaluation (so only the
certification of its feasible rows between samples, :mod:`wmm_gym.rpa.certify`): per call, per
feasible row, and the evaluation rate a search would have if every feasible row were certified
inside the evaluation (the searches do not: only the rows that may beat the best so far are).

``--profile P`` also runs cProfile on the batched path of problem P and prints the top entries by
internal time.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import pstats  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from experiments import bench_report  # noqa: E402
from experiments.bench_dynamics import _pin_one_core  # noqa: E402

STAGES = ("profiles", "collision", "dynamics", "clipping")
SINGLE_ROWS = 64  # candidates of the B = 1 workload


def workload(ev, batch: int, seed: int = 0) -> list[np.ndarray]:
    """The batches (each (B, d)) evaluated in one pass: 64 single rows for B = 1, else one."""
    rng = np.random.default_rng(seed)
    n = SINGLE_ROWS if batch == 1 else batch
    X = np.clip(ev.initial_guess() + rng.normal(0.0, 0.2, (n, ev.dim)), -1.0, 1.0)
    return [X[i : i + batch] for i in range(0, n, batch)]


@contextlib.contextmanager
def timed_stages(ev):
    """Within the block, ``ev.evaluate`` adds the seconds of each stage call to the dict yielded:
    the evaluator's own calls of the parametrisation (``decode``, ``sample`` on the grid and
    ``at_knots``), ``collision_model.margins``, ``dynamics.coefficients`` and its clipper
    are wrapped in timers (a few microseconds each)."""
    from wmm_gym.model import dynamics

    acc = dict.fromkeys(STAGES, 0.0)

    def timer(fn, key):
        def wrapped(*args, **kwargs):
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            acc[key] += time.perf_counter() - t0
            return out

        return wrapped

    targets = [
        (ev.parametrisation, "decode", "profiles"),
        (ev.parametrisation, "sample", "profiles"),
        (ev.parametrisation, "at_knots", "profiles"),
        (ev.collision_model, "margins", "collision"),
        (dynamics, "coefficients", "dynamics"),
        (ev, "_clipper", "clipping"),
    ]
    saved = [(obj, name, getattr(obj, name), name in vars(obj)) for obj, name, _ in targets]
    try:
        for obj, name, key in targets:
            setattr(obj, name, timer(getattr(obj, name), key))
        yield acc
    finally:
        for obj, name, fn, own in saved:
            if own:
                setattr(obj, name, fn)
            else:  # a method: drop the instance attribute that shadowed it
                delattr(obj, name)


def bench(pid: str, batch: int, repeats: int) -> dict:
    """Evaluations per second and stage shares of problem ``pid`` at batch size ``batch``."""
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(pid)
    batches = workload(ev, batch)
    n = sum(len(X) for X in batches)
    feasible = np.mean(np.concatenate([ev.evaluate(X).feasible for X in batches]))
    # plain evaluations: the throughput
    totals = np.empty((repeats, len(batches)))
    for r in range(repeats):
        for j, X in enumerate(batches):
            t0 = time.perf_counter()
            ev.evaluate(X)
            totals[r, j] = time.perf_counter() - t0
    total = float(totals.min(axis=0).sum())  # each call at its least disturbed pass
    # timed evaluations: the stages of each call, from its least disturbed pass
    best = {k: 0.0 for k in (*STAGES, "rest")}
    with timed_stages(ev) as acc:
        for X in batches:
            runs = []
            for _ in range(repeats):
                before = dict(acc)
                t0 = time.perf_counter()
                ev.evaluate(X)
                runs.append((time.perf_counter() - t0, {k: acc[k] - before[k] for k in STAGES}))
            t, parts = min(runs, key=lambda run: run[0])
            for k in STAGES:
                best[k] += parts[k]
            best["rest"] += t - sum(parts.values())
    timed = sum(best.values())
    # certification of the feasible rows between samples (Evaluator.certify, given the
    # evaluation): its cost per call, and the rate if the search saw certified values
    evals = [ev.evaluate(X) for X in batches]
    ev.certify(batches[0], evals[0])  # warm (builds the certifier)
    certs = np.empty((repeats, len(batches)))
    for r in range(repeats):
        for j, (X, e) in enumerate(zip(batches, evals, strict=True)):
            t0 = time.perf_counter()
            ev.certify(X, e)
            certs[r, j] = time.perf_counter() - t0
    cert = float(certs.min(axis=0).sum())
    n_feasible = int(sum(e.feasible.sum() for e in evals))

    return {
        "problem": pid,
        "batch": batch,
        "rate": n / total,
        "ms_per_call": 1e3 * total / len(batches),
        "feasible": feasible,
        "shares": {k: v / timed for k, v in best.items()},
        "certify_ms_per_call": 1e3 * cert / len(batches),
        "certify_ms_per_row": 1e3 * cert / n_feasible if n_feasible else float("nan"),
        "certified_rate": n / (total + cert),
    }


def profile(pid: str, batch: int, calls: int = 20, top: int = 25) -> str:
    """cProfile's top ``top`` entries by internal time over ``calls`` evaluations of a batch."""
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(pid)
    (X,) = workload(ev, batch)[:1]
    ev.evaluate(X)  # warm caches (traced dynamics program, prepared geometry)
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(calls):
        ev.evaluate(X)
    pr.disable()
    out = io.StringIO()
    pstats.Stats(pr, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problems", nargs="+", default=["p2", "p4-zmp", "p7"])
    p.add_argument("--batches", nargs="+", type=int, default=[1, 256])
    p.add_argument("--repeats", type=int, default=7, help="timed passes (best of)")
    p.add_argument("--profile", metavar="PROBLEM", help="cProfile the batched path of PROBLEM")
    p.add_argument("--profile-batch", type=int, default=256)
    bench_report.add_argument(p)
    args = p.parse_args(argv)
    if any(b < 1 for b in args.batches) or args.repeats < 1:
        p.error(f"batches {args.batches} and repeats {args.repeats} must be >= 1")
    where = _pin_one_core()
    intro = f"default sampling, best of {args.repeats} passes; {where}; 1 BLAS thread\n"
    print(intro)
    head = " | ".join(f"{k} %" for k in (*STAGES, "rest"))
    cert = "certify ms per call | certify ms per feasible row | evaluations/s if all certified"
    lines = [f"| problem | B | evaluations/s | ms per call | feasible | {head} | {cert} |",
             "|---|---|---|---|---|" + "---|" * (len(STAGES) + 4)]
    print("\n".join(lines))
    for pid in args.problems:
        for batch in args.batches:
            r = bench(pid, batch, args.repeats)
            shares = " | ".join(f"{100 * v:.0f}" for v in r["shares"].values())
            lines.append(
                f"| {pid} | {batch} | {r['rate']:.0f} | {r['ms_per_call']:.2f} | "
                f"{100 * r['feasible']:.0f} % | {shares} | {r['certify_ms_per_call']:.2f} | "
                f"{r['certify_ms_per_row']:.3f} | {r['certified_rate']:.0f} |".replace("nan", "-")
            )
            print(lines[-1])
    if args.markdown:
        bench_report.write_section("bench_evaluator", "The evaluator (one core)",
                                   intro + "\n" + "\n".join(lines), args.markdown)
    if args.profile:
        print(f"\ncProfile of {args.profile}, B = {args.profile_batch}:\n")
        print(profile(args.profile, args.profile_batch))


if __name__ == "__main__":
    main()
