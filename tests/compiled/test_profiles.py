"""The compiled profiles (wmm_gym.compiled.profiles) against the numpy reference.

The oracle is :class:`wmm_gym.rpa.profiles.Parametrisation` itself (decode, sample, at_knots),
on every shipped problem, for random candidates, the initial guess and candidates on the box's
faces and corners; the motion basis's pieces against scipy's B-splines for other node counts
and degrees than the shipped problems use.
"""

from __future__ import annotations

import numpy as np
import pytest

import wmm_gym
from tests.compiled.shipped import shipped_problems
from wmm_gym.compiled.profiles import CompiledProfiles, motion_pieces
from wmm_gym.rpa.profiles import MotionBasis

PROBLEMS = shipped_problems()
CP_FIELDS = ("motion", "platform", "arm", "goal_q", "ee_goal", "residual")
PROFILE_FIELDS = ("xi", "lam", "lam_xi", "lam_xixi", "q", "q_xi", "q_xixi", "curvature")


def assert_close(got: np.ndarray, ref: np.ndarray, what: str, rtol: float = 1e-12) -> None:
    """|got - ref| <= rtol times the scale of each row's coordinate over its samples (at least
    1): a heading's second derivative near a cusp of the path reaches 1e4 and its rounding
    with it, where the samples around it are of order 1."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert got.shape == ref.shape, what
    scale = np.abs(ref)
    if ref.ndim >= 2:
        scale = np.max(scale, axis=1, keepdims=True)
    err = np.abs(got - ref) / np.maximum(scale, 1.0)
    worst = np.unravel_index(err.argmax(), err.shape)
    assert np.all(err <= rtol), f"{what}: worst {err.max():.3g} at {worst}"


def candidates(ev: wmm_gym.Evaluator, seed: int = 0) -> np.ndarray:
    """Random rows, the initial guess, box corners, and rows with single faces at +-1."""
    rng = np.random.default_rng(seed)
    d = ev.dim
    faces = rng.uniform(-1, 1, (4, d))
    faces[0, ::2], faces[1, 1::2], faces[2, :], faces[3, :] = 1.0, -1.0, 1.0, -1.0
    corners = np.sign(rng.uniform(-1, 1, (3, d)))
    return np.vstack([rng.uniform(-1, 1, (8, d)), ev.initial_guess(), faces, corners])


@pytest.mark.parametrize("name", PROBLEMS)
def test_compiled_profiles_equal_the_numpy_path(name, evaluator):
    ev = evaluator(name)
    par = ev.parametrisation
    X = candidates(ev)
    cp = par.decode(X, trusted=True)
    prof = par.sample(cp)
    knots = par.at_knots(cp, prof)
    cp_c, prof_c, knots_c = CompiledProfiles(par)(X)
    for f in CP_FIELDS:
        assert_close(getattr(cp_c, f), getattr(cp, f), f"control points {f}")
    for f in PROFILE_FIELDS:
        assert_close(getattr(prof_c, f), getattr(prof, f), f"grid {f}")
        assert_close(getattr(knots_c, f), getattr(knots, f), f"knots {f}")
    for p in (prof_c, knots_c):
        np.testing.assert_array_equal(p.goal_q, cp.goal_q)
        np.testing.assert_array_equal(p.residual, cp.residual)


@pytest.mark.parametrize("name", ["p2", "p4-zmp", "mm7-shelf"])
def test_compiled_profiles_at_points_equal_at_xi(name, evaluator):
    """at_xi at each row's own points (the certification's zoom), lambda given at some."""
    ev = evaluator(name)
    par = ev.parametrisation
    X = candidates(ev, seed=7)
    cp = par.decode(X, trusted=True)
    rng = np.random.default_rng(1)
    xs = np.sort(rng.uniform(0.0, 1.0, (len(X), 17)), axis=1)
    xs[:, 0], xs[:, -1] = 0.0, 1.0
    lam = np.where(rng.uniform(size=xs.shape) < 0.3, rng.uniform(0.0, 1.0, xs.shape), np.nan)
    comp = CompiledProfiles(par)
    for given in (None, lam):
        ref, got = par.at_xi(cp, xs, given), comp.at_xi(cp, xs, given)
        for f in PROFILE_FIELDS:
            assert_close(getattr(got, f), getattr(ref, f), f"at points {f}")
        np.testing.assert_array_equal(got.goal_q, cp.goal_q)


def test_a_row_does_not_depend_on_its_batch(evaluator):
    """Each row is computed alone: one candidate gives the same bits as within a batch."""
    ev = evaluator("p2")
    comp = CompiledProfiles(ev.parametrisation)
    X = candidates(ev, seed=3)
    _, prof, knots = comp(X)
    for i in (0, 8, len(X) - 1):
        _, p1, k1 = comp(X[i : i + 1])
        for f in PROFILE_FIELDS[1:]:
            np.testing.assert_array_equal(getattr(p1, f)[0], getattr(prof, f)[i], err_msg=f)
            np.testing.assert_array_equal(getattr(k1, f)[0], getattr(knots, f)[i], err_msg=f)


def test_headings_that_wind_are_unwrapped_like_numpy(evaluator):
    """Candidates whose heading leaves (-pi, pi] on the grid: the same branch as np.unwrap."""
    ev = evaluator("p2")
    par, comp = ev.parametrisation, CompiledProfiles(ev.parametrisation)
    X = np.sign(np.random.default_rng(5).uniform(-1, 1, (200, ev.dim)))
    ref = par.sample(par.decode(X, trusted=True)).q[..., 2]
    wound = np.any(np.abs(ref) > np.pi, axis=1)
    assert wound.any()  # the case is exercised
    assert_close(comp(X[wound])[1].q[..., 2], ref[wound], "unwrapped heading")


@pytest.mark.parametrize("nm, degree", [(1, 1), (1, 2), (2, 2), (3, 3), (5, 2), (6, 3)])
def test_motion_pieces_equal_scipy_bsplines(nm, degree):
    """S, s, s' of every interior basis from the pieces equal MotionBasis.matrices (scipy)."""
    basis = MotionBasis(nm, degree)
    breaks, C = motion_pieces(basis)
    xi = np.concatenate([np.random.default_rng(nm).uniform(0, 1, 50), breaks])
    ref = basis.matrices(xi)  # (3, nm, S)
    k = np.clip(np.searchsorted(breaks, xi, side="right") - 1, 0, breaks.size - 2)
    r = xi - breaks[k]
    got = np.zeros_like(ref)
    for p in range(C.shape[1]):
        got += np.moveaxis(C[k, p], 0, -1) * r**p
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-13)
