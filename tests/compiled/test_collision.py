"""The compiled collision test against the numpy reference (every shipped problem, colliding,
free and near-contact configurations, with and without growth and refinement, several tasks in
one batch) and against shapely distances."""

from __future__ import annotations

import dataclasses
import zlib
from dataclasses import replace

import numpy as np
import pytest

from tests.compiled.shipped import shipped_problems
from tests.geometry.test_collision import (
    body_shapes,
    oracle_clearance,
    problem_with,
    random_convex,
    random_q,
)
from wmm_gym.compiled.collision import CollisionModel as Compiled
from wmm_gym.geometry.collision import CollisionModel as Reference
from wmm_gym.geometry.collision import CollisionReport, group_margins
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import Obstacle, load_problem

FIELDS = [f.name for f in dataclasses.fields(CollisionReport)]


def assert_same(got: CollisionReport, want: CollisionReport) -> None:
    for f in FIELDS:
        a, b = getattr(got, f), getattr(want, f)
        if b.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=f)
        else:
            np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12, err_msg=f)


def paths_of(problem, rng, B: int, S: int) -> np.ndarray:
    """B paths of S samples: straight lines between random configurations over the floor
    (half of them short, so that the growth leaves steps in doubt and the refinement runs),
    the first two from the start."""
    robot = problem.robot
    W, H = problem.floor
    n = 2 * B
    lo = np.where(np.isfinite(robot.qa_min), robot.qa_min, -np.pi)
    hi = np.where(np.isfinite(robot.qa_max), robot.qa_max, np.pi)
    ends = np.column_stack([
        rng.uniform(0.0, W, n), rng.uniform(0.0, H, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(lo, hi, (n, robot.na)),
    ]).reshape(B, 2, -1)  # fmt: skip
    ends[:2, 0] = problem.start  # from the start (free), held still, then leaving it
    ends[0, 1] = problem.start
    short = np.arange(B) % 2 == 1
    ends[short, 1] = ends[short, 0] + 0.05 * (ends[short, 1] - ends[short, 0])
    t = np.linspace(0.0, 1.0, S)[None, :, None]
    return ends[:, :1] + (ends[:, 1:] - ends[:, :1]) * t


@pytest.mark.parametrize("pid", shipped_problems())
def test_compiled_margins_equal_the_reference_on_every_shipped_problem(pid):
    problem = load_problem(pid)
    ref, comp = Reference(problem), Compiled(problem)
    rng = np.random.default_rng(zlib.crc32(pid.encode()))
    q = paths_of(problem, rng, 24, 9)
    hits = 0
    for kw in ({}, {"refine": False}, {"inflate": False}, {"cap": np.inf}):
        want = ref.margins(q, **kw)
        assert_same(comp.margins(q, **kw), want)
        hits += int(want.collides.sum())
    assert_same(comp.margins(q[:1, :1]), ref.margins(q[:1, :1]))  # one sample, one path
    assert 0 < hits < 4 * len(q)  # colliding and free paths alike


def test_the_evaluators_paths_and_near_contacts_on_the_seven_joint_robot():
    """The search's own paths (refinement included), then configurations within 1e-5 .. 1e-9
    of contact with the shelf (bisected on the reference's exact margin)."""
    ev = Evaluator("mm7-shelf")
    rng = np.random.default_rng(2)
    X = np.clip(ev.initial_guess() + rng.normal(0.0, 0.2, (16, ev.dim)), -1.0, 1.0)
    q = ev.parametrisation.profiles(X).q[:, ev._collision_rows]
    ref, comp = Reference(ev._geometry_problem), Compiled(ev._geometry_problem)
    want = ref.margins(q)
    assert_same(comp.margins(q), want)
    assert want.collides.any() and not want.collides.all()
    # near contacts: along the segment from a colliding sample to a free one
    flat = q.reshape(-1, q.shape[-1])
    m = ref.configuration(flat)
    bad, good = flat[m.collides][0], flat[~m.collides][0]
    lo, hi = 0.0, 1.0  # bad at lo, free at hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ref.configuration(bad + mid * (good - bad)).collides else (lo, mid)
    eps = np.array([-1e-5, -1e-7, -1e-9, 1e-9, 1e-7, 1e-5])
    near = bad + (hi + eps)[:, None] * (good - bad)
    sample = near[:, None, :]
    for kw in ({"inflate": False, "cap": np.inf}, {}):
        assert_same(comp.margins(sample, **kw), ref.margins(sample, **kw))
    path = np.stack([near[:3], near[3:]], axis=1)  # steps across the contact
    assert_same(comp.margins(path), ref.margins(path))


def test_several_tasks_in_one_batch_as_the_reference():
    """group_margins over compiled models (a task family's obstacles per row) equals the
    reference's over its own models."""
    base = load_problem("p2")
    rng = np.random.default_rng(4)
    problems = [base] + [
        replace(base, obstacles=tuple(random_convex(rng, k)[0] for k in kinds))
        for kinds in (("box", "circle"), ("poly", "poly", "circle"))
    ]
    refs = [Reference(p) for p in problems]
    comps = [Compiled(p) for p in problems]
    comps = [comps[0]] + [replace_robot(c, comps[0]) for c in comps[1:]]
    refs = [refs[0]] + [replace_robot(r, refs[0]) for r in refs[1:]]
    q = paths_of(base, rng, 18, 7)
    groups = [(k, np.arange(k, 18, 3)) for k in range(3)]
    assert_same(group_margins(comps, groups, q), group_margins(refs, groups, q))


def replace_robot(model, like):
    """``model`` checking ``like``'s robot object (group_margins asks for one robot)."""
    model.robot = like.robot
    return model


def test_non_finite_configurations_collide():
    problem = load_problem("p2")
    q = paths_of(problem, np.random.default_rng(0), 4, 5)
    q[1, 2, 4] = np.nan
    rep = Compiled(problem).margins(q)
    assert rep.collides[1]
    assert_same(
        Compiled(problem).margins(q[[0, 2, 3]]), Reference(problem).margins(q[[0, 2, 3]])
    )


@pytest.mark.parametrize("kind", ["polygon", "box", "circle"])
def test_compiled_clearance_matches_shapely(kind):
    """Sign agrees with shapely's intersects; the clearance equals shapely's distance when free
    (tall obstacles, the wmm2 platform and arm)."""
    rng = np.random.default_rng({"polygon": 12, "box": 13, "circle": 14}[kind])
    n_free = n_hit = 0
    for _ in range(12):
        ob, geom, radius = random_convex(rng, kind)
        p = problem_with("wmm2", [ob])
        q = random_q(rng, p.robot, 25, lo=2.5, hi=7.5)
        exact = Compiled(p).margins(q[:, None, :], cap=np.inf, inflate=False).obstacle_margin
        for i in range(len(q)):
            d, hit = oracle_clearance(geom, radius, body_shapes(p.robot, q[i]))
            if abs(d) < 1e-9:
                continue  # touching: either answer is right
            assert (exact[i] < 0) == hit, (d, exact[i])
            if hit:
                n_hit += 1
            else:
                n_free += 1
                assert exact[i] == pytest.approx(d, abs=1e-9)
    assert n_free > 20 and n_hit > 10


def test_an_obstacle_above_the_platform_only_meets_the_arm():
    """Height ranges: a slab from 0.5 m up to 0.55 m clears both the platform (0 .. 0.45 m) of
    p2 and its links (capsules of radius 0.05 at z = 0.65 m); up to 0.7 m it meets the links."""
    base = replace(load_problem("p2"), floor=(10.0, 10.0))
    q = np.array([[[5.0, 5.0, 0.3] + [0.0] * base.robot.na]])
    for top, hit in ((0.55, False), (0.7, True)):
        slab = Obstacle("polygon", vertices=np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 6.0],
                                                      [4.0, 6.0]]), z_min=0.5, z_max=top)
        p = replace(base, obstacles=(slab,))
        got = Compiled(p).margins(q, inflate=False, cap=np.inf)
        assert_same(got, Reference(p).margins(q, inflate=False, cap=np.inf))
        assert bool(got.collides[0]) == hit
