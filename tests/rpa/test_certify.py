"""Tests of wmm_gym.rpa.certify: certified travel times hold at every instant of [0, T].

Oracles (none of them the certification code): a dense grid 20 times finer than the evaluator's
plus every knot of the time law (path-knot crossings and motion knots), on which the torques,
velocities, accelerations and the stability index are recomputed from the profiles; Pinocchio's
inverse dynamics and centroidal momentum rate (experiments/pinocchio_models.py) for the torques
and the ZMP on 4,001 samples. "Tight": at 0.999 T the dense grid breaks a bound.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import optimisers
from experiments.pinocchio_models import build
from wmm_gym.model import dynamics
from wmm_gym.rpa.certify import PHI_TOLERANCE, TOLERANCE, Certifier, coefficient_rows
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import available_problems, load_problem

FACTOR = 20  # the dense grid: 20 times finer than the evaluator's

_EVALUATORS: dict[str, Evaluator] = {}
_RESULTS: dict[str, optimisers.Result] = {}
BUDGET = 1000  # evaluations of the short cmaes runs


def evaluator(pid: str) -> Evaluator:
    if pid not in _EVALUATORS:
        _EVALUATORS[pid] = Evaluator(pid)
    return _EVALUATORS[pid]


def optimised(pid: str) -> optimisers.Result:
    """A short cmaes run on ``pid`` (seed 0), shared by the tests."""
    if pid not in _RESULTS:
        _RESULTS[pid] = optimisers.minimize("cmaes", evaluator(pid), budget=BUDGET, seed=0)
    return _RESULTS[pid]


def _ratio(value: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """|value| over the bound on its side (B, S, n); 0 where that bound is infinite."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(value > 0, value / hi, value / lo)
    return np.where(np.isfinite(r), r, 0.0)


