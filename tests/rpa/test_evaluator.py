"""End-to-end tests of the RPA fitness, ``wmm_gym.rpa.evaluator``.

Oracles, independent of the evaluator's own chain where it matters:

- a feasible candidate replayed 4 times finer (``trajectory(x, samples=4 S)``) meets its bounds
  at its T (torques, stability, joints, velocities, accelerations, curvature), connects the start
  to the goal at rest, and is collision-free, by :func:`collision_margins` on the fine samples and
  by an exact shapely model of docs/model.md's shapes (:func:`shapely_clearances`);
- its T is the smallest T of a brute-force scan of the bounds in T (torques ``D / T^2 + Q`` of
  :func:`wmm_gym.model.dynamics.coefficients`, the ZMP's Phi, E/T by the trapezoid rule) refined by
  bisection, and for p3 its J is the least of a scan of J(T) over the admissible T;
- the graded cost orders every infeasible candidate after every feasible one and falls along a
  segment towards feasibility; determinism, input errors and batch consistency.

Feasible candidates: the corridor's initial guess perturbed (p1, p2, p3, p3-et, p4), a short
seeded CMA-ES run where that guess is infeasible (p4-zmp, p5b), and variants of p2 and p3 that
make the other bounds active at T* (rates and accelerations, E/T, an interior optimum of J).
"""

from __future__ import annotations

import dataclasses
import functools

import cma
import numpy as np
import pytest
import shapely
from scipy.optimize import brentq
from shapely.geometry import Point, Polygon

from wmm_gym.geometry import collision
from wmm_gym.model import dynamics
from wmm_gym.model.kinematics import ee_state, world_frames
from wmm_gym.rpa.evaluator import CONSTRAINTS, INFEASIBLE_COST, Evaluator
from wmm_gym.tasks import available_problems, load_problem
from wmm_gym.tasks.problem import Problem

FINE = 4  # resampling factor of the trajectory checks
GEOMETRIC = ("joint", "curvature", "collision", "floor", "reach")
T_SCAN = np.geomspace(0.05, 500.0, 6000)


# ---------------------------------------------------------------------------------------------
# Problems and feasible candidates


def _variant(pid: str, new_id: str, *, limits=None, **cost) -> Problem:
    p = load_problem(pid)
    limits = dataclasses.replace(p.limits, **(limits or {}))
    return dataclasses.replace(
        p, id=new_id, limits=limits, cost=dataclasses.replace(p.cost, **cost)
    )


_V = np.array([4.5, 4.5, 0.2, 0.8])  # rad/s, tau order
_A = np.array([2.0, 2.0, 0.15, 0.6])  # rad/s^2
#: variants that make other bounds active at T*: rates and accelerations (p2-va), E/T
#: (p3-et-tight), stability (p4-zmp-strong), and an interior optimum of J(T) (p3-interior:
#: eq. (16)'s Tm admissible)
VARIANTS = {
    "p2-va": lambda: _variant(
        "p2", "p2-va", limits={"v_min": -_V, "v_max": _V, "a_min": -0.8 * _A, "a_max": _A}
    ),
    "p3-et-tight": lambda: _variant("p3-et", "p3-et-tight", et_max=0.05),
    "p3-interior": lambda: _variant("p3", "p3-interior", alpha=0.9, w=np.full(4, 0.5)),
    "p4-zmp-strong": lambda: _strong("p4-zmp", 3.0),
}
#: variants whose feasible candidates are those of another problem (still feasible there)
SEEDED = {"p4-zmp-strong": "p4-zmp"}


def _strong(pid: str, factor: float) -> Problem:
    """``pid`` with torque bounds ``factor`` times larger: stability becomes active at T*."""
    lim = load_problem(pid).limits
    tau = {"tau_min": factor * lim.tau_min, "tau_max": factor * lim.tau_max}
    return _variant(pid, f"{pid}-strong", limits=tau)


def make_problem(pid: str) -> Problem:
    return VARIANTS[pid]() if pid in VARIANTS else load_problem(pid)


def _cma_feasible(ev: Evaluator, budget: int, seed: int) -> np.ndarray:
    """Feasible candidates met by a short seeded CMA-ES run from the initial guess."""
    es = cma.CMAEvolutionStrategy(
        ev.initial_guess(),
        0.3,
        {"bounds": [-1.0, 1.0], "seed": seed, "verbose": -9, "popsize": 16},
    )
    found = []
    used = 0
    while used < budget:
        X = np.asarray(es.ask())
        e = ev.evaluate(X)
        es.tell(list(X), e.cost.tolist())
        found.append(X[e.feasible])
        used += len(X)
    return np.concatenate(found)


