"""Tests of wmm_gym.rpa.roadmap and .corridor: milestones, node centres, nominal MPP goal,
decimation, initial guess.

Oracle: an independent shapely model of docs/model.md's collision shapes (platform footprint prism,
link capsules, floor rectangle, prism obstacles), checked at the samples of the path.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely
import shapely.affinity
from shapely.geometry import LineString, Point, Polygon, box

from tests.rpa.test_profiles import PROBLEMS, cfg, make_problem, square
from wmm_gym.model.kinematics import ee_state, world_frames
from wmm_gym.rpa import corridor, roadmap
from wmm_gym.rpa.corridor import default_parametrisation
from wmm_gym.rpa.goal import nominal_at, nominal_goal
from wmm_gym.rpa.profiles import Parametrisation
from wmm_gym.tasks.problem import Discretisation, Goal, Problem


# -- a shapely collision oracle -------------------------------------------------------------
def _obstacle_distance(geoms, ob) -> np.ndarray:
    """Distance of each shapely geometry to an obstacle's footprint (0 when overlapping)."""
    if ob.kind == "circle":
        return np.maximum(shapely.distance(geoms, Point(ob.center)) - ob.radius, 0.0)
    return shapely.distance(geoms, Polygon(ob.vertices))


def configs_free(problem: Problem, q: np.ndarray) -> np.ndarray:
    """(...) bool: the configurations q (..., 3 + na) are inside the floor and hit no obstacle."""
    robot = problem.robot
    lead = q.shape[:-1]
    q = q.reshape(-1, q.shape[-1])
    W, H = problem.floor
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    fp = robot.footprint
    corners = np.stack(
        [q[:, None, 0] + c[:, None] * fp[:, 0] - s[:, None] * fp[:, 1],
         q[:, None, 1] + s[:, None] * fp[:, 0] + c[:, None] * fp[:, 1]], -1,
    )  # fmt: skip
    polys = shapely.polygons(corners)
    ok = shapely.covered_by(polys, box(0, 0, W, H))
    z0, z1 = robot.platform_height
    for ob in problem.obstacles:
        if ob.z_min < z1 and ob.z_max > z0:
            ok &= _obstacle_distance(polys, ob) > 0.0
    W_R, W_p = world_frames(robot, q)
    for j, lk in enumerate(robot.links):
        a = W_p[:, j] + W_R[:, j] @ lk.capsule_start
        b = W_p[:, j] + W_R[:, j] @ lk.capsule_end
        r = lk.capsule_radius
        ends = np.concatenate([a[:, :2], b[:, :2]])
        inside = (
            (ends[:, 0] >= r) & (ends[:, 0] <= W - r) & (ends[:, 1] >= r) & (ends[:, 1] <= H - r)
        )
        ok &= inside[: len(q)] & inside[len(q) :]
        segs = shapely.linestrings(np.stack([a[:, :2], b[:, :2] + 1e-12], 1))
        z_lo, z_hi = np.minimum(a[:, 2], b[:, 2]) - r, np.maximum(a[:, 2], b[:, 2]) + r
        for ob in problem.obstacles:
            overlap = (z_lo < ob.z_max) & (z_hi > ob.z_min)
            ok &= ~overlap | (_obstacle_distance(segs, ob) > r)
    return ok.reshape(lead)


def path_free(problem: Problem):
    """is_free(q (B, S, 3 + na)) -> (B,) for the corridor functions."""
    return lambda q: configs_free(problem, q).all(axis=-1)


def config_free(problem: Problem):
    return lambda q: configs_free(problem, q)


def tunnel() -> Problem:
    """Two rooms joined by a 1.6 m wide tunnel: the arm held sideways (as at start and goal)
    hits the tunnel walls, folded it passes."""
    walls = [square(3.0, 0.0, 7.0, 1.2), square(3.0, 2.8, 7.0, 4.0)]
    return make_problem(
        "tunnel", "wmm2", (10, 4), walls, cfg(1.5, 2.0, 0, 90, 0),
        Goal("config", q=cfg(8.5, 2.0, 0, 90, 0)),
    )  # fmt: skip


