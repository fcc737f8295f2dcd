"""Multi-task batched evaluation (wmm_gym.rpa.multitask): every row of a batch mixing tasks of
a family equals, bit for bit, the evaluation of that candidate by its own task's evaluator."""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.envs.task import TaskPool
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.rpa.multitask import MultiTaskEvaluator, compatible, merge_evaluations


def _assert_rows_equal(batch, i, single, j=0):
    for key in ("cost", "T", "J", "feasible"):
        a, b = getattr(batch, key)[i], getattr(single, key)[j]
        assert a == b or (np.isnan(a) and np.isnan(b)), (key, a, b)
    assert batch.margins.keys() == single.margins.keys()
    for d in ("margins", "violations"):
        for k, v in getattr(single, d).items():
            a, b = getattr(batch, d)[k][i], v[j]
            assert a == b or (np.isnan(a) and np.isnan(b)), (d, k, a, b)


@pytest.mark.parametrize("family, n", [("p2", 6), ("p4-zmp", 3)])
def test_multitask_batch_equals_per_task_evaluations_exactly(family, n):
    pool = TaskPool(family, seed=5, size=n)
    evs = [t.evaluator for t in pool]
    rng = np.random.default_rng(1)
    tasks = rng.integers(0, n, 3 * n)  # repeats and any order
    tasks[:n] = np.arange(n)
    X0 = np.stack([evs[t].initial_guess() for t in tasks])
    X = np.clip(X0 + rng.normal(0, 0.15, X0.shape), -1, 1)
    X[-1] = rng.uniform(-1, 1, X.shape[1])  # a wild one (infeasible, graded)
    batch = MultiTaskEvaluator(evs).evaluate(X, tasks)
    assert batch.feasible.any() and not batch.feasible.all()
    for i, t in enumerate(tasks):
        _assert_rows_equal(batch, i, evs[t].evaluate(X[i : i + 1]))


def test_multitask_rejects_tasks_of_other_families_and_bad_indices():
    p1, p2 = Evaluator("p1"), Evaluator("p2")
    assert not compatible(p1, p2) and compatible(p2, p2)
    with pytest.raises(ValueError, match="not of the family"):
        MultiTaskEvaluator([p2, p1])
    m = MultiTaskEvaluator([p2])
    x = p2.initial_guess()[None]
    with pytest.raises(ValueError, match="task indices"):
        m.evaluate(x, [1])
    with pytest.raises(ValueError, match="shape"):
        m.evaluate(x, [0, 0])


def test_merge_evaluations_puts_each_part_at_its_rows():
    ev = Evaluator("p2")
    rng = np.random.default_rng(0)
    X = np.clip(ev.initial_guess() + rng.normal(0, 0.3, (5, ev.dim)), -1, 1)
    whole = ev.evaluate(X)
    rows_a, rows_b = np.array([0, 3]), np.array([1, 2, 4])
    merged = merge_evaluations(
        [(ev.evaluate(X[rows_a]), rows_a), (ev.evaluate(X[rows_b]), rows_b)], 5
    )
    for i in range(5):
        _assert_rows_equal(merged, i, whole, i)


@pytest.mark.parametrize("family, n", [("p2", 6), ("p4-zmp", 3)])
def test_multitask_certification_equals_each_tasks_own(family, n):
    """One certified multi-task call (the vector env's step) against each task's
    Evaluator.certify of its row: certified T, J, cost and feasibility agree."""
    pool = TaskPool(family, seed=5, size=n)
    evs = [t.evaluator for t in pool]
    rng = np.random.default_rng(2)
    tasks = np.concatenate([np.arange(n), rng.integers(0, n, 2 * n)])
    X0 = np.stack([evs[t].initial_guess() for t in tasks])
    X = np.clip(X0 + rng.normal(0, 0.1, X0.shape), -1, 1)
    batch = MultiTaskEvaluator(evs).evaluate(X, tasks, certify=True)
    grid = MultiTaskEvaluator(evs).evaluate(X, tasks)
    assert batch.feasible.any()
    moved = 0
    for i, t in enumerate(tasks):
        own = evs[t].certify(X[i : i + 1])
        for key in ("cost", "T", "J", "feasible"):
            a, b = getattr(batch, key)[i], getattr(own, key)[0]
            assert a == b or (np.isnan(a) and np.isnan(b)), (i, key, a, b)
        moved += bool(grid.feasible[i] and batch.T[i] != grid.T[i])
    # the certification is not a no-op here: some grid T were too short between samples
    assert moved > 0 or family == "p4-zmp"


def test_certified_batch_splits_incompatible_tasks():
    """p4 and p4-zmp (same x, stability off and on) cannot share a multi-task call: each row
    is certified by its own evaluator, and a compatible pair shares one call; both agree with
    the evaluators' own certification."""
    from wmm_gym.rpa.multitask import certified_batch

    a, b = Evaluator("p4"), Evaluator("p4-zmp")
    rng = np.random.default_rng(0)
    X = np.clip(a.initial_guess() + rng.normal(0, 0.05, (4, a.dim)), -1, 1)
    for evs in ([a, b], [a, Evaluator("p4")]):
        index = np.array([0, 1, 1, 0])
        out = certified_batch(evs, index, X)
        for i, k in enumerate(index):
            own = evs[k].certify(X[i : i + 1])
            for key in ("cost", "T", "feasible"):
                x, y = getattr(out, key)[i], getattr(own, key)[0]
                assert x == y or (np.isnan(x) and np.isnan(y)), (key, i, x, y)


@pytest.mark.parametrize("pid", ["p5a", "p5b"])
def test_multitask_batch_of_mpp_tasks_equals_each_tasks_own(pid):
    """MPP tasks (the final configuration decoded from x, p5b with a free yaw) of one robot
    and floor, differing by their start (so by their corridors): each row of a mixed batch,
    certified or not, is its own task's single-row evaluation, bit for bit."""
    import dataclasses

    from wmm_gym.tasks.loader import load_problem

    p = load_problem(pid)
    starts = [np.asarray(p.start, float) + d for d in ([0, 0, 0, 0, 0], [0.3, -0.2, 0.2, 0, 0],
                                                      [-0.2, 0.4, -0.3, 0.1, 0])]  # fmt: skip
    evs = [Evaluator(dataclasses.replace(p, start=s)) for s in starts]
    rng = np.random.default_rng(4)
    tasks = np.array([0, 1, 2, 2, 0, 1, 1])
    X0 = np.stack([evs[t].initial_guess() for t in tasks])
    X = np.clip(X0 + rng.normal(0, 0.05, X0.shape), -1, 1)
    m = MultiTaskEvaluator(evs)
    for certify in (False, True):
        batch = m.evaluate(X, tasks, certify=certify)
        assert batch.feasible.any()
        for i, t in enumerate(tasks):
            own = evs[t].certify(X[i : i + 1]) if certify else evs[t].evaluate(X[i : i + 1])
            _assert_rows_equal(batch, i, own)
