"""The collocation's mesh machinery: rows without a finite bound left out, the arm-blended warm
start, the clearances that decide which geometry rows a refined mesh leaves out, and the
optimum unchanged when they are left out.

Oracles: the bounds as given, finite differences of the blended motion, the exact distance of
a square to a circle and to the walls, and the closed-form bang-bang time of a straight drive.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from wmm_gym.geometry import collision
from wmm_gym.refine import collocation as C
from wmm_gym.refine import transcription as Tr
from wmm_gym.refine.lines import _line_guess
from wmm_gym.refine.types import Motion
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.problem import Obstacle

from .test_collocation import straight_drive


def test_rows_without_a_finite_bound_are_left_out():
    e = ca.SX.sym("e", 4)
    rows = Tr._bounded(
        [
            (e, [-np.inf, 0.0, -np.inf, -1.0], [np.inf, np.inf, 2.0, 1.0], 7),
            (e[:2], -np.inf, np.inf, 3),  # no bound at all: gone
        ]
    )
    assert len(rows) == 1
    ex, lo, hi, group = rows[0]
    assert ex.numel() == 3 and group == 7
    np.testing.assert_array_equal(lo, [0.0, -np.inf, -1.0])
    np.testing.assert_array_equal(hi, [np.inf, 2.0, 1.0])
    f = ca.Function("f", [e], [ex])
    np.testing.assert_array_equal(np.array(f([1.0, 2.0, 3.0, 4.0])).ravel(), [2.0, 3.0, 4.0])


def _swinging_motion(n=801, T=3.0) -> Motion:
    """A platform driving a curve while the arm swings out and back (a wmm2 motion)."""
    t = np.linspace(0.0, T, n)
    w = 2 * np.pi / T
    q = np.zeros((n, 5))
    q[:, 0], q[:, 1] = 1.0 + t, 1.0 + 0.2 * np.sin(w * t)
    q[:, 2] = 0.3 * np.sin(w * t)
    q[:, 3], q[:, 4] = 1.5 * np.sin(w * t / 2) ** 2, -1.0 + 0.5 * t / T
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=np.zeros((n, 4)), T=T)


def test_arm_blended_keeps_the_platform_and_moves_the_arm_straight():
    warm = _swinging_motion()
    m = C.arm_blended(warm)
    np.testing.assert_array_equal(m.q[:, :3], warm.q[:, :3])
    np.testing.assert_array_equal(m.qd[:, :3], warm.qd[:, :3])
    np.testing.assert_allclose(m.q[[0, -1], 3:], warm.q[[0, -1], 3:], atol=1e-12)
    np.testing.assert_allclose(m.qd[[0, -1], 3:], 0.0, atol=1e-12)
    # straight: every arm joint on the segment from the first configuration to the last
    d = warm.q[-1, 3:] - warm.q[0, 3:]
    frac = (m.q[:, 3:] - warm.q[0, 3:]) / d
    np.testing.assert_allclose(frac[:, 0], frac[:, 1], atol=1e-12)
    assert np.all(np.diff(frac[:, 0]) >= 0)
    # the rates are the derivatives of the positions
    dt = m.t[1] - m.t[0]
    fd = (m.q[2:, 3:] - m.q[:-2, 3:]) / (2 * dt)
    np.testing.assert_allclose(m.qd[1:-1, 3:], fd, atol=1e-5)
    fdd = (m.qd[2:, 3:] - m.qd[:-2, 3:]) / (2 * dt)
    np.testing.assert_allclose(m.qdd[1:-1, 3:], fdd, atol=1e-4)


def _square_circle_distance(c, half, center, radius):
    """Exact distance of an axis-aligned square (centre c, half side) to a circle."""
    d = np.maximum(np.abs(np.asarray(center) - np.asarray(c)) - half, 0.0)
    return float(np.hypot(*d)) - radius


def test_clearances_of_the_row_groups():
    """Platform-circle gap within the 72 directions' error below the exact distance, floor gap
    exact, and a pair's rows are the ones a drop mask removes."""
    base = load_problem("p2")
    circle = Obstacle(kind="circle", vertices=None, center=np.array([4.0, 4.0]), radius=0.5)
    p = dataclasses.replace(base, obstacles=(circle,))
    model = Tr._Model(p, 0.02)
    xs = np.array([1.0, 2.0, 3.0, 6.0])
    Zc = np.zeros((model.nz, xs.size))
    Zc[0], Zc[1] = xs, 1.5  # heading 0, arm folded back over the platform
    Zc[3], Zc[4] = 2.35, -2.35
    _, gaps = _line_guess(model, Zc)
    half = float(np.abs(p.robot.footprint).max())
    for k, x in enumerate(xs):
        exact = _square_circle_distance((x, 1.5), half, circle.center, circle.radius)
        gap = gaps[1 + model.na + 0, k]  # pair 0: the platform against the circle
        assert exact - 0.02 <= gap <= exact + 1e-12
        assert gaps[0, k] == pytest.approx(min(x - half, 1.5 - half, 8.0 - x - half), abs=1e-12)
    # dropping the platform-circle pair at every point removes exactly its rows there
    N = 4
    K = Tr._POINTS * N + 1
    full = Tr._Transcription(model, N, 0.0)
    drop = np.zeros((gaps.shape[0], K), bool)
    drop[1 + model.na] = True
    part = Tr._Transcription(model, N, 0.0, drop)
    per_point = int(np.sum(model.all_rows.group == 1 + model.na))
    assert per_point == 4 + 1  # the footprint's 4 corners, the circle's centre
    assert full.lbg.size - part.lbg.size == per_point * K


