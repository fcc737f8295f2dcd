"""Tests of the optimisers package: the ask/tell contract, the driver, the registry (each
method's internals: test_method_internals.py).

Most tests run on :class:`FakeQuadraticEvaluator`, a test double of the evaluator protocol with a
known constrained optimum; the tests on the real problem p1 follow at the end.
"""

from __future__ import annotations

import json
import math
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest

import optimisers
from optimisers import registry
from optimisers.base import Optimiser, Recorder, Result

METHODS = ("sa", "cmaes", "de", "scipy-de", "random")


class FakeQuadraticEvaluator:
    """Test double of ``wmm_gym.rpa.evaluator.Evaluator``: a constrained quadratic in 4 dimensions.

    Feasible: the ball ``|x - C| <= R``, where ``J = 1 + |x - A|^2``, ``cost = J`` and
    ``T = 2 J + 0.1 sum(x)`` (positive, distinct from J). Infeasible: ``cost = 10 + (|x - C| -
    R)``, larger than any feasible cost and decreasing towards the ball; ``T = J = inf``.
    A lies outside the ball, so the optimum is on its boundary: ``1 + (|A - C| - R)^2``.
    Every call is logged in ``batches``.
    """

    A = np.array([0.9, 0.9, -0.8, 0.5])
    C = np.full(4, 0.2)
    R = 0.5
    dim = 4
    problem = SimpleNamespace(id="fake-quadratic")

    def __init__(self, start=None):
        self.batches: list[np.ndarray] = []
        self._start = self.C if start is None else np.asarray(start, dtype=float)

    def initial_guess(self) -> np.ndarray:
        return self._start.copy()

    def evaluate(self, X):
        X = np.asarray(X, dtype=float)
        self.batches.append(X.copy())
        J = 1.0 + ((X - self.A) ** 2).sum(axis=1)
        violation = np.linalg.norm(X - self.C, axis=1) - self.R
        feasible = violation <= 0.0
        return SimpleNamespace(
            cost=np.where(feasible, J, 10.0 + violation),
            T=np.where(feasible, 2.0 * J + 0.1 * X.sum(axis=1), np.inf),
            J=np.where(feasible, J, np.inf),
            feasible=feasible,
        )

    @classmethod
    def optimum(cls) -> float:
        return 1.0 + (np.linalg.norm(cls.A - cls.C) - cls.R) ** 2

    @property
    def evaluated(self) -> np.ndarray:
        return np.vstack(self.batches)


def assert_reports_its_evaluation(result, evaluator):
    """``result``'s cost, T, J, feasible are those of ``evaluator`` at ``result.x``."""
    e = evaluator.evaluate(result.x[None])
    reported = (result.cost, result.T, result.J, result.feasible)
    assert reported == (e.cost[0], e.T[0], e.J[0], e.feasible[0])


def run(method, budget=300, seed=0, evaluator=None, **kwargs):
    evaluator = FakeQuadraticEvaluator() if evaluator is None else evaluator
    return optimisers.minimize(method, evaluator, budget=budget, seed=seed, **kwargs), evaluator


# --------------------------------------------------------------------------------------------
# Search quality on the fake problem
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("method", "margin"),
    [("sa", 0.5), ("cmaes", 0.5), ("de", 0.5), ("scipy-de", 0.5), ("random", 0.0)],
)
def test_improves_on_first_evaluation(method, margin):
    """From the centre of the feasible ball (cost 3.07; optimum 1.88), 300 evaluations."""
    result, ev = run(method, budget=300)
    first = ev.evaluate(ev.evaluated[:1]).cost[0]
    assert first == pytest.approx(3.07)
    assert result.cost < first - margin
    assert result.feasible


