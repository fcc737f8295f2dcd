"""Evaluation in worker processes (wmm_gym.rpa.workers): the same numbers as in this process."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wmm_gym  # noqa: F401  (registers the ids)
from wmm_gym.envs.task import TaskPool
from wmm_gym.rpa import workers as workers_module
from wmm_gym.rpa.multitask import certified_batch
from wmm_gym.rpa.workers import Workers


def _batch(n_tasks=5, rows=13, seed=0):
    pool = TaskPool("p2", seed=7, size=n_tasks)
    rng = np.random.default_rng(seed)
    tasks = np.concatenate([np.arange(n_tasks), rng.integers(0, n_tasks, rows - n_tasks)])
    X0 = np.stack([pool[int(t)].evaluator.initial_guess() for t in tasks])
    X = np.clip(X0 + rng.normal(0, 0.1, X0.shape), -1, 1)
    return pool, tasks, X


def _assert_equal(a, b):
    for key in ("cost", "T", "J", "feasible"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    for d in ("margins", "violations"):
        for k, v in getattr(b, d).items():
            np.testing.assert_array_equal(getattr(a, d)[k], v, err_msg=f"{d} {k}")


def test_workers_give_the_numbers_of_one_call_in_this_process(monkeypatch):
    pool, tasks, X = _batch()
    evs = [pool[i].evaluator for i in range(len(pool))]
    here = certified_batch(evs, tasks, X)
    assert here.feasible.any()
    w = Workers(2)
    try:
        problems = [pool[int(t)].evaluator for t in tasks]
        _assert_equal(w.certified(X, problems), here)
        _assert_equal(w.certified(X, problems), here)  # evaluators kept: none resent
        monkeypatch.setattr(workers_module, "CACHE", 3)  # caches start afresh every call
        _assert_equal(w.certified(X, problems), here)
        _assert_equal(w.certified(X[:1], problems[:1]), certified_batch(evs[:1], tasks[:1], X[:1]))
    finally:
        w.close()


def test_worker_errors_are_raised_here_and_closed_workers_refuse():
    pool, tasks, X = _batch(2, 4)
    w = Workers(1)
    problems = [pool[int(t)].evaluator for t in tasks]
    with pytest.raises(RuntimeError, match="worker 0: ValueError: candidates must have shape"):
        w.certified(X[:, :-1], problems)
    assert w.certified(X, problems).T.shape == (4,)  # still in step after the error
    with pytest.raises(ValueError, match="3 evaluators for 4 candidates"):
        w.certified(X, problems[:3])
    w.close()
    with pytest.raises(RuntimeError, match="closed"):
        w.certified(X, problems)
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        Workers(0)


def test_vector_env_with_workers_steps_as_without():
    kw = dict(family="p2", pool="test", pool_size=6, action_mode="residual")
    a = gym.make_vec("RPA-WMM-v0", num_envs=6, **kw)
    b = gym.make_vec("RPA-WMM-v0", num_envs=6, workers=2, **kw)
    try:
        oa, _ = a.reset(seed=3)
        ob, _ = b.reset(seed=3)
        np.testing.assert_array_equal(oa, ob)
        rng = np.random.default_rng(0)
        for _ in range(3):
            act = rng.normal(0, 0.2, a.action_space.shape).astype(np.float32)
            ra, rb = a.step(act), b.step(act)
            np.testing.assert_array_equal(ra[1], rb[1])  # rewards
            np.testing.assert_array_equal(ra[4]["final_info"]["T"], rb[4]["final_info"]["T"])
            np.testing.assert_array_equal(ra[0], rb[0])
        procs = list(b.unwrapped._workers._procs)
        assert len(procs) == 1 and all(p.is_alive() for p in procs)  # and a part here
    finally:
        a.close()
        b.close()
    assert not any(p.is_alive() for p in procs)
    with pytest.raises(ValueError, match="workers must be an integer >= 0"):
        gym.make_vec("RPA-WMM-v0", num_envs=2, workers=-1)


def _here_case(n_tasks, rows, seed):
    """(distinct evaluators, row evaluators, X, the in-process result) of a batch."""
    pool, tasks, X = _batch(n_tasks, rows, seed=seed)
    evs = [pool[i].evaluator for i in range(len(pool))]
    return evs, [pool[int(t)].evaluator for t in tasks], tasks, X, certified_batch(evs, tasks, X)


def test_workers_with_a_part_here_give_the_same_numbers_and_raise_its_errors():
    evs, problems, tasks, X, here = _here_case(4, 11, 2)
    w = Workers(1, here=True)
    try:
        _assert_equal(w.certified(X, problems), here)
        _assert_equal(w.certified(X[:1], problems[:1]), certified_batch(evs[:1], tasks[:1], X[:1]))
        with pytest.raises(ValueError, match="candidates must have shape"):
            w.certified(X[:, :-1], problems)  # this process's part fails: raised here
        _assert_equal(w.certified(X, problems), here)  # the worker's pipe still in step
    finally:
        w.close()


def test_held_evaluators_are_not_sent_again_and_give_the_same_numbers(monkeypatch):
    evs, problems, _, X, here = _here_case(3, 7, 4)
    w = Workers(1, here=True)
    try:
        w.hold(evs)
        sent = []
        post = w._post
        monkeypatch.setattr(w, "_post", lambda k, msg: (sent.append(msg), post(k, msg))[1])
        _assert_equal(w.certified(X, problems), here)
        assert sent and all(not msg[1] for msg in sent)  # no evaluator in the batches
    finally:
        w.close()
