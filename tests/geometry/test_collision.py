"""The batched collision test against independent oracles: shapely distances, support-function
penetration depths, kinematics.world_frames, dense re-sampling of the motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from wmm_gym.geometry.collision import (
    CLEARANCE_CAP,
    capsule_endpoints,
    collision_margins,
    configuration_margin,
    motion_bounds,
)
from wmm_gym.model.kinematics import world_frames
from wmm_gym.tasks import Obstacle, load_problem

BASE = {"wmm1": "p1", "wmm2": "p2", "wmm3": "p7"}


def problem_with(robot: str, obstacles=(), floor=(100.0, 100.0)):
    """A shipped problem of that robot, with other obstacles and floor (no loader checks)."""
    return replace(load_problem(BASE[robot]), obstacles=tuple(obstacles), floor=floor)


def random_convex(rng, kind: str) -> tuple[Obstacle, shapely.Geometry, float]:
    """An obstacle, its shapely footprint and its radius (0 for polygons)."""
    if kind == "circle":
        ob = Obstacle("circle", center=rng.uniform(3, 7, 2), radius=rng.uniform(0.05, 1.0))
        return ob, Point(ob.center), ob.radius
    if kind == "box":
        x0, y0 = rng.uniform(3, 6, 2)
        w, h = rng.uniform(0.02, 2.0, 2)
        hull = box(x0, y0, x0 + w, y0 + h)
    else:
        pts = rng.uniform(-1, 1, (rng.integers(3, 9), 2)) * rng.uniform(0.1, 1.5)
        hull = shapely.convex_hull(shapely.MultiPoint(pts + rng.uniform(3, 7, 2)))
    v = np.array(hull.exterior.coords)[:-1]
    if not hull.exterior.is_ccw:
        v = v[::-1]
    return Obstacle("polygon", vertices=v), hull, 0.0


def body_shapes(robot, q):
    """Shapely footprints of the bodies at configuration q: [(geometry, radius), ...]."""
    c, s = np.cos(q[2]), np.sin(q[2])
    fp = robot.footprint @ np.array([[c, s], [-s, c]]) + q[:2]
    a, b = capsule_endpoints(robot, q)
    links = [
        (
            LineString([a[j, :2], b[j, :2]])
            if np.hypot(*(b[j, :2] - a[j, :2])) > 1e-12
            else Point(a[j, :2]),
            lk.capsule_radius,
        )
        for j, lk in enumerate(robot.links)
    ]
    return [(Polygon(fp), 0.0)] + links


def oracle_clearance(geom, radius, shapes) -> tuple[float, bool]:
    """Smallest clearance of tall obstacle ``geom`` (+ radius) to the bodies, and collision."""
    dists, hit = [], False
    for g, r in shapes:
        d = geom.distance(g) - r - radius
        dists.append(d)
        hit |= geom.intersects(g) if r + radius == 0.0 else d < 0.0
    return min(dists), hit


def random_q(rng, robot, n, lo=2.0, hi=8.0):
    return np.column_stack(
        [
            rng.uniform(lo, hi, (n, 2)),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(robot.qa_min, robot.qa_max, (n, robot.na)),
        ]
    )


@pytest.mark.parametrize("robot", ["wmm1", "wmm2", "wmm3"])
def test_capsule_endpoints_match_world_frames(robot):
    rng = np.random.default_rng(1)
    p = load_problem(BASE[robot])
    q = random_q(rng, p.robot, 200)
    a, b = capsule_endpoints(p.robot, q)
    W_R, W_p = world_frames(p.robot, q)
    for j, lk in enumerate(p.robot.links):
        np.testing.assert_allclose(a[:, j], W_p[:, j] + W_R[:, j] @ lk.capsule_start, atol=1e-12)
        np.testing.assert_allclose(b[:, j], W_p[:, j] + W_R[:, j] @ lk.capsule_end, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["polygon", "box", "circle"])
def test_clearance_matches_shapely(kind):
    """Sign agrees with shapely's intersects; the clearance equals shapely's distance when free."""
    rng = np.random.default_rng({"polygon": 2, "box": 3, "circle": 4}[kind])
    n_free = n_hit = 0
    for _ in range(60):
        ob, geom, radius = random_convex(rng, kind)
        p = problem_with("wmm2", [ob])
        q = random_q(rng, p.robot, 25, lo=2.5, hi=7.5)
        exact = collision_margins(p, q[:, None, :], cap=np.inf, inflate=False).obstacle_margin
        capped = collision_margins(p, q[:, None, :]).obstacle_margin
        single = configuration_margin(p, q)
        for i in range(len(q)):
            d, hit = oracle_clearance(geom, radius, body_shapes(p.robot, q[i]))
            if abs(d) < 1e-9:
                continue  # touching: either answer is right
            assert (exact[i] < 0) == hit, (d, exact[i])
            assert single.collides[i] == hit
            if not hit:
                n_free += 1
                assert exact[i] == pytest.approx(d, abs=1e-9)
                assert single.obstacle[i] == pytest.approx(d, abs=1e-9)
                assert capped[i] == pytest.approx(min(d, CLEARANCE_CAP), abs=1e-9)
            else:
                n_hit += 1
                assert capped[i] == exact[i] < 0
    assert n_free > 200 and n_hit > 100  # both regimes are exercised


def support_signed_distance(a_pts, a_r, b_pts, b_r, n_dirs=20000):
    """Oracle: signed distance of convex hulls (+ radii) = -min_u (h_A(u) + h_B(-u)), scanned over
    a dense set of directions plus the edge normals of both point sets (where the minimum of a
    polygon pair lies)."""
    ang = np.linspace(0, 2 * np.pi, n_dirs, endpoint=False)
    dirs = [np.stack([np.cos(ang), np.sin(ang)], 1)]
    for pts in (a_pts, b_pts):
        if len(pts) > 1:
            e = np.diff(pts, axis=0)
            e = e[np.hypot(e[:, 0], e[:, 1]) > 1e-12]
            nrm = np.stack([e[:, 1], -e[:, 0]], 1) / np.hypot(e[:, 0], e[:, 1])[:, None]
            dirs += [nrm, -nrm]
    u = np.concatenate(dirs)
    h_a = (a_pts @ u.T).max(axis=0) + a_r
    h_b = (-(b_pts @ u.T)).max(axis=0) + b_r
    return -np.min(h_a + h_b)


@pytest.mark.slow
def test_penetration_depth_matches_support_function_scan():
    """Negative margins are minus the penetration depth (minimal translation distance)."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(80):
        kind = rng.choice(["polygon", "box", "circle"])
        ob, geom, radius = random_convex(rng, kind)
        p = problem_with("wmm2", [ob])
        q = random_q(rng, p.robot, 10, lo=3.0, hi=7.0)
        m = configuration_margin(p, q).obstacle
        ob_pts = np.array(geom.exterior.coords) if kind != "circle" else ob.center[None]
        for i in range(len(q)):
            if m[i] >= 0:
                continue
            sds = []
            for g, r in body_shapes(p.robot, q[i]):
                pts = np.array(g.exterior.coords if isinstance(g, Polygon) else g.coords)
                sds.append(support_signed_distance(pts, r, ob_pts, radius))
            assert m[i] == pytest.approx(min(sds), abs=1e-7)
            checked += 1
    assert checked > 100