@pytest.mark.parametrize(("method", "tol"), [("sa", 0.05), ("cmaes", 1e-3), ("de", 0.2)])
def test_reaches_the_constrained_optimum_and_beats_random(method, tol):
    for seed in range(3):
        result, _ = run(method, budget=1000, seed=seed)
        floor, _ = run("random", budget=1000, seed=seed)
        assert result.cost - FakeQuadraticEvaluator.optimum() < tol
        assert result.cost < floor.cost
        assert result.feasible
        x_star = FakeQuadraticEvaluator.C + FakeQuadraticEvaluator.R * (
            FakeQuadraticEvaluator.A - FakeQuadraticEvaluator.C
        ) / np.linalg.norm(FakeQuadraticEvaluator.A - FakeQuadraticEvaluator.C)
        assert np.linalg.norm(result.x - x_star) < 3 * math.sqrt(tol)


# --------------------------------------------------------------------------------------------
# Budget, x0, determinism, history: the same accounting for every method
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("budget", [1, 7, 997])
def test_budget_is_exact(method, budget):
    result, ev = run(method, budget=budget)
    assert sum(len(b) for b in ev.batches) == budget
    assert result.evaluations == budget
    assert len(result.history) == len(ev.batches)  # one history row per evaluator call
    assert result.history.evaluations[-1] == budget
    np.testing.assert_array_equal(
        result.history.evaluations, np.cumsum([len(b) for b in ev.batches])
    )


@pytest.mark.parametrize("method", METHODS)
def test_batches_follow_the_method_batch_size(method):
    _, ev = run(method, budget=500)
    sizes = [len(b) for b in ev.batches]
    # de: NP = 3 d; scipy-de: popsize 15 x d members, then one generation per scipy call
    expected = {"sa": 16, "random": 32, "de": 12, "scipy-de": 60}.get(method)
    if expected is not None:
        assert sizes[:-1] == [expected] * (len(sizes) - 1)
        assert sizes[-1] == 500 - expected * (len(sizes) - 1)
    else:  # cmaes: pycma's default population 4 + floor(3 ln 4) = 8 in the first run
        assert sizes[0] == 8


@pytest.mark.parametrize("method", METHODS)
def test_first_point_is_x0(method):
    x0 = np.array([0.1, -0.3, 1.0, -1.0])  # on the bounds too (pycma would repair those)
    _, ev = run(method, budget=50, x0=x0)
    np.testing.assert_array_equal(ev.batches[0][0], x0)
    _, ev = run(method, budget=50, evaluator=FakeQuadraticEvaluator(start=[0.3, 0.1, 0.0, 0.2]))
    np.testing.assert_array_equal(ev.batches[0][0], [0.3, 0.1, 0.0, 0.2])  # default: guess


def test_search_is_centred_on_x0():
    x0 = np.array([-0.6, 0.6, -0.6, 0.6])
    _, ev = run("cmaes", budget=8, x0=x0, restarts="none")
    assert np.abs(ev.evaluated[1:].mean(axis=0) - x0).max() < 0.45  # 7 samples, sigma0 0.3
    _, ev = run("sa", budget=30, x0=x0, batch=30)  # one batch: x0 and 29 neighbours of x0
    changed = np.abs(ev.evaluated[1:] - x0) > 0
    assert (changed.sum(axis=1) == 2).all()  # n_perturb = 2 coordinates per neighbour
    assert np.abs(ev.evaluated - x0).max() <= 0.1 + 1e-12


@pytest.mark.parametrize("method", METHODS)
def test_x0_out_of_box_or_bad_shape_is_an_error(method):
    with pytest.raises(ValueError, match=r"x0 must lie in \[-1, 1\]"):
        run(method, x0=[0.0, 0.0, 1.5, 0.0])
    with pytest.raises(ValueError, match=r"x0 must have shape \(4,\)"):
        run(method, x0=[0.0, 0.0])
    with pytest.raises(ValueError, match="x0 must be finite"):
        run(method, x0=[0.0, np.nan, 0.0, 0.0])


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_run_whatever_the_global_random_state(method):
    np.random.seed(1)  # noqa: NPY002 (the legacy global state on purpose)
    a, ev_a = run(method, budget=400, seed=11)
    np.random.seed(2)  # noqa: NPY002 (the legacy global state on purpose)
    b, ev_b = run(method, budget=400, seed=11)
    np.testing.assert_array_equal(ev_a.evaluated, ev_b.evaluated)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.cost == b.cost and a.T == b.T
    np.testing.assert_array_equal(a.history.best_cost, b.history.best_cost)
    c, ev_c = run(method, budget=400, seed=12)
    assert not np.array_equal(ev_a.evaluated, ev_c.evaluated)


