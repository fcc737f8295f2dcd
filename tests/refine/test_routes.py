"""Starts from other basins: routes that pass an obstacle on the other side, candidates that
follow them, elbow branches of an end-effector goal, and the best verified start kept."""

import dataclasses

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from wmm_gym.model.robot import load_robot
from wmm_gym.refine import routes, starts
from wmm_gym.rpa import roadmap
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.problem import Obstacle

CENTRE, RADIUS = np.array([3.0, 3.0]), 0.5


@pytest.fixture(scope="module")
def ev():
    """p1 with a pillar on the straight line from start to goal: two ways around it."""
    p = load_problem("p1")
    pillar = Obstacle(kind="circle", center=CENTRE, radius=RADIUS)
    return Evaluator(dataclasses.replace(p, obstacles=(pillar,)))


def _line(ev, ms):
    goal = ev.parametrisation.nominal_goal_q[:2]
    return np.vstack([ev.problem.start[:2], np.asarray(ms).reshape(-1, 2), goal])


def _encloses(a, b) -> bool:
    """Oracle (shapely): the loop a then b backwards encloses the pillar (a and b pass it on
    different sides)."""
    loop = Polygon(np.vstack([a, b[::-1][1:-1]])).buffer(0)
    return bool(loop.contains(Point(CENTRE)))


@pytest.fixture(scope="module")
def other(ev):
    goal = ev.parametrisation.nominal_goal_q[:2]
    found = routes.homotopy_routes(ev.problem, goal, ev.corridor.milestones, n=3)
    assert len(found) == 1  # one other class around one pillar (winding +1 or -1)
    return found[0]


def test_the_other_route_passes_the_pillar_on_the_other_side_and_clears_it(ev, other):
    ref, alt = _line(ev, ev.corridor.milestones), _line(ev, other.milestones)
    assert _encloses(ref, alt)
    assert abs(other.signature[0]) == 1
    radius = roadmap.platform_radius(ev.problem)
    for line in (ref, alt):  # the platform's circumscribed circle clears the pillar
        assert LineString(line).distance(Point(CENTRE)) >= RADIUS + radius
    W, H = ev.problem.floor
    assert shapely.box(radius, radius, W - radius, H - radius).covers(LineString(alt))


def test_the_candidate_of_a_route_follows_it_collision_free(ev, other):
    ev2, x = routes.route_start(ev, other.milestones)
    prof = ev2.parametrisation.profiles(x[None])
    path = prof.q[0, :, :2]
    ref, alt = _line(ev, ev.corridor.milestones), _line(ev, other.milestones)
    assert _encloses(path, ref) and not _encloses(path, alt)
    # oracle (shapely): the footprint at every sample stays off the pillar
    foot = ev.robot.footprint
    for q in prof.q[0, ::5]:
        c, s = np.cos(q[2]), np.sin(q[2])
        body = Polygon(q[:2] + foot @ np.array([[c, s], [-s, c]]))
        assert body.distance(Point(CENTRE)) > RADIUS
    e = ev2.certify(x)
    assert e.feasible[0] and not e.failed(0)
    # the search's evaluator reads the same x as another path: the parametrisations differ
    assert not np.allclose(ev.parametrisation.profiles(x[None]).q[0, :, :2], path)


def test_the_corridor_route_has_no_other_class_where_the_walls_close_it():
    """p4: the left triangle touches the left wall, the right one the right wall: every route
    passes between them, so no other homotopy class is offered."""
    p = load_problem("p4")
    goal = roadmap.goal_position(p)
    assert routes.homotopy_routes(p, goal, roadmap.milestones(p, goal_xy=goal), n=3) == []


def test_winding_numbers_against_shapely():
    rng = np.random.default_rng(0)
    for _ in range(50):
        loop = rng.uniform(0, 4, (6, 2))
        poly = Polygon(loop)
        if not poly.is_valid:
            continue
        p = rng.uniform(0, 4, 2)
        assert abs(routes.winding(loop, p)) == int(poly.contains(Point(p)))


def test_the_elbow_flip_keeps_the_end_effector_where_it_was():
    """wmm2's planar arm: the end-effector 0.1 + 0.5 e(q1) + 0.5 e(q1 + q2) from P (the
    oracle); the flip (q1 + q2, -q2) reaches the same point with the other elbow."""
    robot = load_robot("wmm2")
    e = lambda a: np.array([np.cos(a), np.sin(a)])  # noqa: E731
    reach = lambda q: np.array([0.1, 0]) + 0.5 * e(q[0]) + 0.5 * e(q[0] + q[1])  # noqa: E731
    for qa in ([0.3, 1.0], [-0.5, -0.7], [1.2, 0.4]):
        qa = np.array(qa)
        (label, flip), = routes.branches(robot, qa, robot.qa_min, robot.qa_max)
        assert np.allclose(reach(flip), reach(qa), atol=1e-9)
        assert np.sign(flip[1]) == -np.sign(qa[1]) and "elbow" in label
    assert routes.branches(robot, np.zeros(2), robot.qa_min, robot.qa_max) == []  # straight
    near = np.array([2.2, 0.5])  # its flip would turn joint 1 past 135 deg
    assert routes.branches(robot, near, robot.qa_min, robot.qa_max) == []


def test_candidates_offer_the_other_route_first_then_a_wider_one_then_the_archive(ev, other):
    x = ev.initial_guess()
    archive = [(np.full(ev.dim, 0.5), 1.0, 1.0), (x, 1.0, 0.99)]
    got = starts.candidates(ev, x, archive, 3)
    assert [s.kind for s in got] == ["route", "wide", "archive"]
    assert np.allclose(got[0].milestones, other.milestones) and got[0].evaluator is not ev
    ref = _line(ev, ev.corridor.milestones)
    wide = _line(ev, got[1].milestones)  # the corridor's side, farther from the pillar
    assert not _encloses(wide, ref)
    assert LineString(wide).distance(Point(CENTRE)) > LineString(ref).distance(Point(CENTRE))
    assert [s.kind for s in starts.candidates(ev, x, archive, 1)] == ["route"]
    assert starts.candidates(None, x, archive, 2)[0].kind == "archive"


@pytest.mark.slow
def test_the_best_verified_start_is_kept_whatever_its_parametrisation(ev, other, monkeypatch):
    """The search's best and the other route's candidate, the collocation off: the result is
    the one of least verified J of the two refined alone (the oracle), in its own
    parametrisation, and the records name each start's kind and route."""
    from wmm_gym.refine import pipeline

    monkeypatch.setattr(pipeline, "_collocation_stage", lambda *a, **kw: (
        pipeline.StageReport("collocation", reason="off"), None))
    ev2, x2 = routes.route_start(ev, other.milestones)
    x0 = ev.initial_guess()
    alone = [pipeline.refine_one(e, x, forward=False) for e, x in ((ev, x0), (ev2, x2))]
    start = starts.Start(other.label, x2, ev2, "route", other.milestones)
    R = pipeline.refine(ev, x0, starts=[start], forward=False)
    best = int(np.argmin([a.J for a in alone]))
    assert R.J == alone[best].J and np.array_equal(R.x, (x0, x2)[best])
    assert [r["accepted"] for r in R.starts] == [best == 0, best == 1]
    assert [r["kind"] for r in R.starts] == ["search", "route"]
    assert np.allclose(R.starts[1]["milestones"], other.milestones)
    assert R.starts[1]["T_retimed"] == pytest.approx(alone[1].stages["retimed"].T)
    assert R.rpa_T == alone[0].rpa_T