def dense_worst(ev: Evaluator, X: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B,) largest |tau|, |velocity|, |acceleration| over its bound and (B,) least Phi on the
    dense grid plus every knot, at travel times T (B,) (Phi = inf when stability is off)."""
    par = ev.parametrisation
    xi = np.linspace(0.0, 1.0, FACTOR * (par.xi.size - 1) + 1)
    cp = par.decode(X)
    prof = par.sample(cp, xi)
    kn = par.at_knots(cp, prof)
    q, qx, qxx = (np.concatenate([getattr(prof, k), getattr(kn, k)], axis=1)
                  for k in ("q", "q_xi", "q_xixi"))  # fmt: skip
    coef = dynamics.coefficients(ev.robot, q, qx, qxx)
    lim = ev.problem.limits
    T = np.asarray(T, dtype=float)
    t3 = T[:, None, None]
    worst = np.maximum.reduce([
        _ratio(coef.tau(T), lim.tau_min, lim.tau_max).max(axis=(1, 2)),
        _ratio(coef.nu_xi / t3, lim.v_min, lim.v_max).max(axis=(1, 2)),
        _ratio(coef.nu_xixi / t3**2, lim.a_min, lim.a_max).max(axis=(1, 2)),
    ])  # fmt: skip
    phi = coef.phi(T).min(axis=1) if ev.problem.stability else np.full(len(T), np.inf)
    return worst, phi


def assert_certified_and_tight(ev, X, T, tight=True):
    """At T the dense grid meets every bound within tolerance; at 0.999 T it breaks one."""
    worst, phi = dense_worst(ev, X, T)
    assert np.all(worst <= 1.0 + TOLERANCE), worst
    assert np.all(phi >= -PHI_TOLERANCE), phi
    if tight:
        worst, phi = dense_worst(ev, X, 0.999 * T)
        assert np.all((worst > 1.0) | (phi < 0.0)), (worst, phi)


def near_guess(ev: Evaluator, n: int, seed: int, sigma: float = 0.2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(ev.initial_guess() + rng.normal(0.0, sigma, (n, ev.dim)), -1.0, 1.0)


# -- random candidates -----------------------------------------------------------------------------
@pytest.mark.parametrize("pid", ["p1", "p2", "p7-carry"])
def test_random_candidates_are_certified_on_a_dense_grid_and_tight(pid):
    ev = evaluator(pid)
    X = near_guess(ev, 48, seed=1)
    X = X[ev.evaluate(X).feasible][:16]
    assert len(X) >= 8
    c = Certifier(ev.problem, ev.parametrisation, ev._H_scale)(X)
    assert c.feasible.all()
    assert np.all(c.T >= c.T_grid) and np.allclose(c.J, c.T)  # minimum time
    assert_certified_and_tight(ev, X, c.T)
    # the test can fail: at the grid's T some candidate breaks a bound between samples
    worst, phi = dense_worst(ev, X, c.T_grid)
    assert np.max(worst) > 1.0 + 1e-6 or np.min(phi) < -1e-9


def test_batch_equals_single_rows():
    ev = evaluator("p7-carry")
    X = near_guess(ev, 24, seed=2)
    X = X[ev.evaluate(X).feasible][:6]
    cert = Certifier(ev.problem, ev.parametrisation, ev._H_scale)
    c = cert(X)
    assert c.rounds > 0  # some row located peaks: the batch pads the others' extra samples
    for i, x in enumerate(X):  # exactly: a row's T does not depend on the rest of the batch
        one = cert(x)
        np.testing.assert_array_equal(one.T, c.T[i])
        np.testing.assert_array_equal(one.J, c.J[i])


def test_velocity_and_acceleration_bounds_are_certified():
    """p1 with velocity and acceleration bounds at 60 % of what its torque-bound T needs, so the
    velocity and acceleration peaks (between samples too) set T."""
    base = evaluator("p1")
    X = near_guess(base, 32, seed=3)
    X = X[base.evaluate(X).feasible][:8]
    e = base.evaluate(X)
    prof = base.parametrisation.profiles(X)
    coef = dynamics.coefficients(base.robot, prof.q, prof.q_xi, prof.q_xixi)
    v = np.max(np.abs(coef.nu_xi) / e.T[:, None, None], axis=(0, 1))
    a = np.max(np.abs(coef.nu_xixi) / e.T[:, None, None] ** 2, axis=(0, 1))
    p = load_problem("p1")
    lim = replace(p.limits, v_min=-0.6 * v, v_max=0.6 * v, a_min=-0.6 * a, a_max=0.6 * a)
    ev = Evaluator(replace(p, limits=lim))
    ok = ev.evaluate(X).feasible
    assert ok.sum() >= 4
    X = X[ok]
    c = ev.certify(X)
    assert c.feasible.all() and np.all(c.T > e.T[ok]) and np.max(c.T / e.T[ok]) > 1.5
    assert_certified_and_tight(ev, X, c.T)


# -- optimised results -----------------------------------------------------------------------------
FAST = ("p1",)


@pytest.mark.parametrize(
    "pid",
    [pid if pid in FAST else pytest.param(pid, marks=pytest.mark.slow)
     for pid in available_problems()],
)  # fmt: skip
def test_optimised_results_are_certified(pid):
    """A short cmaes run's Result reports a certified T: the dense grid meets every bound there
    and breaks one at 0.999 T (minimum time), its J is the certified one."""
    ev = evaluator(pid)
    res = optimised(pid)
    again = ev.certify(res.x)
    if pid == "p7":  # infeasible by construction (its goal posture cannot be held at rest)
        assert not res.feasible and not again.feasible[0]
        return
    assert res.feasible and again.feasible[0]
    assert res.T == pytest.approx(float(again.T[0]), rel=1e-12)
    assert res.J == pytest.approx(float(again.J[0]), rel=1e-12)
    assert res.history.best_T[-1] == res.T
    assert res.T >= float(ev.evaluate(res.x).T[0])
    X = np.asarray(res.x)[None]
    # tight where a pointwise bound sets T: not for alpha > 0 (an interior optimum may set it)
    # nor with an E/T bound (an integral of the grid, which the certification leaves as it is)
    cost = ev.problem.cost
    assert_certified_and_tight(
        ev, X, np.array([res.T]), tight=cost.alpha == 0 and cost.et_max is None
    )


def test_trajectory_replays_at_the_certified_time():
    ev = evaluator("p7-carry")
    X = near_guess(ev, 16, seed=4)
    x = X[np.argmax(ev.evaluate(X).feasible)]
    tr = ev.trajectory(x, samples=FACTOR * 199 + 1)
    assert tr.T == pytest.approx(float(ev.certify(x).T[0]), rel=1e-12)
    assert np.max(np.abs(tr.tau) / ev.problem.limits.tau_max) <= 1.0 + TOLERANCE
    assert tr.phi.min() >= -PHI_TOLERANCE


# -- Pinocchio -------------------------------------------------------------------------------------
def pinocchio_worst(ev: Evaluator, x: np.ndarray, T: float, samples: int = 4001):
    """Largest |tau| / tau_max and least Phi of candidate x at T from Pinocchio on ``samples``
    points of [0, T] plus the knots of the time law."""
    par = ev.parametrisation
    cp = par.decode(x[None])
    prof = par.sample(cp, np.linspace(0.0, 1.0, samples))
    kn = par.at_knots(cp, prof)
    q, qx, qxx = (np.concatenate([getattr(prof, k), getattr(kn, k)], axis=1)[0]
                  for k in ("q", "q_xi", "q_xixi"))  # fmt: skip
    qd, qdd = qx / T, qxx / T**2
    pr = build(ev.robot)
    r = ev.robot
    worst, phi = 0.0, np.inf
    for k in range(len(q)):
        c, s = np.cos(q[k, 2]), np.sin(q[k, 2])
        nu = pr.nu_of(qd[k, 0] * c + qd[k, 1] * s, qd[k, 2], qd[k, 3:])
        nud = pr.nu_of(qdd[k, 0] * c + qdd[k, 1] * s, qdd[k, 2], qdd[k, 3:])
        tau = pr.tau(q[k], nu, nud)
        worst = max(worst, float(np.max(np.abs(tau) / ev.problem.limits.tau_max)))
        F, N = pr.force_moment(q[k], nu, nud)
        x0, y0 = -N[1] / F[2], N[0] / F[2]
        phi = min(phi, 1.0 - (x0 / r.zmp_a) ** 2 - (y0 / r.zmp_b) ** 2)
    return worst, phi


@pytest.mark.slow
def test_pinocchio_torques_and_zmp_at_the_certified_time():
    """p4-zmp (wmm2, stability on): an optimised candidate, whose grid T breaks a bound between
    samples per Pinocchio, meets every torque bound and Phi >= 0 at its certified T."""
    ev = evaluator("p4-zmp")
    x = np.asarray(optimised("p4-zmp").x)
    c = ev.certify(x)
    T_grid, T = float(ev.evaluate(x).T[0]), float(c.T[0])
    worst, phi = pinocchio_worst(ev, x, T)
    assert worst <= 1.0 + TOLERANCE and phi >= -PHI_TOLERANCE, (worst, phi)
    worst_g, phi_g = pinocchio_worst(ev, x, T_grid)
    assert T > T_grid and (worst_g > 1.0 + 1e-6 or phi_g < -1e-9), (worst_g, phi_g)


# -- what a run reports ----------------------------------------------------------------------------
class _Toy:
    """An evaluator whose certified cost is its grid cost times 1 + |x_1| / 100 (feasible where
    x_0 > -0.5), to check the Recorder's bookkeeping against a plain replay."""

    dim = 3
    problem = None

    def __init__(self):
        self.certified_rows = 0

    def initial_guess(self):
        return np.full(self.dim, 0.5)

    def _ev(self, X, factor):
        from wmm_gym.rpa.evaluator import Evaluation

        X = np.asarray(X, dtype=float)
        ok = X[:, 0] > -0.5
        c = 1.0 + np.sum(X**2, axis=1) * factor
        cost = np.where(ok, c, 1000.0 + np.abs(X[:, 0]))
        T = np.where(ok, c, np.nan)
        return Evaluation(cost=cost, T=T, J=T, feasible=ok, margins={}, violations={})

    def evaluate(self, X):
        return self._ev(X, 1.0)

    def certify(self, X):
        self.certified_rows += len(X)
        return self._ev(X, 1.0 + np.abs(np.asarray(X)[:, 1]) / 100)