def test_height_ranges():
    """A low obstacle (0.3 m) hits the platform (0..0.45 m) but not a link at z = 0.65 m."""
    p0 = load_problem("p2")
    low = Obstacle(
        "polygon", vertices=np.array([[2.0, 1.0], [3.0, 1.0], [3.0, 2.0], [2.0, 2.0]]), z_max=0.3
    )
    p = replace(p0, obstacles=(low,), floor=(10.0, 10.0))
    # arm straight along +x over the obstacle, platform well clear of it
    over = np.array([1.0, 1.5, 0.0, 0.0, 0.0])
    m = configuration_margin(p, over)
    assert not m.collides
    assert m.obstacle == pytest.approx(0.3)  # vertical gap: link bottom 0.60 - obstacle top 0.30
    tall = replace(p, obstacles=(replace(low, z_max=np.inf),))
    assert configuration_margin(tall, over).collides  # the same place with a tall obstacle
    # platform over the low obstacle: collides, penetration is the smaller of the two escapes
    on = np.array([2.5, 1.5, 0.0, 0.0, 0.0])
    m = configuration_margin(p, on)
    assert m.collides and m.obstacle == pytest.approx(-0.3)  # lifting 0.3 m would clear it
    # a floating obstacle above the arm (z 0.8..2): free, clearance 0.1 m over the link
    high = replace(low, z_min=0.8, z_max=2.0)
    m = configuration_margin(replace(p, obstacles=(high,)), over)
    assert not m.collides and m.obstacle == pytest.approx(0.1)


