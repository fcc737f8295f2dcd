"""Direct collocation (wmm_gym.refine.collocation) and the dynamics on CasADi symbols.

Oracles: the numpy dynamics and kinematics of the project (the symbolic ones must equal them to
round-off), the closed-form minimum time of a straight bang-bang drive, and, for p1, the
project's numpy dynamics evaluated on the returned motion resampled densely.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wmm_gym.geometry.collision import capsule_endpoints
from wmm_gym.model import dynamics, load_robot
from wmm_gym.model.kinematics import ee_state, world_frames
from wmm_gym.refine import symbolic
from wmm_gym.refine.collocation import CollocationResult, collocate
from wmm_gym.refine.types import Motion
from wmm_gym.tasks import load_problem

ROBOTS = ["wmm1", "wmm2", "wmm3"]


@pytest.mark.parametrize("name", ROBOTS)
def test_symbolic_dynamics_equal_numpy(name):
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    S = 40
    q, qd, qdd = (rng.uniform(-2.0, 2.0, (S, robot.nq)) for _ in range(3))
    # the platform obeys no lateral slip: (xdot, ydot) along the heading
    v = rng.uniform(-2.0, 2.0, S)
    qd[:, 0], qd[:, 1] = v * np.cos(q[:, 2]), v * np.sin(q[:, 2])
    coef = dynamics.coefficients(robot, q[None], qd[None], qdd[None])
    tau, F, N = (np.array(x).T for x in symbolic.dynamics_function(robot).map(S)(q.T, qd.T, qdd.T))
    for got, want in ((tau, coef.tau(1.0)[0]), (F, coef.force(1.0)[0]), (N, coef.moment(1.0)[0])):
        scale = max(1.0, np.abs(want).max())
        assert np.abs(got - want).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", ROBOTS)
def test_symbolic_kinematics_equal_numpy(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    kin = symbolic.kinematics_function(robot)
    for q in rng.uniform(-2.0, 2.0, (5, robot.nq)):
        caps, corners, ee, R = (np.array(x) for x in kin(q))
        a, b = capsule_endpoints(robot, q)
        np.testing.assert_allclose(caps[:, 0::2].T, a, atol=1e-12)
        np.testing.assert_allclose(caps[:, 1::2].T, b, atol=1e-12)
        np.testing.assert_allclose(ee.ravel(), ee_state(robot, q)[:3], atol=1e-12)
        W_R, _ = world_frames(robot, q)
        np.testing.assert_allclose(R, W_R[-1], atol=1e-12)
        c, s = math.cos(q[2]), math.sin(q[2])
        fp = robot.footprint
        want = np.stack([q[0] + c * fp[:, 0] - s * fp[:, 1], q[1] + s * fp[:, 0] + c * fp[:, 1]])
        np.testing.assert_allclose(corners, want, atol=1e-12)


def _straight_motion(robot, start, goal, T, n=400) -> Motion:
    """A smooth rest-to-rest straight drive (cubic blend), arm fixed: a warm start."""
    t = np.linspace(0.0, T, n)
    sg = t / T
    s, sd, sdd = 3 * sg**2 - 2 * sg**3, (6 * sg - 6 * sg**2) / T, (6 - 12 * sg) / T**2
    d = goal - start
    q = start + s[:, None] * d
    qd, qdd = sd[:, None] * d, sdd[:, None] * d
    q[:, 2:], qd[:, 2:], qdd[:, 2:] = start[2:], 0.0, 0.0
    tau = dynamics.coefficients(robot, q[None], qd[None], qdd[None]).tau(1.0)[0]
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=tau, T=T)


def straight_drive(obstacles=()):
    """wmm1 with its arm locked (rate bounds +-1e-9 rad/s) on a straight diagonal from (1, 1)
    to (5, 5): the problem, a smooth warm start of 4.5 s, and the bang-bang optimum
    T = 2 sqrt(d / a_max) with a_max = tau_max / (rw M / 2 + Iyw / rw)."""
    base = load_problem("p1")
    robot = base.robot
    start = np.array([1.0, 1.0, math.pi / 4, 0.0])
    goal = np.array([5.0, 5.0, math.pi / 4, 0.0])
    inf = np.inf
    limits = dataclasses.replace(
        base.limits, v_min=np.array([-inf, -inf, -1e-9]), v_max=np.array([inf, inf, 1e-9])
    )  # (as inequalities: equalities at every point would outnumber the variables)
    problem = dataclasses.replace(
        base, start=start, goal=dataclasses.replace(base.goal, q=goal), limits=limits,
        obstacles=tuple(obstacles),
    )
    a_max = robot.wheel_tau_max / (
        robot.wheel_radius * robot.total_mass / 2 + robot.wheel_spin_inertia / robot.wheel_radius
    )
    T_star = 2.0 * math.sqrt(math.hypot(4.0, 4.0) / a_max)
    return problem, _straight_motion(robot, start, goal, 4.5), T_star


@pytest.mark.slow
def test_straight_drive_is_bang_bang():
    """Both wheels at their torque bound, T the closed form (:func:`straight_drive`)."""
    problem, warm, T_star = straight_drive()
    robot = problem.robot
    goal = problem.goal.q
    res = collocate(problem, warm, nodes=24)
    assert isinstance(res, CollocationResult) and res.success, res.message
    tau_max = robot.wheel_tau_max
    assert abs(res.J - T_star) <= 5e-3 * T_star, (res.J, T_star)
    m = res.motion
    assert abs(m.T - res.J) < 1e-12
    # bang-bang: the wheels at +bound, then -bound, away from the switch
    mid = np.abs(m.t - m.T / 2) > 0.1 * m.T
    assert np.all(np.abs(np.abs(m.tau[mid, :2]) - tau_max) < 1e-3 * tau_max)
    np.testing.assert_allclose(m.q[-1], goal, atol=1e-6)
    np.testing.assert_allclose(m.qd[[0, -1]], 0.0, atol=1e-7)  # IPOPT tolerance


def _motion_checks(problem, m: Motion):
    """Dense resampling of the returned motion (10 x its own density, quintic Hermite in
    (q, qd, qdd): the controls are quadratic between the nodes, so a linear interpolation of
    qdd would err by more than the tolerance) checked by the numpy dynamics; consistency of q,
    qd, qdd."""
    from scipy.interpolate import BPoly

    t = np.linspace(0.0, m.T, 10 * len(m.t))
    poly = BPoly.from_derivatives(m.t, np.stack([m.q, m.qd, m.qdd], axis=1))
    q, qd, qdd = poly(t), poly.derivative(1)(t), poly.derivative(2)(t)
    robot = problem.robot
    tau = dynamics.coefficients(robot, q[None], qd[None], qdd[None]).tau(1.0)[0]
    lim = problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    excess = np.maximum(tau - lim.tau_max, lim.tau_min - tau) / ref
    # q is the integral of qd: trapezoid on the motion's own samples
    dq = np.cumsum(0.5 * (m.qd[1:] + m.qd[:-1]) * np.diff(m.t)[:, None], axis=0)
    np.testing.assert_allclose(m.q[1:] - m.q[0], dq, atol=1e-4)
    lateral = -m.qd[:, 0] * np.sin(m.q[:, 2]) + m.qd[:, 1] * np.cos(m.q[:, 2])
    assert np.abs(lateral).max() < 1e-12
    return excess.max()


@pytest.mark.slow
def test_p1_from_cmaes_reaches_target():
    import optimisers
    from wmm_gym import Evaluator

    ev = Evaluator("p1")
    r = optimisers.minimize("cmaes", ev, budget=3000, seed=0)
    tr = ev.trajectory(r.x, samples=1000)
    warm = Motion(t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, tau=tr.tau, T=tr.T)
    res = collocate(ev.problem, warm)
    assert res.success, res.message
    assert res.J <= 3.112, res.message
    assert res.J < tr.T
    assert _motion_checks(ev.problem, res.motion) <= 1e-4
    np.testing.assert_allclose(res.motion.q[-1], ev.problem.goal.q, atol=1e-5)
    np.testing.assert_allclose(res.motion.q[0], ev.problem.start, atol=1e-12)
    assert [n for n, _ in res.mesh] == sorted(n for n, _ in res.mesh)


@pytest.mark.slow
def test_p5a_mpp_with_stability_and_obstacles():
    """An MPP goal (end-effector pose, yaw fixed), the ZMP constraint and two obstacles: the
    motion reaches the end-effector goal at rest, stays stable (phi >= -1e-5 by the numpy
    dynamics) and collision-free by the project's collision module (grown margins)."""
    import optimisers
    from wmm_gym import Evaluator
    from wmm_gym.geometry.collision import collision_margins

    ev = Evaluator("p5a")
    r = optimisers.minimize("cmaes", ev, budget=3000, seed=0)
    tr = ev.trajectory(r.x, samples=1000)
    warm = Motion(t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, tau=tr.tau, T=tr.T)
    p = ev.problem
    res = collocate(p, warm, nodes=60, max_nodes=60)  # one mesh: the check, not the optimum
    m = res.motion
    # (its intervals split where the motion exceeded a bound between the points)
    assert m is not None and len(res.mesh) == 1 and res.mesh[0][0] >= 60, res.message
    assert m.T < tr.T
    assert _motion_checks(p, m) <= 1e-4
    coef = dynamics.coefficients(p.robot, m.q[None], m.qd[None], m.qdd[None])
    assert coef.phi(1.0).min() >= -1e-5
    assert not collision_margins(p, m.q[None]).collides[0]
    ee = ee_state(p.robot, m.q[-1])
    keep = ~p.goal.free
    err = ee - p.goal.ee
    err[3:] = np.angle(np.exp(1j * err[3:]))
    assert np.abs(err[keep]).max() < 1e-4
    np.testing.assert_allclose(m.qd[[0, -1]], 0.0, atol=1e-7)


@pytest.mark.slow
def test_a_work_budget_stops_the_mesh_refinement():
    """The budget counts IPOPT iterations and mesh levels, never seconds: the bang-bang case
    again, from a 12-interval mesh with room to refine, with no refined level allowed, then
    with only the first mesh's iterations: both stop after the first mesh (unsettled, its
    motion returned; the first, bit for bit the unbounded run's first mesh)."""
    problem, warm, _ = straight_drive()
    free = collocate(problem, warm, nodes=12, max_nodes=96)
    assert len(free.mesh) >= 2 and free.success
    lines = []
    res = collocate(problem, warm, nodes=12, max_nodes=96, mesh_levels=0, report=lines.append)
    assert res.motion is not None and not res.success
    assert len(res.mesh) == 1 and "after 0 refined levels" in res.message
    assert res.mesh[0] == free.mesh[0]
    first = sum(int(line.split(" iterations")[0].rsplit(" ", 1)[1]) for line in lines)
    res = collocate(problem, warm, nodes=12, max_nodes=96, total_iter=first)
    assert len(res.mesh) == 1 and f"budget of {first} IPOPT iterations" in res.message
