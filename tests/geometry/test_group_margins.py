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


def test_group_margins_equal_each_models_own_margins_exactly():
    pool = TaskPool("p2", seed=11, size=5)
    evs = [t.evaluator for t in pool]
    models = [e.collision_model for e in evs]
    rng = np.random.default_rng(3)
    tasks = np.concatenate([np.arange(5), rng.integers(0, 5, 25)])
    q = _paths(evs, tasks, rng, 0.25)
    groups = [(k, np.flatnonzero(tasks == k)) for k in range(5)]
    rep = group_margins(models, groups, q)
    refined = 0
    for k, rows in groups:
        own = models[k].margins(q[rows])
        for f in _FIELDS:
            np.testing.assert_array_equal(getattr(rep, f)[rows], getattr(own, f), err_msg=f)
        coarse = models[k].margins(q[rows], refine=False)
        refined += int(np.sum(coarse.margin != own.margin))
    # the batch holds colliding, free and doubtful paths (sub-steps refined per group)
    assert rep.collides.any() and not rep.collides.all()
    assert refined > 0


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
