"""Tests of wmm_gym.rpa.profiles: x <-> control points, sampled profiles and their derivatives.

Oracles: scipy's BSpline (the path splines), central finite differences (the xi-derivatives),
three-point (Menger) curvature, wmm_gym.model.kinematics.ee_state (MPP goals); one-sided
differences of lambda'' (the motion knots' kinks); the shared-grid sampler (per-row points).
Problems are built from the dataclasses (``make_problem``), independently of the loader.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import BSpline

from wmm_gym.model.kinematics import ee_state
from wmm_gym.model.robot import load_robot
from wmm_gym.rpa.corridor import default_parametrisation
from wmm_gym.rpa.goal import nominal_at
from wmm_gym.rpa.profiles import Parametrisation
from wmm_gym.tasks.problem import Cost, Discretisation, Goal, Limits, Obstacle, Problem

D = np.deg2rad


def cfg(x, y, *deg) -> np.ndarray:
    """A configuration (x, y, theta, qa...) from metres and degrees."""
    return np.array([x, y, *D(deg)], dtype=float)


def square(x0, y0, x1, y1, **kw) -> Obstacle:
    return Obstacle("polygon", vertices=np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), **kw)


def make_problem(
    id: str,
    robot: str,
    floor,
    obstacles,
    start,
    goal: Goal,
    disc: Discretisation | None = None,
    milestones=None,
) -> Problem:
    r = load_robot(robot)
    inf = np.full(r.ntau, np.inf)
    limits = Limits(
        qa_min=r.qa_min, qa_max=r.qa_max, v_min=-inf, v_max=inf, a_min=-inf, a_max=inf,
        tau_min=-r.tau_max, tau_max=r.tau_max,
    )  # fmt: skip
    return Problem(
        id=id, description="test", robot=r, floor=tuple(float(f) for f in floor),
        obstacles=tuple(obstacles), start=np.asarray(start, float), goal=goal, limits=limits,
        stability=False, cost=Cost(), discretisation=disc or Discretisation(),
        milestones=None if milestones is None else np.asarray(milestones, float),
    )  # fmt: skip


P4_TRIANGLES = [
    Obstacle("polygon", vertices=np.array([[0.0, 3.5], [3.5, 3.5], [0.0, 5.5]])),
    Obstacle("polygon", vertices=np.array([[8.0, 3.5], [8.0, 5.5], [4.5, 5.5]])),
]


def problems() -> dict[str, Problem]:
    """p1, a p2-like GPP layout, p5a/p5b-like MPP tasks, a p7-like wmm3 task, a wmm3 MPP task."""
    p2_obstacles = [
        square(4.5, 0.0, 8.0, 3.5),
        Obstacle("circle", center=np.array([4.0, 4.0]), radius=0.5),
    ]
    ee = np.array([1.222, 7.071, 0.65, D(135.0), 0.0, 0.0])
    no_free = np.zeros(6, bool)
    yaw_free = no_free.copy()
    yaw_free[3] = True
    mpp_disc = Discretisation(arm_nodes=6)
    return {
        "p1": make_problem(
            "p1", "wmm1", (6, 6), [], cfg(1, 1, 45, -20), Goal("config", q=cfg(5, 5, 45, 20))
        ),
        "p2": make_problem(
            "p2", "wmm2", (8, 7), p2_obstacles, cfg(1.0, 0.7, 0, 0, -90),
            Goal("config", q=cfg(7.2, 4.5, 0, 0, -90)),
        ),
        "p5a": make_problem(
            "p5a", "wmm2", (8, 8), P4_TRIANGLES, cfg(1.3, 2.3, 0, 0, 90),
            Goal("ee", ee=ee, free=no_free), mpp_disc,
        ),
        "p5b": make_problem(
            "p5b", "wmm2", (8, 8), P4_TRIANGLES, cfg(1.3, 2.3, 0, 0, 90),
            Goal("ee", ee=ee, free=yaw_free), mpp_disc,
        ),
        "p7": make_problem(
            "p7", "wmm3", (6, 6), [square(1.6, 2.3, 2.9, 3.7, z_max=2.0)],
            cfg(1.0, 0.5, 90, 90, -45, 45), Goal("config", q=cfg(3.5, 5.5, 90, 90, 0, 0)),
        ),
        "w3mpp": make_problem(
            "w3mpp", "wmm3", (6, 6), [], cfg(1.0, 0.5, 90, 90, -45, 45),
            Goal("ee", ee=np.array([4.0, 4.0, 0.9, D(30.0), D(20.0), 0.0]), free=no_free),
        ),
    }  # fmt: skip


PROBLEMS = problems()
NAMES = list(PROBLEMS)
CENTRES = {}  # one corridor per problem (the default centres need the roadmap)


def par_of(name: str) -> Parametrisation:
    if name not in CENTRES:
        CENTRES[name] = default_parametrisation(PROBLEMS[name]).centres
    return Parametrisation(PROBLEMS[name], CENTRES[name], nominal_at(PROBLEMS[name]))


def random_x(par: Parametrisation, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, par.dim))


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


# -- parametrisation ------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_round_trip_x_control_points_x(name):
    par = par_of(name)
    X = np.vstack([random_x(par, 50), np.ones(par.dim), -np.ones(par.dim), np.zeros(par.dim)])
    cp = par.decode(X)
    back = par.encode(cp)
    L = par.layout
    moved = np.zeros(par.dim, dtype=bool)
    moved[L.goal_arm] = np.asarray(PROBLEMS[name].goal.free)[[2, 4, 5]].sum() < 3 if (
        PROBLEMS[name].is_mpp) else False
    # the final arm configuration is moved onto a fixed z, pitch or roll: there the round trip
    # is from control points to x and back (a configuration on the target stays as it is)
    np.testing.assert_allclose(back[:, ~moved], X[:, ~moved], atol=1e-12)
    on = np.max(np.abs(cp.residual), axis=1) <= 1e-13
    again = par.decode(back[on])
    np.testing.assert_allclose(again.goal_q, cp.goal_q[on], atol=1e-12)
    assert on.all() or name == "w3mpp"  # w3mpp's pitch is out of the arm's reach


@pytest.mark.parametrize("name", NAMES)
def test_layout_covers_x_once(name):
    par = par_of(name)
    p = PROBLEMS[name]
    L, na, disc = par.layout, p.robot.na, p.discretisation
    sizes = {
        "motion": disc.nm, "platform": 2 * disc.platform_nodes, "arm": na * disc.arm_nodes,
        "goal_arm": na if p.is_mpp else 0,
        "goal_ee": int(np.sum(p.goal.free[[0, 1, 3]])) if p.is_mpp else 0,
    }  # fmt: skip
    stops = 0
    for key, size in sizes.items():
        sl = getattr(L, key)
        assert sl.start == stops and sl.stop - sl.start == size, key
        stops = sl.stop
    assert par.dim == stops


def test_decoded_control_points_fix_the_boundary_and_respect_boxes():
    par = par_of("p2")
    p = PROBLEMS["p2"]
    cp = par.decode(random_x(par, 40))
    s, g = p.start, p.goal.q
    np.testing.assert_allclose(cp.platform[:, 0], np.broadcast_to(s[:2], (40, 2)))
    np.testing.assert_allclose(cp.platform[:, -1], np.broadcast_to(g[:2], (40, 2)))
    d_start = cp.platform[:, 1] - cp.platform[:, 0]
    d_goal = cp.platform[:, -1] - cp.platform[:, -2]
    np.testing.assert_allclose(np.arctan2(d_start[:, 1], d_start[:, 0]), s[2], atol=1e-12)
    np.testing.assert_allclose(np.arctan2(d_goal[:, 1], d_goal[:, 0]), g[2], atol=1e-12)
    nodes = cp.platform[:, 2:-2]
    hw = p.discretisation.corridor_half_width
    assert np.all(np.abs(nodes - par.centres) <= hw + 1e-12)
    assert np.all((nodes >= 0) & (nodes <= np.array(p.floor)))
    np.testing.assert_allclose(cp.arm[:, 0], np.broadcast_to(s[3:], (40, 2)))
    np.testing.assert_allclose(cp.arm[:, -1], np.broadcast_to(g[3:], (40, 2)))
    assert np.all((cp.arm >= p.robot.qa_min - 1e-12) & (cp.arm <= p.robot.qa_max + 1e-12))


def test_x_outside_the_box_is_clipped_and_non_finite_raises():
    par = par_of("p2")
    X = random_x(par, 5) * 3.0
    a, b = par.profiles(X), par.profiles(np.clip(X, -1, 1))
    np.testing.assert_array_equal(a.q, b.q)
    for bad in (np.nan, np.inf, -np.inf):
        Y = np.zeros((2, par.dim))
        Y[1, 4] = bad
        with pytest.raises(ValueError, match=r"x must be finite: NaN or inf at indices \[\[1, 4"):
            par.profiles(Y)
    with pytest.raises(ValueError, match="shape"):
        par.decode(np.zeros((2, par.dim + 1)))
    with pytest.raises(ValueError, match="xi"):
        par.profiles(X, xi=np.array([0.5, 0.2]))


def test_bad_centres_raise():
    with pytest.raises(ValueError, match="centres"):
        Parametrisation(PROBLEMS["p2"], np.full((7, 2), 100.0), nominal_at(PROBLEMS["p2"]))


# -- the splines against scipy ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["p2", "p7"])
def test_paths_equal_scipy_bsplines_at_lambda(name):
    par = par_of(name)
    X = random_x(par, 6, seed=3)
    cp, pr = par.decode(X), par.profiles(X)
    k = par.platform.order - 1
    for b in range(len(X)):
        spl = BSpline(par.platform.knots, cp.platform[b], k)
        np.testing.assert_allclose(pr.q[b, :, :2], spl(pr.lam[b]), atol=1e-12)
        arm = BSpline(par.arm.knots, cp.arm[b], par.arm.order - 1)
        np.testing.assert_allclose(pr.q[b, :, 3:], arm(pr.lam[b]), atol=1e-12)
        np.testing.assert_allclose(
            pr.q_xi[b, :, 3:], arm.derivative(1)(pr.lam[b]) * pr.lam_xi[b, :, None], atol=1e-10
        )
        u = np.random.default_rng(b).uniform(0, 1, (1, 50))
        ours = par.platform.derivatives(cp.platform[b : b + 1], u)  # (4, 2, 1, 50)
        for m in range(4):
            np.testing.assert_allclose(
                ours[m, :, 0].T, spl.derivative(m)(u[0]) if m else spl(u[0]), atol=1e-9
            )


# -- boundary conditions, monotonicity, nonholonomy -----------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_boundary_conditions(name):
    par = par_of(name)
    p = PROBLEMS[name]
    pr = par.profiles(random_x(par, 30, seed=1))
    np.testing.assert_array_equal(pr.lam[:, 0], 0.0)
    np.testing.assert_array_equal(pr.lam[:, -1], 1.0)
    np.testing.assert_allclose(pr.q[:, 0], np.broadcast_to(p.start, pr.q[:, 0].shape), atol=1e-12)
    np.testing.assert_array_equal(pr.q[:, 0, 2], p.start[2])  # exactly the start heading
    end, goal = pr.q[:, -1], pr.goal_q
    np.testing.assert_allclose(end[:, [0, 1]], goal[:, [0, 1]], atol=1e-12)
    np.testing.assert_allclose(end[:, 3:], goal[:, 3:], atol=1e-12)
    np.testing.assert_allclose(wrap(end[:, 2] - goal[:, 2]), 0.0, atol=1e-9)
    if not p.is_mpp:
        np.testing.assert_allclose(goal, np.broadcast_to(p.goal.q, goal.shape))
    for i in (0, -1):  # eqs. (6b), (10c)
        np.testing.assert_array_equal(pr.lam_xi[:, i], 0.0)
        np.testing.assert_allclose(pr.q_xi[:, i], 0.0, atol=1e-12)


@pytest.mark.parametrize("nm", [1, 2, 3, 6])
def test_motion_profile_is_monotone_even_at_the_corners(nm):
    p = PROBLEMS["p2"]
    import dataclasses

    p = dataclasses.replace(p, discretisation=dataclasses.replace(p.discretisation, nm=nm))
    par = Parametrisation(p, par_of("p2").centres, nominal_at(p))
    corners = np.array(list(itertools.product([-1.0, 1.0], repeat=nm)))
    X = np.zeros((len(corners) + 200, par.dim))
    X[: len(corners), par.layout.motion] = corners
    X[len(corners) :] = random_x(par, 200, seed=nm)
    xi = np.linspace(0, 1, 2001)
    pr = par.profiles(X, xi)
    assert np.all(pr.lam_xi[:, 1:-1] > 0)  # eq. (10b)
    assert np.all(np.diff(pr.lam, axis=1) > 0)
    # lambda integrates lambda' (trapezoid on the fine grid)
    integral = np.concatenate(
        [np.zeros((len(X), 1)), np.cumsum(0.5 * (pr.lam_xi[:, 1:] + pr.lam_xi[:, :-1]), 1)], 1
    ) * (xi[1] - xi[0])
    np.testing.assert_allclose(integral, pr.lam, atol=1e-5)


def test_default_motion_is_a_symmetric_bell():
    par = par_of("p2")
    xi = np.linspace(0, 1, 201)
    pr = par.profiles(np.zeros(par.dim), xi)
    v = pr.lam_xi[0]
    np.testing.assert_allclose(v, v[::-1], atol=1e-12)
    np.testing.assert_allclose(pr.lam[0] + pr.lam[0, ::-1], 1.0, atol=1e-12)
    # unimodal: rises to its peak at xi = 1/2 (a plateau is allowed with the quadratic speed spline)
    assert v[100] == pytest.approx(v.max(), abs=1e-12)
    assert np.all(np.diff(v[:101]) > -1e-12) and np.all(np.diff(v[100:]) < 1e-12)
    assert v[50] > 0.5 * v[100] and v[0] == 0.0


@pytest.mark.parametrize("name", NAMES)
def test_nonholonomic_constraint_holds_at_every_sample(name):
    par = par_of(name)
    pr = par.profiles(random_x(par, 40, seed=2))
    th = pr.q[..., 2]
    lateral = -pr.q_xi[..., 0] * np.sin(th) + pr.q_xi[..., 1] * np.cos(th)  # eq. (1)
    scale = np.abs(pr.q_xi[..., :2]).max()
    np.testing.assert_allclose(lateral, 0.0, atol=1e-13 * scale)
    # and the platform drives forwards: speed along the heading >= 0
    forward = pr.q_xi[..., 0] * np.cos(th) + pr.q_xi[..., 1] * np.sin(th)
    assert np.all(forward >= -1e-13 * scale)


def test_straight_corridor_gives_a_straight_uniform_path():
    """p1 with nodes at the corridor centres: the straight line, heading constant 45 deg."""
    par = par_of("p1")
    cp = par.decode(np.zeros((1, par.dim)))
    plat = cp.platform.copy()
    plat[:, 2:-2] = par.centres
    cp = type(cp)(cp.motion, plat, cp.arm, cp.goal_q, cp.ee_goal, cp.residual)
    pr = par.sample(cp)
    np.testing.assert_allclose(pr.curvature, 0.0, atol=1e-10)
    np.testing.assert_allclose(pr.q[0, :, 2], D(45.0), atol=1e-12)
    np.testing.assert_allclose(pr.q[0, :, 0], pr.q[0, :, 1], atol=1e-12)
    # uniform parametrisation: the position moves linearly with lambda
    np.testing.assert_allclose(pr.q[0, :, 0], 1.0 + 4.0 * pr.lam[0], atol=1e-12)


# -- derivatives against finite differences -------------------------------------------------
def _stencil(n: int, h: float, seed: int, width: int = 1) -> np.ndarray:
    """Grid of the points xi0 + k h, k = -width..width, for n interior xi0 (sorted, disjoint)."""
    xi0 = np.sort(np.random.default_rng(seed).uniform(0.02, 0.98, n))
    xi0 = xi0[np.concatenate([[True], np.diff(xi0) > (2 * width + 1) * h])]
    return (xi0[:, None] + h * np.arange(-width, width + 1)).ravel()


def _assert_derivative(f: np.ndarray, df: np.ndarray, h: float, what: str):
    """df at the stencil centres equals the central difference of f (both (B, n, 5, ...)).

    Tolerance: the central difference D(h) errs by about (D(2h) - D(h)) / 3 (its error is
    O(h^2)), so each point gets 10 |D(2h) - D(h)| plus rounding 1e-8 of the scale; a wrong term
    of the chain rule is an O(1) relative error and stays far outside."""
    d1 = (f[:, :, 3] - f[:, :, 1]) / (2 * h)
    d2 = (f[:, :, 4] - f[:, :, 0]) / (4 * h)
    err = np.abs(df[:, :, 2] - d1)
    tol = 10 * np.abs(d2 - d1) + 1e-8 * (1.0 + np.abs(df).max())
    worst = np.unravel_index(np.argmax(err - tol), err.shape)
    assert np.all(err <= tol), f"{what}: {df[:, :, 2][worst]} vs difference {d1[worst]}"


@pytest.mark.parametrize("name", NAMES)
def test_xi_derivatives_equal_central_differences(name):
    par = par_of(name)
    h = 1e-5
    xi = _stencil(40, h, seed=7, width=2)
    pr = par.profiles(random_x(par, 12, seed=5), xi)
    B = pr.q.shape[0]
    shape = (B, -1, 5, pr.q.shape[-1])
    q, q1, q2 = (a.reshape(shape) for a in (pr.q, pr.q_xi, pr.q_xixi))
    for j in range(q.shape[-1]):
        _assert_derivative(q[..., j], q1[..., j], h, f"q_xi[{j}]")
        _assert_derivative(q1[..., j], q2[..., j], h, f"q_xixi[{j}]")
    lam, l1, l2 = (a.reshape(B, -1, 5) for a in (pr.lam, pr.lam_xi, pr.lam_xixi))
    _assert_derivative(lam, l1, h, "lam_xi")
    _assert_derivative(l1, l2, h, "lam_xixi")


def _menger(a, b, c):
    """Signed curvature of the circle through the points a, b, c (..., 2)."""
    ab, bc, ca = b - a, c - b, a - c
    cross = ab[..., 0] * bc[..., 1] - ab[..., 1] * bc[..., 0]
    n = np.linalg.norm
    return 2 * cross / (n(ab, axis=-1) * n(bc, axis=-1) * n(ca, axis=-1))


@pytest.mark.parametrize("name", ["p1", "p2", "p7"])
def test_curvature_matches_three_point_circle(name):
    """Menger curvature of the circle through P(xi - h), P(xi), P(xi + h), signed by the turn;
    its O(h^2) error is estimated by the circle through P(xi -+ 2h), as for the derivatives."""
    par = par_of(name)
    h = 1e-4
    xi = _stencil(40, h, seed=11, width=2)
    pr = par.profiles(random_x(par, 12, seed=13), xi)
    B = pr.q.shape[0]
    P = pr.q[..., :2].reshape(B, -1, 5, 2)
    m1 = _menger(P[:, :, 1], P[:, :, 2], P[:, :, 3])
    m2 = _menger(P[:, :, 0], P[:, :, 2], P[:, :, 4])
    kappa = pr.curvature.reshape(B, -1, 5)[:, :, 2]
    tol = 10 * np.abs(m2 - m1) + 1e-8 * (1 + np.abs(kappa).max())
    assert np.all(np.abs(kappa - m1) <= tol)
    assert np.abs(kappa).max() > 1.0  # the random paths do turn


def test_heading_on_a_grid_not_starting_at_zero_is_the_same_branch():
    par = par_of("p2")
    X = random_x(par, 10, seed=4)
    full = par.profiles(X)
    part = par.profiles(X, full.xi[50:])
    np.testing.assert_allclose(part.q, full.q[:, 50:], atol=1e-12)


# -- MPP goals (section 5.3) ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["p5a", "p5b"])
def test_mpp_end_effector_reaches_the_target(name):
    p = PROBLEMS[name]
    par = par_of(name)
    X = random_x(par, 30, seed=8)
    cp, pr = par.decode(X), par.profiles(X)
    ee = ee_state(p.robot, pr.q[:, -1])
    target = p.goal.ee
    np.testing.assert_allclose(ee[:, [0, 1, 2, 4, 5]], np.broadcast_to(target[[0, 1, 2, 4, 5]],
                               (30, 5)), atol=1e-9)  # fmt: skip
    if p.goal.free[3]:  # the yaw is a variable: it spans [-pi, pi] and the target follows it
        np.testing.assert_allclose(wrap(ee[:, 3] - cp.ee_goal[:, 3]), 0.0, atol=1e-9)
        assert np.ptp(cp.ee_goal[:, 3]) > 3.0
    else:
        np.testing.assert_allclose(wrap(ee[:, 3] - target[3]), 0.0, atol=1e-9)
    np.testing.assert_allclose(pr.residual, 0.0, atol=1e-12)
    # the final arm configuration is a variable of the box
    np.testing.assert_allclose(pr.q[:, -1, 3:], par.qa_lo + 0.5 * (X[:, par.layout.goal_arm] + 1)
                               * (par.qa_hi - par.qa_lo), atol=1e-12)  # fmt: skip


def test_mpp_wmm3_reports_the_unreachable_residual():
    p = PROBLEMS["w3mpp"]
    par = par_of("w3mpp")
    pr = par.profiles(random_x(par, 20, seed=9))
    ee = ee_state(p.robot, pr.q[:, -1])
    target = p.goal.ee
    np.testing.assert_allclose(ee[:, :2], np.broadcast_to(target[:2], (20, 2)), atol=1e-9)
    np.testing.assert_allclose(wrap(ee[:, 3] - target[3]), 0.0, atol=1e-9)
    np.testing.assert_allclose(pr.residual[:, 0], target[2] - ee[:, 2], atol=1e-9)
    np.testing.assert_allclose(pr.residual[:, 1], wrap(target[4] - ee[:, 4]), atol=1e-9)
    np.testing.assert_allclose(pr.residual[:, 2], wrap(target[5] - ee[:, 5]), atol=1e-9)
    assert np.abs(pr.residual).max() > 0.05


# -- the kinks of the time law ----------------------------------------------------------------
@pytest.mark.parametrize("nm", [1, 3, 6])
def test_motion_knots_are_where_lambda_third_derivative_jumps(nm):
    """The motion knots are the interior knots of lambda' (uniform: j / nm for degree 2);
    one-sided finite differences of lambda'' have different slopes there, and nowhere else."""
    p = PROBLEMS["p1"]
    p = replace(p, discretisation=replace(p.discretisation, nm=nm))
    par = Parametrisation(p, par_of("p1").centres, nominal_at(p))
    km = par.motion_knots()
    np.testing.assert_allclose(km, np.arange(1, nm) / nm, atol=1e-15)
    x = random_x(par, 1, seed=5)
    h = 1e-4
    for xi0 in [*km, 0.123, 0.777]:
        l2 = par.profiles(
            x, xi=np.array([xi0 - 2 * h, xi0 - h, xi0, xi0 + h, xi0 + 2 * h])
        ).lam_xixi[0]
        left, right = (l2[2] - l2[0]) / (2 * h), (l2[4] - l2[2]) / (2 * h)
        jump = abs(right - left) > 1e-3 * (abs(left) + abs(right) + 1e-9)
        assert jump == any(abs(xi0 - k) < 1e-12 for k in km), (xi0, left, right)


@pytest.mark.parametrize("name", NAMES)
def test_at_knots_checks_the_path_crossings_and_the_motion_knots(name):
    par = par_of(name)
    X = random_x(par, 4, seed=6)
    cp = par.decode(X)
    kn = par.at_knots(cp, par.sample(cp))
    kp, km = par.path_knots(), par.motion_knots()
    assert kn.xi.shape == (4, par.knot_count) == (4, max(kp.size, 1) + km.size)
    np.testing.assert_array_equal(
        kn.xi[:, kn.xi.shape[1] - km.size :], np.broadcast_to(km, (4, km.size))
    )
    if kp.size:  # lambda crosses each path knot at its column
        np.testing.assert_allclose(
            kn.lam[:, : kp.size], np.broadcast_to(kp, (4, kp.size)), atol=1e-12
        )
    for b in range(4):  # every column equals the shared-grid sampler at that xi
        ref = par.profiles(X[b], xi=np.sort(kn.xi[b]))
        order = np.argsort(kn.xi[b])
        for f in ("lam_xi", "lam_xixi"):
            np.testing.assert_allclose(
                getattr(kn, f)[b, order], getattr(ref, f)[0], rtol=1e-9, atol=1e-12
            )
        for f in ("q_xi", "q_xixi"):
            np.testing.assert_allclose(
                getattr(kn, f)[b, order], getattr(ref, f)[0], rtol=1e-7, atol=1e-9
            )


@pytest.mark.parametrize("name", ["p2", "p5b", "w3mpp"])
def test_at_xi_gives_each_row_its_own_points(name):
    par = par_of(name)
    X = random_x(par, 3, seed=7)
    xs = np.random.default_rng(8).uniform(0.0, 1.0, (3, 5))
    got = par.at_xi(par.decode(X), xs)
    for b in range(3):
        order = np.argsort(xs[b])
        ref = par.profiles(X[b], xi=xs[b, order])
        for f in ("lam", "lam_xi", "lam_xixi", "curvature"):
            np.testing.assert_allclose(
                getattr(got, f)[b, order], getattr(ref, f)[0], rtol=1e-10, atol=1e-12
            )
        for f in ("q_xi", "q_xixi"):
            np.testing.assert_allclose(
                getattr(got, f)[b, order], getattr(ref, f)[0], rtol=1e-10, atol=1e-10
            )
        np.testing.assert_allclose(wrap(got.q[b, order] - ref.q[0]), 0.0, atol=1e-10)


@pytest.mark.parametrize(
    "bad, why",
    [
        (np.zeros(4, dtype=complex), "real numbers"),
        (np.array(["0.5"] * 4), "real numbers"),
        (np.array([np.datetime64("2026-01-01")] * 4), "real numbers"),
        (np.ones(4, dtype=bool), "real numbers"),
        ([0.0, None, 0.0, 0.0], "real numbers"),
        (np.zeros((2, 2, 4)), "shape"),
        (np.zeros(5), "shape"),
    ],
)
def test_one_candidate_check_refuses_what_is_not_a_real_array(bad, why):
    from wmm_gym.rpa.candidates import candidates

    with pytest.raises(ValueError, match=why):
        candidates(bad, 4)
    with pytest.raises(ValueError, match=why):
        candidates(bad, 4, single=True)


def test_one_candidate_check_clips_or_refuses_by_tolerance():
    from wmm_gym.rpa.candidates import candidates

    X = np.array([[0.5, -1.0 - 1e-12, 1.0 + 1e-12, 2.0]])
    np.testing.assert_array_equal(candidates(X, 4), [[0.5, -1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match=r"must lie in \[-1, 1\].*\[\[0, 3\]\]"):
        candidates(X, 4, tolerance=1e-9)
    assert candidates(X[0], 4, single=True).shape == (4,)
    assert candidates(X[0], 4).shape == (1, 4)
    assert candidates(X, 4) is not X  # a new array: the caller's is not clipped in place
