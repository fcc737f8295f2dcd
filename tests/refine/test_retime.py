"""Re-timing against independent solutions: an LP on a small grid (scipy's linprog) and the
bang-bang structure of the time-optimal timing; the motion's consistency between grid points."""

import numpy as np
import pytest
from scipy.optimize import linprog

from wmm_gym.refine.retime import GeometricPath, path_constraints, retime, solve_topp
from wmm_gym.rpa.evaluator import Evaluator


@pytest.fixture(scope="module", params=["p1", "p7-carry"])
def case(request):
    ev = Evaluator(request.param)
    return ev, GeometricPath(ev.parametrisation, ev.initial_guess())


def _lp_next(con, s, i, x_i):
    """Largest x_{i+1} from x_i such that the rest of the path still ends at rest, as one LP
    over x_{i+1..K-1}, u_{i..K-2} (scipy's linprog): the reachability step TOPP-RA takes."""
    K = s.size
    d = np.diff(s)
    xs = list(range(i + 1, K))  # LP column k -> x_{xs[k]}
    us = list(range(i, K - 1))
    nx = len(xs) + len(us)
    cx = {j: k for k, j in enumerate(xs)}
    cu = {j: len(xs) + k for k, j in enumerate(us)}
    A, b = [], []
    for st in us:
        for j in (st, st + 1):  # the stage's bounds at s_st and s_{st+1}
            F = con.F
            row = np.zeros((F.shape[0], nx))
            row[:, cu[st]] = F @ con.a[j]
            rhs = con.g - F @ con.c[j]
            if j in cx:
                row[:, cx[j]] = F @ con.b[j]
            else:  # j == i: x_i is fixed
                rhs = rhs - (F @ con.b[j]) * x_i
            A.append(row)
            b.append(rhs)
    Aeq = np.zeros((len(us) + 1, nx))
    beq = np.zeros(len(us) + 1)
    for k, st in enumerate(us):  # x_{st+1} - x_st - 2 d u_st = 0
        Aeq[k, cx[st + 1]] = 1.0
        Aeq[k, cu[st]] = -2.0 * d[st]
        if st in cx:
            Aeq[k, cx[st]] = -1.0
        else:
            beq[k] = x_i
    Aeq[-1, cx[K - 1]] = 1.0  # rest at the end
    bounds = [(0.0, float(con.xbound[j, 1])) for j in xs] + [(None, None)] * len(us)
    c = np.zeros(nx)
    c[cx[i + 1]] = -1.0
    res = linprog(c, A_ub=np.vstack(A), b_ub=np.concatenate(b), A_eq=Aeq, b_eq=beq,
                  bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return res.x[cx[i + 1]]


def test_topp_matches_linprog(case):
    ev, path = case
    s = np.linspace(0.0, 1.0, 30)
    con = path_constraints(ev.problem, path(s))
    x, u = solve_topp(con, s)
    assert x.max() > 0
    nxt = np.array([_lp_next(con, s, i, x[i]) for i in range(s.size - 2)])
    # every step goes as fast as possible while the path can still end at rest
    np.testing.assert_allclose(x[1:-1], nxt, atol=1e-6 * x.max(), rtol=2e-3)


def test_bang_bang_some_bound_active_everywhere(case):
    ev, path = case
    s = np.linspace(0.0, 1.0, 60)
    con = path_constraints(ev.problem, path(s))
    x, u = solve_topp(con, s)
    # normalised slack of every row at both ends of each stage, and of the velocity bound
    scale = np.abs(con.F) @ np.ones(con.F.shape[1])
    v0 = con.slack(u, x[:-1], slice(0, -1))
    v1 = con.slack(u, x[1:], slice(1, None))
    ref = np.maximum(np.abs(con.g), 1.0) * np.maximum(scale, 1.0)
    vnorm = np.minimum(v0 / ref, v1 / ref).min(axis=1)
    assert np.all(np.minimum(v0, v1).min(axis=1) >= -1e-6 * ref.max())  # admissible
    xb = (con.xbound[:-1, 1] - x[:-1]) / np.maximum(con.xbound[:-1, 1], 1e-9)
    active = np.minimum(vnorm, xb)
    # at every stage, some bound is (numerically) active: the timing is bang-bang; the only
    # exceptions are the switches from accelerating to braking, where u_i is set by reaching
    # the braking curve (a bound active at a later stage): isolated stages, a few of them
    free = np.flatnonzero(active > 1e-5)
    assert free.size <= s.size // 10, (free, active[free])
    assert np.all(np.diff(free) > 1), free


def test_motion_is_exact_between_grid_points(case):
    ev, path = case
    r = retime(ev.problem, path, grid=300)
    m = r.motion(6001)
    dt = np.diff(m.t)[:, None]
    # trapezoid: the positions integrate the velocities, the velocities the accelerations
    assert np.max(np.abs(np.diff(m.q, axis=0) - 0.5 * dt * (m.qd[1:] + m.qd[:-1]))) < 1e-5
    assert np.max(np.abs(np.diff(m.qd, axis=0) - 0.5 * dt * (m.qdd[1:] + m.qdd[:-1]))) < 1e-3
    np.testing.assert_allclose(m.q[0], ev.problem.start, atol=1e-12)
    np.testing.assert_allclose(m.qd[[0, -1]], 0.0, atol=1e-12)
    # faster than the RPA timing of the same path, when that is feasible
    e = ev.evaluate(path.x)
    if e.feasible[0]:
        assert r.T < e.T[0]


def test_retime_grid_converges():
    ev = Evaluator("p1")
    path = GeometricPath(ev.parametrisation, ev.initial_guess())
    T = [retime(ev.problem, path, grid=K).T for K in (250, 500, 1000, 2000)]
    d = np.abs(np.diff(T))
    assert d[-1] < d[0] and d[-1] < 1e-3 * T[-1]


def test_zmp_polygon_keeps_phi_nonnegative():
    """On a stability problem the re-timed motion's stability index, computed by the project's
    own ZMP code (not the polygon), is >= 0 on a dense sampling; the torques within bounds."""
    from wmm_gym.model import dynamics

    ev = Evaluator("p7-carry")
    path = GeometricPath(ev.parametrisation, ev.initial_guess())
    r = retime(ev.problem, path, grid=400)
    m = r.motion(4001)
    c = dynamics.coefficients(ev.robot, m.q[None], m.qd[None], m.qdd[None])
    assert c.phi(1.0).min() >= -1e-5
    lim = ev.problem.limits
    assert np.all(m.tau <= lim.tau_max * (1 + 1e-3)) and np.all(m.tau >= lim.tau_min * (1 + 1e-3))
    assert r.T < ev.evaluate(path.x).T[0]
