"""Tests of the pymunk replay (wmm_gym.refine.replay): a motion pushed into an obstacle is caught
at the contact time shapely finds by bisection, with its depth; the replay's separation of
random configurations equals the project's exact clearance (wmm_gym.geometry) to rounding, for
polygons, circles and capsules, separated and penetrating; the height filter agrees with the
project's on which configurations collide."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from wmm_gym.geometry.chain import capsule_endpoints, capsule_layout
from wmm_gym.geometry.collision import configuration_margin
from wmm_gym.refine import replay
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.problem import Obstacle

AGREEMENT = 1e-9
"""The pymunk scene holds the project's own shapes exactly, in double precision: separations
agree to rounding (pymunk's contact depths for polygons included)."""

BOX = np.array([[3.0, 0.5], [4.0, 0.5], [4.0, 5.5], [3.0, 5.5]])


def _robot_shape(problem, q):
    """The robot at q as one shapely geometry: its footprint and its floor-projected capsules."""
    robot = problem.robot
    c, s = np.cos(q[2]), np.sin(q[2])
    foot = np.asarray(robot.footprint) @ np.array([[c, s], [-s, c]]) + q[:2]
    parts = [Polygon(foot)]
    a, b = capsule_endpoints(robot, q)
    for j, (_, body) in enumerate(capsule_layout(robot)):
        parts.append(LineString([a[j, :2], b[j, :2]]).buffer(body.radius, quad_segs=256))
    return shapely.union_all(parts)


def _random_configurations(problem, n, seed):
    rng = np.random.default_rng(seed)
    W, H = problem.floor
    lim = problem.limits
    arm = [rng.uniform(max(lo, -3.0), min(hi, 3.0), n) for lo, hi in zip(lim.qa_min, lim.qa_max,
                                                                        strict=True)]
    return np.column_stack([rng.uniform(0, W, n), rng.uniform(0, H, n),
                            rng.uniform(-np.pi, np.pi, n), *arm])


def test_a_motion_pushed_into_an_obstacle_is_caught_at_its_contact_time():
    problem = replace(load_problem("p1"), obstacles=(Obstacle("polygon", vertices=BOX),))
    T, depth = 2.0, 0.03
    # along +x with the arm turning, until the robot's leading point is `depth` into the box
    base = lambda t: np.array([1.0 + 0.6 * t, 3.0, 0.0, -0.8 + 0.5 * t])  # noqa: E731

    def reach(t):  # the robot's leading x: a footprint vertex or a capsule's round end
        q = base(t)
        c, s = np.cos(q[2]), np.sin(q[2])
        foot = q[0] + np.asarray(problem.robot.footprint) @ np.array([c, -s])
        a, b = capsule_endpoints(problem.robot, q)
        r = np.array([body.radius for _, body in capsule_layout(problem.robot)])
        return max(foot.max(), (np.maximum(a[:, 0], b[:, 0]) + r).max())

    end = 3.0 + depth
    lo, hi = 0.0, 10.0  # time scale s.t. the robot ends `depth` into the box at T
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if reach(mid) < end else (lo, mid)
    stretch = lo / T
    t = np.linspace(0.0, T, 400)
    motion = SimpleNamespace(t=t, q=np.array([base(stretch * ti) for ti in t]))
    box = Polygon(BOX)
    a, b = 0.0, T  # the first contact, by bisection on shapely's intersection test
    for _ in range(60):
        mid = 0.5 * (a + b)
        a, b = (a, mid) if _robot_shape(problem, base(stretch * mid)).intersects(box) else (mid, b)
    report = replay.replay(problem, motion)
    assert report.collides and len(report.contacts) >= 1
    # (shapely's round ends are polygons: they touch up to 1e-5 s late)
    assert b - 1e-5 <= report.first_contact <= b + report.step + 1e-9
    assert report.least_separation == pytest.approx(-depth, abs=1e-6)
    assert max(c.depth for c in report.contacts) == pytest.approx(depth, abs=1e-6)
    json.dumps(report.to_dict(), allow_nan=False)  # strict JSON for solution.json
    assert f"t = {report.first_contact:.3f} s" in report.summary()
    # the same motion stopped 2 mm short of the box touches nothing
    short = SimpleNamespace(t=t, q=motion.q.copy())
    short.q[:, 0] -= depth + 0.002
    clear = replay.replay(problem, short)
    assert not clear.collides and clear.least_separation == pytest.approx(0.002, abs=1e-6)


def test_the_fine_step_keeps_every_body_point_within_the_resolution():
    problem = replace(load_problem("p1"), obstacles=(Obstacle("polygon", vertices=BOX),))
    t = np.linspace(0.0, 1.0, 50)
    q = np.column_stack([1 + t, 3 + 0 * t, 2 * t, -t])
    report = replay.replay(problem, SimpleNamespace(t=t, q=q), resolution=0.004)
    fine = np.linspace(0, 1, report.steps)
    qf = np.column_stack([np.interp(fine, t, q[:, j]) for j in range(4)])
    a, _ = capsule_endpoints(problem.robot, qf)
    moved = np.linalg.norm(np.diff(a[:, :, :2], axis=0), axis=-1).max()
    assert moved <= 0.004 + 1e-12 and report.resolution <= 0.004 + 1e-12


@pytest.mark.parametrize("problem_id", ["p2", "p4", "p6"])
def test_separations_of_random_configurations_equal_the_projects_clearances(problem_id):
    problem = load_problem(problem_id)
    q = _random_configurations(problem, 150, seed=1)
    expected = np.minimum(configuration_margin(problem, q).obstacle, replay.NEAR)
    got = replay.separations(problem, q)
    assert (expected < 0).sum() > 10 and (expected > 0).sum() > 10  # both regimes met
    np.testing.assert_allclose(got, expected, atol=AGREEMENT, rtol=0)


def test_only_bodies_whose_heights_overlap_an_obstacle_meet_it():
    p = load_problem("p2")
    low = Obstacle("polygon", vertices=np.array([[3.0, 3.0], [5.0, 3.0], [5.0, 5.0], [3.0, 5.0]]),
                   z_min=0.0, z_max=0.3)  # under the arm (wmm2's links at 0.65 m)
    high = Obstacle("circle", center=np.array([2.0, 2.0]), radius=0.6, z_min=0.55, z_max=3.0)
    problem = replace(p, obstacles=(low, high))  # over the platform (0.45 m tall)
    q = _random_configurations(problem, 200, seed=3)
    q[:, :2] = np.random.default_rng(4).uniform(1.0, 5.5, (200, 2))
    margin = configuration_margin(problem, q)
    got = replay.separations(problem, q)
    assert np.array_equal(got < 0, margin.obstacle < 0)
    assert (got < 0).sum() > 5
    # some configurations overlap an obstacle in the floor plane only: no contact there
    shapes = [_robot_shape(problem, qi) for qi in q]
    flat = np.array([s.intersects(Polygon(low.vertices)) or s.distance(shapely.Point(2, 2)) < 0.6
                     for s in shapes])
    assert (flat & (got >= 0)).sum() > 5
