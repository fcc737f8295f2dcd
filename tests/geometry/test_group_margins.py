"""Collision margins of several tasks' paths in one batch (collision.group_margins): equal,
path for path and bit for bit, to each task's own collision model; models of another robot,
floor or tolerance are refused."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from wmm_gym.envs.task import TaskPool
from wmm_gym.geometry import collision
from wmm_gym.geometry.collision import CollisionModel, group_margins, same_robot_and_floor
from wmm_gym.rpa.multitask import MultiTaskEvaluator

_FIELDS = [f.name for f in dataclasses.fields(collision.CollisionReport)]


def _paths(evs, tasks, rng, scale):
    X0 = np.stack([evs[t].initial_guess() for t in tasks])
    X = np.clip(X0 + rng.normal(0, scale, X0.shape), -1, 1)
    return np.concatenate(
        [evs[t].parametrisation.profiles(X[i : i + 1]).q for i, t in enumerate(tasks)]
    )


@pytest.mark.parametrize("budget", ["default", "small"])
def test_group_margins_equal_each_models_own_margins_exactly(monkeypatch, budget):
    """Also when the refinement runs out of its budget: each model keeps its own (in one
    refinement of all groups' doubtful steps)."""
    pool = TaskPool("p2", seed=11, size=5)
    evs = [t.evaluator for t in pool]
    models = [e.collision_model for e in evs]
    rng = np.random.default_rng(3)
    tasks = np.concatenate([np.arange(5), rng.integers(0, 5, 25)])
    q = _paths(evs, tasks, rng, 0.25)
    groups = [(k, np.flatnonzero(tasks == k)) for k in range(5)]
    plenty = [models[k].margins(q[rows]) for k, rows in groups]
    if budget == "small":  # a piece or so per model and level
        monkeypatch.setattr(collision, "_refine_budget", lambda B, S: 5)
    rep = group_margins(models, groups, q)
    refined = changed = 0
    for (k, rows), full in zip(groups, plenty, strict=True):
        own = models[k].margins(q[rows])
        for f in _FIELDS:
            np.testing.assert_array_equal(getattr(rep, f)[rows], getattr(own, f), err_msg=f)
        coarse = models[k].margins(q[rows], refine=False)
        refined += int(np.sum(coarse.margin != full.margin))
        changed += int(np.sum(own.margin != full.margin))
    # the batch holds colliding, free and doubtful paths (sub-steps refined per group)
    assert rep.collides.any() and not rep.collides.all()
    assert refined > 0
    assert (changed > 0) == (budget == "small")  # the small budget did bind


def test_group_margins_refuse_another_floor_and_the_evaluator_falls_back():
    pool = TaskPool("p2", seed=11, size=2)
    evs = [t.evaluator for t in pool]
    wide = dataclasses.replace(evs[1].collision_model.problem, floor=(9.0, 7.0))
    other = CollisionModel(wide)
    assert same_robot_and_floor(evs[0].collision_model, evs[1].collision_model)
    assert not same_robot_and_floor(evs[0].collision_model, other)
    q = _paths(evs, [0, 1], np.random.default_rng(0), 0.0)
    with pytest.raises(ValueError, match="floor"):
        group_margins([evs[0].collision_model, other], [(0, [0]), (1, [1])], q)
    # a batch whose tasks do not all share one floor: those that do in one call, the rest alone
    evs[1] = copy.copy(evs[1])  # (the pool's evaluators are cached: not changed here)
    evs[1].collision_model = other
    m = MultiTaskEvaluator(evs)
    X = np.stack([evs[0].initial_guess(), evs[1].initial_guess(), evs[0].initial_guess()])
    batch = m.evaluate(X, [0, 1, 0])
    for i, t in enumerate([0, 1, 0]):
        single = evs[t].evaluate(X[i : i + 1])
        assert batch.cost[i] == single.cost[0]
        for k, v in single.margins.items():
            assert batch.margins[k][i] == v[0], k


def _scenes(n=12, seed=4):
    """Models of p2's robot and floor, each with 3 obstacles of random layouts (axis-aligned
    box, rotated box, triangle, hexagon, circle, elevated box, low circle) and places, so that
    one place of the lists holds obstacles of one layout in several models (stacked) and of
    others."""
    from wmm_gym.tasks.loader import load_problem
    from wmm_gym.tasks.problem import Obstacle

    rng = np.random.default_rng(seed)

    def shape(kind, c, r):
        ang = {"tri": 3, "hexa": 6}.get(kind, 4)
        if kind in ("circle", "low"):
            return Obstacle("circle", center=c, radius=r, z_max=0.2 if kind == "low" else np.inf)
        phi = np.pi / 4 + (rng.uniform(0, np.pi) if kind in ("rot", "tri", "hexa") else 0.0)
        t = phi + 2 * np.pi * np.arange(ang) / ang
        v = c + r * np.stack([np.cos(t), np.sin(t)], axis=1)
        if kind == "high":
            return Obstacle("polygon", vertices=v, z_min=0.45, z_max=0.9)
        return Obstacle("polygon", vertices=v)

    kinds = ["box", "rot", "tri", "hexa", "circle", "high", "low"]
    base = load_problem("p2")
    models = []
    for _ in range(n):
        obs = [shape(kinds[rng.integers(len(kinds))], rng.uniform([2.8, 0.8], [5.2, 6.2]),
                     rng.uniform(0.15, 0.3)) for _ in range(3)]  # fmt: skip
        models.append(CollisionModel(dataclasses.replace(base, obstacles=tuple(obs))))
    return models


def _scene_paths(n, rng, S=21):
    """n straight paths of wmm2 across the middle of p2's floor, arms swinging."""
    s = np.linspace(0, 1, S)
    q = np.zeros((n, S, 5))
    a = rng.uniform([1.5, 1.0], [2.5, 6.0], (n, 2))
    b = rng.uniform([5.5, 1.0], [6.5, 6.0], (n, 2))
    q[..., :2] = a[:, None] + (b - a)[:, None] * s[:, None]
    q[..., 2] = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])[:, None]
    swing = rng.uniform(-0.8, 0.8, (n, 1, 2)) * np.sin(np.pi * s)[None, :, None]
    q[..., 3:] = swing + rng.normal(0, 0.2, (n, 1, 2))
    return q


