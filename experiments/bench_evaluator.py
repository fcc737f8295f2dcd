"""Benchmark: evaluations per second of the RPA fitness on one core, with the share of each stage,
for the reference (numpy) and the compiled backends side by side.

Run from the repository root::

    python -m experiments.bench_evaluator [--problems p2 p4-zmp p7 mm7-reach]
        [--batches 1 16 64 256] [--repeats 7] [--clock wall|cpu]
        [--cmaes-problems p1 p2 ...] [--cmaes-budget 3000] [--profile p2] [--profile-batch 256]
        [--profile-backend numpy|compiled] [--profile-certify]
        [--threads N [--thread-batches 64 256] [--threads-only]]

For each problem and batch size B it times ``Evaluator.evaluate`` of both backends on a fixed
workload (B = 1: 64 candidates evaluated one at a time; larger B: one batch of B candidates):
the corridor's initial guess perturbed by N(0, 0.2^2) per coordinate and clipped to the box, a
mix of feasible and infeasible candidates like a search population. Each call is timed
``--repeats`` times, the backends' passes interleaved so that both see the same load, and its
best time kept (on a machine shared with other jobs the best is the least disturbed; ``--clock
cpu`` counts this process's CPU time instead of the wall's). Then the same calls are repeated
with the evaluator's own stage calls wrapped in timers (:func:`timed_stages`):
``parametrisation.profiles``, ``collision_model.margins``, the backend's ``coefficients`` and
the evaluator's clipper; "rest" is the rest of the call (input checks, joint and curvature
bounds, the graded cost). Threads are limited to one (BLAS) and the process is pinned to one
core where the OS allows.

The certification columns time ``Evaluator.certify`` given each call's evaluation (so only the
certification of its feasible rows between samples, :mod:`wmm_gym.rpa.certify`): per call, per
feasible row, and the evaluation rate a search would have if every feasible row were certified
inside the evaluation (the searches do not: only the rows that may beat the best so far are).

The cmaes table gives the evaluations per second of a cmaes run (its defaults, seed 0, from the
initial guess) on each problem with either backend: the rate the budgets of
:mod:`experiments.defaults` are planned on.

``--threads N`` adds a table of the compiled backend with N threads per evaluator
(``Evaluator(..., threads=N)``, :mod:`wmm_gym.rpa.threads`) against one, at the batch sizes
``--thread-batches`` (default 64 and 256): evaluations per second of ``evaluate``, of
``certify`` given the evaluation, and of both, the two evaluators' passes interleaved, on every
core the process may use (not pinned: the table says how many), whether the two gave the
same bits, and the share of one thread's CPU time spent in kernels that release the GIL
(:func:`kernel_share`: with Amdahl's law, the most threads can gain). ``--threads-only``
skips the other tables; with ``--markdown`` it has a section of its own.

``--profile P`` also runs cProfile on the batched path of problem P (``--profile-backend``, with
the certification of each batch if ``--profile-certify``) and prints the top entries by internal
time.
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
from experiments.defaults import REPRODUCED_PROBLEMS  # noqa: E402

STAGES = ("profiles", "collision", "dynamics", "clipping")
BACKENDS = ("numpy", "compiled")  # the reference first
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def clock() -> float:
    """Seconds of the clock ``--clock`` chose: wall time, or this process's CPU time (less
    disturbed on a machine shared with other jobs, though they still share its caches)."""
    return _CLOCK[0]()


_CLOCK = [time.perf_counter]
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
    ``at_knots``), ``collision_model.margins``, its backend's ``coefficients`` and its clipper
    are wrapped in timers (a few microseconds each)."""
    acc = dict.fromkeys(STAGES, 0.0)

    def timer(fn, key):
        def wrapped(*args, **kwargs):
            t0 = clock()
            out = fn(*args, **kwargs)
            acc[key] += clock() - t0
            return out

        return wrapped

    targets = [
        (ev.parametrisation, "decode", "profiles"),
        (ev.parametrisation, "sample", "profiles"),
        (ev.parametrisation, "at_knots", "profiles"),
        (ev.collision_model, "margins", "collision"),
        (ev, "coefficients", "dynamics"),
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


def _best_calls(ev, batches: list[np.ndarray], fn) -> np.ndarray:
    """Seconds of one pass of ``fn(ev, X, j)`` over the batches, per call."""
    out = np.empty(len(batches))
    for j, X in enumerate(batches):
        t0 = clock()
        fn(ev, X, j)
        out[j] = clock() - t0
    return out


def bench(pid: str, batch: int, repeats: int, backends=BACKENDS) -> dict[str, dict]:
    """Evaluations per second and stage shares of problem ``pid`` at batch size ``batch``, per
    backend; the backends' passes interleaved, so that both see the same load."""
    from wmm_gym.rpa.evaluator import Evaluator

    evs = {b: Evaluator(pid, backend=b) for b in backends}
    batches = workload(evs[backends[0]], batch)
    n = sum(len(X) for X in batches)
    evals = {b: [ev.evaluate(X) for X in batches] for b, ev in evs.items()}  # warm, and kept
    for b, ev in evs.items():
        ev.certify(batches[0], evals[b][0])  # warm (builds the certifier)
    # plain evaluations, then the certification of the feasible rows between samples given
    # each call's evaluation: each call at its least disturbed pass
    plain = {b: np.full(len(batches), np.inf) for b in backends}
    cert = {b: np.full(len(batches), np.inf) for b in backends}
    for _ in range(repeats):
        for b, ev in evs.items():
            plain[b] = np.minimum(plain[b], _best_calls(ev, batches, lambda e, X, j: e.evaluate(X)))
            cert[b] = np.minimum(cert[b], _best_calls(
                ev, batches, lambda e, X, j, b=b: e.certify(X, evals[b][j])))  # fmt: skip
    out = {}
    for b, ev in evs.items():
        total, c = float(plain[b].sum()), float(cert[b].sum())
        n_feasible = int(sum(e.feasible.sum() for e in evals[b]))
        out[b] = {
            "problem": pid,
            "batch": batch,
            "backend": b,
            "rate": n / total,
            "ms_per_call": 1e3 * total / len(batches),
            "feasible": n_feasible / n,
            "shares": _shares(ev, batches, repeats),
            "certify_ms_per_call": 1e3 * c / len(batches),
            "certify_ms_per_row": 1e3 * c / n_feasible if n_feasible else float("nan"),
            "certified_rate": n / (total + c),
        }
    return out


def _shares(ev, batches: list[np.ndarray], repeats: int) -> dict[str, float]:
    """The share of each stage in the evaluations of the batches (timed calls, each from its
    least disturbed pass)."""
    best = {k: 0.0 for k in (*STAGES, "rest")}
    with timed_stages(ev) as acc:
        for X in batches:
            runs = []
            for _ in range(repeats):
                before = dict(acc)
                t0 = clock()
                ev.evaluate(X)
                runs.append((clock() - t0, {k: acc[k] - before[k] for k in STAGES}))
            t, parts = min(runs, key=lambda run: run[0])
            for k in STAGES:
                best[k] += parts[k]
            best["rest"] += t - sum(parts.values())
    timed = sum(best.values())
    return {k: v / timed for k, v in best.items()}


def bench_threads(pid: str, batch: int, repeats: int, threads: int) -> dict:
    """The compiled backend on problem ``pid``, one batch of ``batch`` rows: evaluations per
    second of 1 and of ``threads`` threads (plain, certified given the evaluation, both), the
    passes interleaved, each at its least disturbed; ``same``: both gave the same bits."""
    from wmm_gym.rpa.evaluator import Evaluator

    counts = (1, threads)
    evs = {t: Evaluator(pid, backend="compiled", threads=t) for t in counts}
    (X,) = workload(evs[1], batch)[:1]
    evals = {t: ev.evaluate(X) for t, ev in evs.items()}  # warm, and kept
    certs = {t: ev.certify(X, evals[t]) for t, ev in evs.items()}  # warm (the certifier)
    same = all(
        np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True)
        for a, b in ((evals[1], evals[threads]), (certs[1], certs[threads]))
        for f in ("cost", "T", "J", "T_eval")
    ) and all(np.array_equal(certs[1].margins[k], certs[threads].margins[k], equal_nan=True)
              for k in certs[1].margins)  # fmt: skip
    plain, cert = dict.fromkeys(counts, np.inf), dict.fromkeys(counts, np.inf)
    for _ in range(repeats):
        for t, ev in evs.items():
            plain[t] = min(plain[t], _best_calls(ev, [X], lambda e, X, j: e.evaluate(X))[0])
            cert[t] = min(cert[t], _best_calls(
                ev, [X], lambda e, X, j, t=t: e.certify(X, evals[t]))[0])  # fmt: skip
    return {"problem": pid, "batch": batch, "threads": threads, "same": same,
            "feasible": float(evals[1].feasible.mean()),
            **{f"rate_{t}": batch / plain[t] for t in counts},
            **{f"certify_{t}": batch / cert[t] for t in counts},
            **{f"both_{t}": batch / (plain[t] + cert[t]) for t in counts}}  # fmt: skip