@pytest.mark.slow
def test_left_out_rows_do_not_change_the_optimum():
    """The bang-bang straight drive (see test_collocation) with a circle far off the line: the
    refined meshes leave the pair's rows out, and T stays the closed-form 2 sqrt(d / a_max)."""
    far = Obstacle(kind="circle", vertices=None, center=np.array([6.5, 1.5]), radius=0.4)
    problem, warm, T_star = straight_drive([far])
    res = C.collocate(problem, warm, nodes=24, max_nodes=48)
    assert res.motion is not None and len(res.mesh) == 2, res.message
    assert abs(res.J - T_star) <= 5e-3 * T_star, (res.J, T_star)
    # the far pair is left out of the refined mesh: the optimum's clearances say so
    model = Tr._Model(problem, 0.02)
    gaps = C._points_guess(model, Tr.uniform_mesh(48), res.motion)[-1]
    assert np.all(gaps[1 + model.na :] > C._DROP_REFINE)


@pytest.mark.slow
def test_a_mesh_refined_at_the_switch_reaches_the_closed_form_with_fewer_intervals():
    """The transcription on a non-uniform mesh (h_k = T w_k): the bang-bang straight drive
    (see test_collocation) from 12 uniform intervals (0.24 % above T = 2 sqrt(d / a_max)) with
    only the intervals next to its switch (t = T / 2) split: 16 intervals are within 0.1 %
    (uniform doubling: 24), 20 within 0.025 % (uniform: 48; 24 are 0.063 % above). The switch
    is where the controls, continuous, lose."""
    problem, warm, T_star = straight_drive()
    model = Tr._Model(problem, 0.02)

    def solve(mesh):
        run = C._Run(model, C._goal_heading(problem, warm), 500, False, 20, C.TOTAL_ITER)
        out, status = run.solve(mesh, warm, C._MU_WARM)
        assert out is not None, status
        return out

    assert solve(Tr.uniform_mesh(12))[0] > (1 + 1e-3) * T_star
    assert solve(Tr.uniform_mesh(24))[0] > (1 + 2.5e-4) * T_star
    mesh = Tr.uniform_mesh(12)
    for tol in (1e-3, 2.5e-4):  # split the two intervals on each side of the switch
        mid = 0.5 * (mesh[1:] + mesh[:-1])
        mesh = C._split(mesh, np.abs(mid - 0.5) < 2.0 * np.diff(mesh))
        T, _, motion, used, _, _ = solve(mesh)
        assert T_star <= T <= (1 + tol) * T_star, (len(mesh) - 1, T, T_star)
    assert len(mesh) - 1 == 20 and np.isclose(mesh, 0.5).any()
    np.testing.assert_array_equal(used, mesh)
    # the dense motion: 20 samples per interval of the mesh, its nodes among them
    assert len(motion) == 20 * 20 + 1
    np.testing.assert_allclose(motion.t[::20], T * mesh, atol=1e-12)
    np.testing.assert_allclose(motion.q[-1], problem.goal.q, atol=1e-6)


def _translation(T=2.0, v=1.0, n=2001) -> tuple:
    """wmm1 (p1's problem without obstacles) driving straight along x at speed v, arm still."""
    problem = dataclasses.replace(load_problem("p1"), obstacles=())
    t = np.linspace(0.0, T, n)
    q = np.zeros((n, 4))
    q[:, 0], q[:, 1] = 1.0 + v * t, 1.5
    qd = np.zeros_like(q)
    qd[:, 0] = v
    return problem, Motion(t=t, q=q, qd=qd, qdd=np.zeros_like(q), tau=np.zeros((n, 3)), T=T)


