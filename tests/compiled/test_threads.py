"""``Evaluator(p, backend="compiled", threads=k)``: a batch's rows in k contiguous chunks on
threads of this process give the same bits as one thread (every stage computes each row on
its own), for evaluations, certifications given the evaluation or computed afresh, and the
multi-task batches of the vector environment."""

from __future__ import annotations

import numpy as np
import pytest

from tests.compiled.test_evaluator import candidates
from wmm_gym.envs.task import TaskPool
from wmm_gym.geometry import collision
from wmm_gym.rpa import threads
from wmm_gym.rpa.evaluator import THREADS_VARIABLE, Evaluation, Evaluator
from wmm_gym.rpa.multitask import certified_batch

COUNTS = (1, 2, 3)


def assert_identical(a: Evaluation, b: Evaluation, what: str) -> None:
    for key in ("cost", "T", "J", "feasible", "T_eval"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.dtype == y.dtype, f"{what}: {key}"
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: {key}")
    for table in ("margins", "violations"):
        assert list(getattr(a, table)) == list(getattr(b, table))
        for k, v in getattr(a, table).items():
            np.testing.assert_array_equal(getattr(b, table)[k], v, err_msg=f"{what}: {table} {k}")


@pytest.mark.parametrize("pid", ["p2", "mm7-shelf"])
def test_thread_counts_give_the_same_bits(pid):
    evs = {k: Evaluator(pid, backend="compiled", threads=k) for k in COUNTS}
    X = candidates(evs[1], 37, seed=3)  # 40 rows: 5 chunks of 8 possible, so 3 are cut
    assert len(threads.chunks(len(X), 3)) == 3
    plain = {k: ev.evaluate(X) for k, ev in evs.items()}
    given = {k: ev.certify(X, plain[k]) for k, ev in evs.items()}  # the kept chunks' profiles
    fresh = {k: ev.certify(X) for k, ev in evs.items()}
    other = {k: ev.certify(X, plain[1]) for k, ev in evs.items()}  # not its own: computed anew
    ref = plain[1]
    assert ref.feasible.any() and not ref.feasible.all()
    assert (given[1].T[ref.feasible] != ref.T[ref.feasible]).any()  # certification moved some T
    for k in COUNTS[1:]:
        assert_identical(plain[1], plain[k], f"evaluate, {k} threads")
        assert_identical(given[1], given[k], f"certify given the evaluation, {k} threads")
        assert_identical(given[1], fresh[k], f"certify, {k} threads")
        assert_identical(given[1], other[k], f"certify of another evaluation, {k} threads")
    one = Evaluator(pid, backend="compiled", threads=3).certify(X[5])  # one row: one chunk
    for key in ("cost", "T", "J"):
        np.testing.assert_array_equal(getattr(one, key), getattr(given[1], key)[5:6])


def test_the_collision_refinement_budget_spans_the_whole_batch(monkeypatch):
    """A batch whose collision refinement runs out of budget (wide perturbations of mm7-shelf):
    the budget is shared by the batch's doubtful steps in order, so the threads' chunks share
    the whole batch's test."""
    evs = {k: Evaluator("mm7-shelf", backend="compiled", threads=k) for k in COUNTS}
    rng = np.random.default_rng(0)
    rng.normal(0.0, 0.2, (256, evs[1].dim))  # the draws of the batch found binding
    X = np.clip(evs[1].initial_guess() + rng.normal(0.0, 0.5, (256, evs[1].dim)), -1.0, 1.0)
    out = {k: ev.evaluate(X) for k, ev in evs.items()}
    for k in COUNTS[1:]:
        assert_identical(out[1], out[k], f"mm7-shelf, {k} threads")
    monkeypatch.setattr(collision, "_refine_budget", lambda B, S: 10**12)
    unbounded = evs[1].evaluate(X)  # the budget binds in this batch: some margins differ
    assert any((unbounded.margins[k] != out[1].margins[k]).any() for k in out[1].margins)


def test_multitask_batches_are_cut_between_threads(monkeypatch):
    """The vector environment's path: tasks of a family, rows of several tasks per chunk, each
    row the bits of its own task's evaluator."""
    monkeypatch.setenv("WMM_GYM_BACKEND", "compiled")
    monkeypatch.setenv(THREADS_VARIABLE, "3")
    pool = TaskPool("p2", seed=5, size=4)
    evs = [pool[i].evaluator for i in range(len(pool))]
    assert all(e.threads == 3 and e.backend == "compiled" for e in evs)
    rng = np.random.default_rng(1)
    index = rng.integers(0, len(evs), 29)
    X = np.clip(np.stack([evs[t].initial_guess() for t in index])
                + rng.normal(0.0, 0.1, (29, evs[0].dim)), -1.0, 1.0)  # fmt: skip
    threaded = certified_batch(evs, index, X)
    monkeypatch.setattr(evs[0], "threads", 1)
    alone = certified_batch(evs, index, X)
    assert alone.feasible.any()
    assert_identical(alone, threaded, "multi-task batch, 3 threads")
    for t in range(len(evs)):  # the compiled profiles of each row by its own task's constants
        rows = np.flatnonzero(index == t)
        assert rows.size
        own = evs[t].certify(X[rows])
        for key in ("cost", "T", "J", "feasible", "T_eval"):
            np.testing.assert_array_equal(getattr(threaded, key)[rows], getattr(own, key))


def test_chunks_cover_the_rows_in_order():
    for B in (1, 7, 8, 16, 17, 40, 256):
        for k in (1, 2, 3, 64):
            parts = threads.chunks(B, k)
            assert parts[0].start == 0 and parts[-1].stop == B
            assert all(a.stop == b.start for a, b in zip(parts, parts[1:], strict=False))
            assert len(parts) == max(1, min(k, B // threads.MIN_ROWS))
            sizes = [p.stop - p.start for p in parts]
            assert max(sizes) - min(sizes) <= 1


def test_run_keeps_the_order_and_raises_the_first_error():
    assert threads.run(lambda x: x * x, list(range(7))) == [x * x for x in range(7)]
    # a nested call inside a pool thread runs serially (no wait on its own pool)
    assert threads.run(lambda x: sum(threads.run(abs, [-x, x])), [1, 2, 3]) == [2, 4, 6]

    def fail(x):
        if x == 2:
            raise KeyError(x)
        return x

    with pytest.raises(KeyError):
        threads.run(fail, [0, 1, 2, 3])


def test_threads_keyword_and_variable(monkeypatch):
    monkeypatch.delenv(THREADS_VARIABLE, raising=False)
    assert Evaluator("p1", backend="compiled").threads == 1
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    assert Evaluator("p1", backend="compiled").threads == 2
    assert Evaluator("p1", backend="compiled", threads=3).threads == 3
    assert Evaluator("p1", backend="numpy").threads == 1  # the variable is the compiled one's
    with pytest.raises(ValueError, match="threads=2 needs backend='compiled'"):
        Evaluator("p1", backend="numpy", threads=2)
    for bad in (0, 65, 1.5, True):
        with pytest.raises(ValueError, match=r"threads must be an integer in \[1, 64\]"):
            Evaluator("p1", backend="compiled", threads=bad)
    monkeypatch.setenv(THREADS_VARIABLE, "many")
    with pytest.raises(ValueError, match=r"WMM_GYM_THREADS='many'; expected an integer"):
        Evaluator("p1", backend="compiled")


def test_vector_env_passes_backend_and_threads_to_its_tasks(monkeypatch):
    """``gym.make_vec(..., backend=, threads=)``: every task's evaluator built so, and a step
    the same with 1 or 2 threads."""
    import gymnasium as gym

    import wmm_gym  # noqa: F401  (registers the ids)

    monkeypatch.delenv("WMM_GYM_BACKEND", raising=False)
    monkeypatch.delenv(THREADS_VARIABLE, raising=False)
    steps = {}
    for k in (1, 2):
        venv = gym.make_vec("RPA-WMM-v0", num_envs=24, family="p2", pool_size=5,
                            action_mode="residual", backend="compiled", threads=k)  # fmt: skip
        try:
            venv.reset(seed=3)
            tasks = [venv.unwrapped.pool[i] for i in range(5)] + list(venv.unwrapped.tasks)
            assert all(t.evaluator.backend == "compiled" and t.evaluator.threads == k
                       for t in tasks)  # fmt: skip
            A = np.random.default_rng(0).normal(0.0, 0.3, venv.action_space.shape)
            steps[k] = venv.step(A.astype(np.float32))
        finally:
            venv.close()
    (_, r1, _, _, info1), (_, r2, _, _, info2) = steps[1], steps[2]
    np.testing.assert_array_equal(r1, r2)
    assert info1["final_info"]["feasible"].any()
    for key in ("cost", "T", "J", "feasible"):
        np.testing.assert_array_equal(info1["final_info"][key], info2["final_info"][key])
    assert Evaluator("p1").backend == "numpy"  # the variables untouched