def test_floor_margin_matches_shapely():
    rng = np.random.default_rng(6)
    W, H = 4.0, 3.0
    p = problem_with("wmm2", floor=(W, H))
    q = random_q(rng, p.robot, 400, lo=-0.5, hi=4.5)
    m = configuration_margin(p, q)
    rect = box(0, 0, W, H)
    n_in = 0
    for i in range(len(q)):
        shapes = body_shapes(p.robot, q[i])
        inside = all(rect.contains(g.buffer(r, 256) if r else g) for g, r in shapes)
        d = min(rect.exterior.distance(g) - r for g, r in shapes)
        d = min(d, 0.65 - 0.05)  # the links' distance to the ground plane z = 0
        if abs(d) < 1e-6:
            continue
        assert (m.floor[i] >= 0) == inside
        if inside:
            n_in += 1
            assert m.floor[i] == pytest.approx(d, abs=1e-9)
    assert n_in > 30


def test_arm_below_the_ground_is_outside_the_floor():
    p = load_problem("p7")  # wmm3: link 2 pitches down 80 deg, link 3 points straight down
    q = np.array([3.0, 3.0, 0.0, 0.0, np.deg2rad(80.0), np.deg2rad(10.0)])
    a, b = capsule_endpoints(p.robot, q)
    lowest = min(a[:, 2].min(), b[:, 2].min()) - 0.05
    assert lowest < 0
    assert configuration_margin(p, q).floor == pytest.approx(lowest)


def test_no_tunnelling_through_a_thin_wall():
    """Two samples 1 m apart on either side of a 1 cm wall: free at both samples, caught by the
    inflation."""
    wall = Obstacle(
        "polygon", vertices=np.array([[3.0, 0.0], [3.01, 0.0], [3.01, 6.0], [3.0, 6.0]])
    )
    p = problem_with("wmm2", [wall], floor=(8.0, 6.0))
    q = np.array([[[2.2, 3.0, 0.0, np.pi / 2, 0.0], [3.8, 3.0, 0.0, np.pi / 2, 0.0]]])
    assert not configuration_margin(p, q[0]).collides.any()
    assert not collision_margins(p, q, inflate=False).collides[0]
    rep = collision_margins(p, q)
    assert rep.collides[0] and rep.obstacle_margin[0] < 0
    # densely re-sampled, the motion does cross the wall
    t = np.linspace(0, 1, 400)[:, None]
    dense = (q[0, 0] + (q[0, 1] - q[0, 0]) * t)[None]
    assert collision_margins(p, dense, inflate=False).collides[0]