@functools.cache
def feasible_set(pid: str, n: int = 4) -> tuple[Evaluator, np.ndarray]:
    """An evaluator and ``n`` feasible candidates (d,) of distinct travel times."""
    ev = Evaluator(make_problem(pid))
    rng = np.random.default_rng(12345)
    x0 = ev.initial_guess()
    if pid in SEEDED:
        X = feasible_set(SEEDED[pid], n)[1]
        X = X[ev.evaluate(X).feasible]
    elif ev.evaluate(x0).feasible[0]:
        X = np.concatenate([x0[None], x0 + rng.normal(0, 0.15, (48, ev.dim))])
        X = np.clip(X, -1.0, 1.0)
        X = X[ev.evaluate(X).feasible]
    else:
        X = _cma_feasible(ev, budget=320, seed=1)
    assert len(X) >= n, f"{pid}: only {len(X)} feasible candidates found"
    T = ev.evaluate(X).T
    pick = np.linspace(0, (len(X) - 1) / 2, n).round().astype(int)  # the better half
    return ev, X[np.argsort(T)][pick]


FEASIBLE = ["p1", "p2", "p2-va", "p3", "p3-interior", "p3-et", "p3-et-tight", "p4", "p4-zmp"]
FEASIBLE += ["p4-zmp-strong", "p5b"]
WEIGHTED = ["p3", "p3-interior"]
MIN_TIME = [p for p in FEASIBLE if p not in WEIGHTED]


QUICK = {"p1", "p2", "p3", "p3-et", "p4-zmp"}
"""Problems whose first candidate the default run checks: one of each kind (minimum time, weighted
cost, effort bound, stability); the others, end-effector goals included, run with ``-m slow``."""


def cases(pids):
    """``(pid, i)`` for the 4 feasible candidates of each problem: the first (shortest T) of the
    :data:`QUICK` problems in the default run, the rest marked slow (the same checks on more
    problems and candidates)."""
    return [
        pytest.param(p, i, marks=() if i == 0 and p in QUICK else pytest.mark.slow)
        for p in pids
        for i in range(4)
    ]


# ---------------------------------------------------------------------------------------------
# Independent oracles


def _obstacle_distance(geoms, ob) -> np.ndarray:
    """2-D distance of shapely geometries to an obstacle's footprint (0 when overlapping)."""
    if ob.kind == "circle":
        return np.maximum(shapely.distance(geoms, Point(ob.center)) - ob.radius, 0.0)
    return shapely.distance(geoms, Polygon(ob.vertices))


def _prism_clearance(d, lo, hi, ob) -> np.ndarray:
    """Clearance of a body prism (heights lo..hi) whose footprint is at distance d >= 0 from an
    obstacle's: Euclidean over the footprint and height gaps, 0 when both overlap."""
    below = -np.inf if ob.z_min <= 0 else ob.z_min - hi
    h = np.maximum(np.maximum(below, lo - ob.z_max), 0.0)
    return np.hypot(d, h)


