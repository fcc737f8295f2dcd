"""The constraint registry, ``wmm_gym.rpa.constraints``.

Oracles: the time-scaling kinds' per-sample excess at u against the bounds evaluated directly in
T (``direct_excess`` of the clipping tests: velocities nu_xi / T, accelerations nu_xixi / T^2,
torques D / T^2 + Q, stability H0 + H2 / T^2 + H4 / T^4, E/T by the trapezoid rule); the
clipper's margins against minus the largest excess at T_eval; the graded cost against its
definition; and a constraint added to the registry reaching the evaluation with nothing else
changed.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.rpa.test_clipping import XI, case, direct_excess, et_cost
from wmm_gym.rpa import constraints
from wmm_gym.rpa.clipping import Clipper
from wmm_gym.rpa.constraints import (
    CHECKS,
    INFEASIBLE_COST,
    KINDS,
    NAMES,
    REGISTRY,
    TIME_SCALING,
    Check,
    graded_cost,
)
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks.problem import Cost

ALL = (
    "joint",
    "curvature",
    "collision",
    "floor",
    "reach",
    "velocity",
    "acceleration",
    "torque",
    "stability",
    "et",
    "rest",
    "duration",
)


def test_registry_declares_every_constraint_once():
    assert NAMES == ALL
    assert len(set(NAMES)) == len(NAMES)
    assert KINDS == ("velocity", "acceleration", "torque", "stability", "et")
    assert {k.name for k in TIME_SCALING} | {k.name for k in CHECKS} == set(NAMES)
    for k in REGISTRY:
        assert k.units in ("m", "normalised") and k.label, k
        assert k.grading in ("geometric", "time", "duration"), k
        assert (k.grading == "time") == (k in TIME_SCALING), k
    assert constraints.UNITS["collision"] == "m" and constraints.UNITS["torque"] == "normalised"
    assert constraints.get("torque") is TIME_SCALING[2]
    with pytest.raises(ValueError, match=r"unknown constraint 'nope'; expected one of \('joint'"):
        constraints.get("nope")


def test_evaluation_and_clip_result_follow_the_registry():
    ev = Evaluator("p1")
    e = ev.evaluate(ev.initial_guess())
    assert list(e.margins) == list(e.violations) == list(NAMES)
    c = case("velocity", seed=1, B=2)
    r = Clipper(XI, c["limits"], Cost())(c["nu_xi"], c["nu_xixi"], c["D"], c["Q"])
    assert list(r.margins) == list(r.violations) == list(KINDS)


def _setup(kind: str, seed: int):
    c = case(kind, seed=seed, B=5)
    cost = et_cost(c) if kind == "et" else Cost()
    clipper = Clipper(XI, c["limits"], cost)
    coefs = clipper.coefficients(
        c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["H"], H_scale=c["H_scale"]
    )
    return c, cost, clipper, coefs


@pytest.mark.parametrize(
    "kind", ["velocity", "acceleration", "torque", "asymmetric", "stability", "stability_bad", "et"]
)
def test_excess_at_u_matches_the_bounds_evaluated_in_T(kind):
    c, cost, _, coefs = _setup(kind, seed=4)
    B = c["D"].shape[0]
    rng = np.random.default_rng(5)
    for T in (rng.uniform(0.3, 3.0, B), np.full(B, 0.05), np.full(B, 40.0)):
        u = 1.0 / T**2
        direct = direct_excess(c, cost, T[:, None])
        checked = 0
        for k in TIME_SCALING:
            if not k.enabled(coefs):
                assert np.all(k.margin(coefs, u) == np.inf), k.name
                continue
            e = k.excess(coefs, u)
            assert e.shape == ((B, 1) if k.name == "et" else (B, XI.size)), k.name
            np.testing.assert_allclose(
                e.max(axis=1), direct[k.name][:, 0], rtol=1e-10, atol=1e-12, err_msg=k.name
            )
            # the fast margin (per-joint extremes) is minus the largest excess
            np.testing.assert_allclose(
                k.margin(coefs, u), -e.max(axis=1), rtol=1e-13, atol=1e-14, err_msg=k.name
            )
            checked += 1
        assert checked == 3 + (c["H"] is not None) + (cost.et_max is not None)


@pytest.mark.parametrize("kind", ["torque_fast", "conflict", "stability_bad", "et", "gravity"])
def test_clip_margins_are_minus_the_largest_excess_at_T_eval(kind):
    c, cost, clipper, coefs = _setup(kind, seed=6)
    r = clipper(c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["H"], H_scale=c["H_scale"])
    assert (~r.feasible).any() or kind == "et"  # et: margins at T*, some exactly 0
    with np.errstate(divide="ignore"):
        u = 1.0 / r.T_eval**2
    for k in TIME_SCALING:
        if k.enabled(coefs):
            want = -k.excess(coefs, u).max(axis=1)
            np.testing.assert_allclose(r.bound(k.name).margin, want, rtol=1e-12, atol=1e-14)


def test_excess_on_other_samples_for_checks_between_the_grid_points():
    """A certifier asks for the excess on arrays of another number of samples: the bounds are
    tiled to it; E/T (an integral on the clipper's grid) is then off."""
    c, cost, clipper, coefs = _setup("et", seed=8)
    fine = [np.concatenate([a, a[:, ::-1]], axis=1) for a in (c["nu_xi"], c["nu_xixi"], c["D"])]
    Q = np.concatenate([c["Q"], c["Q"][:, ::-1]], axis=1)
    other = clipper.coefficients(fine[0], fine[1], fine[2], Q)
    u = np.full(c["D"].shape[0], 0.7)
    assert not constraints.get("et").enabled(other)
    for name in ("velocity", "acceleration", "torque"):
        k = constraints.get(name)
        e = k.excess(other, u)
        assert e.shape == (c["D"].shape[0], 2 * XI.size)
        np.testing.assert_array_equal(e[:, : XI.size], k.excess(coefs, u))
        np.testing.assert_array_equal(e[:, XI.size :], k.excess(coefs, u)[:, ::-1])


def test_graded_cost_is_its_definition():
    rng = np.random.default_rng(0)
    viol = {k: rng.uniform(0.0, 1.0, 7) for k in NAMES}
    t = rng.uniform(0.0, 1.0, 7)
    geometric = sum(viol[k] for k in ("joint", "curvature", "collision", "floor", "reach", "rest"))
    want = INFEASIBLE_COST + 10.0 * geometric + t + viol["duration"]
    np.testing.assert_allclose(graded_cost(viol, t), want, rtol=1e-15)


def test_a_new_check_is_one_object(monkeypatch):
    """Appending a Check to the registry adds its margin and violation to every evaluation, makes
    violating candidates infeasible and grades them by 10 x its violation."""

    class Clearance(Check):
        def measure(self, st):
            m = np.minimum(st.collision.obstacle_margin, st.collision.self_margin) - 5.0
            return m, np.maximum(-m, 0.0)

    ev = Evaluator("p2")
    rng = np.random.default_rng(1)
    X = np.clip(ev.initial_guess() + rng.normal(0.0, 0.05, (8, ev.dim)), -1, 1)
    before = ev.evaluate(X)
    assert before.feasible.any()
    new = Clearance("clearance", "m", "5 m clear of every obstacle", "geometric")
    monkeypatch.setattr(constraints, "REGISTRY", (*REGISTRY, new))
    monkeypatch.setattr(constraints, "CHECKS", (*CHECKS, new))
    after = ev.evaluate(X)
    assert list(after.margins) == [*NAMES, "clearance"]
    v = after.violations["clearance"]
    assert np.all(v > 0) and not after.feasible.any()
    assert all("clearance" in after.failed(i) for i in range(len(X)))
    f = before.feasible
    np.testing.assert_allclose(after.cost[f], INFEASIBLE_COST + 10.0 * v[f], rtol=1e-12)
    np.testing.assert_allclose(after.cost[~f], before.cost[~f] + 10.0 * v[~f], rtol=1e-12)
    for k in NAMES:
        np.testing.assert_array_equal(after.margins[k], before.margins[k])