@pytest.mark.parametrize("robot", ["wmm1", "wmm2", "wmm3"])
def test_motion_bounds_cover_dense_motion(robot):
    """Every body point's path length between two samples (q moving linearly) is at most L."""
    rng = np.random.default_rng(7)
    p = problem_with(robot)
    r = p.robot
    q0 = random_q(rng, r, 50)
    q1 = q0 + np.column_stack([rng.normal(0, 0.3, (50, 2)), rng.normal(0, 0.6, (50, 1 + r.na))])
    step, step_rel = motion_bounds(p, np.stack([q0, q1], 1))
    t = np.linspace(0, 1, 301)[None, :, None]
    dense = q0[:, None] + (q1 - q0)[:, None] * t  # (50, 301, nq)
    c, s = np.cos(dense[..., 2]), np.sin(dense[..., 2])
    fx = dense[..., 0, None] + c[..., None] * r.footprint[:, 0] - s[..., None] * r.footprint[:, 1]
    fy = dense[..., 1, None] + s[..., None] * r.footprint[:, 0] + c[..., None] * r.footprint[:, 1]
    path = np.hypot(np.diff(fx, axis=1), np.diff(fy, axis=1)).sum(axis=1).max(axis=1)
    assert np.all(path <= step[:, 0, 0] + 1e-9)
    a, b = capsule_endpoints(r, dense)  # (50, 301, na, 3)
    zero = dense.copy()
    zero[..., :3] = 0.0  # the same arm motion on a fixed platform
    (
        a0,
        b0,
    ) = capsule_endpoints(r, zero)
    inner = [(a + (b - a) * f, a0 + (b0 - a0) * f) for f in (0.25, 0.5, 0.75)]
    for pts, pts_rel in [(a, a0), (b, b0)] + inner:
        length = np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(axis=1)  # (50, na)
        assert np.all(length <= step[:, 0, 1:] + 1e-9)
        length_rel = np.linalg.norm(np.diff(pts_rel, axis=1), axis=-1).sum(axis=1)
        assert np.all(length_rel <= step_rel[:, 0] + 1e-9)


def test_inflated_margins_are_safe_between_samples():
    """Whenever the inflated test passes a step, the densely re-sampled step is free too."""
    rng = np.random.default_rng(8)
    obstacles = [random_convex(rng, k)[0] for k in ("polygon", "box", "circle", "polygon")]
    p = problem_with("wmm2", obstacles, floor=(10.0, 10.0))
    q0 = random_q(rng, p.robot, 400, lo=1.0, hi=9.0)
    q1 = q0 + np.column_stack([rng.normal(0, 0.4, (400, 2)), rng.normal(0, 0.5, (400, 3))])
    rep = collision_margins(p, np.stack([q0, q1], 1))
    passed = ~rep.collides
    assert passed.sum() > 50
    t = np.linspace(0, 1, 200)[None, :, None]
    dense = q0[passed, None] + (q1 - q0)[passed, None] * t
    fine = collision_margins(p, dense, inflate=False, cap=np.inf)
    assert not fine.collides.any()
    assert np.all(fine.sample_margin.min(axis=1) >= rep.margin[passed] - 1e-12)


def test_sample_margin_and_report_consistency():
    p = load_problem("p6")
    rng = np.random.default_rng(9)
    q = np.stack([random_q(rng, p.robot, 12, lo=0.5, hi=9.5) for _ in range(30)], 1)  # (12, 30)
    rep = collision_margins(p, q, inflate=False, cap=np.inf)
    single = configuration_margin(p, q.reshape(-1, 5))
    per_sample = np.minimum(np.minimum(single.obstacle, single.floor), single.self).reshape(12, 30)
    np.testing.assert_allclose(rep.sample_margin, per_sample, atol=1e-12)
    np.testing.assert_allclose(rep.obstacle_margin, single.obstacle.reshape(12, 30).min(1))
    np.testing.assert_array_equal(rep.collides, rep.margin < 0)