# -- the oracle itself ------------------------------------------------------------------------
def test_oracle_accepts_start_and_goal_and_rejects_known_collisions():
    for name in ("p1", "p2", "p7"):
        p = PROBLEMS[name]
        assert configs_free(p, np.stack([p.start, p.goal.q])).all(), name
    p2 = PROBLEMS["p2"]
    assert not configs_free(p2, cfg(4.0, 4.0, 0, 0, 0))  # platform on the circle
    assert not configs_free(p2, cfg(0.2, 3.0, 0, 0, 0))  # platform across the wall x = 0
    assert not configs_free(p2, cfg(3.6, 3.0, 90, -90, 0))  # arm reaches into the square
    t = tunnel()
    assert configs_free(t, np.stack([t.start, t.goal.q])).all()
    assert not configs_free(t, cfg(5.0, 2.0, 0, 90, 0))


# -- milestones and centres -------------------------------------------------------------------
def _assert_clears(problem: Problem, pts: np.ndarray, radius: float):
    line = LineString(pts)
    W, H = problem.floor
    assert box(radius, radius, W - radius, H - radius).buffer(1e-9).covers(line)
    for ob in problem.obstacles:
        geom = (
            Point(ob.center).buffer(ob.radius, 256) if ob.kind == "circle" else Polygon(ob.vertices)
        )
        assert line.distance(geom) >= radius - 1e-6, (ob, line.distance(geom))


@pytest.mark.parametrize("name", ["p2", "p5a", "p7"])
def test_milestones_clear_the_inflated_obstacles(name):
    p = PROBLEMS[name]
    goal = nominal_at(p).xy
    ms = roadmap.milestones(p, goal_xy=goal)
    assert len(ms) >= 1  # the straight line is blocked in these layouts
    assert LineString([p.start[:2], goal]).distance(
        shapely.union_all([Polygon(o.vertices) if o.kind == "polygon"
                           else Point(o.center).buffer(o.radius) for o in p.obstacles])
    ) < roadmap.platform_radius(p)  # fmt: skip
    _assert_clears(
        p, np.vstack([p.start[:2], ms, goal]), roadmap.platform_radius(p) + roadmap.MARGIN
    )


def test_grid_fallback_clears_the_inflated_obstacles():
    p = PROBLEMS["p2"]
    r = roadmap.platform_radius(p) + roadmap.MARGIN
    free = roadmap._Free(p, r)
    path = roadmap._grid_path(p, free, p.start[:2], p.goal.q[:2])
    assert path is not None and len(path) >= 3
    _assert_clears(p, np.array(path), r)
    vis = roadmap._visibility_path(p, free, p.start[:2], p.goal.q[:2])
    length = lambda pts: np.sum(np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1))  # noqa: E731
    assert length(vis) <= length(path) + 1e-9  # the visibility graph gives the shortest


def test_milestones_free_floor_given_and_blocked():
    assert roadmap.milestones(PROBLEMS["p1"], nominal_at(PROBLEMS["p1"]).xy).shape == (0, 2)
    assert roadmap.milestones(tunnel(), nominal_at(tunnel()).xy).shape == (0, 2)
    import dataclasses

    given = np.array([[2.0, 5.0], [6.0, 6.0]])
    p = dataclasses.replace(PROBLEMS["p2"], milestones=given)
    np.testing.assert_array_equal(roadmap.milestones(p, nominal_at(p).xy), given)
    wall = make_problem(
        "wall", "wmm2", (6, 4), [square(2.5, 0.0, 3.5, 4.0)], cfg(1, 2, 0, 0, 0),
        Goal("config", q=cfg(5, 2, 0, 0, 0)),
    )  # fmt: skip
    with pytest.raises(ValueError, match="milestones"):
        roadmap.milestones(wall, nominal_at(wall).xy)


@pytest.mark.parametrize("np_", [1, 4, 7, 12])
def test_node_centres_lie_evenly_on_the_broken_line(np_):
    p = PROBLEMS["p2"]
    ms = roadmap.milestones(p, nominal_at(p).xy)
    pts = np.vstack([p.start[:2], ms, p.goal.q[:2]])
    line = LineString(pts)
    c = roadmap.node_centres(p, ms, np_, nominal_at(p).xy)
    assert c.shape == (np_, 2)
    assert max(line.distance(Point(x)) for x in c) < 1e-9
    s = np.array([line.project(Point(x)) for x in c])
    # Greville abscissae of the clamped uniform platform spline, written out independently
    k = min(p.discretisation.platform_order, np_ + 4)
    knots = np.r_[np.zeros(k), np.linspace(0, 1, np_ + 4 - k + 2)[1:-1], np.ones(k)]
    g = np.array([knots[i + 1 : i + k].mean() for i in range(np_ + 4)])
    np.testing.assert_allclose(s, line.length * g[2:-2], atol=1e-9)
    if k == 4:  # cubic: evenly spread, j / (np_ + 1)
        np.testing.assert_allclose(g[2:-2], np.arange(1, np_ + 1) / (np_ + 1), atol=1e-12)


