"""The compiled clipper (wmm_gym.compiled.clipping) against the numpy reference and a scan.

Oracles: :class:`wmm_gym.rpa.clipping.Clipper` on the coefficient arrays of every shipped
problem (random candidates, the initial guess, candidates on the box's faces), and on the
synthetic cases of tests/rpa/test_clipping.py (every kind active, several stability windows,
bounded torque windows, windows that close by conflict, infeasible rows), whose admissible
windows are also checked against the brute-force scan in T of those tests. The evaluator with
``backend="compiled"`` against ``backend="numpy"`` on every shipped problem.
"""

from __future__ import annotations

import numpy as np
import pytest

import wmm_gym
from tests.compiled.shipped import shipped_problems
from tests.compiled.test_profiles import candidates
from tests.rpa.test_clipping import FEASIBLE, INFEASIBLE, XI, case, cost_for, scan_windows
from wmm_gym.compiled.clipping import Clipper as CompiledClipper
from wmm_gym.rpa import certify, constraints
from wmm_gym.rpa.clipping import KINDS, Clipper

PROBLEMS = shipped_problems()
RESULT_FIELDS = ("T", "J", "violation", "T_eval", "windows")
REPORT_FIELDS = ("windows", "violation", "margin")


def assert_same(got: np.ndarray, ref: np.ndarray, what: str, rtol: float = 1e-12) -> None:
    """Equal within rtol relative (absolute below 1), nan and inf where the reference has them."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert got.shape == ref.shape, f"{what}: shape {got.shape}, expected {ref.shape}"
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref), err_msg=what)
    np.testing.assert_array_equal(np.isposinf(got), np.isposinf(ref), err_msg=what)
    np.testing.assert_array_equal(np.isneginf(got), np.isneginf(ref), err_msg=what)
    ok = np.isfinite(ref)
    err = np.abs(got[ok] - ref[ok]) / np.maximum(np.abs(ref[ok]), 1.0)
    assert np.all(err <= rtol), f"{what}: worst relative difference {err.max():.3g}"


def assert_same_clip(got, ref) -> None:
    np.testing.assert_array_equal(got.feasible, ref.feasible)
    for f in RESULT_FIELDS:
        assert_same(getattr(got, f), getattr(ref, f), f)
    assert tuple(got.reports) == tuple(ref.reports) == KINDS
    for k in KINDS:
        for f in REPORT_FIELDS:
            assert_same(getattr(got.reports[k], f), getattr(ref.reports[k], f), f"{k}.{f}")


def problem_arrays(ev: wmm_gym.Evaluator, X: np.ndarray):
    """(clipper arguments, H_scale) of candidates X from the numpy stages."""
    par = ev.parametrisation
    cp = par.decode(X, trusted=True)
    prof = par.sample(cp)
    coef = certify.base_coefficients(ev.robot, prof, par.at_knots(cp, prof))
    H = constraints.stability_terms(coef) if ev.problem.stability else None
    return (coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H), ev._H_scale


@pytest.mark.parametrize("name", PROBLEMS)
def test_compiled_clipper_equals_the_reference_on_shipped_problems(name, evaluator):
    ev = evaluator(name)
    args, hs = problem_arrays(ev, candidates(ev, seed=2))
    p = ev.problem
    compiled = CompiledClipper(ev.parametrisation.xi, p.limits, p.cost, checks=ev.clipper.checks)
    assert_same_clip(compiled(*args, H_scale=hs), ev.clipper(*args, H_scale=hs))


def synthetic(kind: str, alpha: float, beta: float, seed: int = 1):
    c = case(kind, seed=seed)
    cost = cost_for(kind, c, alpha=alpha, beta=beta)
    args = (c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["H"])
    return c, cost, args


# (0.6, 0.4): J's cubic, the general case; the pure-time cost in the slow run
@pytest.mark.parametrize(
    "alpha, beta", [pytest.param(0.0, 0.0, marks=pytest.mark.slow), (0.6, 0.4)]
)
@pytest.mark.parametrize("kind", FEASIBLE + INFEASIBLE)
def test_synthetic_cases_equal_the_reference_and_the_scan(kind, alpha, beta):
    c, cost, args = synthetic(kind, alpha, beta)
    got = CompiledClipper(XI, c["limits"], cost)(*args, H_scale=c["H_scale"])
    assert_same_clip(got, Clipper(XI, c["limits"], cost)(*args, H_scale=c["H_scale"]))
    for b, wins in enumerate(scan_windows(c, cost)):
        w = got.windows[b][~np.isnan(got.windows[b, :, 0])]
        assert len(w) == len(wins) and bool(got.feasible[b]) == (len(wins) > 0)
        np.testing.assert_allclose(w, np.reshape(wins, (-1, 2)), rtol=1e-9)
    assert got.feasible.all() if kind in FEASIBLE else not got.feasible.any()


def test_rows_with_more_windows_than_the_capacity_run_again():
    """The stability case has four admissible windows per row: from a capacity of one, the
    kernel is run again with room for them, and the result is the reference's."""
    c, cost, args = synthetic("stability", 0.0, 0.0, seed=2)
    c["limits"] = case("stability", seed=2)["limits"]
    ref = Clipper(XI, c["limits"], cost)(*args, H_scale=c["H_scale"])
    compiled = CompiledClipper(XI, c["limits"], cost)
    compiled._capacity = 1
    got = compiled(*args, H_scale=c["H_scale"])
    assert (~np.isnan(ref.windows[..., 0])).sum(axis=1).max() > 1
    assert compiled._capacity > 1
    assert_same_clip(got, ref)