def test_self_collision_of_the_spatial_arm():
    """wmm3: link 3 folded onto the platform, and link 3 against link 1 (3-D capsules)."""
    p = problem_with("wmm3")
    r = p.robot
    rng = np.random.default_rng(10)
    q = random_q(rng, r, 3000)
    m = configuration_margin(p, q)
    a, b = capsule_endpoints(r, q)
    t = np.linspace(0, 1, 400)
    n_hit = 0
    for i in np.flatnonzero(m.self < 0.3)[:80]:
        # links 2 and 3 against the platform prism, in P (the support scan when they overlap)
        c, s = np.cos(q[i, 2]), np.sin(q[i, 2])
        to_p = np.array([[c, s], [-s, c]])
        plat = np.inf
        for j in (1, 2):
            seg = (np.array([a[i, j, :2], b[i, j, :2]]) - q[i, :2]) @ to_p.T
            line = LineString(seg) if np.hypot(*(seg[1] - seg[0])) > 1e-12 else Point(seg[0])
            if Polygon(r.footprint).intersects(line):
                d2 = support_signed_distance(seg, 0.05, r.footprint, 0.0)
            else:
                d2 = Polygon(r.footprint).distance(line) - 0.05
            z = np.array([a[i, j, 2], b[i, j, 2]])
            h = max(
                r.platform_height[0] - (z.max() + 0.05), (z.min() - 0.05) - r.platform_height[1]
            )
            plat = min(plat, np.hypot(max(d2, 0), max(h, 0)) if (d2 > 0 or h > 0) else max(d2, h))
        # link 1 against link 3: dense sampling of both segments
        p1 = a[i, 0] + (b[i, 0] - a[i, 0]) * t[:, None]
        p3 = a[i, 2] + (b[i, 2] - a[i, 2]) * t[:, None]
        d13 = np.linalg.norm(p1[:, None] - p3[None], axis=-1).min() - 0.1
        oracle = min(plat, d13)
        assert m.self[i] == pytest.approx(oracle, abs=2e-3)
        n_hit += oracle < 0
    assert n_hit > 5
    # the planar arms never meet their platform: nothing to check, nothing reported
    p2 = load_problem("p2")
    assert np.all(configuration_margin(p2, random_q(rng, p2.robot, 50)).self == np.inf)


def test_bad_inputs():
    p = load_problem("p2")
    with pytest.raises(ValueError, match=r"shape \(4, 5\); expected \(B, S, 3 \+ na\)"):
        collision_margins(p, np.zeros((4, 5)))
    with pytest.raises(ValueError, match="3 \\+ na = 5"):
        configuration_margin(p, np.zeros(4))
    q = np.tile(p.start, (2, 3, 1))
    q[1, 1, 0] = np.nan
    assert collision_margins(p, q).collides.tolist() == [False, True]


def test_motion_bound_is_tight_for_a_counter_rotating_arm():
    """The platform turns in place by 0.5 rad while joint 1 turns back: the links only follow
    joint 1's point, 0.1 m off the turning axis, along a 0.05 m arc; the bound says so."""
    p = load_problem("p2")
    q0 = np.array([4.0, 5.0, 0.0, 0.0, -np.pi / 2])
    q1 = q0 + np.array([0.0, 0.0, 0.5, -0.5, 0.0])
    step, _ = motion_bounds(p, np.stack([q0, q1])[None])
    np.testing.assert_allclose(step[0, 0, 1:], [0.05, 0.05], rtol=1e-12)
    assert step[0, 0, 0] == pytest.approx(0.5 * np.hypot(0.3, 0.3))  # the footprint's corners
    dense = q0 + (q1 - q0) * np.linspace(0, 1, 2001)[:, None]
    a, _ = capsule_endpoints(p.robot, dense)
    actual = np.linalg.norm(np.diff(a, axis=0), axis=-1).sum(axis=0)
    np.testing.assert_allclose(actual, [0.05, 0.05], rtol=1e-6)


def test_refinement_certifies_a_close_pass():
    """Big steps along a wall 4 cm away: the growth alone cannot certify the motion, sub-steps
    can; dense re-sampling agrees, and the refined margin stays a lower bound."""
    wall = Obstacle(
        "polygon", vertices=np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 1.0], [0.0, 1.0]])
    )
    p = problem_with("wmm2", [wall], floor=(10.0, 10.0))
    # platform 4 cm above the wall, arm folded over the platform's top-left, moving along +x
    q = np.zeros((1, 6, 5))
    q[0, :, 0] = np.linspace(2.0, 4.5, 6)  # 0.5 m steps: 25 sub-steps each
    q[0, :, 1] = 1.34
    q[0, :, 3:] = [np.pi / 2, np.pi / 2]
    coarse = collision_margins(p, q, refine=False)
    fine = collision_margins(p, q)
    assert coarse.collides[0] and not fine.collides[0]
    dense = q[0, 0] + (q[0, -1] - q[0, 0]) * np.linspace(0, 1, 2000)[:, None]
    truth = configuration_margin(p, dense).obstacle.min()
    assert truth == pytest.approx(0.04) and fine.obstacle_margin[0] <= truth