def test_stacked_obstacles_of_every_layout_equal_each_models_own_margins():
    """Obstacles of different scenes at one place of their lists are checked together, those
    of one layout stacked (one obstacle per row); each path's margins are still those of its
    own model, bit for bit."""
    models = _scenes()
    rng = np.random.default_rng(5)
    tasks = np.concatenate([np.arange(len(models)), rng.integers(0, len(models), 60)])
    q = _scene_paths(len(tasks), rng)
    groups = [(k, np.flatnonzero(tasks == k)) for k in range(len(models))]
    scenes = [(models[k].obstacles, rows) for k, rows in groups]
    slots = collision._slots(scenes)
    stacked = [ob for _, ob, _ in slots if ob.columns is not None]
    assert len(stacked) >= 5 and {ob.layout for ob in stacked} >= {
        (None, True), ((4, True), True), ((4, True), False), (None, False)
    }  # circles, boxes, elevated boxes, low circles among them
    rep = group_margins(models, groups, q)
    refined = 0
    for k, rows in groups:
        own = models[k].margins(q[rows])
        for f in _FIELDS:
            np.testing.assert_array_equal(getattr(rep, f)[rows], getattr(own, f), err_msg=f)
        refined += int(np.sum(models[k].margins(q[rows], refine=False).margin != own.margin))
    assert rep.collides.any() and not rep.collides.all() and refined > 0


def test_group_cumsum_is_each_groups_own_running_sum():
    rng = np.random.default_rng(0)
    v = rng.integers(1, 9, 200)
    g = rng.integers(0, 7, 200)
    want = np.empty_like(v)
    for k in range(7):
        r = np.flatnonzero(g == k)
        want[r] = np.cumsum(v[r])
    np.testing.assert_array_equal(collision._group_cumsum(v, g), want)
