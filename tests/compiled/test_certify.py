"""The compiled certification's peak search (wmm_gym.compiled.certify) against the reference's
(:meth:`wmm_gym.rpa.certify.Certifier._peaks`: its excess, then its brackets): the same
brackets, bit for bit and in the same order, on the samples of real candidates with located
points padded as the rounds pad them, a stability-free, an ellipse and a polygon region."""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.compiled.certify import Certifier
from wmm_gym.rpa import certify as ref


@pytest.mark.parametrize("name", ["p2", "p4-zmp", "mm7-shelf"])
def test_compiled_peaks_equal_the_reference(name, evaluator):
    ev = evaluator(name)
    rng = np.random.default_rng(2)
    X = np.clip(ev.initial_guess() + rng.normal(0.0, 0.3, (12, ev.dim)), -1.0, 1.0)
    par = ev.parametrisation
    cp = par.decode(X, trusted=True)
    prof = par.sample(cp)
    knots = par.at_knots(cp, prof)
    base = ref.base_coefficients(ev.robot, prof, knots, ev.coefficients)
    B = len(X)
    # located points: up to three per row, 0 the padding of rows with fewer (as _scatter)
    pts = np.where(rng.uniform(size=(B, 3)) < 0.6, rng.uniform(0.0, 1.0, (B, 3)), 0.0)
    extra = ref._padded(ev.coefficients(ev.robot, *_at(par, cp, pts)), pts > 0, base)
    coef = ref._join(base, extra)
    xs = np.concatenate([np.broadcast_to(prof.xi, (B, prof.xi.size)), knots.xi,
                         np.where(pts > 0, pts, np.inf)], axis=1)  # fmt: skip
    args = (ev.problem, par, ev._H_scale)
    mine, theirs = Certifier(*args), ref.Certifier(*args)
    live = np.flatnonzero(rng.uniform(size=B) < 0.8)
    # travel times where bounds are active: the grid's own T, and shorter (more peaks)
    T = ev.clipper(base.nu_xi, base.nu_xixi, base.D_tau, base.Q_tau,
                   ref.stability_terms(base) if ev.problem.stability else None,
                   H_scale=ev._H_scale).T  # fmt: skip
    T = np.where(np.isfinite(T), T, 5.0)
    found = 0
    for scale, near in ((1.0, ref.NEAR), (0.7, 1e-3), (1.3, ref.NEAR)):
        u = 1.0 / (scale * T) ** 2
        got = mine._peaks(coef, u, xs, live, near)
        want = theirs._peaks(coef, u, xs, live, near)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
        found += got[0].size
    assert found > 0  # the case is exercised


def _at(par, cp, pts):
    p = par.at_xi(cp, pts)
    return p.q, p.q_xi, p.q_xixi
