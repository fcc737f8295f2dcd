"""Tests of each optimiser's internals against recomputations: simulated annealing's calibration,
cooling and moves, differential evolution's selection and crossover, scipy's DE driven through
the ask/tell contract, CMA-ES's restarts (on :class:`FakeQuadraticEvaluator`, the test double of
tests/optimisers/test_optimisers.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import optimisers
from tests.optimisers import test_optimisers as base


def test_sa_calibration_and_cooling_follow_their_formulas():
    budget = 500
    opt = optimisers.get("sa")(4, x0=base.FakeQuadraticEvaluator.C, seed=5, budget=budget, batch=1)
    ev = base.FakeQuadraticEvaluator()
    costs = []
    for _ in range(budget):
        X = opt.ask()
        costs.append(ev.evaluate(X).cost[0])
        opt.tell(X, costs[-1:])
        if opt.evaluations == 21:  # x0 and the 20 calibration proposals (greedy)
            current, uphill = costs[0], []
            for c in costs[1:]:
                if c > current:
                    uphill.append(c - current)
                current = min(current, c)
            t0 = -np.median(uphill) / math.log(0.3)
            assert opt.temperature == pytest.approx(t0, rel=1e-12)
    # geometric cooling from the budget: T0 * t_final after the last of 479 annealing steps
    assert opt.temperature == pytest.approx(t0 * 1e-3, rel=1e-9)


def test_sa_proposals_perturb_few_coordinates_and_restart_from_best():
    """Cost 0 at x0 and 1 elsewhere with t0 tiny: the chain stays at x0, so every proposal is
    a neighbour of x0; restarts reset the step to step0."""
    x0 = np.array([0.5, -0.5, 0.9, 0.0, 0.3])
    opt = optimisers.get("sa")(
        5, x0=x0, seed=1, budget=300, t0=1e-12, n_perturb=2, step0=0.4, restart_after=50, batch=1
    )
    proposals = []
    for _ in range(300):
        X = opt.ask()
        proposals.append(X[0])
        opt.tell(X, [0.0 if np.array_equal(X[0], x0) else 1.0])
    P = np.array(proposals[1:])
    assert ((P != x0).sum(axis=1) <= 2).all()
    assert np.abs(P - x0).max() <= 0.4 + 1e-12 and np.abs(P).max() <= 1.0
    np.testing.assert_array_equal(opt.current, x0)
    assert opt.restarts == 299 // 50
    assert opt.step < 0.4  # acceptance 0 shrinks the step between restarts


def test_sa_step_grows_when_everything_is_accepted():
    opt = optimisers.get("sa")(3, seed=0, budget=81, step0=0.05, t0=1.0, batch=1)
    for _ in range(81):
        X = opt.ask()
        opt.tell(X, [0.0])  # flat cost: every move is accepted
    # 80 proposals after x0: 4 adaptations of exp(1.0 * (1 - 0.44)) each
    assert opt.step == pytest.approx(0.05 * math.exp(4 * 0.56), rel=1e-12)


def test_sa_correlated_moves_follow_the_states_covariance():
    """Correlated moves are ``x + s L z``: over many proposals from one state, the covariance of
    the moves is ``s^2 C`` (C set here; numpy's sample covariance as the oracle)."""
    opt = optimisers.get("sa")(3, seed=4, budget=10**6, p_adaptive=1.0, adaptive_after=0)
    X = opt.ask(1)
    opt.tell(X, [1.0])  # x0 = 0 is the state
    C = np.array([[4.0, 3.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 0.25]]) * 1e-3  # a valley
    opt.state_cov = C
    Y = opt.ask(40000)
    assert opt._kinds.all()  # every proposal is a correlated move
    assert np.count_nonzero(Y != 0.0, axis=1).min() == 3  # all coordinates move together
    S = np.cov(Y, rowvar=False) / opt.adaptive_scale**2
    np.testing.assert_allclose(S, C, atol=0.03 * C.max())
    assert opt.adaptive_scale == pytest.approx(2.4 / math.sqrt(3))


def test_sa_correlated_moves_adapt_their_own_scale_and_can_be_off():
    opt = optimisers.get("sa")(
        3, seed=0, budget=81, t0=1.0, batch=1, p_adaptive=1.0, adaptive_after=0
    )
    for _ in range(81):
        X = opt.ask()
        opt.tell(X, [0.0])  # flat cost: every move is accepted
    assert opt.step == 0.1  # the coordinate step never moved: no coordinate moves
    # 80 correlated proposals: 4 adaptations of exp(1.0 * (1 - 0.234)) each
    assert opt.adaptive_scale == pytest.approx(2.4 / math.sqrt(3) * math.exp(4 * 0.766))
    a, ev_a = base.run("sa", budget=900, seed=3, p_adaptive=0.0)
    b, ev_b = base.run("sa", budget=900, seed=3, adaptive_after=10**6)
    np.testing.assert_array_equal(ev_a.evaluated, ev_b.evaluated)  # no extra random draws
    c, ev_c = base.run("sa", budget=900, seed=3)  # default: correlated moves after 500 proposals
    np.testing.assert_array_equal(ev_c.evaluated[:500], ev_a.evaluated[:500])
    assert not np.array_equal(ev_c.evaluated, ev_a.evaluated)


def test_de_generation_is_greedy_selection_of_trials():
    ev = base.FakeQuadraticEvaluator()
    opt = optimisers.get("de")(4, x0=ev.C, seed=2, popsize=12, budget=12 * 6)
    X = opt.ask()
    init = ev.evaluate(X).cost
    opt.tell(X, init)
    np.testing.assert_array_equal(X[0], ev.C)
    low = ev.C - 0.1  # the population fills [x0 - 0.1, x0 + 0.1], 11 Latin hypercube strata
    strata = np.sort(np.floor((X[1:] - low) / 0.2 * 11), axis=0)
    assert np.abs(X - ev.C).max() <= 0.1
    np.testing.assert_array_equal(strata, np.tile(np.arange(11)[:, None], (1, 4)))
    for _ in range(5):
        before, before_cost = opt.population.copy(), opt.population_cost.copy()
        T = opt.ask()
        assert (np.sum(T != before, axis=1) >= 1).all()  # at least one coordinate crossed
        c = ev.evaluate(T).cost
        opt.tell(T, c)
        keep = c <= before_cost
        np.testing.assert_array_equal(opt.population, np.where(keep[:, None], T, before))
        np.testing.assert_array_equal(opt.population_cost, np.where(keep, c, before_cost))


@pytest.mark.parametrize("eigen", [0.0, 1.0])
def test_de_crossover_axis_aligned_or_in_the_population_eigenbasis(eigen):
    """With CR = 0 a trial takes exactly one coordinate from its mutant: one axis of the box
    (classic DE) or, rotated, one eigenvector of the population's covariance (checked against
    numpy's eigendecomposition of the population as it was when the trials were asked)."""
    ev = base.FakeQuadraticEvaluator()
    opt = optimisers.get("de")(
        4, x0=ev.C, seed=5, popsize=12, budget=12 * 4, recombination=0.0, eigen_crossover=eigen
    )
    X = opt.ask()
    opt.tell(X, ev.evaluate(X).cost)
    for _ in range(3):
        P = opt.population.copy()
        T = opt.ask()
        inside = np.abs(T).max(axis=1) < 1.0  # no coordinate redrawn (all are, here)
        assert inside.all()
        step = T - P
        _, B = np.linalg.eigh(np.cov(P, rowvar=False))
        along = step @ B if eigen else step  # coordinates of the move in the crossover's basis
        moved = np.abs(along) > 1e-12 * np.abs(step).max()
        assert (moved.sum(axis=1) == 1).all()
        if eigen:  # the eigenvectors are not the box's axes: the moves are not axis-aligned
            assert (np.sum(np.abs(step) > 1e-12, axis=1) > 1).all()
        opt.tell(T, ev.evaluate(T).cost)


def _scipy_batches(evaluator, seed, x0, **kwargs):
    """The batches scipy's own ``differential_evolution`` evaluates (the oracle of scipy-de)."""
    from scipy.optimize import differential_evolution

    batches = []

    def f(x):
        batches.append(np.asarray(x, dtype=float).T.copy())
        return evaluator.evaluate(batches[-1]).cost

    child = np.random.SeedSequence(seed).spawn(1)[0]
    differential_evolution(
        f,
        [(-1.0, 1.0)] * evaluator.dim,
        x0=x0,
        rng=np.random.default_rng(child),
        vectorized=True,
        updating="deferred",
        polish=False,
        maxiter=5,
        **kwargs,
    )
    return batches


@pytest.mark.parametrize("options", [{}, {"strategy": "rand1bin", "popsize": 5}])
def test_scipy_de_evaluates_what_scipy_evaluates(options):
    """Up to scipy's own stop, scipy-de's batches are those of scipy's differential_evolution
    run directly with the same seed (x0 exact, not up to scipy's scaling)."""
    ev = base.FakeQuadraticEvaluator()
    expected = _scipy_batches(base.FakeQuadraticEvaluator(), 7, ev.C, **options)
    n = sum(len(b) for b in expected)
    _, ev = base.run("scipy-de", budget=n, seed=7, maxiter=5, **options)
    assert [len(b) for b in ev.batches] == [len(b) for b in expected]
    np.testing.assert_array_equal(ev.batches[0][0], ev.C)
    np.testing.assert_allclose(np.vstack(ev.batches), np.vstack(expected), rtol=0, atol=1e-15)


def test_scipy_de_restarts_from_the_best_when_scipy_stops():
    """On a flat cost scipy converges at once (std 0); the search restarts from the best
    point with the next seed and still spends the budget exactly, in whole generations."""
    opt = optimisers.get("scipy-de")(4, seed=0, budget=500, popsize=5)
    sizes = []
    while sum(sizes) < 500:
        X = opt.ask(min(opt.batch_size, 500 - sum(sizes)))
        sizes.append(len(X))
        opt.tell(X, np.ones(len(X)))
    assert opt.restarts >= 2 and sizes[:-1] == [20] * (len(sizes) - 1)
    opt.close()


def test_scipy_de_worker_thread_ends_with_the_run():
    import gc
    import threading

    def workers():
        return [t for t in threading.enumerate() if t.name == "scipy-de-worker"]

    base.run("scipy-de", budget=130)  # minimize closes it
    assert not workers()
    opt = optimisers.get("scipy-de")(4, seed=0, budget=100)
    X = opt.ask(5)
    assert len(workers()) == 1 and opt._max_ask() == 60 - 5
    with pytest.raises(ValueError, match="at most 55 points now"):
        opt.tell(X, np.zeros(5)) or opt.ask(56)
    thread = workers()[0]
    del opt, X  # forgotten mid-run: the finaliser stops the thread
    gc.collect()
    thread.join(timeout=10)
    assert not thread.is_alive()


@pytest.mark.parametrize("restarts", ["ipop", "bipop"])
def test_cmaes_restarts(restarts):
    """On a plateau pycma stops on flat fitness: IPOP doubles the population each restart;
    BIPOP alternates with small populations; each run's batches are its population."""
    opt = optimisers.get("cmaes")(4, seed=0, budget=2000, restarts=restarts)
    sizes = []
    while sum(sizes) < 600:
        X = opt.ask()
        sizes.append(len(X))
        opt.tell(X, np.ones(len(X)))
    popsizes = [run["popsize"] for run in opt.runs]
    assert len(popsizes) >= 4
    assert all(run["stop"] for run in opt.runs[:-1])
    large = [run["popsize"] for run in opt.runs if run["regime"] == "large"]
    assert large == [8 * 2**k for k in range(len(large))]
    if restarts == "ipop":
        assert popsizes == large
        assert all(run["sigma0"] == 0.3 for run in opt.runs)
    else:
        assert any(run["regime"] == "small" for run in opt.runs)
        last_large, used = 8, {"large": 0, "small": 0}
        for run in opt.runs:
            if run is not opt.runs[0]:  # the regime that has used fewer evaluations runs next
                assert run["regime"] == ("small" if used["small"] < used["large"] else "large")
            if run["regime"] == "large":
                last_large = run["popsize"]
            else:  # floor(8 (last_large / 16)^(U^2)), sigma0 10^(-2U)
                ratio = last_large / 16
                assert math.floor(8 * min(1, ratio)) <= run["popsize"] <= 8 * max(1, ratio)
                assert 0.3 * 1e-2 <= run["sigma0"] <= 0.3
            used[run["regime"]] += run["evaluations"]
    served = iter(sizes)
    for run in opt.runs[:-1]:
        count = 0
        while count < run["evaluations"]:
            size = next(served)
            assert size == run["popsize"]
            count += size
    one = optimisers.get("cmaes")(4, seed=0, budget=2000, max_restarts=0)
    for _ in range(60):
        X = one.ask()
        one.tell(X, np.ones(len(X)))
    assert len(one.runs) == 1


def test_cmaes_leaves_the_global_numpy_state_alone():
    np.random.seed(123)  # noqa: NPY002 (the legacy global state on purpose)
    state = np.random.get_state()[1].copy()  # noqa: NPY002 (the legacy global state on purpose)
    base.run("cmaes", budget=200)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002 (the legacy global state on purpose)