@pytest.mark.parametrize("method", ("sa", "cmaes", "de", "scipy-de"))
def test_interleaved_runs_stay_reproducible(method):
    """Two optimisers stepped alternately give the runs each gives alone (no shared state)."""
    alone = [run(method, budget=200, seed=s)[1].evaluated for s in (3, 4)]
    evs = [FakeQuadraticEvaluator(), FakeQuadraticEvaluator()]
    opts = [
        optimisers.get(method)(4, x0=ev.initial_guess(), seed=s, budget=200)
        for ev, s in zip(evs, (3, 4), strict=True)
    ]
    done = [0, 0]
    while min(done) < 200:
        for i in (0, 1):
            if done[i] < 200:
                X = opts[i].ask(min(opts[i].batch_size, 200 - done[i]))
                opts[i].tell(X, evs[i].evaluate(X).cost)
                done[i] += len(X)
    for i in (0, 1):
        np.testing.assert_array_equal(evs[i].evaluated, alone[i])


def test_seed_none_is_recorded_and_reproduces():
    a, ev_a = run("sa", budget=100, seed=None)
    assert isinstance(a.seed, int)
    b, ev_b = run("sa", budget=100, seed=a.seed)
    np.testing.assert_array_equal(ev_a.evaluated, ev_b.evaluated)


@pytest.mark.parametrize("method", METHODS)
def test_history_matches_a_recomputation_from_the_log(method):
    start = np.array([-0.9, -0.9, 0.9, -0.9])  # infeasible: best_T is nan at first
    result, ev = run(method, budget=1500, evaluator=FakeQuadraticEvaluator(start=start))
    h = result.history
    assert np.all(np.diff(h.evaluations) > 0)
    assert np.all(np.diff(h.wall_time) >= 0) and h.wall_time[-1] <= result.wall_time
    assert np.all(np.diff(h.best_cost) <= 0)
    oracle = FakeQuadraticEvaluator()
    best_cost, best_T, x_best = math.inf, math.nan, None
    for k, X in enumerate(ev.batches):
        e = oracle.evaluate(X)
        best_cost = min(best_cost, e.cost.min())
        assert h.best_cost[k] == best_cost
        if e.feasible.any():
            i = np.flatnonzero(e.feasible)[np.argmin(e.cost[e.feasible])]
            if x_best is None or e.cost[i] < oracle.evaluate(x_best[None]).cost[0]:
                x_best, best_T = X[i], e.T[i]
        np.testing.assert_equal(h.best_T[k], best_T)
    if not oracle.evaluate(ev.batches[0]).feasible.any():  # x0 and its neighbours: infeasible
        assert math.isnan(h.best_T[0])
    feasible_T = h.best_T[~np.isnan(h.best_T)]
    assert feasible_T.size  # a feasible point was found
    np.testing.assert_array_equal(result.x, x_best)
    assert_reports_its_evaluation(result, oracle)


def test_incumbent_prefers_feasible_even_if_costs_overlap():
    """With a mis-graded evaluator (infeasible cheaper than feasible), x is the feasible one."""
    rec = Recorder(budget=3)
    X = np.array([[0.0], [0.5], [1.0]])
    evaluation = SimpleNamespace(
        cost=np.array([1.0, 5.0, 3.0]),
        T=np.array([np.inf, 4.0, 2.0]),
        J=np.array([np.inf, 5.0, 3.0]),
        feasible=np.array([False, True, True]),
    )
    rec.record(X, evaluation)
    result = rec.result(optimiser="x", seed=0, problem_id=None, options={})
    assert result.x.tolist() == [1.0] and result.T == 2.0 and result.feasible
    assert result.history.best_cost[-1] == 1.0  # the running minimum of the cost


