"""The roadmap and the collision test on a floor at the problem files' limits: 256 obstacles of
64 vertices on a 30 m square floor (wmm_gym.tasks.loader's MAX_OBSTACLES, MAX_POLYGON_VERTICES,
MAX_FLOOR), drawn at random as the roadmap benchmark draws them.

Oracles: shapely distances from the route to the obstacles as given (not the roadmap's inflated
polygons) and from the bodies to them; the work the visibility search may do (its edge budget)
and the pairs the collision test compares (a brute-force count over shapely's bounds), never a
time.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box

from experiments.bench_roadmap import crowded_floor
from tests.geometry.test_collision import body_shapes
from wmm_gym.geometry import collision
from wmm_gym.geometry.collision import CLEARANCE_CAP as CAP
from wmm_gym.rpa import roadmap
from wmm_gym.rpa.goal import nominal_at
from wmm_gym.tasks.loader import MAX_FLOOR, MAX_OBSTACLES, MAX_POLYGON_VERTICES


def test_a_route_across_a_floor_at_the_limits_clears_every_obstacle_within_the_edge_budget():
    p = crowded_floor(MAX_OBSTACLES, MAX_POLYGON_VERTICES, seed=3, floor=MAX_FLOOR)
    radius = roadmap.platform_radius(p) + roadmap.MARGIN
    free = roadmap._Free(p, radius)
    start, goal = p.start[:2], p.goal.q[:2]
    tested = [0]
    roadmap._visibility_path(p, free, start, goal, tested=tested)
    nodes = len(roadmap._visibility_nodes(p, free, start, goal)[0])
    assert tested[0] <= roadmap.MAX_EDGE_TESTS + nodes  # the budget, overrun by one chunk at most
    ms = roadmap.milestones(p, nominal_at(p).xy)
    route = LineString(np.vstack([start, ms, goal]))
    assert len(ms) >= 3  # no straight line across such a floor
    clearance = min(route.distance(Polygon(ob.vertices)) for ob in p.obstacles)
    assert clearance >= radius - 1e-9, clearance
    assert box(radius, radius, MAX_FLOOR - radius, MAX_FLOOR - radius).buffer(1e-9).covers(route)
    straight = np.linalg.norm(goal - start)
    assert route.length < 1.25 * straight  # a route around the obstacles, not a wander


# -- the collision test on that floor: its spatial index --------------------------------------
def _configurations(p, n, seed):
    """n configurations spread over the floor (x, y, heading, arm in its ranges)."""
    rng = np.random.default_rng(seed)
    W, H = p.floor
    r = p.robot
    return np.column_stack([rng.uniform(1.0, W - 1.0, n), rng.uniform(1.0, H - 1.0, n),
                            rng.uniform(-np.pi, np.pi, n),
                            rng.uniform(r.qa_min, r.qa_max, (n, r.na))])  # fmt: skip


def test_the_collision_test_on_a_floor_at_the_limits_tests_only_the_pairs_that_are_near(
    monkeypatch,
):
    """Single configurations (no growth between samples), capped at CLEARANCE_CAP: the index
    hands each (body, obstacle) pair only the configurations whose body box comes within the
    cap of the obstacle's box, counted against a brute-force count over shapely's bounds;
    the clearances are shapely's, and those of the full all-pairs test to the bit."""
    p = crowded_floor(MAX_OBSTACLES, MAX_POLYGON_VERTICES, seed=3, floor=MAX_FLOOR)
    q = _configurations(p, 200, seed=5)
    model = collision.CollisionModel(p)
    got = model.margins(q[:, None], cap=CAP)
    shapes = [body_shapes(p.robot, qk) for qk in q]
    obstacles = [Polygon(ob.vertices) for ob in p.obstacles]
    # work: the triples whose boxes come within the cap, no more (the index's own margin
    # for rounding is far below these boxes' spacing)
    ob_box = np.array([g.bounds for g in obstacles])  # xlo, ylo, xhi, yhi
    body_box = np.array([[(*(np.array(g.bounds[:2]) - r), *(np.array(g.bounds[2:]) + r))
                          for g, r in s] for s in shapes])  # fmt: skip  # (n, nb, 4)
    gap = np.maximum(
        np.maximum(ob_box[:, 0] - body_box[..., 2, None], body_box[..., 0, None] - ob_box[:, 2]),
        np.maximum(ob_box[:, 1] - body_box[..., 3, None], body_box[..., 1, None] - ob_box[:, 3]),
    )  # (n, nb, obstacles): the separating-axis gap of the boxes
    assert (gap < CAP - 1e-6).sum() <= model.box_tests <= (gap <= CAP + 1e-6).sum()
    assert model.box_tests < 0.02 * gap.size  # every pair on every row: 50 times the work
    # the clearances: shapely's where free, a collision where shapely sees one
    obstacles = np.array(obstacles)
    for k, s in enumerate(shapes):
        d = [shapely.distance(obstacles, g) - r for g, r in s]
        hit = any(shapely.intersects(obstacles, g).any() if r == 0.0 else (dk < 0).any()
                  for (g, r), dk in zip(s, d, strict=True))  # fmt: skip
        if hit:
            assert got.obstacle_margin[k] < 0.0
        else:
            assert got.obstacle_margin[k] == pytest.approx(min(np.min(d), CAP), abs=1e-9)
    # and the all-pairs test, bit for bit, on paths (growth between samples, refinement)
    paths = np.linspace(q[:20], q[:20] + 0.3, 20, axis=1)
    indexed = collision.CollisionModel(p).margins(paths)
    monkeypatch.setattr(collision, "_INDEXED", len(p.obstacles) + 1)
    full = collision.CollisionModel(p).margins(paths)
    for a, b in zip(dataclasses.astuple(indexed), dataclasses.astuple(full), strict=True):
        np.testing.assert_array_equal(a, b)