def test_run_reports_the_best_certified_row_among_the_grid_improvements():
    toy = _Toy()
    res = optimisers.minimize("random", toy, budget=600, seed=3)
    # replay: every feasible row improving the least grid cost so far is certified; the result
    # is the least certified among them, and the history the running least at every call
    rng_rows = []
    grid_best, best = np.inf, (np.inf, None)
    for X in _batches_of_random(toy, 600, seed=3):
        e, c = toy.evaluate(X), toy.certify(X)
        for i in range(len(X)):  # rows of one call are measured against the previous calls
            if e.feasible[i] and e.cost[i] < grid_best and c.cost[i] < best[0]:
                best = (float(c.cost[i]), X[i])
        if e.feasible.any():
            grid_best = min(grid_best, float(e.cost[e.feasible].min()))
        rng_rows.append(best[0])
    assert res.T == best[0] and np.array_equal(res.x, best[1])
    np.testing.assert_array_equal(res.history.best_T, rng_rows)
    assert res.T == float(toy.certify(res.x[None]).T[0])


def _batches_of_random(toy, budget, seed):
    """The batches ``minimize("random", ...)`` evaluates (ask/tell replayed)."""
    opt = optimisers.get("random")(toy.dim, x0=toy.initial_guess(), seed=seed, budget=budget)
    done = 0
    while done < budget:
        X = opt.ask(min(opt.batch_size, budget - done))
        opt.tell(X, toy.evaluate(X).cost)
        done += len(X)
        yield X


@pytest.mark.parametrize("pid", ["p2", "p4-zmp"])
def test_channel_excess_equals_the_full_excess_of_that_channel(pid):
    """The zoom's one-channel excess gives the full table's numbers bit for bit (every kind of
    channel, stability included), so the located peaks do not change."""
    ev = evaluator(pid)
    cert = ev.certifier
    rng = np.random.default_rng(4)
    X = np.clip(ev.initial_guess() + rng.normal(0, 0.2, (6, ev.dim)), -1, 1)
    prof = ev.parametrisation.profiles(X)
    coef = dynamics.coefficients(ev.robot, prof.q, prof.q_xi, prof.q_xixi)
    u = rng.uniform(0.01, 0.5, 6)
    full = cert.excess(coef, u)  # (6, S, C)
    C = full.shape[2]
    assert C == 3 * cert.n + int(ev.problem.stability)
    rows = np.repeat(np.arange(6), C)
    channels = np.tile(np.arange(C), 6)
    got = cert.channel_excess(coefficient_rows(coef, rows), u[rows], channels)
    np.testing.assert_array_equal(got, full[rows, :, channels])
