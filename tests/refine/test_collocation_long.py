"""The collocation on the shipped URDF robot mm7 (a prismatic lift and a 7-joint arm): a start
with its lift at the joint's lower bound (as mm7-shelf's) keeps the NLP feasible, and a short
mesh of a drive with the lift raised converges to a verified motion.

Oracles: the problem's own joint bounds and boundary configurations; the pipeline's
verification (the project's dynamics, the collision module's certified margins at ten times
the collocation's density, a forward simulation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wmm_gym.tasks import load_problem

DATA = Path(__file__).parent / "data"


def _blend(problem, T: float):
    """A rest-to-rest cubic blend of every coordinate from the start to the goal in T (the
    drive is straight ahead: the platform does not slip sideways)."""
    from wmm_gym.model import dynamics
    from wmm_gym.refine.types import Motion

    t = np.linspace(0.0, T, 401)
    s = t / T
    b, bd, bdd = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / T, (6 - 12 * s) / T**2
    q0, q1 = np.asarray(problem.start, float), np.asarray(problem.goal.q, float)
    q, qd, qdd = (q0 + b[:, None] * (q1 - q0), bd[:, None] * (q1 - q0),
                  bdd[:, None] * (q1 - q0))
    c = dynamics.coefficients(problem.robot, q[None], qd[None], qdd[None])
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=c.tau(1.0)[0], T=T)


@pytest.mark.parametrize("name", ["mm7-shelf", str(DATA / "mm7-open.toml"), "p2"])
def test_the_joint_rows_hold_at_the_boundary_configurations(name):
    from wmm_gym.refine import transcription as Tr

    p = load_problem(name)
    lo, hi = Tr._joint_bounds(p)
    lim = p.limits
    ends = [np.asarray(p.start, float)[3:], np.asarray(p.goal.q, float)[3:]]
    for q in ends:  # the fixed start and goal nodes satisfy their own rows
        assert np.all(lo <= q) and np.all(q <= hi)
    # tightened by the margin wherever the boundary configurations leave room for it
    room_lo = np.min(ends, axis=0) - lim.qa_min >= Tr._Q_MARGIN
    room_hi = lim.qa_max - np.max(ends, axis=0) >= Tr._Q_MARGIN
    assert np.allclose(lo[room_lo], lim.qa_min[room_lo] + Tr._Q_MARGIN)
    assert np.allclose(hi[room_hi], lim.qa_max[room_hi] - Tr._Q_MARGIN)
    assert np.all(lo >= lim.qa_min) and np.all(hi <= lim.qa_max)
    if name == "mm7-shelf":  # its lift starts down, at the bound
        assert p.start[3] == lim.qa_min[0] and lo[0] == lim.qa_min[0]


@pytest.mark.slow
def test_a_seven_joint_arm_with_a_lift_collocates_and_verifies_on_a_short_mesh():
    from wmm_gym.refine.pipeline import _collocation_stage

    p = load_problem(str(DATA / "mm7-open.toml"))
    assert p.robot.na == 8 and p.start[3] == p.limits.qa_min[0]
    warm = _blend(p, 4.0)
    rep, dense = _collocation_stage(p, warm, verify_opts={"forward": True},
                                    budget={"nodes": 4, "mesh_levels": 0, "max_iter": 500})
    assert rep.ok and dense is not None, rep.reason
    assert rep.verify.ok and rep.T < 0.6 * warm.T