# -- MPP nominal goal -------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["p5a", "p5b"])
def test_nominal_goal_is_free_and_reaches_the_target(name):
    p = PROBLEMS[name]
    nom = nominal_goal(p, config_free(p))
    assert configs_free(p, nom.q)
    ee = ee_state(p.robot, nom.q)
    np.testing.assert_allclose(ee[[0, 1, 2, 4, 5]], p.goal.ee[[0, 1, 2, 4, 5]], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (ee[3] - nom.ee[3]))), 0.0, atol=1e-9)
    assert np.all((nom.qa >= p.robot.qa_min) & (nom.qa <= p.robot.qa_max))
    again = nominal_goal(p, config_free(p))
    np.testing.assert_array_equal(again.q, nom.q)
    # the parametrisation's goal map decodes the same end from the same arm and target
    np.testing.assert_allclose(nominal_at(p, nom.qa, nom.ee).q, nom.q, atol=1e-12)


def _stands_still(robot, q: np.ndarray) -> bool:
    """Pinocchio's oracle: the centre of mass of the robot at rest in ``q`` projects into the
    stability ellipse (the static ZMP)."""
    import pinocchio as pin

    from experiments.pinocchio_models import build

    pr = build(robot)
    qp = pin.neutral(pr.model)
    i = pr.model.joints[pr.base].idx_q
    qp[i : i + 4] = [q[0], q[1], np.cos(q[2]), np.sin(q[2])]
    for k, jid in enumerate(pr.arm):
        qp[pr.model.joints[jid].idx_q] = q[3 + k]
    com = pin.centerOfMass(pr.model, pr.data, qp)
    c, s = np.cos(q[2]), np.sin(q[2])
    d = np.array([[c, s], [-s, c]]) @ (com[:2] - q[:2]) - np.asarray(robot.msp)
    return bool((d[0] / robot.zmp_a) ** 2 + (d[1] / robot.zmp_b) ** 2 <= 1.0)


@pytest.mark.parametrize("name", ["p5a", "mm7-reach"])
def test_standing_still_agrees_with_the_centre_of_mass_oracle(name):
    """The evaluator's test at rest (eq. (20) at u = 0; an ellipse for wmm2, the support polygon
    for mm7) against Pinocchio's centre of mass projected into the region (shapely)."""
    import pinocchio as pin

    from experiments.pinocchio_models import build
    from wmm_gym.rpa.constraints import stands_still
    from wmm_gym.tasks import load_problem

    p = load_problem(name)
    if p.robot.stability_polygon is not None:  # mm7 stands still anywhere in its own: shrunk
        small = 0.1 * np.asarray(p.robot.stability_polygon)
        p = dataclasses.replace(p, robot=dataclasses.replace(p.robot, stability_polygon=small))
    robot = p.robot
    rng = np.random.default_rng(3)
    lo, hi = p.arm_range
    q = np.concatenate([rng.uniform(0, 5, (300, 2)), rng.uniform(-np.pi, np.pi, (300, 1)),
                        rng.uniform(lo, hi, (300, robot.na))], axis=1)  # fmt: skip
    got = stands_still(robot, q)
    pr = build(robot)
    if robot.stability_polygon is None:
        region = Point(0, 0).buffer(1.0, quad_segs=256)
        region = shapely.affinity.scale(region, robot.zmp_a, robot.zmp_b, origin=(0, 0))
        region = shapely.affinity.translate(region, *robot.msp)
    else:
        region = Polygon(robot.stability_polygon)
    want, near = [], []
    for qi in q:
        qp = pin.neutral(pr.model)
        i = pr.model.joints[pr.base].idx_q
        qp[i : i + 4] = [qi[0], qi[1], np.cos(qi[2]), np.sin(qi[2])]
        for k, jid in enumerate(pr.arm):
            j = pr.model.joints[jid]
            qp[j.idx_q : j.idx_q + j.nq] = [qi[3 + k]] if j.nq == 1 else [np.cos(qi[3 + k]),
                                                                          np.sin(qi[3 + k])]
        com = pin.centerOfMass(pr.model, pr.data, qp)
        c, sn = np.cos(qi[2]), np.sin(qi[2])
        d = np.array([[c, sn], [-sn, c]]) @ (com[:2] - qi[:2])
        want.append(region.covers(Point(d)))
        near.append(region.exterior.distance(Point(d)) < 1e-3)
    want, near = np.array(want), np.array(near)
    assert 0.1 < want.mean() < 0.95  # both kinds drawn
    np.testing.assert_array_equal(got[~near], want[~near])