def test_result_to_dict_is_json_and_round_trips():
    start = np.array([-0.9, -0.9, 0.9, -0.9])
    result, _ = run("de", budget=300, evaluator=FakeQuadraticEvaluator(start=start))
    text = json.dumps(result.to_dict(), allow_nan=False)
    back = Result.from_dict(json.loads(text))
    np.testing.assert_array_equal(back.x, result.x)
    np.testing.assert_array_equal(back.history.best_T, result.history.best_T)  # nan survives
    assert (back.cost, back.T, back.J, back.feasible) == (
        result.cost,
        result.T,
        result.J,
        result.feasible,
    )
    assert back.options == {**result.options, "mutation": [0.5, 1.0]}  # tuples become lists
    assert (back.optimiser, back.problem_id, back.seed) == ("de", "fake-quadratic", 0)
    assert result.options["popsize"] is None and result.options["recombination"] == 0.9


def test_result_is_immutable():
    result, _ = run("random", budget=40)
    with pytest.raises(AttributeError):
        result.cost = 0.0
    with pytest.raises(ValueError):
        result.x[0] = 0.0
    with pytest.raises(ValueError):
        result.history.best_cost[0] = 0.0


def test_callback_sees_progress_and_can_stop():
    seen = []

    def callback(info):
        seen.append(info)
        return info.evaluations >= 100

    result, ev = run("random", budget=1000, callback=callback, batch=30)
    assert [p.evaluations for p in seen] == [30, 60, 90, 120]
    assert result.evaluations == 120 == sum(len(b) for b in ev.batches)
    assert all(p.budget == 1000 for p in seen)
    np.testing.assert_array_equal([p.best_cost for p in seen], result.history.best_cost)


# --------------------------------------------------------------------------------------------
# Errors: budget, names, options, the ask/tell protocol, the evaluator's output
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("budget", [0, -5, 2.5, True, None])
def test_bad_budget(budget):
    with pytest.raises(ValueError, match="budget must be an integer >= 1"):
        optimisers.minimize("sa", FakeQuadraticEvaluator(), budget=budget)


def test_bad_seed():
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        optimisers.minimize("sa", FakeQuadraticEvaluator(), budget=5, seed=-1)


def test_unknown_name_lists_the_choices():
    with pytest.raises(ValueError, match="unknown optimiser 'anneal'; available: ") as info:
        optimisers.minimize("anneal", FakeQuadraticEvaluator(), budget=5)
    for name in (*METHODS, "ppo", "sac"):
        assert name in str(info.value)
    assert set(METHODS) | {"ppo", "sac"} <= set(optimisers.available())


@pytest.mark.parametrize("method", METHODS)
def test_unknown_option_names_the_valid_ones(method):
    with pytest.raises(ValueError, match=rf"unknown option 'tempo' for optimiser '{method}'"):
        run(method, tempo=3)
    with pytest.raises(ValueError) as info:
        run(method, tempo=3)
    for key in optimisers.get(method).defaults:
        assert key in str(info.value)


