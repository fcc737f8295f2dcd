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
from wmm_gym.rpa.goal import nominal_at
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
    goal = nominal_at(p).xy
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
    got = starts.candidates(ev, x, archive, 4)
    # the corridor's initial guess is x itself: its arm swung the other way comes next
    assert [s.kind for s in got] == ["route", "swing", "wide", "archive"]
    assert np.allclose(got[0].milestones, other.milestones) and got[0].evaluator is not ev
    assert got[1].evaluator is None and got[1].milestones is None
    ref = _line(ev, ev.corridor.milestones)
    wide = _line(ev, got[2].milestones)  # the corridor's side, farther from the pillar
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


def test_a_swung_joint_goes_first_towards_the_bound_away_from_its_goal():
    """Oracle: the corridor's fold weights (2.5 sin(pi u), at most 1) at the arm's Greville
    abscissae, the joint moved from its node values to mid-range plus 0.9 (then 0.45) of the
    way to the bound on the other side of its start from its goal; a joint that returns where
    it started is not swung."""
    ev4 = Evaluator("p4")
    par = ev4.parametrisation
    arm = par.decode(ev4.initial_guess()).arm[0]  # (0, 90) deg -> (90, -90) deg
    (j1, (a, b)), (j2, (c, _)) = routes.swung_arms(par, arm)
    assert (j1, j2) == (0, 1)
    w = np.minimum(2.5 * np.sin(np.pi * par.arm.greville[1:-1]), 1.0)
    lo, hi = par.qa_lo, par.qa_hi
    assert np.allclose(a[:, 0], arm[1:-1, 0] + w * (0.9 * lo[0] - arm[1:-1, 0]))
    assert np.allclose(b[:, 0], arm[1:-1, 0] + w * (0.45 * lo[0] - arm[1:-1, 0]))
    assert np.allclose(a[:, 1], arm[1:-1, 1]) and np.allclose(c[:, 0], arm[1:-1, 0])
    assert np.allclose(c[:, 1], arm[1:-1, 1] + w * (0.9 * hi[1] - arm[1:-1, 1]))  # 90 -> -90
    back = arm.copy()
    back[-1] = back[0]  # every joint returns: nothing to swing
    assert routes.swung_arms(par, back) == []



def test_p4_is_offered_its_arm_swung_the_other_way():
    """p4 (the arm's joint 1 from 0 to 90 deg, the platform turning left about the left
    triangle's tip): after the corridor's initial guess, in which joint 1 never turns right of
    its start, the default starts offer the same platform path with joint 1 turned right first
    (below -90 deg, as far as 0.9 of the way to its -135 deg bound), collision-free."""
    ev4 = Evaluator("p4")
    x0 = ev4.initial_guess()
    got = starts.candidates(ev4, np.zeros(ev4.dim), (), starts.STARTS - 1)
    assert [s.kind for s in got] == ["corridor", "swing"]
    assert np.array_equal(got[0].x, x0) and "joint 1" in got[1].label
    par = ev4.parametrisation
    q0, qs = (par.profiles(x[None]).q[0] for x in (x0, got[1].x))
    assert np.allclose(qs[:, :3], q0[:, :3])  # the same platform path
    assert np.allclose(qs[:, 4], q0[:, 4])  # and joint 2's
    assert q0[:, 3].min() > -0.01
    assert np.radians(-0.9 * 135.0) - 1e-6 <= qs[:, 3].min() < np.radians(-90.0)
    assert np.allclose(qs[[0, -1], 3], q0[[0, -1], 3])  # from the same start to the same goal
    assert not ev4.collision_model.margins(qs[None]).collides[0]


@pytest.mark.slow
def test_p4_refined_from_the_default_starts_reaches_the_basin_of_the_swung_arm():
    """p4 refined from the corridor's initial guess with the default other starts: the swung
    arm's start has the least first-mesh T, is refined in full and verified, below 4.42 s
    (an independent direct collocation from hand-made platform routes found 4.400 s; every
    start the refinement had before stayed in a basin at 4.449 s)."""
    from wmm_gym.refine import pipeline

    ev4 = Evaluator("p4")
    x0 = ev4.initial_guess()
    R = pipeline.refine(ev4, x0, starts=starts.candidates(ev4, x0, (), starts.STARTS - 1))
    accepted = [r for r in R.starts if r["accepted"]]
    assert [r["kind"] for r in accepted] == ["swing"]
    assert R.stage == "collocation" and R.stages["collocation"].ok
    assert R.stages["collocation"].verify.ok and R.T <= 4.42


