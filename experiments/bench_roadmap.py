"""Benchmark of the corridor's roadmap on crowded floors: the time to find the milestones and
to build the evaluator (which finds them) at the problem files' limits.

``python -m experiments.bench_roadmap`` (defaults: ``--obstacles 16,64,256``, 64-sided polygons
of radius 0.2 to 0.6 m at random on a 30 m square floor, p2's robot from one corner to the
opposite one, seed 0): one table row per obstacle count, with the visibility graph's nodes,
the edges its search tested and whether it gave way to the grid path
(:data:`wmm_gym.rpa.roadmap.MAX_EDGE_TESTS`). ``--evaluator`` also times ``Evaluator(problem)``
to its end (built, or refused for want of a free initial guess: p2's few platform nodes across
a crowded 30 m floor).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np


def crowded_floor(n: int, vertices: int = 64, floor: float = 30.0, seed: int = 0):
    """p2 on a ``floor`` m square floor with ``n`` regular ``vertices``-gons of radius 0.2 to
    0.6 m at random (none within 1.5 m of the start or goal), start and goal 1.5 m from
    opposite corners."""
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
    return dataclasses.replace(base, id=f"crowded-{n}", floor=(floor, floor),
                               obstacles=tuple(obstacles), start=start,
                               goal=Goal("config", q=goal), milestones=None)  # fmt: skip


def measure(problem, evaluator: bool = False) -> dict:
    """Seconds to the milestones (and to the evaluator), with the search's counts."""
    from wmm_gym.rpa import roadmap

    tested: list[int] = []
    visible = roadmap._Edges.visible

    def counting(self, free, pts, trim, k, count):  # the search's own counter, kept
        out = visible(self, free, pts, trim, k, count)
        tested[:] = count
        return out

    roadmap._Edges.visible = counting
    try:
        free = roadmap._Free(problem, roadmap.platform_radius(problem) + roadmap.MARGIN)
        nodes = len(roadmap._visibility_nodes(problem, free, problem.start[:2],
                                              roadmap.goal_position(problem))[0])  # fmt: skip
        t0 = time.perf_counter()
        ms = roadmap.milestones(problem)
        row = {"nodes": nodes, "milestones": len(ms), "edges_tested": tested[0] if tested else 0,
               "milestones_s": time.perf_counter() - t0}  # fmt: skip
    finally:
        roadmap._Edges.visible = visible
    row["grid"] = row["edges_tested"] > roadmap.MAX_EDGE_TESTS
    if evaluator:
        from wmm_gym.rpa.evaluator import Evaluator

        t0 = time.perf_counter()
        try:
            Evaluator(problem)
            row["evaluator"] = "built"
        except ValueError:  # p2's few nodes find no free initial guess across such a floor
            row["evaluator"] = "no initial guess"
        row["evaluator_s"] = time.perf_counter() - t0
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.bench_roadmap")
    ap.add_argument("--obstacles", default="16,64,256", help="comma-separated counts")
    ap.add_argument("--vertices", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--evaluator", action="store_true", help="also time Evaluator(problem)")
    args = ap.parse_args(argv)
    print("| obstacles | nodes | edges tested | grid path | milestones | milestones s |"
          + (" evaluator | evaluator s |" if args.evaluator else ""))  # fmt: skip
    print("|---|---|---|---|---|---|" + ("---|---|" if args.evaluator else ""))
    for n in (int(k) for k in args.obstacles.split(",")):
        r = measure(crowded_floor(n, args.vertices, seed=args.seed), args.evaluator)
        extra = f" {r['evaluator']} | {r['evaluator_s']:.1f} |" if args.evaluator else ""
        print(f"| {n} | {r['nodes']} | {r['edges_tested']} | {'yes' if r['grid'] else 'no'} | "
              f"{r['milestones']} | {r['milestones_s']:.1f} |{extra}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
