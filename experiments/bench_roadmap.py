"""Benchmark of the corridor's roadmap on crowded floors: the time to find the milestones and
to build the evaluator (which finds them) at the problem files' limits.

``python -m experiments.bench_roadmap`` (defaults: ``--obstacles 16,64,256``, 64-sided polygons
of radius 0.2 to 0.6 m at random on a 30 m square floor, p2's robot from one corner to the
opposite one, 40 platform nodes, seed 0): one table row per obstacle count, with the
visibility graph's nodes, the edges its search tested and whether it gave way to the grid path
(:data:`wmm_gym.rpa.roadmap.MAX_EDGE_TESTS`). ``--evaluator`` also times ``Evaluator(problem)``
to its end (built, or refused for want of a free initial guess). ``--markdown [FILE]`` also
writes the table into docs/benchmarks.md (:mod:`experiments.bench_report`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np


def crowded_floor(n: int, vertices: int = 64, seed: int = 0, floor: float = 30.0,
                  platform_nodes: int | None = None):  # fmt: skip
    """p2 on a ``floor`` m square floor with ``n`` regular ``vertices``-gons of radius 0.2 to
    0.6 m at random (none within 1.5 m of the start or goal), start and goal 1.5 m from
    opposite corners; ``platform_nodes``: its discretisation.np (default p2's)."""
    from wmm_gym.tasks import Goal, load_problem
    from wmm_gym.tasks.problem import Obstacle

    base = load_problem("p2")
    rng = np.random.default_rng(seed)
    start = np.array(base.start, dtype=float)
    start[:2] = 1.5, 1.5
    goal = np.array(base.goal.q, dtype=float)
    goal[:2] = floor - 1.5, floor - 1.5
    obstacles: list[Obstacle] = []
    while len(obstacles) < n:
        r = rng.uniform(0.2, 0.6)
        c = rng.uniform(r, floor - r, 2)
        if min(np.hypot(*(c - start[:2])), np.hypot(*(c - goal[:2]))) < r + 1.5:
            continue
        ang = np.linspace(0.0, 2 * np.pi, vertices, endpoint=False) + rng.uniform(0, 1)
        v = c + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        obstacles.append(Obstacle(kind="polygon", vertices=v, z_max=2.0))
    disc = base.discretisation
    if platform_nodes is not None:
        disc = dataclasses.replace(disc, platform_nodes=platform_nodes)
    return dataclasses.replace(base, id=f"crowded-{n}", floor=(floor, floor),
                               obstacles=tuple(obstacles), start=start, discretisation=disc,
                               goal=Goal("config", q=goal), milestones=None)  # fmt: skip


def measure(problem, evaluator: bool = False) -> dict:
    """Seconds to the milestones (and to the evaluator), with the search's counts."""
    from wmm_gym.rpa import roadmap
    from wmm_gym.rpa.goal import nominal_at

    free = roadmap._Free(problem, roadmap.platform_radius(problem) + roadmap.MARGIN)
    start, goal = problem.start[:2], nominal_at(problem).xy
    nodes = len(roadmap._visibility_nodes(problem, free, start, goal)[0])
    tested = [0]
    found = roadmap._visibility_path(problem, free, start, goal, tested=tested)
    t0 = time.perf_counter()
    ms = roadmap.milestones(problem, nominal_at(problem).xy)
    row = {"nodes": nodes, "milestones": len(ms), "edges_tested": tested[0],
           "grid": found is None, "milestones_s": time.perf_counter() - t0}  # fmt: skip
    if evaluator:
        from wmm_gym.rpa.evaluator import Evaluator

        t0 = time.perf_counter()
        try:
            Evaluator(problem)
            row["evaluator"] = "built"
        except ValueError:  # too few platform nodes find no free initial guess on such a floor
            row["evaluator"] = "no initial guess"
        row["evaluator_s"] = time.perf_counter() - t0
    return row


def table(rows: list[tuple[int, dict]], evaluator: bool) -> str:
    head = "| obstacles | nodes | edges tested | grid path | milestones | milestones (s) |"
    rule = "|---|---|---|---|---|---|"
    if evaluator:
        head, rule = head + " evaluator | evaluator (s) |", rule + "---|---|"
    lines = [head, rule]
    for n, r in rows:
        extra = f" {r['evaluator']} | {r['evaluator_s']:.1f} |" if evaluator else ""
        lines.append(f"| {n} | {r['nodes']} | {r['edges_tested']} | "
                     f"{'yes' if r['grid'] else 'no'} | {r['milestones']} | "
                     f"{r['milestones_s']:.2f} |{extra}")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from experiments import bench_report

    ap = argparse.ArgumentParser(prog="python -m experiments.bench_roadmap")
    ap.add_argument("--obstacles", default="16,64,256", help="comma-separated counts")
    ap.add_argument("--vertices", type=int, default=64)
    ap.add_argument("--platform-nodes", type=int, default=40,
                    help="the problem's discretisation.np (p2's 7 cannot follow a 40 m route)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--evaluator", action="store_true", help="also time Evaluator(problem)")
    bench_report.add_argument(ap)
    args = ap.parse_args(argv)
    load = f"load average {os.getloadavg()[0]:.1f} at the start"
    print(load)
    rows = []
    for n in (int(k) for k in args.obstacles.split(",")):
        problem = crowded_floor(n, args.vertices, args.seed, platform_nodes=args.platform_nodes)
        rows.append((n, measure(problem, args.evaluator)))
        print(table(rows[-1:], args.evaluator).splitlines()[-1], flush=True)
    text = table(rows, args.evaluator)
    print(text)
    if args.markdown is not None:
        bench_report.write_section(
            "bench_roadmap", "The corridor's roadmap on crowded floors (64-gons on a 30 m floor)",
            load + "\n\n" + text, args.markdown,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