def test_point_clearance_follows_the_motion_between_points():
    """A pure translation at 1 m/s: a body point moves v dt between neighbouring points, so
    the clearance is 1 mm + v dt / 2 there (the points at 1/4, 1/2, 3/4 of each interval),
    at a node the larger of its two intervals', and never above the model's (2 cm)."""
    problem, motion = _translation()
    model = Tr._Model(problem, 0.02)
    mesh = np.r_[np.linspace(0.0, 0.5, 51), np.linspace(0.5, 1.0, 11)[1:]]  # fine, then coarse
    N = len(mesh) - 1
    c = C.point_clearance(model, mesh, motion)
    assert c.shape == (4 * N + 1,)
    gap = 2.0 * np.diff(mesh) / 4  # s between neighbouring points of each interval
    want = np.minimum(C._CLEAR_MIN + C._CLEAR_STEP * gap, 0.02)
    for j in range(3):  # inner points, interval by interval
        np.testing.assert_allclose(c[N + 1 + j * N : N + 1 + (j + 1) * N], want, rtol=1e-9)
    nodes = c[: N + 1]
    np.testing.assert_allclose(nodes[1:-1], np.maximum(want[:-1], want[1:]), rtol=1e-9)
    assert nodes[50] == pytest.approx(1e-3 + C._CLEAR_STEP * 0.025)  # the coarse side's
    assert nodes[10] == pytest.approx(1e-3 + C._CLEAR_STEP * 0.005)
    fast = _translation(v=2.0)[1]  # 50 mm between the coarse points: the model's 2 cm
    assert C.point_clearance(model, mesh, fast)[50] == pytest.approx(0.02)


def test_contact_mesh_splits_the_intervals_near_an_obstacle():
    """The straight drive past a circle 3 cm from the platform's side at mid-course (not
    active: the clearance is 2 cm): the intervals split are those with a point where the exact
    square-circle distance is under twice the point's clearance, and only those."""
    base, _, _ = straight_drive()
    half = float(np.abs(base.robot.footprint).max())
    u = np.array([1.0, -1.0]) / np.sqrt(2.0)  # perpendicular to the diagonal
    r = 0.2
    centre = np.array([3.0, 3.0]) + (half + r + 0.03) * u
    circle = Obstacle(kind="circle", vertices=None, center=centre, radius=r)
    problem, warm, _ = straight_drive([circle])
    res = C.collocate(problem, warm, nodes=12, max_nodes=12)
    assert res.motion is not None, res.message
    model = Tr._Model(problem, 0.02)
    mesh = Tr.uniform_mesh(12)
    split = C.contact_mesh(mesh, res.motion, model)
    added = np.setdiff1d(split, mesh)
    # the exact distance of the (heading pi/4) square to the circle at every point
    Z = C._points_guess(model, mesh, res.motion)[0]
    pts = np.hstack([Z, *[C._states_of_motion(res.motion, res.motion.T * (
        mesh[:-1] + sg * np.diff(mesh)))[0] for sg in Tr._INNER]])
    along = (pts[:2].T - centre) @ u  # the square's side faces the circle
    across = (pts[:2].T - centre) @ np.array([1.0, 1.0]) / np.sqrt(2.0)
    dist = np.hypot(np.maximum(np.abs(along) - half, 0.0),
                    np.maximum(np.abs(across) - half, 0.0)) - r
    near = C._interval_min(dist - 2.0 * C.point_clearance(model, mesh, res.motion), 12) < 0
    assert 0 < near.sum() < 12
    np.testing.assert_allclose(added, 0.5 * (mesh[:-1] + mesh[1:])[near], atol=1e-12)


def test_violations_between_the_points_name_their_intervals():
    """A torque 1e-4 (relative) above its bound at one sample flags the interval holding it
    (both at a node); 3e-5 above is forgiven (the verification allows 1e-4)."""
    problem, motion = _translation()  # 2,001 samples: 100 intervals of 20
    model = Tr._Model(problem, 0.02)
    bound = float(problem.limits.tau_max[0])
    assert not C._violations(model, motion, 20).any()
    for sample, want in ((505, [25]), (500, [24, 25])):
        tau = motion.tau.copy()
        tau[sample, 0] = bound * (1 + 1e-4)
        bad = C._violations(model, dataclasses.replace(motion, tau=tau), 20)
        np.testing.assert_array_equal(np.flatnonzero(bad), want)
    tau = motion.tau.copy()
    tau[505, 0] = bound * (1 + 3e-5)
    assert not C._violations(model, dataclasses.replace(motion, tau=tau), 20).any()