@pytest.mark.parametrize("name", ["p5a", "p5b"])
def test_a_nominal_goal_the_robot_can_stand_still_in(name):
    from wmm_gym.rpa.constraints import stands_still
    from wmm_gym.tasks import load_problem

    p = load_problem(name)
    assert p.stability
    plain = nominal_goal(p, config_free(p))
    # the grid's order alone (nearest the start's arm) picks a goal that tips the robot over
    assert not _stands_still(p.robot, plain.q)
    nom = nominal_goal(p, lambda q: configs_free(p, q) & stands_still(p.robot, q))
    assert _stands_still(p.robot, nom.q) and configs_free(p, nom.q)
    ee = ee_state(p.robot, nom.q)
    np.testing.assert_allclose(ee[[0, 1, 2, 4, 5]], p.goal.ee[[0, 1, 2, 4, 5]], atol=1e-9)
    # none accepted: the first of the grid's order
    none = nominal_goal(p, lambda q: np.zeros(q.shape[:-1], bool))
    anything = nominal_goal(p, lambda q: np.ones(q.shape[:-1], bool))
    np.testing.assert_array_equal(none.q, anything.q)


def test_the_nominal_goals_are_the_grid_s_accepted_configurations_in_order():
    from wmm_gym.rpa.constraints import stands_still
    from wmm_gym.rpa.goal import nominal_goals
    from wmm_gym.tasks import load_problem

    p = load_problem("p5a")

    def accept(q):
        return configs_free(p, q) & stands_still(p.robot, q)

    goals = nominal_goals(p, accept, 3)
    assert len(goals) == 3
    first = nominal_goal(p, accept)
    np.testing.assert_array_equal(goals[0].q, first.q)
    assert len({tuple(np.round(g.qa, 9)) for g in goals}) == 3  # distinct arm configurations
    for g in goals:  # each on the target, free and standing still (Pinocchio)
        assert _stands_still(p.robot, g.q) and configs_free(p, g.q)
        np.testing.assert_allclose(ee_state(p.robot, g.q)[:3], p.goal.ee[:3], atol=1e-9)
    # in the grid's order: nearest the start's arm first
    d = [np.linalg.norm(g.qa - p.start[3:]) for g in goals]
    assert d == sorted(d)
    assert nominal_goals(p, lambda q: np.zeros(q.shape[:-1], bool), 3) == []


def test_a_configuration_goal_is_its_own_nominal_end():
    p = PROBLEMS["p2"]
    nom = nominal_at(p)
    np.testing.assert_array_equal(nom.q, p.goal.q)
    np.testing.assert_array_equal(nom.xy, p.goal.q[:2])
    np.testing.assert_allclose(nom.ee, ee_state(p.robot, p.goal.q), atol=1e-15)


# -- initial guess ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["p1", "p2", "p5a", "p7"])
def test_initial_guess_is_collision_free_and_deterministic(name):
    p = PROBLEMS[name]
    nom = nominal_goal(p, config_free(p)) if p.is_mpp else None
    goal = (nom or nominal_at(p)).xy
    ms = roadmap.milestones(p, goal_xy=goal)
    centres = roadmap.node_centres(p, ms, p.discretisation.platform_nodes, goal)
    par = Parametrisation(p, centres, nom or nominal_at(p))
    is_free = path_free(p)
    x0 = corridor.initial_guess(par, is_free, ms)
    assert x0.shape == (par.dim,) and np.all(np.abs(x0) <= 1)
    pr = par.profiles(x0, np.linspace(0, 1, 400))
    assert is_free(pr.q)[0]
    if nom is not None:
        np.testing.assert_allclose(pr.q[0, -1, 3:], nom.qa, atol=1e-12)
    x1 = corridor.initial_guess(par, is_free, ms)
    np.testing.assert_array_equal(x0, x1)


