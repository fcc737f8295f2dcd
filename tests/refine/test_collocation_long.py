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


def test_an_arm_reaching_over_a_table_is_separated_from_it_in_3d():
    from wmm_gym.geometry import collision
    from wmm_gym.refine import transcription as Tr
    from wmm_gym.refine.lines import _line_guess

    p = load_problem("mm7-shelf")
    m = Tr._Model(p, 0.02)
    goal = np.asarray(p.goal.q, float)
    Zc = np.zeros((m.nz, 1))
    Zc[: m.nq, 0] = goal
    L, gaps = _line_guess(m, Zc)
    table = max(range(len(p.obstacles)), key=lambda j: -p.obstacles[j].z_max)
    spatial = [i for i, pr in enumerate(m.pairs) if pr.heights is not None]
    assert spatial  # the hand over the table: its pairs by planes in 3-D
    for i in spatial:
        assert m.pairs[i].heights == (0.0, p.obstacles[table].z_max)
    # at the goal the hand is above the table: the 3-D separations are positive lower bounds
    # of the distances the collision module finds
    g0 = 1 + len(m.radii)
    sep = gaps[g0 + np.array(spatial), 0]
    margin = collision.configuration_margin(p, goal[None]).obstacle[0]
    assert np.all(sep > 0.0) and np.min(sep) <= margin + 1e-9
    # and the goal node's rows hold with those planes (the planar rows would not: the NLP
    # would be infeasible at its fixed goal)
    rows, _ = m.path_all(Zc[:, 0], np.zeros(m.nu), L[:, 0])
    rows = np.array(rows).ravel()
    lo, hi = m.all_rows.lo, m.all_rows.hi
    geo = np.isin(m.all_rows.group, g0 + np.array(spatial))
    assert np.all(rows[geo] >= lo[geo] - 1e-12) and np.all(rows[geo] <= hi[geo] + 1e-12)
    planar = Tr._Model(p, 0.02, ends=np.zeros((0, m.nq)))
    assert all(pr.heights is None for pr in planar.pairs)
    assert min(_line_guess(planar, Zc)[1][g0 : g0 + len(planar.pairs), 0]) < 0.0