def test_splits_near_a_contact_stop_once_they_change_t_by_less_than_the_tolerance():
    """The straight drive past a circle 3 cm from the platform's side, with room for no
    doubling (max_nodes 20 on a first mesh of 12): the intervals near the contact are split
    level after level, and the refinement stops at the first split that changes T by less
    than mesh_tol, within that tolerance of the closed-form bang-bang time; with a tolerance
    no split meets, it goes on to mesh_levels."""
    base, _, _ = straight_drive()
    half = float(np.abs(base.robot.footprint).max())
    u = np.array([1.0, -1.0]) / np.sqrt(2.0)
    r = 0.2
    circle = Obstacle(kind="circle", vertices=None, radius=r,
                      center=np.array([3.0, 3.0]) + (half + r + 0.03) * u)
    problem, warm, T_star = straight_drive([circle])
    kw = {"nodes": 12, "max_nodes": 20, "mesh_levels": 3}
    res = C.collocate(problem, warm, mesh_tol=1e-3, **kw)
    (_, T0), *splits = res.mesh
    Ts = [T0] + [t for _, t in splits]
    assert res.success and "near a contact" in res.message, res.message
    # every level but the last changed T by more than the tolerance, the last by less
    changes = np.abs(np.diff(Ts)) / np.array(Ts[:-1])
    assert np.all(changes[:-1] > 1e-3) and changes[-1] <= 1e-3
    assert T_star <= res.motion.T <= T_star * (1 + 1e-3)
    longer = C.collocate(problem, warm, mesh_tol=1e-12, **kw)
    assert not longer.success and len(longer.mesh) == 4  # the first mesh and 3 levels
    assert len(res.mesh) < len(longer.mesh)


def test_dense_gaps_see_an_obstacle_passed_between_the_points():
    """The straight drive past a small circle that the footprint's path nears only between two
    points of a coarse mesh: the points' clearance of that pair is large, the dense one (the
    least over the motion's samples in the intervals a point touches) is the path's own least
    clearance to the circle, a lower bound of the exact distance (the collision module's) at
    every sample, and within a centimetre of it."""
    base, warm, _ = straight_drive()
    half = float(np.abs(base.robot.footprint).max())
    u = np.array([1.0, -1.0]) / np.sqrt(2.0)
    # the footprint's centre passes (3, 3) near t = 0.375 T: between the points 0.25 and 0.5
    s = np.interp(0.375 * warm.T, warm.t, np.hypot(*(warm.q[:, :2] - warm.q[0, :2]).T))
    at = warm.q[0, :2] + s * np.array([1.0, 1.0]) / np.sqrt(2.0)
    circle = Obstacle(kind="circle", vertices=None, radius=0.05,
                      center=at + (half + 0.05 + 0.03) * u)
    problem, warm, _ = straight_drive([circle])
    model = Tr._Model(problem, 0.02)
    mesh = Tr.uniform_mesh(1)
    points = C._points_guess(model, mesh, warm)[4]
    dense = C._dense_gaps(model, mesh, warm)
    g = 1 + len(model.radii)  # the group of the footprint's pair with the circle
    exact = collision.configuration_margin(problem, warm.q).obstacle
    assert points[g].min() > 0.1 and dense[g].max() <= exact.min() + 1e-9
    assert dense[g].max() >= exact.min() - 0.01
    assert np.all(dense <= points + 1e-12)


def test_a_repair_never_goes_beyond_max_nodes(monkeypatch):
    """A repair splits the intervals where the optimum exceeds a bound between its points; a
    split beyond ``max_nodes`` is not solved (the budget's largest mesh holds for repairs too),
    one within it is."""
    solved = []

    def solve(mesh, guess, mu_init, name="", margin=None, share=1.0):
        solved.append(len(mesh) - 1)
        return (1.0, 1.0, guess, mesh, None, None), "Solve_Succeeded"

    monkeypatch.setattr(C, "_violations", lambda model, motion, per: np.ones(8, bool))
    for max_nodes, expected in ((12, []), (16, [16])):
        solved.clear()
        run = C._Run(None, 0.0, 100, False, 20, 10_000, max_nodes=max_nodes)
        run.solve = solve  # type: ignore[method-assign]
        monkeypatch.setattr(C, "_REPAIRS", 1)
        out = C._repaired(run, (1.0, 1.0, None, C.uniform_mesh(8), None, None))
        assert solved == expected
        assert len(out[3]) - 1 == (16 if expected else 8)