def test_initial_guess_folds_the_arm_when_the_straight_arm_path_collides():
    p = tunnel()
    par = default_parametrisation(p)
    is_free = path_free(p)
    x0 = corridor.initial_guess(par, is_free, roadmap.milestones(p, par.nominal.xy))
    pr = par.profiles(x0)
    assert is_free(pr.q)[0]
    straight = pr.q.copy()
    straight[..., 3:] = p.start[3:]  # the arm held as at start and goal all along
    assert not is_free(straight)[0]
    assert np.abs(pr.q[0, :, 4]).max() > np.deg2rad(45)  # joint 2 folded on the way


def test_initial_guess_without_a_free_candidate_raises():
    p = tunnel()
    par = default_parametrisation(p)
    with pytest.raises(ValueError, match="initial guess"):
        corridor.initial_guess(par, lambda q: np.zeros(len(q), bool), np.zeros((0, 2)),
                               random_batches=1, batch=4)


# -- decimation and the whole pre-processing --------------------------------------------------
def test_decimation_reaches_the_minimums_on_a_free_floor():
    p = PROBLEMS["p1"]
    d = p.discretisation
    nom = nominal_at(p)
    ms = roadmap.milestones(p, nom.xy)
    assert corridor.decimate(p, path_free(p), ms, nom) == (d.platform_nodes_min, d.arm_nodes_min)


def _decimated_path_free(p: Problem, np_: int, na: int, arm_path: np.ndarray) -> bool:
    """The decimation's test path, rebuilt here: platform nodes on the broken line, arm nodes
    on ``arm_path`` at the Greville abscissae (interpolated), default motion."""
    q = corridor.with_nodes(p, np_, na)
    ms = roadmap.milestones(q, nominal_at(q).xy)
    par = Parametrisation(q, roadmap.node_centres(q, ms, np_, nominal_at(q).xy), nominal_at(q))
    cp = par.decode(np.zeros(par.dim))
    grid = np.linspace(0, 1, len(arm_path))
    g = par.arm.greville[1:-1]
    nodes = np.stack([np.interp(g, grid, arm_path[:, j]) for j in range(arm_path.shape[1])], 1)
    platform = cp.platform.copy()
    platform[0, 2:-2] = par.centres
    arm = cp.arm.copy()
    arm[0, 1:-1] = nodes
    cp = type(cp)(cp.motion, platform, arm, cp.goal_q, cp.ee_goal, cp.residual)
    return bool(path_free(p)(par.sample(cp).q)[0])


def test_decimation_stops_at_the_last_collision_free_counts():
    import dataclasses

    p = PROBLEMS["p2"]
    p = dataclasses.replace(
        p,
        discretisation=Discretisation(
            platform_nodes=9, arm_nodes=4, platform_nodes_min=1, arm_nodes_min=1, decimate=True
        ),
    )
    par = default_parametrisation(p)
    ms = roadmap.milestones(p, par.nominal.xy)
    x0 = corridor.initial_guess(par, path_free(p), ms)
    arm_path = corridor.arm_path_of(par, x0)
    assert not _decimated_path_free(p, 9, 4, np.stack([p.start[3:], p.goal.q[3:]]))
    assert _decimated_path_free(p, 9, 4, arm_path)
    np_, na = corridor.decimate(p, path_free(p), ms, par.nominal, arm_path)
    assert 1 <= np_ <= 9 and 1 <= na <= 4 and (np_, na) != (9, 4)
    assert _decimated_path_free(p, np_, na, arm_path)
    for trial in [(np_ - 1, na - 1), (np_ - 1, na), (np_, na - 1)]:
        if min(trial) >= 1:
            assert not _decimated_path_free(p, *trial, arm_path), trial


def test_plan_chains_the_steps():
    import dataclasses

    p = PROBLEMS["p2"]
    p = dataclasses.replace(p, discretisation=dataclasses.replace(p.discretisation, decimate=True))
    plan = corridor.plan(p, path_free(p))
    nodes = plan.problem.discretisation.platform_nodes
    assert plan.parametrisation.np_ == nodes == len(plan.centres)
    assert plan.problem.discretisation.platform_nodes <= p.discretisation.platform_nodes
    assert path_free(p)(plan.parametrisation.profiles(plan.x0).q)[0]


def test_milestones_from_a_start_inside_the_inflated_region():
    """The start 0.4 m from a wall (free, but closer than the circumscribed radius)."""
    p = make_problem(
        "near_wall", "wmm1", (6, 4), [square(2.5, 1.0, 3.5, 3.0)], cfg(0.4, 2.0, 0, 0),
        Goal("config", q=cfg(5.5, 2.0, 0, 0)),
    )  # fmt: skip
    assert configs_free(p, p.start)
    r = roadmap.platform_radius(p) + roadmap.MARGIN
    ms = roadmap.milestones(p, nominal_at(p).xy)
    assert len(ms) >= 1
    pts = np.vstack([p.start[:2], ms, p.goal.q[:2]])
    first = pts[1] - pts[0]
    pts[0] += r * first / np.linalg.norm(first)  # the first radius is exempt
    _assert_clears(p, pts, r)