def test_a_mixed_batch_equals_its_rows_alone():
    """Feasible and infeasible rows together (the infeasible graded by the reference on those
    rows only) give each row's own result."""
    c, cost, args = synthetic("stability_bad", 0.0, 0.0)
    c2, _, args2 = synthetic("stability", 0.0, 0.0)
    mixed = tuple(np.concatenate([a, b]) for a, b in zip(args[:4], args2[:4], strict=True))
    H = tuple(np.concatenate([a, b]) for a, b in zip(args[4], args2[4], strict=True))
    hs = np.concatenate([c["H_scale"], c2["H_scale"]])
    compiled = CompiledClipper(XI, c["limits"], cost)
    got = compiled(*mixed, H, H_scale=hs)
    assert got.feasible.any() and not got.feasible.all()
    assert_same_clip(got, Clipper(XI, c["limits"], cost)(*mixed, H, H_scale=hs))


@pytest.mark.parametrize("name", PROBLEMS)
def test_compiled_evaluator_equals_the_numpy_one(name, evaluator):
    """Feasibility identical; T, J, cost and margins of the feasible rows within 1e-12. An
    infeasible row's least-violating T comes from a grid-and-zoom search (tests/rpa) that
    locates its least to about 1e-7 of a cell: profiles equal to rounding may move it by that
    much, and its margins (taken there) with it, while the least violation itself moves less
    (the search's value is flat at its least)."""
    ref_ev = evaluator(name)
    ev = wmm_gym.Evaluator(name, backend="compiled")
    X = candidates(ref_ev, seed=4)
    got, ref = ev.evaluate(X), ref_ev.evaluate(X)
    np.testing.assert_array_equal(got.feasible, ref.feasible)
    f, bad = ref.feasible, ~ref.feasible
    for k in ("cost", "T", "J", "T_eval"):
        assert_same(getattr(got, k)[f], getattr(ref, k)[f], k)
    assert_same(got.cost[bad], ref.cost[bad], "graded cost", rtol=1e-10)
    assert_same(got.T_eval[bad], ref.T_eval[bad], "T_eval of infeasible rows", rtol=1e-5)
    for k in ref.margins:
        assert_same(got.margins[k][f], ref.margins[k][f], f"margin {k}")
        assert_same(got.margins[k][bad], ref.margins[k][bad], f"margin {k}", rtol=1e-5)
        assert_same(got.violations[k], ref.violations[k], f"violation {k}", rtol=1e-10)