@pytest.mark.parametrize(
    ("method", "options", "match"),
    [
        ("sa", {"step0": 0.0}, "option 'step0' of optimiser 'sa' must be a number in"),
        ("sa", {"batch": 0}, "option 'batch' of optimiser 'sa' must be an integer >= 1"),
        ("sa", {"t0": -1.0}, "option 't0'"),
        ("sa", {"cooling": 1.5}, "option 'cooling'"),
        ("sa", {"target_accept": 1.0}, "option 'target_accept'"),
        ("sa", {"p_adaptive": 1.5}, "option 'p_adaptive' of optimiser 'sa' must be a number"),
        ("sa", {"adaptive_after": -1}, "option 'adaptive_after' .* integer >= 0"),
        ("sa", {"adaptive_memory": 0.5}, "option 'adaptive_memory'"),
        ("sa", {"adaptive_target": 1.0}, "option 'adaptive_target'"),
        ("cmaes", {"sigma0": -0.1}, "option 'sigma0' of optimiser 'cmaes'"),
        ("cmaes", {"restarts": "lots"}, "option 'restarts' .* one of 'ipop', 'bipop', 'none'"),
        ("cmaes", {"popsize": 1}, "option 'popsize' of optimiser 'cmaes' must be an integer >= 2"),
        ("cmaes", {"cma_options": {"seed": 3}}, "may not set 'seed'"),
        ("cmaes", {"cma_options": {"tolfunny": 3}}, "'tolfunny' is not a pycma option"),
        ("de", {"popsize": 3}, "option 'popsize' of optimiser 'de' must be an integer >= 4"),
        ("de", {"mutation": (1.0, 0.5)}, "option 'mutation'"),
        ("de", {"recombination": 1.2}, "option 'recombination'"),
        ("de", {"init": "sobol"}, "option 'init'"),
        ("de", {"eigen_crossover": 1.5}, "option 'eigen_crossover'"),
        ("scipy-de", {"strategy": "best9bin"}, "bad option for optimiser 'scipy-de': .*strategy"),
        ("scipy-de", {"mutation": 2.5}, "bad option for optimiser 'scipy-de': .*mutation"),
        ("scipy-de", {"init": "grid"}, "bad option for optimiser 'scipy-de': .*initiali"),
        ("scipy-de", {"popsize": 0}, "option 'popsize' of optimiser 'scipy-de' must be"),
        ("scipy-de", {"tol": -1.0}, "option 'tol' of optimiser 'scipy-de'"),
        ("random", {"batch": "many"}, "option 'batch' of optimiser 'random'"),
    ],
)
def test_bad_option_values(method, options, match):
    with pytest.raises(ValueError, match=match):
        run(method, **options)


@pytest.mark.parametrize(
    ("method", "options"),
    [
        ("sa", {"batch": 7}),
        ("random", {"batch": 9}),
        ("de", {"popsize": 12}),
        ("cmaes", {"popsize": 6, "restarts": "none"}),
        ("scipy-de", {"popsize": 3}),
    ],
)
def test_candidates_per_ask_is_the_largest_batch_the_run_evaluates(method, options):
    """Oracle: the batches the evaluator actually received."""
    result, evaluator = run(method, budget=200, **options)
    largest = max(len(batch) for batch in evaluator.batches)
    assert optimisers.get(method).candidates_per_ask(evaluator.dim, options) == largest


def test_batches_over_the_memory_limit_are_refused_before_the_method_is_built(monkeypatch):
    from optimisers import base

    evaluator = FakeQuadraticEvaluator()
    per_candidate = 64 * evaluator.dim  # the fallback estimate: no problem discretisation
    assert base.candidate_bytes(evaluator) == per_candidate
    monkeypatch.setattr(base, "MEMORY_LIMIT", 100 * per_candidate)
    with pytest.raises(
        ValueError, match=r"option batch of optimiser 'sa' asks for 101 .*at most 100"
    ):
        optimisers.minimize("sa", evaluator, budget=5, batch=101)
    assert evaluator.batches == []  # nothing evaluated
    result, _ = run("sa", budget=150, batch=100)  # at the limit: runs
    assert result.evaluations == 150
    with pytest.raises(ValueError, match="popsize of optimiser 'scipy-de' asks for 104"):
        run("scipy-de", popsize=26)  # 26 per dimension x 4 dimensions


@pytest.mark.parametrize("name", ["budget", "seed", "x0", "callback"])
def test_arguments_of_the_run_are_not_options(name):
    from optimisers import base

    with pytest.raises(ValueError, match=rf"'{name}' is not an option of optimiser 'cmaes'"):
        base.check_options("cmaes", FakeQuadraticEvaluator(), {name: 3})


def test_the_recorder_is_the_one_count_of_the_budget():
    """The driver stops on the recorder's count; the optimiser's own count agrees with it."""
    evaluator = FakeQuadraticEvaluator()
    seen = []
    result = optimisers.minimize(
        "de", evaluator, budget=57, seed=1, callback=lambda p: seen.append(p.evaluations)
    )
    assert seen[-1] == result.evaluations == len(evaluator.evaluated) == 57