# -- the visibility search against the all-pairs graph ---------------------------------------
def _all_pairs_path(problem, free, start, goal):
    """The reference: every pair of nodes tested, the graph built, networkx's shortest path."""
    import itertools

    import networkx as nx

    pts, trim = roadmap._visibility_nodes(problem, free, start, goal)
    i, j = np.array(list(itertools.combinations(range(len(pts)), 2))).T
    ok = free.segments_ok(pts[i], pts[j], trim[i], trim[j])  # every pair, in one call
    g = nx.Graph()
    g.add_nodes_from(range(len(pts)))
    for a, b in zip(i[ok], j[ok], strict=True):
        g.add_edge(a, b, weight=float(np.linalg.norm(pts[a] - pts[b])))
    try:
        return [pts[i] for i in nx.shortest_path(g, 0, 1, weight="weight")]
    except nx.NetworkXNoPath:
        return None


def _random_scene(seed: int, n: int = 6, floor: float = 6.0):
    """p2's robot on a floor of n random convex polygons (3 to 8 vertices) or circles, start
    and goal in opposite corners."""
    import dataclasses

    from wmm_gym.tasks.problem import Obstacle

    base = PROBLEMS["p2"]
    rng = np.random.default_rng(seed)
    start = np.array(base.start, float)
    start[:2] = 1.2, 1.2
    goal = np.array(base.goal.q, float)
    goal[:2] = floor - 1.2, floor - 1.2
    obstacles = []
    while len(obstacles) < n:
        r = rng.uniform(0.2, 0.8)
        c = rng.uniform(r, floor - r, 2)
        if min(np.hypot(*(c - start[:2])), np.hypot(*(c - goal[:2]))) < r + 1.2:
            continue
        if rng.random() < 0.25:
            obstacles.append(Obstacle(kind="circle", center=c, radius=float(r), z_max=2.0))
            continue
        k = int(rng.integers(3, 9))
        ang = (np.arange(k) + rng.uniform(0.15, 0.85, k)) * 2 * np.pi / k
        v = c + r * np.stack([np.cos(ang), np.sin(ang)], 1)
        obstacles.append(Obstacle(kind="polygon", vertices=v, z_max=2.0))
    return dataclasses.replace(base, floor=(floor, floor), obstacles=tuple(obstacles),
                               start=start, goal=Goal("config", q=goal),
                               milestones=None)  # fmt: skip


def test_the_visibility_search_finds_the_all_pairs_graphs_shortest_path():
    """On random scenes (routes of 1 to 8 milestones, and none), the lazy search returns the
    very path of the all-pairs graph: the same nodes, bit for bit, having tested far fewer
    edges than all pairs."""
    routes = []
    for seed in range(8):
        p = _random_scene(seed)
        free = roadmap._Free(p, roadmap.platform_radius(p) + roadmap.MARGIN)
        start, goal = p.start[:2], nominal_at(p).xy
        got = roadmap._visibility_path(p, free, start, goal)
        want = _all_pairs_path(p, free, start, goal)
        assert (got is None) == (want is None), seed
        if want is not None:
            np.testing.assert_array_equal(np.array(got), np.array(want), err_msg=str(seed))
            routes.append(len(want) - 2)
    assert max(routes) >= 3 and min(routes) == 0  # detours and straight lines both met


def test_a_search_past_its_edge_budget_gives_way_to_the_grid_path():
    p = _random_scene(3)
    free = roadmap._Free(p, roadmap.platform_radius(p) + roadmap.MARGIN)
    start, goal = p.start[:2], nominal_at(p).xy
    assert roadmap._visibility_path(p, free, start, goal) is not None
    assert roadmap._visibility_path(p, free, start, goal, max_tests=10) is None
    grid = roadmap._grid_path(p, free, start, goal)
    _assert_clears(p, np.array(grid), free.radius)
    # the string pulling keeps, from each kept point, the farthest point of the path it sees
    for a, b in zip(grid[:-1], grid[1:], strict=True):
        assert free.segment_ok(a, b, False, False)
