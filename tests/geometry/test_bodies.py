"""Several collision bodies per link, platform bodies and general joints (origins with
rotations, any axis, prismatic), against independent oracles: homogeneous transforms for the
chain, shapely for floor projections and height ranges, a brute-force capsule-capsule distance
for self-collision, dense re-sampling of the motion between samples."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shapely.geometry import LineString, Point, Polygon

from wmm_gym.geometry.collision import (
    capsule_endpoints,
    collision_margins,
    configuration_margin,
    motion_bounds,
)
from wmm_gym.geometry.self_pairs import find_disabled_pairs, link_names, part_clearances
from wmm_gym.model.robot import Body, Link, load_robot
from wmm_gym.tasks import Obstacle, load_problem


def random_robot(rng, na: int = 4, platform_bodies: int = 2):
    """A robot on wmm3's platform with ``na`` random general joints (some prismatic), one to
    three random capsules per link (a sphere now and then) and some platform capsules."""
    links = []
    for j in range(na):
        prismatic = rng.random() < 0.3
        axis = rng.normal(size=3)
        if rng.random() < 0.4:  # often an axis of the frame, as in most robots
            axis = np.eye(3)[rng.integers(3)]
        axis /= np.linalg.norm(axis)
        bodies = []
        for _ in range(rng.integers(1, 4)):
            start = rng.uniform(-0.3, 0.3, 3)
            end = start if rng.random() < 0.2 else rng.uniform(-0.4, 0.4, 3)
            bodies.append(Body(start, end, rng.uniform(0.02, 0.08)))
        lim = (-0.2, 0.3) if prismatic else (-2.5, 2.0)
        links.append(
            Link(
                name=f"j{j + 1}",
                kind="prismatic" if prismatic else "revolute",
                origin_R=Rotation.random(random_state=rng.integers(1 << 30)).as_matrix(),
                origin_p=rng.uniform(-0.3, 0.3, 3) + (0.0, 0.0, 0.5 if j == 0 else 0.0),
                axis=axis,
                mass=1.0,
                com=np.zeros(3),
                inertia=np.eye(3) * 0.01,
                q_min=lim[0],
                q_max=lim[1],
                tau_max=10.0,
                qd_max=np.inf,
                bodies=tuple(bodies),
                link_name=f"l{j + 1}",
            )
        )
    plat = tuple(
        Body(rng.uniform(-0.3, 0.3, 3) * (1, 1, 0) + (0, 0, 0.5), rng.uniform(-0.3, 0.3, 3)
             * (1, 1, 0) + (0, 0, 0.6), 0.04)
        for _ in range(platform_bodies)
    )  # fmt: skip
    return replace(load_robot("wmm3"), links=tuple(links), platform_bodies=plat)


def problem_of(robot, obstacles=(), floor=(100.0, 100.0)):
    return replace(load_problem("p7"), robot=robot, obstacles=tuple(obstacles), floor=floor)


def random_q(rng, robot, n, lo=2.0, hi=8.0):
    return np.column_stack([
        rng.uniform(lo, hi, (n, 2)),
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(robot.qa_min, robot.qa_max, (n, robot.na)),
    ])  # fmt: skip


def frames_oracle(robot, q):
    """World rotation and origin of P then of every link frame, by 4x4 transforms."""
    def rot(axis, a):
        return Rotation.from_rotvec(np.asarray(axis) * a).as_matrix()

    T = np.eye(4)
    T[:3, :3] = rot([0, 0, 1], q[2])
    T[:2, 3] = q[:2]
    out = [T.copy()]
    for j, lk in enumerate(robot.links):
        O = np.eye(4)
        O[:3, :3], O[:3, 3] = lk.origin_R, lk.origin_p
        M = np.eye(4)
        if lk.kind == "prismatic":
            M[:3, 3] = np.asarray(lk.axis) * q[3 + j]
        else:
            M[:3, :3] = rot(lk.axis, q[3 + j])
        T = T @ O @ M
        out.append(T.copy())
    return out


def capsules_oracle(robot, q):
    """[(owner, start (3,), end (3,), radius)] of every capsule in W, the collision order."""
    Ts = frames_oracle(robot, q)
    out = []
    for j, lk in enumerate(robot.links):
        for b in lk.bodies:
            out.append((j + 1, *(Ts[j + 1][:3, :3] @ p + Ts[j + 1][:3, 3] for p in
                                 (b.start, b.end)), b.radius))  # fmt: skip
    for b in robot.platform_bodies:
        out.append((0, *(Ts[0][:3, :3] @ p + Ts[0][:3, 3] for p in (b.start, b.end)), b.radius))
    return out


def footprint_oracle(robot, q):
    c, s = np.cos(q[2]), np.sin(q[2])
    return Polygon(robot.footprint @ np.array([[c, s], [-s, c]]) + q[:2])


def projection(a, b):
    return LineString([a[:2], b[:2]]) if np.hypot(*(b[:2] - a[:2])) > 1e-12 else Point(a[:2])


def prism_clearance(d, h):
    return np.hypot(max(d, 0), max(h, 0)) if (d > 0 or h > 0) else max(d, h)


def test_chain_follows_general_joints():
    rng = np.random.default_rng(20)
    for _ in range(5):
        robot = random_robot(rng)
        q = random_q(rng, robot, 20)
        a, b = capsule_endpoints(robot, q)
        for i in range(len(q)):
            caps = capsules_oracle(robot, q[i])
            assert a.shape[1] == len(caps)
            for k, (_, s, e, _) in enumerate(caps):
                np.testing.assert_allclose(a[i, k], s, atol=1e-12)
                np.testing.assert_allclose(b[i, k], e, atol=1e-12)


def test_obstacle_margins_of_multi_body_robots_match_shapely():
    """Floor projections (shapely distances) and height ranges: a low and a high obstacle."""
    rng = np.random.default_rng(21)
    n_free = n_hit = 0
    for _ in range(12):
        robot = random_robot(rng)
        centre = rng.uniform(4, 6, 2)
        poly = Polygon(centre + rng.uniform(0.2, 0.8) * np.array(
            [[-1, -1], [1, -1], [1.3, 0.5], [-0.5, 1]]))  # fmt: skip
        z = (0.0, rng.uniform(0.3, 0.8)) if rng.random() < 0.5 else (rng.uniform(0.4, 0.8), 3.0)
        ob = Obstacle("polygon", vertices=np.array(poly.exterior.coords)[:-1], z_min=z[0],
                      z_max=z[1])  # fmt: skip
        p = problem_of(robot, [ob])
        q = random_q(rng, robot, 40, lo=3.5, hi=6.5)
        m = configuration_margin(p, q)
        for i in range(len(q)):
            shapes = [(footprint_oracle(robot, q[i]), 0.0, robot.platform_height)]
            for _, s, e, r in capsules_oracle(robot, q[i]):
                zr = (min(s[2], e[2]) - r, max(s[2], e[2]) + r)
                shapes.append((projection(s, e), r, zr))
            zlo = -np.inf if z[0] <= 0 else z[0]
            best, hit = np.inf, False
            for g, r, (lo, hi) in shapes:
                d = poly.distance(g) - r
                h = max(zlo - hi, lo - z[1])
                inside = poly.intersects(g) if r == 0 else d < 0
                if h < 0 and (inside or d < 0):
                    hit = True
                    continue
                best = min(best, prism_clearance(d, h))
            if hit:
                n_hit += 1
                assert m.obstacle[i] < 0
            elif abs(best) > 1e-9:
                n_free += 1
                assert m.obstacle[i] == pytest.approx(best, abs=1e-9)
    assert n_free > 100 and n_hit > 20


def capsule_distance_oracle(a0, a1, b0, b1, n=1001):
    """Brute force: the least over dense points of segment A of the exact distance to B."""
    t = np.linspace(0, 1, n)[:, None]
    pa = a0 + (a1 - a0) * t
    d = b1 - b0
    L2 = d @ d
    s = np.clip(((pa - b0) @ d) / L2, 0, 1)[:, None] if L2 > 0 else np.zeros((n, 1))
    return float(np.min(np.linalg.norm(pa - (b0 + s * d), axis=1)))


def self_oracle(robot, q, disabled=frozenset()):
    """Least self-clearance of the checked pairs: capsules of non-adjacent, non-disabled parts
    against each other (brute force) and against the platform prism (stadium x heights)."""
    names = link_names(robot)
    fp = Polygon(robot.footprint)
    h0, h1 = robot.platform_height
    caps = capsules_oracle(robot, np.r_[0.0, 0.0, 0.0, q[3:]])  # in P
    best = np.inf
    for k1, (o1, s1, e1, r1) in enumerate(caps):
        if o1 >= 2 and frozenset(("platform", names[o1])) not in disabled:
            g = projection(s1, e1)
            d = fp.distance(g) - r1
            h = max(h0 - (max(s1[2], e1[2]) + r1), (min(s1[2], e1[2]) - r1) - h1)
            if not (fp.intersects(g) or d < 0) or h >= 0:  # separated: exact
                best = min(best, prism_clearance(d, h))
            else:
                best = min(best, -1.0)  # overlapping: just "in collision"
        for o2, s2, e2, r2 in caps[k1 + 1 :]:
            i, j = sorted((o1, o2))
            if j - i < 2 or frozenset((names[i], names[j])) in disabled:
                continue
            best = min(best, capsule_distance_oracle(s1, e1, s2, e2) - r1 - r2)
    return best


def test_self_collision_of_every_non_adjacent_pair_and_disabled_pairs():
    rng = np.random.default_rng(22)
    checked = n_hit = 0
    for trial in range(4):
        robot = random_robot(rng, na=4)
        q = random_q(rng, robot, 30)
        clear = part_clearances(robot, q[:, 3:])
        names = link_names(robot)
        # disable the pair closest at the first configuration
        (i, j) = min((k for k in clear if k[1] - k[0] >= 2), key=lambda k: clear[k][0])
        disabled = frozenset({frozenset((names[i], names[j]))}) if trial % 2 else frozenset()
        robot = replace(robot, disabled_pairs=disabled)
        m = configuration_margin(problem_of(robot), q)
        for r in range(len(q)):
            oracle = self_oracle(robot, q[r], disabled)
            if oracle == -1.0 or oracle < -1e-3:
                assert m.self[r] < 0
                n_hit += 1
            else:
                assert m.self[r] == pytest.approx(oracle, abs=1e-5)
                checked += 1
    assert checked > 20 and n_hit > 5


def test_disabled_pairs_found_as_always_in_contact():
    """Link 2 holds a sphere inside the platform's prism whatever the joints do; link 3 meets
    the platform only sometimes."""
    base = load_robot("wmm3")
    def link(name, p, bodies):
        return Link(name=name, kind="revolute", origin_R=np.eye(3), origin_p=np.array(p),
                    axis=np.array([0.0, 0.0, 1.0]), mass=1.0, com=np.zeros(3),
                    inertia=np.eye(3) * 0.01, q_min=-2.0, q_max=2.0, tau_max=10.0,
                    qd_max=np.inf, bodies=bodies, link_name=name)  # fmt: skip
    links = (
        link("a", [0.0, 0.0, 0.2], (Body(np.zeros(3), np.zeros(3), 0.05),)),
        link("b", [0.0, 0.0, 0.0], (Body(np.zeros(3), np.zeros(3), 0.05),)),
        link("c", [0.0, 0.0, 0.4], (Body(np.zeros(3), np.zeros(3), 0.05),)),
        link("d", [0.5, 0.0, 0.3], (Body(np.zeros(3), np.array([0.0, 0.0, -0.5]), 0.05),)),
    )
    robot = replace(base, links=links)
    found = find_disabled_pairs(robot, samples=300)
    pairs = {tuple(sorted(p)) for p in found}
    adjacent = {("a", "platform"), ("a", "b"), ("b", "c"), ("c", "d")}
    assert adjacent <= pairs
    assert ("b", "platform") in pairs  # always inside the platform prism
    assert ("a", "c") not in pairs and ("d", "platform") not in pairs
    assert find_disabled_pairs(robot, samples=300) == found  # deterministic
    # checked without them: link b no longer counts against the platform
    m = configuration_margin(problem_of(replace(robot, disabled_pairs=found)),
                             np.array([5.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0]))  # fmt: skip
    assert m.self == pytest.approx(0.15)  # link d's capsule 0.2 m off the footprint's side


@pytest.mark.parametrize("seed", [23, 24])
def test_motion_bounds_of_general_joints_cover_dense_motion(seed):
    """Every capsule point's path length between two samples is at most its bound, in W and
    relative to the platform, for random joints (prismatic ones too)."""
    rng = np.random.default_rng(seed)
    for _ in range(4):
        robot = random_robot(rng)
        p = problem_of(robot)
        q0 = random_q(rng, robot, 30)
        q1 = q0 + np.column_stack([rng.normal(0, 0.3, (30, 2)),
                                   rng.normal(0, 0.5, (30, 1 + robot.na))])  # fmt: skip
        step, step_rel = motion_bounds(p, np.stack([q0, q1], 1))
        t = np.linspace(0, 1, 401)[None, :, None]
        dense = q0[:, None] + (q1 - q0)[:, None] * t
        a, b = capsule_endpoints(robot, dense)
        fixed = dense.copy()
        fixed[..., :3] = 0.0
        a0, b0 = capsule_endpoints(robot, fixed)
        for f in (0.0, 0.3, 1.0):
            pts, rel = a + (b - a) * f, a0 + (b0 - a0) * f
            length = np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(axis=1)
            assert np.all(length <= step[:, 0, 1:] + 1e-9)
            length_rel = np.linalg.norm(np.diff(rel, axis=1), axis=-1).sum(axis=1)
            assert np.all(length_rel <= step_rel[:, 0] + 1e-9)


def test_certified_clearance_of_multi_body_robots_holds_on_a_dense_replay():
    """Whenever the inflated (and refined) test passes a step, the densely re-sampled step is
    free too, with a clearance at least the certified one."""
    rng = np.random.default_rng(25)
    passed_total = 0
    for _ in range(3):
        robot = random_robot(rng, na=3, platform_bodies=1)
        obstacles = [
            Obstacle("polygon", vertices=np.array([[4, 4], [5, 4], [5, 4.6], [4, 4.6]], float)),
            Obstacle("circle", center=np.array([6.0, 5.5]), radius=0.4),
        ]  # fmt: skip
        p = problem_of(robot, obstacles, floor=(10.0, 10.0))
        q0 = random_q(rng, robot, 600, lo=2.0, hi=8.0)
        q1 = q0 + np.column_stack([rng.normal(0, 0.3, (600, 2)),
                                   rng.normal(0, 0.3, (600, 1 + robot.na))])  # fmt: skip
        free = ~configuration_margin(p, q0).collides & ~configuration_margin(p, q1).collides
        q0, q1 = q0[free][:150], q1[free][:150]  # steps between two free samples
        rep = collision_margins(p, np.stack([q0, q1], 1), cap=np.inf)
        passed = ~rep.collides
        passed_total += passed.sum()
        t = np.linspace(0, 1, 300)[None, :, None]
        dense = q0[passed, None] + (q1 - q0)[passed, None] * t
        fine = collision_margins(p, dense, inflate=False, cap=np.inf)
        assert not fine.collides.any()
        assert np.all(fine.sample_margin.min(axis=1) >= rep.margin[passed] - 1e-12)
    assert passed_total > 100


def test_the_collocation_sees_every_capsule():
    """The collocation's symbolic body points are the collision test's capsules (the links'
    several and the platform's), with their radii, and it pairs what the collision test pairs."""
    import casadi as ca

    from wmm_gym.geometry.collision import CollisionModel
    from wmm_gym.refine.transcription import _Model

    rng = np.random.default_rng(26)
    robot = random_robot(rng, na=3, platform_bodies=2)
    ob = Obstacle("circle", center=np.array([5.0, 5.0]), radius=0.3)
    p = problem_of(robot, [ob], floor=(10.0, 10.0))
    m = _Model(p, clearance=0.01)
    qs = ca.SX.sym("q", robot.nq)
    bodies, caps = m.body_points(qs)
    f = ca.Function("caps", [qs], [caps])
    geom = CollisionModel(p)
    assert m.radii == geom.radii and len(bodies) == 1 + len(geom.radii)
    for q in random_q(rng, robot, 5):
        a, b = capsule_endpoints(robot, q)
        got = np.asarray(f(q))
        np.testing.assert_allclose(got[:, 0::2].T, a, atol=1e-12)
        np.testing.assert_allclose(got[:, 1::2].T, b, atol=1e-12)
    assert sorted(m.self_pairs) == sorted([(-1, k) for k in geom.self_platform]
                                          + list(geom.self_pairs))  # fmt: skip
    assert {pair.body for pair in m.pairs} == set(range(-1, len(geom.radii)))