def test_ask_tell_protocol_errors():
    opt = optimisers.get("sa")(4, seed=0, budget=10, batch=3)
    with pytest.raises(RuntimeError, match="tell\\(\\) called without a pending ask"):
        opt.tell(np.zeros((3, 4)), np.zeros(3))
    X = opt.ask()
    assert X.shape == (3, 4) and opt.evaluations == 0
    with pytest.raises(RuntimeError, match="ask\\(\\) called again before tell"):
        opt.ask()
    with pytest.raises(ValueError, match="must receive the \\(3, 4\\) batch of the last ask"):
        opt.tell(X + 0.01, np.zeros(3))
    with pytest.raises(ValueError, match="costs must have shape \\(3,\\)"):
        opt.tell(X, np.zeros(2))
    with pytest.raises(ValueError, match="costs must be finite.*rows \\[1\\]"):
        opt.tell(X, [0.0, np.nan, 1.0])
    opt.tell(X, [3.0, 1.0, 2.0])
    assert opt.evaluations == 3 and opt.best_cost == 1.0
    np.testing.assert_array_equal(opt.best_x, X[1])
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        opt.ask(0)


def test_cmaes_cannot_ask_past_its_generation():
    opt = optimisers.get("cmaes")(4, seed=0, budget=100)
    assert opt.batch_size == 8
    X = opt.ask(5)
    opt.tell(X, np.ones(5))
    assert opt.batch_size == 3
    with pytest.raises(ValueError, match="at most 3 points now"):
        opt.ask(4)


class _BrokenEvaluator(FakeQuadraticEvaluator):
    def __init__(self, broken):
        super().__init__()
        self.broken = broken

    def evaluate(self, X):
        e = super().evaluate(X)
        return SimpleNamespace(**{**vars(e), **self.broken(e)})


@pytest.mark.parametrize(
    ("broken", "match"),
    [
        (lambda e: {"cost": e.cost[:-1]}, "cost of shape"),
        (lambda e: {"cost": np.full_like(e.cost, np.nan)}, "non-finite costs"),
        (lambda e: {"feasible": np.zeros((len(e.cost), 2), bool)}, "feasible of shape"),
    ],
)
def test_bad_evaluator_output_is_reported(broken, match):
    with pytest.raises(ValueError, match=match):
        run("random", budget=10, evaluator=_BrokenEvaluator(broken))


def test_problem_of_the_wrong_kind():
    with pytest.raises(ValueError, match="problem must be an evaluator"):
        optimisers.minimize("sa", 42, budget=5)


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------


def test_registry_rejects_collisions():
    reg = registry.Registry()
    reg.register("toy", Optimiser)
    with pytest.raises(ValueError, match="'toy' is already registered"):
        reg.register("toy", Optimiser)
    with pytest.raises(ValueError, match="'sa' is already registered"):
        optimisers.register("sa", Optimiser)
    reg.register_lazy("later", "some.module")
    with pytest.raises(ValueError, match="'later' is already registered"):
        reg.register_lazy("later", "other.module")
    with pytest.raises(ValueError, match="reserved for module 'some.module'"):
        reg.register("later", Optimiser)  # from another module than the declared one
    with pytest.raises(ValueError, match="non-empty string"):
        reg.register(" toy2", Optimiser)
    assert reg.available() == ("later", "toy")


