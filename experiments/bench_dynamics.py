"""Benchmark: batched dynamics coefficients against a per-sample Pinocchio loop.

Run from the repository root (the Pinocchio model, experiments/pinocchio_models.py, is also the
tests' oracle)::

    python -m experiments.bench_dynamics [--batch 256] [--samples 200] [--repeats 7]
        [--markdown [FILE]]

For each robot it times ``wmm_gym.model.dynamics.coefficients`` on a (B, S) batch (best of several
repeats) and a Python loop that does the same job with Pinocchio for one sample at a time:
``rnea`` (inertial + gravity torques), ``computeGeneralizedGravity`` (gravity part) and
``computeCentroidalMomentumTimeVariation`` (force and moment for the ZMP). The loop is given every
advantage: its inputs are prepared and its outputs projected outside the timed loop, and it runs
on a subset of the samples (its cost per sample does not depend on the batch). Prints a markdown
table of samples per second and the ratio, plus the largest difference between the two results;
``--markdown`` also writes it into docs/benchmarks.md (:mod:`experiments.bench_report`).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from experiments import bench_report  # noqa: E402


def _pin_one_core() -> str:
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    except (AttributeError, OSError):
        return "not pinned"


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_robot(name: str, B: int, S: int, repeats: int, n_pin: int, seed: int = 0) -> dict:
    import pinocchio as pin

    from experiments.pinocchio_models import build, random_states
    from wmm_gym.model import load_robot
    from wmm_gym.model.dynamics import coefficients

    robot = load_robot(name)
    rng = np.random.default_rng(seed)
    q, q_xi, q_xixi, (v, vd, thd, thdd) = random_states(robot, rng, (B, S))
    coefficients(robot, q, q_xi, q_xixi)  # trace the robot's program once (cached)
    t_batch = _best(lambda: coefficients(robot, q, q_xi, q_xixi), repeats)

    # the Pinocchio loop on the first n_pin samples, inputs prepared outside the loop
    pr = build(robot)
    model, data = pr.model, pr.data
    flat = lambda a: a.reshape((B * S,) + a.shape[2:])[:n_pin]  # noqa: E731
    qs, qd1, qd2 = flat(q), flat(q_xi), flat(q_xixi)
    vs, vds, ths, thds = flat(v), flat(vd), flat(thd), flat(thdd)
    q_pin = np.array([pr.q_pin(x) for x in qs])
    v_pin = np.array([pr.S @ pr.nu_of(vs[i], ths[i], qd1[i, 3:]) for i in range(n_pin)])
    a_pin = np.array([pr.S @ pr.nu_of(vds[i], thds[i], qd2[i, 3:]) for i in range(n_pin)])
    tau_all = np.empty((n_pin, model.nv))
    grav = np.empty((n_pin, model.nv))
    dh = np.empty((n_pin, 6))
    com = np.empty((n_pin, 3))

    def pin_loop():
        for i in range(n_pin):
            tau_all[i] = pin.rnea(model, data, q_pin[i], v_pin[i], a_pin[i])
            grav[i] = pin.computeGeneralizedGravity(model, data, q_pin[i])
            dh[i] = pin.computeCentroidalMomentumTimeVariation(
                model, data, q_pin[i], v_pin[i], a_pin[i]
            ).vector
            com[i] = data.com[0]

    t_pin = _best(pin_loop, max(1, repeats // 2))

    # agreement on the looped samples: D_tau and Q_tau after projection S^T
    co = coefficients(robot, q, q_xi, q_xixi)
    D_ref, Q_ref = (tau_all - grav) @ pr.S, grav @ pr.S
    D, Q = flat(co.D_tau), flat(co.Q_tau)
    scale = np.abs(D_ref).max()
    err = max(np.abs(D - D_ref).max(), np.abs(Q - Q_ref).max()) / scale
    return {
        "robot": name,
        "batched": B * S / t_batch,
        "ms_per_call": 1e3 * t_batch,
        "pinocchio": n_pin / t_pin,
        "ratio": (B * S / t_batch) / (n_pin / t_pin),
        "max_rel_diff": err,
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256, help="B, candidates per call")
    p.add_argument("--samples", type=int, default=200, help="S, samples per candidate")
    p.add_argument("--repeats", type=int, default=7, help="timed repeats (best of)")
    p.add_argument("--pin-samples", type=int, default=10240, help="samples in the Pinocchio loop")
    p.add_argument("--robots", nargs="+", default=["wmm1", "wmm2", "wmm3"])
    bench_report.add_argument(p)
    args = p.parse_args(argv)
    where = _pin_one_core()
    n_pin = min(args.pin_samples, args.batch * args.samples)
    head = (
        f"B = {args.batch}, S = {args.samples}, best of {args.repeats}; {where}; "
        f"Pinocchio loop over {n_pin} samples; load average {os.getloadavg()[0]:.1f} at the start"
    )
    print(head + "\n")
    lines = [
        "| robot | batched (samples/s) | batched (ms per call) | Pinocchio loop (samples/s) "
        "| ratio | max rel. difference |",
        "|---|---|---|---|---|---|",
    ]
    print("\n".join(lines))
    for name in args.robots:
        r = bench_robot(name, args.batch, args.samples, args.repeats, n_pin)
        lines.append(
            f"| {r['robot']} | {r['batched']:.3g} | {r['ms_per_call']:.1f} | "
            f"{r['pinocchio']:.3g} | {r['ratio']:.1f}x | {r['max_rel_diff']:.1e} |"
        )
        print(lines[-1], flush=True)
    if args.markdown is not None:
        bench_report.write_section(
            "bench_dynamics", "Batched dynamics coefficients against a per-sample Pinocchio loop",
            head + "\n\n" + "\n".join(lines), args.markdown,
        )


if __name__ == "__main__":
    main()