def test_p5a_is_offered_a_corridor_start_to_a_goal_it_can_stand_still_in():
    """p5a (an end-effector goal under the stability constraint): the corridor's nominal goal
    (the grid's configuration nearest the start's arm) tips the robot over at rest, so its
    initial guess has no travel time; the corridor start is rebuilt on the route to a goal the
    robot stands still in (Pinocchio's centre of mass in the ellipse), feasible, reaching the
    end-effector target, and its swung-arm starts share that route."""
    from tests.rpa.test_corridor import _stands_still
    from wmm_gym.model.kinematics import ee_state

    ev5 = Evaluator("p5a")
    assert not _stands_still(ev5.robot, ev5.corridor.nominal.q)
    assert not ev5.evaluate(ev5.initial_guess()[None]).feasible[0]
    got = starts.candidates(ev5, np.zeros(ev5.dim), (), 4)
    kinds = [s.kind for s in got]
    assert "corridor" in kinds
    c = got[kinds.index("corridor")]
    assert c.evaluator is not None and c.milestones is not None
    goal_q = c.evaluator.parametrisation.decode(c.x).goal_q[0]
    assert _stands_still(ev5.robot, goal_q)
    ee = ee_state(ev5.robot, goal_q)
    np.testing.assert_allclose(ee[[0, 1, 2]], ev5.problem.goal.ee[:3], atol=1e-9)
    assert c.evaluator.evaluate(c.x[None]).feasible[0]
    assert "wide" in kinds
    for s in got:
        par = s.evaluator.parametrisation
        if s.kind == "branch":  # a flipped elbow is offered only where the robot stands still
            assert _stands_still(ev5.robot, par.decode(s.x).goal_q[0])
        if s.kind == "wide":  # every route start ends at the goal the robot stands still in
            np.testing.assert_array_equal(par.nominal_goal_q, c.evaluator.parametrisation.
                                          nominal_goal_q)  # fmt: skip
        if s.kind == "swing":  # on the same route, standing still anywhere on it
            assert s.evaluator is c.evaluator
            np.testing.assert_array_equal(s.milestones, c.milestones)
            q = par.profiles(s.x[None]).q[0]
            assert all(_stands_still(ev5.robot, qi) for qi in q[::10])


def test_a_configuration_goal_keeps_the_corridor_s_own_initial_guess():
    ev4 = Evaluator("p4")
    c = starts.corridor_start(ev4)
    assert c.evaluator is None and np.array_equal(c.x, ev4.initial_guess())


def test_p5a_is_offered_other_goal_arms_it_can_stand_still_in():
    """The next accepted configuration of the nominal grid, then the first on the other elbow
    side, each on the route to its own platform pose: other goal arms than the corridor
    start's, on the end-effector target, standing still there (Pinocchio), candidates
    collision-free whose paths admit a rest-to-rest timing."""
    from tests.rpa.test_corridor import _stands_still
    from wmm_gym.model.kinematics import ee_state
    from wmm_gym.refine.retime import GeometricPath, retime

    ev5 = Evaluator("p5a")
    goal = starts.standing_goal(ev5)
    got = starts.goal_starts(ev5, goal)
    assert [s.kind for s in got] == ["goal", "goal"]
    arms = []
    for g in got:
        par = g.evaluator.parametrisation
        goal_q = par.decode(g.x).goal_q[0]
        assert not np.allclose(goal_q[3:], goal[0].qa)
        assert _stands_still(ev5.robot, goal_q)
        np.testing.assert_allclose(ee_state(ev5.robot, goal_q)[:3], ev5.problem.goal.ee[:3],
                                   atol=1e-9)  # fmt: skip
        # collision-free; a uniform scaling may tip it over on the way, a re-timing does not
        assert g.evaluator.evaluate(g.x[None]).margins["collision"][0] > 0
        assert np.isfinite(retime(ev5.problem, GeometricPath(par, g.x), grid=200).T)
        arms.append(goal_q[3:])
    # a planar two-link arm's elbow side: the sign of its relative angle qa2
    assert np.sign(arms[0][1]) == np.sign(goal[0].qa[1]) != np.sign(arms[1][1])
    assert starts.goal_starts(Evaluator("p4"), starts.standing_goal(Evaluator("p4"))) == []


def test_elbow_sides_of_a_planar_arm_follow_the_sign_of_its_relative_angle():
    from wmm_gym.refine.routes import elbow_sides

    robot = Evaluator("p5a").robot
    for qa2, side in ((1.0, None), (-0.7, None), (0.0, 0)):
        got = elbow_sides(robot, np.array([0.3, qa2]))
        assert len(got) == 1
        if side == 0:
            assert got == (0,)
    up, down = elbow_sides(robot, np.array([0.3, 1.0])), elbow_sides(robot, np.array([0.3, -1.0]))
    assert up != down and 0 not in up + down
    # the flip moves the elbow to the other side
    from wmm_gym.refine.routes import _elbow_flip
    flipped = _elbow_flip(robot, np.array([0.3, 1.0]), 1)
    assert elbow_sides(robot, flipped) == down