def test_lazy_registration_imports_the_module(tmp_path, monkeypatch):
    (tmp_path / "lazy_toy_optimiser.py").write_text(
        textwrap.dedent(
            """
            from optimisers.random_search import RandomSearch
            from optimisers.registry import register

            class Toy(RandomSearch):
                name = "toy"

            register("toy", Toy)
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "REGISTRY", registry.Registry())
    monkeypatch.delitem(sys.modules, "lazy_toy_optimiser", raising=False)
    registry.register_lazy("toy", "lazy_toy_optimiser", requires=("numpy",))
    assert "lazy_toy_optimiser" not in sys.modules
    result, ev = run("toy", budget=10)
    assert result.optimiser == "toy" and sum(len(b) for b in ev.batches) == 10
    registry.register_lazy("ghost", "no_such_module_for_optimisers")
    with pytest.raises(ImportError, match="'ghost' is provided by module"):
        registry.get("ghost")


def test_rl_method_without_the_extra_says_how_to_install(monkeypatch):
    # a fresh registry: another test of the same process may have loaded optimisers.rl already
    fresh = registry.Registry()
    fresh.register_lazy(
        "ppo",
        "optimisers.rl",
        requires=("stable_baselines3", "torch"),
        install=optimisers.RL_INSTALL,
    )
    monkeypatch.setattr(registry, "REGISTRY", fresh)
    monkeypatch.setattr(registry, "_is_installed", lambda package: package != "stable_baselines3")
    with pytest.raises(ImportError, match="'ppo' needs stable_baselines3") as info:
        optimisers.minimize("ppo", FakeQuadraticEvaluator(), budget=10)
    assert 'pip install -e ".[rl]"' in str(info.value)


# --------------------------------------------------------------------------------------------
# The real problem p1 (small budgets)
# --------------------------------------------------------------------------------------------


class CountingEvaluator:
    """Test double around the real evaluator: delegates, and logs every call in ``batches``."""

    def __init__(self, inner):
        self.inner = inner
        self.dim = inner.dim
        self.problem = inner.problem
        self.batches: list[np.ndarray] = []

    def initial_guess(self):
        return self.inner.initial_guess()

    def evaluate(self, X):
        self.batches.append(np.array(X, dtype=float))
        return self.inner.evaluate(X)

    @property
    def evaluated(self) -> np.ndarray:
        return np.vstack(self.batches)


@pytest.fixture(scope="module")
def p1(evaluator):
    """The shared evaluator of p1 (conftest)."""
    return evaluator("p1")


@pytest.mark.parametrize(
    ("method", "budget"),
    [("sa", 300), ("de", 300), pytest.param("cmaes", 2000, marks=pytest.mark.slow)],
)
def test_p1_methods_improve_on_the_initial_guess(p1, method, budget):
    """Each method improves on the corridor's guess of p1 within its budget: sa and de within
    300 evaluations; cmaes (sigma0 0.3 in 22 dimensions) needs about 2000, so its case is
    marked slow (the fake problem's tests check cmaes's search in the default run)."""
    result = optimisers.minimize(method, p1, budget=budget, seed=0)
    start = p1.evaluate(p1.initial_guess()[None])
    assert start.feasible[0]
    assert result.feasible and result.cost < start.cost[0] - 0.05
    assert result.T < start.T[0]


@pytest.mark.parametrize("method", METHODS)
def test_p1_budget_x0_and_result_are_consistent(p1, method):
    ev = CountingEvaluator(p1)
    result = optimisers.minimize(method, ev, budget=97, seed=1)
    assert sum(len(b) for b in ev.batches) == 97 == result.evaluations
    assert len(result.history) == len(ev.batches) and result.problem_id == "p1"
    np.testing.assert_array_equal(ev.batches[0][0], p1.initial_guess())
    again = p1.evaluate(ev.evaluated)  # the evaluator is deterministic: replay the log
    sizes = np.cumsum([len(b) for b in ev.batches])
    running = np.minimum.accumulate(again.cost)[sizes - 1]
    np.testing.assert_array_equal(result.history.best_cost, running)
    assert_reports_its_evaluation(result, p1)
    if again.feasible.any():
        assert result.cost == again.cost[again.feasible].min() and result.feasible


@pytest.mark.parametrize("method", METHODS)
def test_p1_same_seed_same_run(p1, method):
    a, b = CountingEvaluator(p1), CountingEvaluator(p1)
    ra = optimisers.minimize(method, a, budget=60, seed=3)
    rb = optimisers.minimize(method, b, budget=60, seed=3)
    np.testing.assert_array_equal(a.evaluated, b.evaluated)
    assert ra.to_dict() | {"wall_time": 0, "history": 0} == rb.to_dict() | {
        "wall_time": 0,
        "history": 0,
    }


def test_p1_by_problem_id(p1):
    result = optimisers.minimize("random", "p1", budget=3, seed=0)
    assert result.problem_id == "p1" and result.evaluations == 3
    assert result.cost <= p1.evaluate(p1.initial_guess()[None]).cost[0]  # x0 was evaluated