def test_which_paths_collide_does_not_depend_on_the_cap():
    """The evaluator's corridor asks only which paths collide, with the clearances capped at 0
    (fewer pairs computed): the same answer as the search's cap and as no cap at all, on
    paths that graze, cross and clear the obstacles (growth between samples, refinement)."""
    p = crowded_floor(64, MAX_POLYGON_VERTICES, seed=2, floor=12.0)
    q = _configurations(p, 60, seed=7)
    paths = np.linspace(q, q + np.r_[0.8, -0.5, 0.6, 0.3 * np.ones(p.robot.na)], 30, axis=1)
    model = collision.CollisionModel(p)
    hits = [model.margins(paths, cap=cap).collides for cap in (0.0, CAP, np.inf)]
    assert 0 < hits[2].sum() < len(paths)  # both kinds of path
    np.testing.assert_array_equal(hits[0], hits[2])
    np.testing.assert_array_equal(hits[1], hits[2])


def test_the_evaluators_configuration_check_is_the_exact_one():
    """The evaluator's check of single configurations (the MPP task's nominal goal) as paths of
    one sample capped at 0: the collisions of the exact, uncapped configuration margins."""
    from wmm_gym.rpa.evaluator import Evaluator

    p = crowded_floor(64, MAX_POLYGON_VERTICES, seed=2, floor=12.0)
    q = _configurations(p, 300, seed=9).reshape(3, 100, -1)
    ev = Evaluator.__new__(Evaluator)  # the check alone: no corridor on this floor is needed
    ev.collision_model = collision.CollisionModel(p)
    exact = collision.configuration_margin(p, q).collides
    assert 0 < exact.sum() < exact.size
    np.testing.assert_array_equal(ev.config_free(q), ~exact)


@pytest.mark.slow
def test_an_evaluator_on_a_floor_at_the_limits_is_refused_after_little_work(monkeypatch):
    """p2's 7 platform nodes cannot follow a route across 256 64-gons: the evaluator refuses
    the problem (no free initial guess, the problem file to change), having compared a small
    share of the (body, obstacle, sample) triples the all-pairs test compares."""
    from wmm_gym.fields import FileFormatError
    from wmm_gym.rpa import evaluator

    p = crowded_floor(MAX_OBSTACLES, MAX_POLYGON_VERTICES, seed=0, floor=MAX_FLOOR)
    models, rows = [], [0]
    build, count = evaluator._collision_model, collision._rows

    def keep(backend, problem):
        models.append(build(backend, problem))
        return models[-1]

    def counted(model, qT, *args, **kwargs):
        rows[0] += qT.shape[1]
        return count(model, qT, *args, **kwargs)

    monkeypatch.setattr(evaluator, "_collision_model", keep)
    monkeypatch.setattr(collision, "_rows", counted)
    with pytest.raises(FileFormatError, match="no collision-free initial guess.*'milestones'"):
        evaluator.Evaluator(p, backend="numpy")
    (model,) = models
    every = rows[0] * len(model.body_names) * len(p.obstacles)
    assert rows[0] > 0 and model.box_tests < 0.01 * every, (model.box_tests, every)
