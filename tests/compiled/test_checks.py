"""The compiled checks (wmm_gym.compiled.checks) against the registry's own ``measure``.

On every shipped problem, for random candidates, the initial guess and candidates on the box's
faces (arm nodes on their joint bounds: the rounding at the edge), with the numpy stages.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import wmm_gym
from tests.compiled.shipped import shipped_problems
from tests.compiled.test_profiles import candidates
from wmm_gym.compiled import checks
from wmm_gym.rpa import certify, constraints

PROBLEMS = shipped_problems()


def stages(ev: wmm_gym.Evaluator, X: np.ndarray) -> constraints.Stages:
    par, p = ev.parametrisation, ev.problem
    cp = par.decode(X, trusted=True)
    prof = par.sample(cp)
    coef = certify.base_coefficients(ev.robot, prof, par.at_knots(cp, prof))
    H = constraints.stability_terms(coef) if p.stability else None
    clip = ev.clipper(coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H, H_scale=ev._H_scale)
    rep = ev.collision_model.margins(prof.q[:, ev._collision_rows])
    return constraints.Stages(p, prof, rep, coef, clip)


def assert_checks_equal(st: constraints.Stages) -> None:
    got = checks.measure(st)
    assert set(got) == set(checks.COMPILED)
    for name in checks.COMPILED:
        ref = constraints.get(name).measure(st)  # type: ignore[union-attr]
        for g, r, what in zip(got[name], ref, ("margin", "violation"), strict=True):
            np.testing.assert_array_equal(g, r, err_msg=f"{name} {what}")


@pytest.mark.parametrize("name", PROBLEMS)
def test_compiled_checks_equal_the_registry(name, evaluator):
    ev = evaluator(name)
    assert_checks_equal(stages(ev, candidates(ev, seed=7)))


def test_a_finite_curvature_bound_and_violated_rest(evaluator):
    """The branches the shipped problems may leave out: a finite curvature bound that some
    rows break, and torque bounds that gravity breaks at the ends."""
    ev = evaluator("p7")
    st = stages(ev, candidates(ev, seed=8))
    kmax = float(np.median(np.abs(st.profiles.curvature).max(axis=1)))
    tau = np.maximum(np.abs(st.dynamics.Q_tau[:, 0]).max(axis=0) * 0.5, 0.1)
    lim = dataclasses.replace(st.problem.limits, curvature_max=kmax, tau_min=-tau, tau_max=tau)
    st = dataclasses.replace(st, problem=dataclasses.replace(st.problem, limits=lim))
    m_curv, _ = checks.measure(st)["curvature"]
    m_rest, _ = checks.measure(st)["rest"]
    assert (m_curv < 0).any() and (m_curv > 0).any() and (m_rest < 0).any()
    assert_checks_equal(st)
