"""The collocation's self-collision rows of a spatial arm take a capsule against the platform as
the collision module does: its stadium times its height range (a prism), not the capsule.

Oracle: the collision module's exact self margin of single configurations
(:func:`wmm_gym.geometry.collision.configuration_margin`): the largest gap a separating plane of
the rows leaves is the signed distance of two convex bodies, so it never exceeds that margin,
and approaches it on a fine grid of planes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np

from wmm_gym.geometry import collision
from wmm_gym.refine import transcription as Tr
from wmm_gym.tasks import load_problem

DATA = Path(__file__).parent / "data"
CLEAR = 1e-3
#: a fast first-mesh optimum's configuration on ur5m-obstacles: the forearm slants from above
#: the platform's top to below its top edge, clear of it as a capsule, not as a prism
SLANTED = [2.3661, 0.34088, -1.5572, 0.63594, -1.8907, 0.0019674]


def _best_gaps(model: Tr._Model):
    """A function of q: (self pairs,) the largest gap beyond the clearance that a plane of a
    grid leaves between every self pair's rows at q (the offset beta chosen best per
    plane)."""
    qs, ls = ca.SX.sym("q", model.nq), ca.SX.sym("l", model.nl)
    phi, psi = (g.ravel() for g in np.meshgrid(np.linspace(-np.pi, np.pi, 120, endpoint=False),
                                              np.linspace(-0.5 * np.pi, 0.5 * np.pi, 61)))
    o = int(model.pair_at[-1])
    pairs = []
    for i, (e, lo, hi) in enumerate(_bounded_rows(model, qs, ls)):
        lines = np.zeros((model.nl, phi.size))
        lines[o + 3 * i], lines[o + 3 * i + 1] = phi, psi
        pairs.append((ca.Function("f", [qs, ls], [e]).map(phi.size), lines, lo, hi))

    def gaps(q: np.ndarray) -> np.ndarray:
        out = []
        for f, lines, lo, hi in pairs:
            v = np.array(f(np.tile(q[:, None], (1, phi.size)), lines))  # (rows, planes)
            up = np.min(np.where(np.isfinite(lo)[:, None], v - lo[:, None], np.inf), axis=0)
            down = np.max(np.where(np.isfinite(hi)[:, None], v - hi[:, None], -np.inf), axis=0)
            out.append(np.max(up - down))
        return np.array(out)

    return gaps


def _bounded_rows(model: Tr._Model, q, lines) -> list:
    """Per self pair: its rows' expressions and bounds (both bodies' sides)."""
    rows = model._separation_rows(q, lines, obstacle_side=True)
    return [(ca.vertcat(a[0], b[0]), *(np.r_[np.broadcast_to(a[j], a[0].shape[:1]),
                                                 np.broadcast_to(b[j], b[0].shape[:1])]
                                           for j in (1, 2)))
            for a, b in zip(rows[::2], rows[1::2], strict=True)]


def test_the_rows_against_the_platform_hold_a_capsule_as_its_prism():
    problem = dataclasses.replace(load_problem(str(DATA / "ur5m-obstacles.toml")), obstacles=())
    model = Tr._Model(problem, CLEAR)
    assert (-1, 2) in model.self_pairs  # the forearm against the platform is checked
    rng = np.random.default_rng(0)
    lim = problem.limits
    qs = [np.r_[0.0, 0.0, 0.0, SLANTED]]
    qs += [np.r_[0.0, 0.0, 0.0, rng.uniform(lim.qa_min, lim.qa_max)] for _ in range(4)]
    gaps = _best_gaps(model)
    for q in qs:
        margin = float(collision.configuration_margin(problem, q[None]).self[0])
        best = float(np.min(gaps(q))) + CLEAR  # the pairs' least signed distance
        assert best <= margin + 1e-9  # the rows never leave more room than the module sees
        if margin > 0 or q is qs[0]:  # (capsules deep in each other: the module's margin
            # is no penetration depth)
            assert best >= margin - 0.01  # and a grid of planes finds nearly all of it
    # the slanted forearm: a prism 6 cm deep into the platform's, no plane holds the rows
    margin = float(collision.configuration_margin(problem, qs[0][None]).self[0])
    assert margin < -0.05 and np.min(gaps(qs[0])) < -0.05