def shapely_clearances(problem: Problem, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle and floor clearances (K,) (m) of configurations q (K, 3 + na), by shapely.

    Obstacle: the least distance of the platform prism and of the link capsules (stadium
    footprints times their z range) to any obstacle prism, 0 when they overlap. Floor: the least
    distance of a footprint vertex or a capsule's disc to the walls of [0, W] x [0, H], and of a
    capsule to the ground plane, negative outside.
    """
    robot = problem.robot
    W, H = problem.floor
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    fp = robot.footprint
    cx = q[:, None, 0] + c[:, None] * fp[:, 0] - s[:, None] * fp[:, 1]
    cy = q[:, None, 1] + s[:, None] * fp[:, 0] + c[:, None] * fp[:, 1]
    polys = shapely.polygons(np.stack([cx, cy], -1))
    floor = np.min(np.minimum(np.minimum(cx, W - cx), np.minimum(cy, H - cy)), axis=1)
    obst = np.full(len(q), np.inf)
    z0, z1 = robot.platform_height
    for ob in problem.obstacles:
        obst = np.minimum(obst, _prism_clearance(_obstacle_distance(polys, ob), z0, z1, ob))
    W_R, W_p = world_frames(robot, q)
    for j, lk in enumerate(robot.links):
        a = W_p[:, j] + W_R[:, j] @ lk.capsule_start
        b = W_p[:, j] + W_R[:, j] @ lk.capsule_end
        r = lk.capsule_radius
        for e in (a, b):
            walls = np.minimum(np.minimum(e[:, 0], W - e[:, 0]), np.minimum(e[:, 1], H - e[:, 1]))
            floor = np.minimum(floor, np.minimum(walls, e[:, 2]) - r)
        segs = shapely.linestrings(np.stack([a[:, :2], b[:, :2] + 1e-12], axis=1))
        lo, hi = np.minimum(a[:, 2], b[:, 2]) - r, np.maximum(a[:, 2], b[:, 2]) + r
        for ob in problem.obstacles:
            d = np.maximum(_obstacle_distance(segs, ob) - r, 0.0)
            obst = np.minimum(obst, _prism_clearance(d, lo, hi, ob))
    return obst, floor


def rate_profile(ev: Evaluator, x: np.ndarray, xi: np.ndarray | None = None):
    """Profiles and dynamics coefficients of x on ``xi`` (default: the evaluator's grid)."""
    prof = ev.parametrisation.profiles(x[None], xi=xi)
    coef = dynamics.coefficients(ev.robot, prof.q, prof.q_xi, prof.q_xixi)
    return prof, coef


_CROSSINGS: dict = {}


def knot_crossings(ev: Evaluator, x: np.ndarray) -> np.ndarray:
    """(K,) xi where lambda(xi) crosses the interior knots of the platform and arm splines
    (clamped uniform knots, written out from the discretisation), by Brent's method (cached)."""
    key = (id(ev), x.tobytes())
    if key not in _CROSSINGS:
        _CROSSINGS[key] = _knot_crossings(ev, x)
    return _CROSSINGS[key]


def _knot_crossings(ev: Evaluator, x: np.ndarray) -> np.ndarray:
    d = ev.problem.discretisation
    kp, ka = min(d.platform_order, d.platform_nodes + 4), min(d.order, d.arm_nodes + 2)
    knots = np.union1d(
        np.linspace(0, 1, d.platform_nodes + 4 - kp + 2)[1:-1],
        np.linspace(0, 1, d.arm_nodes + 2 - ka + 2)[1:-1],
    )

    def lam(s):
        return ev.parametrisation.profiles(x[None], xi=np.array([s])).lam[0, 0]

    return np.array([brentq(lambda s, k=k: lam(s) - k, 0.0, 1.0, xtol=1e-15) for k in knots])


def admissible(ev: Evaluator, x: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(m,) bool: every bound holds at each travel time T (m,) (s) on the evaluator's grid and
    where lambda crosses the paths' knots (the torques' kinks, which the evaluator checks too).

    Torques D_tau / T^2 + Q_tau, rates nu_xi / T, accelerations nu_xixi / T^2, stability from
    the ZMP (Phi >= 0 with the force and moment D u + Q), E/T by the trapezoid rule of eq. (7)
    on the grid.
    """
    p, lim = ev.problem, ev.problem.limits
    prof_g, coef_g = rate_profile(ev, x)
    xi = np.union1d(prof_g.xi, knot_crossings(ev, x))
    _, coef = rate_profile(ev, x, xi)
    T = np.asarray(T, dtype=float)
    u = 1.0 / T**2
    U = u[:, None, None]
    tau = coef.D_tau[0] * U + coef.Q_tau[0]
    ok = np.all((tau <= lim.tau_max) & (tau >= lim.tau_min), axis=(1, 2))
    rate = coef.nu_xi[0] / T[:, None, None]
    ok &= np.all((rate <= lim.v_max) & (rate >= lim.v_min), axis=(1, 2))
    acc = coef.nu_xixi[0] * U
    ok &= np.all((acc <= lim.a_max) & (acc >= lim.a_min), axis=(1, 2))
    if p.stability:
        F = coef.D_F[0] * U + coef.Q_F[0]
        N = coef.D_N[0] * U + coef.Q_N[0]
        x0, y0 = -N[..., 1] / F[..., 2], N[..., 0] / F[..., 2]
        phi = 1.0 - (x0 / ev.robot.zmp_a) ** 2 - (y0 / ev.robot.zmp_b) ** 2
        ok &= np.all(phi >= 0.0, axis=1)
    if p.cost.et_max is not None:
        tau_g = coef_g.D_tau[0] * U + coef_g.Q_tau[0]
        ok &= effort_per_time(ev, tau_g, prof_g.xi) <= p.cost.et_max
    return ok


def effort_per_time(ev: Evaluator, tau: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """E / T (m,) of torques tau (m, S, n): the trapezoid rule of int sum w (tau / tau_ref)^2."""
    lim = ev.problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    w = np.asarray(ev.problem.cost.w, dtype=float)
    w = np.zeros(len(ref)) if w.size == 0 else w
    return np.trapezoid(np.sum(w * (tau / ref) ** 2, axis=-1), xi, axis=-1)


def smallest_admissible_T(ev: Evaluator, x: np.ndarray) -> float:
    """Brute force: the first admissible T of a log scan, refined by bisection."""
    ok = admissible(ev, x, T_SCAN)
    assert ok.any() and not ok[0], "scan range does not bracket the smallest admissible T"
    i = int(np.argmax(ok))
    lo, hi = T_SCAN[i - 1], T_SCAN[i]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if admissible(ev, x, np.array([mid]))[0]:
            hi = mid
        else:
            lo = mid
    return hi


def j_of_T(ev: Evaluator, x: np.ndarray, T: np.ndarray) -> np.ndarray:
    """J (m,) of eq. (7) at travel times T (m,), beta = 0: (1 - alpha) T + alpha T (E / T)."""
    prof, coef = rate_profile(ev, x)
    tau = coef.D_tau[0] / (T**2)[:, None, None] + coef.Q_tau[0]
    alpha = ev.problem.cost.alpha
    return (1.0 - alpha) * T + alpha * T * effort_per_time(ev, tau, prof.xi)


# ---------------------------------------------------------------------------------------------
# Feasible candidates replayed 4 times finer


def _excess(val: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, int]:
    """Largest excess of val (S, n) over [lo, hi] (n,), relative to max(|lo|, |hi|) over the
    finite bounds, and the sample where it occurs."""
    ref = np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0), np.where(np.isfinite(hi), hi, 0))
    ex = np.maximum(val - hi, lo - val) / np.where(ref > 0, ref, 1.0)
    k = int(np.argmax(ex.max(axis=1)))
    return float(ex[k].max()), k


@pytest.mark.parametrize("pid,i", cases(FEASIBLE))
def test_fine_trajectory_meets_bounds(pid, i):
    """Between the evaluator's samples the bounds hold too: torques, rates and accelerations
    within 1 % of their bounds, Phi >= -0.01. The torques have kinks at the platform spline's
    knots (order 5: the heading acceleration is continuous, its derivative is not), which could
    fall between samples: the evaluator also checks every bound where lambda crosses a knot."""
    ev, X = feasible_set(pid)
    x = X[i]
    p, lim = ev.problem, ev.problem.limits
    S = FINE * p.discretisation.samples
    tr = ev.trajectory(x, samples=S)
    assert tr.feasible and np.isfinite(tr.T)
    assert tr.T == ev.certify(x).T[0]  # replayed at the certified T
    assert tr.t.shape == (S,) and tr.t[-1] == pytest.approx(tr.T, rel=1e-12)
    prof = ev.parametrisation.profiles(x[None], xi=np.linspace(0, 1, S))
    nu_xi, nu_xixi = dynamics.actuated_rates(ev.robot, prof.q, prof.q_xi, prof.q_xixi)
    np.testing.assert_allclose(tr.nu, nu_xi[0] / tr.T, rtol=1e-12, atol=1e-12)
    knots = ev.parametrisation.platform.n_spans  # lambda * knots is an integer at a knot

    def where(k):
        return f"at xi = {tr.t[k] / tr.T:.4f}, lambda * n_spans = {prof.lam[0, k] * knots:.3f}"

    for name, val, lo, hi in (
        ("torque", tr.tau, lim.tau_min, lim.tau_max),
        ("rate", tr.nu, lim.v_min, lim.v_max),
        ("acceleration", nu_xixi[0] / tr.T**2, lim.a_min, lim.a_max),
    ):
        ex, k = _excess(val, lo, hi)
        assert ex <= 0.01, f"T = {tr.T:.4f} s: {name} exceeds its bound by {ex:.2%} {where(k)}"
    if p.stability:
        k = int(np.argmin(tr.phi))
        assert tr.phi[k] >= -0.01, f"T = {tr.T:.4f} s: Phi = {tr.phi[k]:.4f} {where(k)}"


@pytest.mark.parametrize("pid,i", cases(FEASIBLE))
def test_fine_trajectory_joints_start_goal_and_rest(pid, i):
    ev, X = feasible_set(pid)
    p = ev.problem
    S = FINE * p.discretisation.samples
    tr = ev.trajectory(X[i], samples=S)
    lim = p.limits
    qa = tr.q[:, 3:]
    assert np.all(qa >= lim.qa_min - 1e-12) and np.all(qa <= lim.qa_max + 1e-12)
    if np.isfinite(lim.curvature_max):
        prof = ev.parametrisation.profiles(X[i][None], xi=np.linspace(0, 1, S))
        assert np.max(np.abs(prof.curvature)) <= 1.01 * lim.curvature_max
    wrap = lambda a: np.angle(np.exp(1j * a))  # noqa: E731
    start = np.asarray(p.start, dtype=float)
    np.testing.assert_allclose(tr.q[0, [0, 1, 3]], start[[0, 1, 3]], atol=1e-12)
    np.testing.assert_allclose(tr.q[0, 4:], start[4:], atol=1e-12)
    assert abs(wrap(tr.q[0, 2] - start[2])) < 1e-12
    if p.is_mpp:
        goal = np.asarray(p.goal.ee, dtype=float)
        fixed = ~np.asarray(p.goal.free, dtype=bool)
        diff = tr.ee[-1] - goal
        diff[3:] = wrap(diff[3:])
        np.testing.assert_allclose(diff[fixed], 0.0, atol=1e-9)
        np.testing.assert_allclose(tr.ee[-1], ee_state(ev.robot, tr.q[-1]), atol=1e-12)
    else:
        goal = np.asarray(p.goal.q, dtype=float)
        np.testing.assert_allclose(tr.q[-1, :2], goal[:2], atol=1e-9)
        np.testing.assert_allclose(tr.q[-1, 3:], goal[3:], atol=1e-9)
        assert abs(wrap(tr.q[-1, 2] - goal[2])) < 1e-9
    # at rest at both ends: the configuration rates and the actuated rates vanish
    for k in (0, -1):
        np.testing.assert_allclose(tr.qd[k], 0.0, atol=1e-9)
        np.testing.assert_allclose(tr.nu[k], 0.0, atol=1e-9)
    # and nowhere else (the motion profile is strictly increasing inside)
    assert np.all(np.linalg.norm(tr.qd[1:-1, :2], axis=1) + np.abs(tr.qd[1:-1, 3:]).sum(1) > 0)


@pytest.mark.parametrize("pid,i", cases(FEASIBLE))
def test_fine_trajectory_is_collision_free(pid, i):
    ev, X = feasible_set(pid)
    p = ev.problem
    x = X[i]
    e = ev.evaluate(x)
    tr = ev.trajectory(x, samples=FINE * p.discretisation.samples)
    rep = collision.collision_margins(p, tr.q[None], inflate=False)
    assert rep.margin[0] > 0.0
    # the evaluator's margins cover the motion between its samples: the fine samples are at
    # least that clear (a spline departs from the linear motion model by second-order terms)
    cap = collision.CLEARANCE_CAP
    assert rep.obstacle_margin[0] >= min(e.margins["collision"][0], cap) - 2e-3
    assert rep.floor_margin[0] >= e.margins["floor"][0] - 2e-3
    # shapely on every 8th fine configuration and at the ends
    idx = np.unique(np.r_[0 : len(tr.q) : 8, len(tr.q) - 1])
    obst, floor = shapely_clearances(p, tr.q[idx])
    assert np.all(obst > 0.0) and np.all(floor > 0.0)
    assert obst.min() >= min(e.margins["collision"][0], cap) - 2e-3
    assert floor.min() >= e.margins["floor"][0] - 2e-3
    # and collision_margins agrees with shapely at those configurations
    single = collision.collision_margins(p, tr.q[idx][:, None], inflate=False, cap=np.inf)
    np.testing.assert_allclose(single.obstacle_margin, obst, atol=1e-9)
    np.testing.assert_allclose(single.floor_margin, floor, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# T* and J* against brute force


@pytest.mark.parametrize("pid,i", cases(MIN_TIME))
def test_T_is_smallest_admissible_of_scan(pid, i):
    ev, X = feasible_set(pid)
    x = X[i]
    T = ev.evaluate(x).T[0]
    T_scan = smallest_admissible_T(ev, x)
    assert T == pytest.approx(T_scan, rel=1e-6)
    assert admissible(ev, x, np.array([T * (1 + 1e-9)]))[0]
    assert not admissible(ev, x, np.array([T * (1 - 1e-6)]))[0]


@pytest.mark.parametrize("pid,i", cases(WEIGHTED))
def test_J_is_least_over_admissible_scan(pid, i):
    ev, X = feasible_set(pid)
    x = X[i]
    e = ev.evaluate(x)
    T, J = e.T[0], e.J[0]
    assert e.cost[0] == J
    assert J == pytest.approx(j_of_T(ev, x, np.array([T]))[0], rel=1e-9)
    assert admissible(ev, x, np.array([T * (1 + 1e-9)]))[0]
    near = np.geomspace(1e-9, 0.1, 400)
    grid = np.concatenate([T_SCAN, T * (1 + near), T * (1 - near)])
    ok = admissible(ev, x, grid)
    assert ok.sum() > 100
    J_scan = j_of_T(ev, x, grid[ok])
    if pid == "p3-interior":  # eq. (16): T* is the stationary point, inside the window
        assert admissible(ev, x, np.array([T * (1 - 1e-3)]))[0]
    assert J <= J_scan.min() * (1 + 1e-9)
    assert J == pytest.approx(J_scan.min(), rel=1e-7)


@pytest.mark.slow
def test_variants_make_their_bounds_active():
    """The scan tests see each kind of bound active at T* on some candidate: rates and
    accelerations (p2-va), E/T (p3-et-tight), torques (p2), stability (p4-zmp-strong, p5b)."""
    for pid, kinds in (
        ("p2-va", ("velocity", "acceleration")),
        ("p3-et-tight", ("et",)),
        ("p2", ("torque",)),
        ("p4-zmp-strong", ("stability",)),
        ("p5b", ("stability",)),
    ):
        ev, X = feasible_set(pid)
        e = ev.evaluate(X)
        for k in kinds:
            assert np.any(np.abs(e.margins[k]) < 1e-9), (pid, k, e.margins[k])


# ---------------------------------------------------------------------------------------------
# The graded cost


def _pool(ev: Evaluator, X_feasible: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0 = ev.initial_guess()
    parts = [X_feasible, rng.uniform(-1, 1, (64, ev.dim))]
    for sigma in (0.1, 0.3, 0.6):
        parts.append(x0 + rng.normal(0, sigma, (32, ev.dim)))
        parts.append(X_feasible[0] + rng.normal(0, sigma, (32, ev.dim)))
    return np.clip(np.concatenate(parts), -1, 1)


@pytest.mark.parametrize("pid", ["p2", "p3", "p4-zmp", "p5b"])
def test_infeasible_costs_more_than_feasible(pid):
    ev, X = feasible_set(pid)
    e = ev.evaluate(_pool(ev, X, seed=7))
    f = e.feasible
    assert 4 <= f.sum() < len(f) - 16
    assert e.cost[f].max() < e.cost[~f].min()
    assert np.all(e.cost[~f] >= INFEASIBLE_COST)
    assert np.all(np.isnan(e.T[~f])) and np.all(np.isnan(e.J[~f]))
    np.testing.assert_array_equal(e.cost[f], e.J[f])
    for k in CONSTRAINTS:
        assert np.all(e.violations[k] >= 0.0)
        assert np.all(e.violations[k][f] == 0.0)
    for k in GEOMETRIC:  # a violated geometric constraint has a negative margin
        v = e.violations[k] > 0
        assert np.all(e.margins[k][v] < 0)


@pytest.mark.parametrize("pid", ["p2", "p4-zmp", "p5b"])
def test_infeasible_candidate_names_a_failed_constraint(pid):
    """``failed(i)`` is empty exactly for the feasible candidates (near the border of
    feasibility too, where the stability and torque windows each admit some T but not both:
    there every per-kind violation of the clipper is zero, and the evaluator names the kinds
    that fail at the least-violating T)."""
    ev, X = feasible_set(pid)
    e = ev.evaluate(_pool(ev, X, seed=7))
    broken = np.array([len(e.failed(i)) > 0 for i in range(len(e))])
    bad = np.flatnonzero(broken != ~e.feasible)
    assert bad.size == 0, [e.row(i) for i in bad[:3]]


def _segment_costs(ev: Evaluator, xa: np.ndarray, xb: np.ndarray, n: int = 33):
    s = np.linspace(0.0, 1.0, n)
    e = ev.evaluate((1 - s)[:, None] * xa + s[:, None] * xb)
    return s, e


@pytest.mark.parametrize("pid,start", [("p2", "random"), ("p4", "random"), ("p4-zmp", "x0")])
def test_graded_cost_falls_towards_feasibility(pid, start):
    """Along segments from infeasible candidates to a feasible one, the infeasible points nearer
    the feasible end cost less on average, and the cost rank-correlates with the distance."""
    ev, X = feasible_set(pid)
    rng = np.random.default_rng(3)
    if start == "random":
        starts = rng.uniform(-1, 1, (32, ev.dim))
        starts = starts[~ev.evaluate(starts).feasible][:6]
    else:
        starts = ev.initial_guess()[None]
    checked = 0
    for xa in starts:
        xb = X[0]
        s, e = _segment_costs(ev, xa, xb)
        assert not e.feasible[0] and e.feasible[-1]
        bad = ~e.feasible
        mid = np.median(s[bad])  # the infeasible points nearer / farther from the feasible end
        near, far = bad & (s > mid), bad & (s <= mid)
        if near.any():
            assert np.mean(e.cost[near]) < np.mean(e.cost[far])
            checked += 1
        # Spearman rank correlation of cost with s over the infeasible points: clearly negative
        rs = np.argsort(np.argsort(s[bad]))
        rc = np.argsort(np.argsort(e.cost[bad]))
        if bad.sum() >= 6:
            assert np.corrcoef(rs, rc)[0, 1] < -0.5
        # the last infeasible point before the first feasible one costs less than the start
        first = int(np.argmax(e.feasible))
        assert e.cost[first - 1] < e.cost[0]
    assert checked >= 1


# ---------------------------------------------------------------------------------------------
# Initial guess, determinism, input errors, batches


@pytest.mark.parametrize(
    "pid",  # the 8-joint robot's problems are slow: tests/tasks/test_urdf_e2e.py covers them
    [p if not p.startswith("mm7") else pytest.param(p, marks=pytest.mark.slow)
     for p in available_problems()],
)  # fmt: skip
def test_initial_guess_is_collision_free_and_deterministic(pid):
    ev1, ev2 = Evaluator(pid), Evaluator(pid)
    x1, x2 = ev1.initial_guess(), ev2.initial_guess()
    assert x1.shape == (ev1.dim,) and np.all(np.abs(x1) <= 1.0)
    np.testing.assert_array_equal(x1, x2)
    x1[0] += 0.5  # a copy: the evaluator's guess is unchanged
    np.testing.assert_array_equal(ev1.initial_guess(), x2)
    e1, e2 = ev1.evaluate(x2), ev2.evaluate(x2)
    assert e1.violations["collision"][0] == 0.0 and e1.violations["floor"][0] == 0.0
    assert e1.margins["collision"][0] >= 0.0 and e1.margins["floor"][0] >= 0.0
    for a, b in ((e1.cost, e2.cost), (e1.T, e2.T), (e1.J, e2.J)):
        np.testing.assert_array_equal(a, b)
    for k in CONSTRAINTS:
        np.testing.assert_array_equal(e1.margins[k], e2.margins[k])
        np.testing.assert_array_equal(e1.violations[k], e2.violations[k])
    # the guess is collision-free by the exact shapely model too, at 4x the sampling
    tr = ev1.trajectory(x2, samples=FINE * ev1.problem.discretisation.samples)
    obst, floor = shapely_clearances(ev1.problem, tr.q[::4])
    assert np.all(obst > 0.0) and np.all(floor > 0.0)


def test_evaluate_is_deterministic_on_a_batch():
    ev, X = feasible_set("p4-zmp")
    Y = _pool(ev, X, seed=11)[:48]
    a, b = ev.evaluate(Y), ev.evaluate(Y)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.T, b.T)
    for k in CONSTRAINTS:
        np.testing.assert_array_equal(a.margins[k], b.margins[k])


def test_bad_input_is_a_value_error(evaluator):
    ev = evaluator("p2")
    d = ev.dim
    x = ev.initial_guess()
    for bad in (np.zeros(d + 1), np.zeros((2, d - 1)), np.zeros((2, 3, d)), np.zeros(())):
        with pytest.raises(ValueError, match=rf"\(B, {d}\)"):
            ev.evaluate(bad)
    with pytest.raises(ValueError, match=rf"\(B, {d}\)"):
        ev.trajectory(np.zeros(d + 2))
    with pytest.raises(ValueError, match=rf"\({d},\)"):
        ev.trajectory(np.zeros((2, d)))
    for value in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[3] = value
        with pytest.raises(ValueError, match="NaN or inf"):
            ev.evaluate(y)
        with pytest.raises(ValueError, match="NaN or inf"):
            ev.evaluate(np.stack([x, y]))
        with pytest.raises(ValueError, match="NaN or inf"):
            ev.trajectory(y)


@pytest.mark.parametrize("pid", ["p2", "p5b"])
def test_out_of_box_is_clipped(pid, evaluator):
    ev = evaluator(pid)
    rng = np.random.default_rng(5)
    X = ev.initial_guess() + rng.normal(0, 1.5, (8, ev.dim))
    assert np.any(np.abs(X) > 1)
    a, b = ev.evaluate(X), ev.evaluate(np.clip(X, -1, 1))
    np.testing.assert_array_equal(a.cost, b.cost)
    for k in CONSTRAINTS:
        np.testing.assert_array_equal(a.margins[k], b.margins[k])
    ta, tb = ev.trajectory(X[0]), ev.trajectory(np.clip(X[0], -1, 1))
    np.testing.assert_array_equal(ta.q, tb.q)
    assert ta.T == tb.T or (np.isnan(ta.T) and np.isnan(tb.T))


def _assert_rows_equal(batch, single, i, rtol=1e-12):
    for name in ("cost", "T", "J"):
        np.testing.assert_allclose(
            getattr(batch, name)[i], getattr(single, name)[0], rtol=rtol, atol=1e-12, err_msg=name
        )
    assert batch.feasible[i] == single.feasible[0]
    for k in CONSTRAINTS:
        np.testing.assert_allclose(
            batch.margins[k][i], single.margins[k][0], rtol=rtol, atol=1e-12, err_msg=k
        )
        np.testing.assert_allclose(
            batch.violations[k][i], single.violations[k][0], rtol=rtol, atol=1e-12, err_msg=k
        )


@pytest.mark.parametrize("pid", ["p1", "p2", "p4-zmp", "p5b", "p7"])
def test_batch_rows_equal_single_rows(pid, evaluator):
    ev = evaluator(pid)
    rng = np.random.default_rng(9)
    x0 = ev.initial_guess()
    X = np.clip(
        np.concatenate(
            [x0[None], x0 + rng.normal(0, 0.2, (7, ev.dim)), rng.uniform(-1, 1, (4, ev.dim))]
        ),
        -1,
        1,
    )
    batch = ev.evaluate(X)
    for i in range(len(X)):
        _assert_rows_equal(batch, ev.evaluate(X[i]), i)


def test_self_collision_is_a_collision(evaluator):
    """p7's spatial arm can hit the platform or itself: such a path is not collision-free."""
    ev = evaluator("p7")
    rng = np.random.default_rng(0)
    X = np.clip(ev.initial_guess() + rng.normal(0, 0.5, (256, ev.dim)), -1, 1)
    prof = ev.parametrisation.profiles(X)
    # on the samples the evaluator checks (every collision_stride-th and the last)
    rep = collision.collision_margins(ev.problem, prof.q[:, ev._collision_rows])
    hits = rep.self_margin < 0
    assert hits.sum() >= 5
    e = ev.evaluate(X)
    assert np.all(e.violations["collision"][hits] > 0)
    assert np.all(e.margins["collision"] <= rep.self_margin + 1e-12)


def test_feasible_cost_stays_below_infeasible_cost_for_long_travel_times(evaluator):
    """A feasible candidate must cost less than every infeasible one whatever its T: here p1
    with torque bounds a million times smaller, so that every T is about a thousand times
    longer (T ~ 1 / sqrt(tau_max)), beyond INFEASIBLE_COST seconds. Such a motion is reported
    infeasible ("duration"), graded in [INFEASIBLE_COST, INFEASIBLE_COST + 1) by its T."""
    p = load_problem("p1")
    lim = dataclasses.replace(
        p.limits, tau_min=1e-6 * p.limits.tau_min, tau_max=1e-6 * p.limits.tau_max
    )
    ev = Evaluator(dataclasses.replace(p, id="p1-weak", limits=lim))
    rng = np.random.default_rng(2)
    X = np.concatenate([ev.initial_guess()[None], rng.uniform(-1, 1, (63, ev.dim))])
    e = ev.evaluate(X)
    f = e.feasible
    assert not f.any()  # every T is over INFEASIBLE_COST s
    assert e.failed(0) == ["duration"]
    assert INFEASIBLE_COST <= e.cost[0] < INFEASIBLE_COST + 1
    # graded by T: the same candidates under the real bounds keep their order of T
    real = evaluator("p1").evaluate(X)
    both = real.feasible & (e.violations["duration"] > 0)
    assert both.sum() >= 2
    order = np.argsort(real.T[both])
    assert np.all(np.diff(e.cost[both][order]) >= 0)
    # and with the real bounds, feasible candidates cost less than the infeasible ones
    assert real.cost[real.feasible].max() < real.cost[~real.feasible].min()


@pytest.mark.parametrize("pid", ["p2", "p5b"])
def test_arm_nodes_on_the_box_boundary_are_within_joint_bounds(pid, evaluator):
    """Arm control points at the ends of their range (x = +-1, what clipping produces) keep the
    arm path within the joint bounds (convex hull of a B-spline): no joint violation. For MPP
    tasks the final arm configuration at +-1 may land an ulp outside its range: the joint
    margin treats slack within 1e-12 of the box edge as 0."""
    ev = evaluator(pid)
    lay = ev.parametrisation.layout
    rng = np.random.default_rng(4)
    X = np.clip(ev.initial_guess() + rng.normal(0, 0.2, (64, ev.dim)), -1, 1)
    for block in (lay.arm, lay.goal_arm):
        n = block.stop - block.start
        X[:, block] = rng.choice([-1.0, 1.0], (64, n))
    e = ev.evaluate(X)
    np.testing.assert_array_equal(e.violations["joint"], 0.0)
    assert np.all(e.margins["joint"] >= 0.0)


def test_a_goal_the_robot_cannot_hold_at_rest_is_infeasible(evaluator):
    """p7's goal posture (90, 0, 0) deg holds links 2 and 3 horizontal: gravity alone needs
    9.81 (7 x 0.25 + 5 x (0.5 + 0.25)) N m on joint a2, over its 45 N m bound (Table 3). No
    candidate may count as feasible (its deceleration could hold the arm for an instant only);
    p7-carry, which ends in the start posture, can."""
    need = 9.81 * (7.0 * 0.25 + 5.0 * 0.75)
    ev = evaluator("p7")
    rng = np.random.default_rng(1)
    X = np.clip(ev.initial_guess() + rng.normal(0, 0.1, (64, ev.dim)), -1, 1)
    e = ev.evaluate(X)
    assert not e.feasible.any()
    np.testing.assert_allclose(e.violations["rest"], (need - 45.0) / 45.0, rtol=1e-9)
    assert all("rest" in e.failed(i) for i in range(len(e)))
    carry = evaluator("p7-carry")
    e2 = carry.evaluate(carry.initial_guess())
    assert e2.feasible[0] and e2.violations["rest"][0] == 0.0
