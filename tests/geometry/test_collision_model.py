"""CollisionModel: the per-problem geometry held by its user instead of a global cache.

Each model answers for its own problem (shapely distances as the oracle), the function API gives
the same numbers, and the geometry package's imports only point down.
"""

from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

import wmm_gym.geometry
from tests.geometry.test_collision import (
    body_shapes,
    oracle_clearance,
    problem_with,
    random_convex,
    random_q,
)
from wmm_gym.geometry.collision import (
    CollisionModel,
    collision_margins,
    configuration_margin,
    motion_bounds,
)
from wmm_gym.tasks import Obstacle, load_problem


def _oracle(problem, q) -> np.ndarray:
    """Obstacle distance of each configuration by shapely (tall obstacles; 0 on overlap)."""
    out = []
    for qi in q:
        shapes = body_shapes(problem.robot, qi)
        best = np.inf
        for ob in problem.obstacles:
            if ob.kind == "circle":
                geom, radius = Point(ob.center), ob.radius
            else:
                geom, radius = Polygon(ob.vertices), 0.0
            best = min(best, oracle_clearance(geom, radius, shapes)[0])
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("robot", ["wmm1", "wmm2", "wmm3"])
def test_models_of_two_problems_each_answer_for_their_own(robot):
    rng = np.random.default_rng(7)
    obs_a = [random_convex(rng, k)[0] for k in ("box", "poly", "circle")]
    obs_b = [random_convex(rng, k)[0] for k in ("poly", "circle", "poly")]
    pa, pb = problem_with(robot, obs_a), problem_with(robot, obs_b)
    ma, mb = CollisionModel(pa), CollisionModel(pb)
    q = random_q(rng, pa.robot, 60, lo=2.5, hi=7.5)
    for _ in range(2):  # interleaved calls: nothing carried over from one model to the other
        for model, problem in ((ma, pa), (mb, pb)):
            got, want = model.configuration(q).obstacle, _oracle(problem, q)
            free = want > 0.0  # shapely's distance is 0 on overlap, ours minus the depth
            assert free.any() and (~free).any()
            np.testing.assert_allclose(got[free], want[free], atol=1e-9)
            assert np.all(got[~free] <= 1e-9)
    assert not np.allclose(ma.configuration(q).obstacle, mb.configuration(q).obstacle)


def test_function_api_equals_a_held_model_bit_for_bit():
    p = load_problem("p6")
    rng = np.random.default_rng(3)
    model = CollisionModel(p)
    q = np.stack([random_q(rng, p.robot, 30, lo=1.0, hi=9.0) for _ in range(4)])
    q = np.sort(q, axis=1)  # some order along each path, so the steps are not all huge
    for kw in ({}, {"inflate": False}, {"refine": False}, {"cap": np.inf}):
        a, b = model.margins(q, **kw), collision_margins(p, q, **kw)
        for f in ("obstacle_margin", "floor_margin", "self_margin", "sample_margin", "max_step"):
            assert np.array_equal(getattr(a, f), getattr(b, f))
    ca, cb = model.configuration(q[0]), configuration_margin(p, q[0])
    assert np.array_equal(ca.obstacle, cb.obstacle) and np.array_equal(ca.body, cb.body)
    assert ca.body_names == cb.body_names == model.body_names
    for x, y in zip(model.motion_bounds(q), motion_bounds(p, q), strict=True):
        assert np.array_equal(x, y)


def test_a_replaced_problem_gets_its_own_geometry():
    """A problem rebuilt with other obstacles is never answered with the old geometry."""
    p = problem_with("wmm2", [Obstacle("circle", center=np.array([5.0, 5.0]), radius=0.5)])
    q = np.array([5.0, 5.0, 0.0, 0.0, 0.0])
    assert configuration_margin(p, q).collides
    for _ in range(3):
        p = replace(p, obstacles=(Obstacle("circle", center=np.array([8.0, 8.0]), radius=0.5),))
        m = configuration_margin(p, q)
        assert not m.collides
        assert m.obstacle == pytest.approx(_oracle(p, q[None])[0], abs=1e-9)


def test_evaluator_holds_the_model_of_its_problem(evaluator):
    ev = evaluator("p2")
    assert isinstance(ev.collision_model, CollisionModel)
    assert ev.collision_model.problem is ev._geometry_problem
    q = ev.parametrisation.profiles(ev.initial_guess()[None]).q
    assert not collision_margins(ev.problem, q).collides[0]


_ALLOWED = {"__future__", "math", "functools", "dataclasses", "typing", "collections.abc", "numpy",
            "shapely"}  # third-party libraries the project depends on


def _runtime_imports(path: Path) -> set[str]:
    """Top-level modules imported outside ``if TYPE_CHECKING:`` blocks."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            node.body = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            out.add(node.module)
    return out


@pytest.mark.parametrize("path", sorted(Path(wmm_gym.geometry.__file__).parent.glob("*.py")),
                         ids=lambda p: p.name)
def test_geometry_imports_point_down(path):
    for mod in _runtime_imports(path):
        assert mod in _ALLOWED or mod.startswith("wmm_gym.geometry."), (path.name, mod)


@pytest.mark.parametrize("path", sorted(Path(wmm_gym.geometry.__file__).parent.glob("*.py")),
                         ids=lambda p: p.name)
def test_geometry_names_no_task_type_even_for_type_checkers(path):
    """The tasks import the geometry (the loader checks start and goal): the geometry must not
    import the tasks back, not even under TYPE_CHECKING (it reads problems through Scene)."""
    tree = ast.parse(path.read_text())
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(m and m.startswith("wmm_gym.tasks") for m in modules), path.name