#: the compiled kernels called from Python (all ``nogil=True``): (module, attribute)
NOGIL_KERNELS = (("profiles", "_profile_rows"), ("profiles", "_point_rows"),
                 ("profiles", "_decode_rows"), ("collision_kernels", "path_margins"),
                 ("clipping", "_clip_rows"), ("checks", "_check_rows"), ("certify", "_peaks"),
                 ("dynamics", "_run"))  # fmt: skip


@contextlib.contextmanager
def kernel_clock():
    """Within the block, the CPU seconds spent in the compiled kernels that release the GIL
    (:data:`NOGIL_KERNELS` and the robots' generated dynamics) are added up in the list
    yielded (one float)."""
    import importlib

    from wmm_gym.compiled import dynamics

    spent = [0.0]

    def timed(fn):
        def wrapped(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[0] += time.process_time() - t0

        return wrapped

    saved = [(importlib.import_module(f"wmm_gym.compiled.{m}"), name) for m, name in NOGIL_KERNELS]
    saved = [(mod, name, getattr(mod, name)) for mod, name in saved]
    robots = [(rob, rob.run) for rob in dynamics._ROBOTS.values() if rob.run is not None]
    try:
        for mod, name, fn in saved:
            setattr(mod, name, timed(fn))
        for rob, fn in robots:
            rob.run = timed(fn)
        yield spent
    finally:
        for mod, name, fn in saved:
            setattr(mod, name, fn)
        for rob, fn in robots:
            rob.run = fn


def kernel_share(pid: str, batch: int, calls: int = 5) -> dict[str, float]:
    """The share of this process's CPU time in kernels that release the GIL, one thread:
    of ``evaluate`` and of ``certify`` given the evaluation, ``calls`` calls on one batch
    (what bounds the gain of threads: Amdahl's law)."""
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(pid, backend="compiled", threads=1)
    (X,) = workload(ev, batch)[:1]
    e = ev.evaluate(X)
    ev.certify(X, e)  # warm: the kernels loaded, the generated dynamics compiled if cached
    out = {}
    with kernel_clock() as spent:
        for what in ("evaluate", "certify"):
            before, t0 = spent[0], time.process_time()
            for _ in range(calls):
                ev.evaluate(X) if what == "evaluate" else ev.certify(X, e)
            out[what] = (spent[0] - before) / (time.process_time() - t0)
    return out


def _threads_table(args, cores: set[int] | None) -> tuple[str, list[str]]:
    """The intro and lines of the ``--threads`` table (on ``cores``: the affinity restored)."""
    where = "not pinned"
    if cores is not None:
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setaffinity(0, cores)
            where = f"on {len(cores)} cores ({os.cpu_count()} in the machine)"
    N = args.threads
    intro = (f"compiled backend, 1 thread against {N} per evaluator (rows in contiguous chunks); "
             f"best of {args.repeats} passes ({args.clock} clock), interleaved; {where}; "
             f"1 BLAS thread; {_load()} at the start\n")  # fmt: skip
    lines = [f"| problem | B | feasible | evaluate/s: 1 | {N} | ratio | certify/s: 1 | {N} | "
             f"ratio | both/s: 1 | {N} | ratio | same bits | evaluate, certify: CPU in nogil "
             "kernels |", "|---|" * 14]  # fmt: skip
    lines[-1] = lines[-1].replace("||", "|")
    print(intro + "\n" + "\n".join(lines))
    for pid in args.problems:
        for batch in args.thread_batches:
            r = bench_threads(pid, batch, args.repeats, N)
            cells = " | ".join(f"{r[f'{k}_1']:.0f} | {r[f'{k}_{N}']:.0f} | "
                               f"{r[f'{k}_{N}'] / r[f'{k}_1']:.2f}"
                               for k in ("rate", "certify", "both"))  # fmt: skip
            share = kernel_share(pid, batch)
            lines.append(f"| {pid} | {batch} | {100 * r['feasible']:.0f} % | {cells} | "
                         f"{'yes' if r['same'] else 'NO'} | {100 * share['evaluate']:.0f} %, "
                         f"{100 * share['certify']:.0f} % |")  # fmt: skip
            print(lines[-1], flush=True)
    return intro, lines


def cmaes_rates(pid: str, budget: int, backends=BACKENDS) -> dict[str, float]:
    """Evaluations per second of cmaes (its defaults, seed 0) from the initial guess, per
    backend (the runs alternate; the same evaluations, as the backends agree)."""
    import optimisers
    from wmm_gym.rpa.evaluator import Evaluator

    rates = {}
    for b in backends:
        ev = Evaluator(pid, backend=b)
        ev.certify(ev.initial_guess()[None])  # warm: compiled kernels, certifier
        optimisers.minimize("cmaes", ev, budget=20, seed=0)  # warm: the method's imports
        t0 = clock()
        result = optimisers.minimize("cmaes", ev, budget=budget, seed=0)
        rates[b] = result.evaluations / (clock() - t0)
    return rates


def profile(pid: str, batch: int, calls: int = 20, top: int = 25, backend: str = "numpy",
            certify: bool = False) -> str:
    """cProfile's top ``top`` entries by internal time over ``calls`` evaluations of a batch
    with ``backend`` (each followed by its certification when ``certify``)."""
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(pid, backend=backend)
    (X,) = workload(ev, batch)[:1]
    ev.certify(X)  # warm caches (traced dynamics program, prepared geometry, kernels)
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(calls):
        e = ev.evaluate(X)
        if certify:
            ev.certify(X, e)
    pr.disable()
    out = io.StringIO()
    pstats.Stats(pr, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def _load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def _row(r: dict) -> str:
    shares = " | ".join(f"{100 * v:.0f}" for v in r["shares"].values())
    return (
        f"| {r['problem']} | {r['batch']} | {r['backend']} | {r['rate']:.0f} | "
        f"{r['ms_per_call']:.3f} | {100 * r['feasible']:.0f} % | {shares} | "
        f"{r['certify_ms_per_call']:.3f} | {r['certify_ms_per_row']:.3f} | "
        f"{r['certified_rate']:.0f} |".replace("nan", "-")
    )


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problems", nargs="+", default=["p2", "p4-zmp", "p7", "mm7-reach"])
    p.add_argument("--batches", nargs="+", type=int, default=[1, 16, 64, 256])
    p.add_argument("--repeats", type=int, default=7, help="timed passes (best of)")
    p.add_argument("--cmaes-problems", nargs="*", default=list(REPRODUCED_PROBLEMS),
                   help="problems of the cmaes rates (none: skip them)")
    p.add_argument("--cmaes-budget", type=int, default=3000, help="evaluations per cmaes run")
    p.add_argument("--clock", choices=tuple(CLOCKS), default="wall",
                   help="time calls by the wall clock or by this process's CPU time")
    p.add_argument("--profile", metavar="PROBLEM", help="cProfile the batched path of PROBLEM")
    p.add_argument("--profile-batch", type=int, default=256)
    p.add_argument("--profile-backend", choices=BACKENDS, default="numpy")
    p.add_argument("--profile-certify", action="store_true",
                   help="profile the certification of each evaluated batch too")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="add a table of the compiled backend with N threads against one")
    p.add_argument("--thread-batches", nargs="+", type=int, default=[64, 256])
    p.add_argument("--threads-only", action="store_true",
                   help="only the --threads table (and --profile)")
    bench_report.add_argument(p)
    args = p.parse_args(argv)
    if args.threads is not None and not 1 <= args.threads <= 64:
        p.error(f"--threads {args.threads} must be in [1, 64]")
    if args.threads_only and args.threads is None:
        p.error("--threads-only needs --threads N")
    if any(b < 1 for b in args.batches) or args.repeats < 1 or args.cmaes_budget < 1:
        p.error(f"batches {args.batches}, repeats {args.repeats} and cmaes budget "
                f"{args.cmaes_budget} must be >= 1")  # fmt: skip
    cores = None
    with contextlib.suppress(AttributeError, OSError):
        cores = set(os.sched_getaffinity(0))
    _CLOCK[0] = CLOCKS[args.clock]
    if not args.threads_only:
        _one_core_tables(args)
    if args.threads is not None:
        intro, lines = _threads_table(args, cores)
        if args.markdown:
            bench_report.write_section("bench_evaluator_threads", "The compiled evaluator's "
                                       "threads", intro + "\n" + "\n".join(lines),
                                       args.markdown)  # fmt: skip
    if args.profile:
        print(f"\ncProfile of {args.profile}, B = {args.profile_batch}, "
              f"{args.profile_backend}{', certified' if args.profile_certify else ''}:\n")
        print(profile(args.profile, args.profile_batch, backend=args.profile_backend,
                      certify=args.profile_certify))


def _one_core_tables(args) -> None:
    """The per-stage table of both backends and the cmaes rates, pinned to one core."""
    where = _pin_one_core()
    load = _load()
    intro = (f"default sampling, best of {args.repeats} passes ({args.clock} clock), the backends "
             f"interleaved; {where}; 1 BLAS thread; {load} at the start\n")  # fmt: skip
    print(intro)
    head = " | ".join(f"{k} %" for k in (*STAGES, "rest"))
    cert = "certify ms per call | certify ms per feasible row | evaluations/s if all certified"
    lines = [f"| problem | B | backend | evaluations/s | ms per call | feasible | {head} | "
             f"{cert} |", "|---|---|---|---|---|---|" + "---|" * (len(STAGES) + 4)]  # fmt: skip
    print("\n".join(lines))
    for pid in args.problems:
        for batch in args.batches:
            for r in bench(pid, batch, args.repeats).values():
                lines.append(_row(r))
                print(lines[-1], flush=True)
    if args.cmaes_problems:
        lines += ["", f"cmaes, {args.cmaes_budget} evaluations from the initial guess (seed 0), "
                  "evaluations/s:", "", "| problem | numpy | compiled | ratio |",
                  "|---|---|---|---|"]  # fmt: skip
        print("\n".join(lines[-5:]))
        for pid in args.cmaes_problems:
            r = cmaes_rates(pid, args.cmaes_budget)
            lines.append(f"| {pid} | {r['numpy']:.0f} | {r['compiled']:.0f} | "
                         f"{r['compiled'] / r['numpy']:.2f} |")  # fmt: skip
            print(lines[-1], flush=True)
    lines.append(f"\n{_load()} at the end")
    print(lines[-1])
    if args.markdown:
        bench_report.write_section("bench_evaluator", "The evaluator (one core)",
                                   intro + "\n" + "\n".join(lines), args.markdown)


if __name__ == "__main__":
    main()
