"""``python -m wmm_gym.compiled``: compile the kernels ahead, into numba's cache.

The first use of ``backend="compiled"`` on a machine compiles every kernel (minutes of CPU);
later processes load them from the cache in about a second. Running this once after
installation (CI does, before the tests) moves that cost out of the first search. It evaluates
and certifies a few candidates of one problem of each kind: configuration goal, end-effector
goal, ZMP stability, a many-joint URDF robot with several bodies per link.
"""

from __future__ import annotations

import sys
import time

import numpy as np

#: one problem of each kind of kernel signature the evaluator meets
PROBLEMS = ("p2", "p5a", "p4-zmp", "mm7-shelf")


def warm(problems: tuple[str, ...] = PROBLEMS, out=sys.stderr) -> None:
    """Evaluate and certify candidates of each problem with the compiled backend."""
    from wmm_gym.compiled import dynamics
    from wmm_gym.rpa.evaluator import Evaluator

    for pid in problems:
        t0 = time.perf_counter()
        ev = Evaluator(pid, backend="compiled")
        rng = np.random.default_rng(0)
        X = np.clip(ev.initial_guess() + rng.normal(0.0, 0.1, (4, ev.dim)), -1.0, 1.0)
        ev.certify(X)
        ev.certify(X[0])
        print(f"compiled kernels ready for {pid} ({time.perf_counter() - t0:.0f} s)", file=out,
              flush=True)
    # The interpreter too: the robots without a generated compilation on disk run on it.
    t0 = time.perf_counter()
    robot = Evaluator(problems[0]).problem.robot
    q = np.zeros((1, 2, robot.nq))
    dynamics.coefficients(robot, q, q, q, interpreted=True)
    print(f"compiled dynamics interpreter ready ({time.perf_counter() - t0:.0f} s)", file=out,
          flush=True)


if __name__ == "__main__":
    warm()
