"""The collocation's sweep rows (every point's separating lines also hold the bodies at the next
point) and the grouped evaluation of the geometry rows.

Oracles: the points' times on the mesh; the sagitta of an arm rotating at a constant rate;
shapely's convex hull of two poses of the arm (a separating line of both poses and an obstacle
exists exactly when the hull misses it); and the same transcription with every row evaluated by
one function.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
import shapely.geometry as sg

from wmm_gym.geometry.collision import capsule_endpoints
from wmm_gym.refine import collocation as C
from wmm_gym.refine import transcription as Tr
from wmm_gym.refine.types import Motion
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.problem import Obstacle


def _point_times(mesh: np.ndarray, T: float = 1.0) -> np.ndarray:
    """Times of the points in the transcription's order (nodes, then 1/4, 1/2, 3/4 points)."""
    tk = T * mesh
    return np.concatenate([tk, *(tk[:-1] + s * np.diff(tk) for s in Tr._INNER)])


def test_next_points_are_the_successors_in_time():
    mesh = np.r_[np.linspace(0.0, 0.3, 4), np.linspace(0.3, 1.0, 8)[1:]]  # non-uniform
    N = len(mesh) - 1
    t = _point_times(mesh)
    cur, nxt = Tr.next_points(N)
    assert cur.size == nxt.size == 4 * N
    order = np.argsort(t)
    np.testing.assert_array_equal(np.sort(cur), np.sort(order[:-1]))
    succ = dict(zip(order[:-1], order[1:], strict=True))
    np.testing.assert_array_equal(nxt, [succ[c] for c in cur])
    assert np.all(t[nxt] > t[cur])


def _arm_swing(omega=2.0, T=1.0, n=4001):
    """wmm1 (p1, no obstacles) standing still, its arm turning at ``omega`` rad/s."""
    problem = dataclasses.replace(load_problem("p1"), obstacles=())
    t = np.linspace(0.0, T, n)
    q = np.tile(np.asarray(problem.start, float), (n, 1))
    q[:, 3] = -1.0 + omega * t
    qd = np.zeros_like(q)
    qd[:, 3] = omega
    return problem, Motion(t=t, q=q, qd=qd, qdd=np.zeros_like(q), tau=np.zeros((n, 3)), T=T)


def test_sweep_clearance_is_a_millimetre_plus_twice_the_sagitta():
    """An arm of length 1 m turning at omega about a still platform: between points dt apart
    its tip leaves the chord by R (1 - cos(omega dt / 2)) (the corners stay: no bend), so the
    clearance is 1 mm plus twice that, capped at the model's; a still arm has none."""
    omega = 8.0
    problem, motion = _arm_swing(omega)
    a, b = capsule_endpoints(problem.robot, motion.q[:1])
    R = float(np.linalg.norm(b[0, 0, :2] - a[0, 0, :2]))
    assert R == pytest.approx(1.0)
    model = Tr._Model(problem, 0.02)
    mesh = np.r_[np.linspace(0.0, 0.5, 11), np.linspace(0.5, 1.0, 3)[1:]]  # fine, then coarse
    N = len(mesh) - 1
    c = C.sweep_clearance(model, mesh, motion)
    cur, nxt = Tr.next_points(N)
    t = _point_times(mesh)
    dt = t[nxt] - t[cur]
    want = np.minimum(1e-3 + 2.0 * R * (1.0 - np.cos(omega * dt / 2)), 0.02)
    np.testing.assert_allclose(c[cur], want, rtol=1e-6)
    assert want.min() < 0.005 and want.max() == 0.02  # both regimes are exercised
    still = dataclasses.replace(motion, q=motion.q * [1, 1, 1, 0] + [0, 0, 0, 0.3])
    np.testing.assert_allclose(C.sweep_clearance(model, mesh, still), 1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("where, blocked", [("inside", True), ("outside", False)])
def test_sweep_rows_admit_a_line_exactly_when_the_hull_of_both_poses_misses(where, blocked):
    """The arm at two angles 0.4 rad apart, a 2 cm circle on the bisector: at 0.5 m (inside
    the swept sector) a line separates it from each pose alone but from none of both (the
    point's rows with the sweep rows at the next pose); at 1.2 m (beyond the tip) one does.
    shapely's hull of the two capsules says the same."""
    base = load_problem("p1")
    q_a = np.asarray(base.start, float).copy()
    q_b = q_a.copy()
    q_b[3] += 0.4
    a, b = capsule_endpoints(base.robot, np.stack([q_a, q_b]))
    joint = a[0, 0, :2]
    mid = 0.5 * ((b[0, 0, :2] - joint) + (b[1, 0, :2] - joint))
    u = mid / np.linalg.norm(mid)
    centre = joint + (0.5 if where == "inside" else 1.2) * u
    circle = Obstacle(kind="circle", vertices=None, center=centre, radius=0.02)
    problem = dataclasses.replace(base, obstacles=(circle,))
    model = Tr._Model(problem, 1e-3)
    link_pairs = [i for i, p in enumerate(model.pairs) if p.body == 0]
    assert link_pairs == [1]  # pair 0 the platform, pair 1 the link
    grp = 1 + model.na + 1
    fun, arrays = model.groups[grp]
    sfun, sarrays = model.sweep_groups[grp]
    za, zb = (np.r_[q, np.zeros(model.nz - model.nq)] for q in (q_a, q_b))
    angles = np.linspace(-np.pi, np.pi, 3600, endpoint=False)

    def feasible(parts, phi):
        lines = np.zeros(model.nl)
        lines[2] = phi  # pair 1's angle; beta = 0
        up, down = np.inf, -np.inf
        for f, z, arr in parts:
            v0 = np.array(f(z, lines)).ravel()
            up = min(up, np.min(np.where(arr.lo > -1e5, v0 - arr.lo, np.inf)))
            down = max(down, np.max(np.where(arr.hi < 1e5, v0 - arr.hi, -np.inf)))
        return up >= down  # an offset beta in [down, up] holds every row

    alone_a = any(feasible([(fun, za, arrays)], p) for p in angles)
    alone_b = any(feasible([(fun, zb, arrays)], p) for p in angles)
    both = any(feasible([(fun, za, arrays), (sfun, zb, sarrays)], p) for p in angles)
    assert alone_a and alone_b
    assert both == (not blocked)
    caps = [sg.LineString([a[k, 0, :2], b[k, 0, :2]]).buffer(0.05 + 1e-3) for k in (0, 1)]
    hull = caps[0].union(caps[1]).convex_hull
    assert hull.intersects(sg.Point(centre).buffer(0.02)) == blocked


def test_grouped_rows_are_the_rows_of_one_function():
    """p2's transcription on 6 intervals with sweep rows and per-point clearances: keeping every
    group by the drop mask (each group's rows by its own function) gives the same constraints
    and bounds as no mask (one function for all), value for value."""
    problem = load_problem("p2")
    model = Tr._Model(problem, 0.02)
    N = 6
    K = Tr._POINTS * N + 1
    groups = 1 + model.na + len(model.pairs)
    clear = np.linspace(0.002, 0.02, K)
    one = Tr._Transcription(model, N, 0.0, None, None, clear, sweep=True)
    keep_all = np.zeros((groups, K), bool)
    grouped = Tr._Transcription(model, N, 0.0, keep_all, None, clear, sweep=True)
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.0, 1.0, one.nlp["x"].numel())
    x[0] = 5.0
    rows = []
    for tr in (one, grouped):
        g = np.array(ca.Function("g", [tr.nlp["x"]], [tr.nlp["g"]])(x)).ravel()
        rows.append(np.array(sorted(zip(g, tr.lbg, tr.ubg, strict=True))))
    assert rows[0].shape == rows[1].shape
    np.testing.assert_array_equal(rows[0], rows[1])
    # without the sweep, fewer rows: the sweep adds the body sides at the next points
    plain = Tr._Transcription(model, N, 0.0, None, None, clear, sweep=False)
    n_body = sum(int(np.sum(arr.clear_lo)) for _, arr in model.sweep_groups.values())
    assert one.lbg.size - plain.lbg.size == n_body * 4 * N


def test_the_energy_bound_is_a_chain_of_local_rows_equal_to_booles_rule():
    """p3-et's E / T <= et_max: accumulated interval by interval (the chain rows hold at the
    packed guess), its last value times T equals E as the cost computes it (Boole's rule, the
    same problem with J = E), and no constraint row is dense (the Jacobian's densest row has
    the nonzeros of one interval, not of every point)."""
    from wmm_gym.refine.pipeline import rpa_motion
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator("p3-et")
    warm = rpa_motion(ev, ev.initial_guess(), 400)
    energy = dataclasses.replace(
        ev.problem, cost=dataclasses.replace(ev.problem.cost, alpha=1.0, et_max=None)
    )
    N = 6
    mesh = Tr.uniform_mesh(N)
    out = []
    for problem in (ev.problem, energy):
        model = Tr._Model(problem, 0.02)
        tr = Tr._Transcription(model, N, float(warm.q[-1, 2]), None, mesh)
        Z, A, Am, L, _ = C._points_guess(model, mesh, warm)
        x = tr.pack(warm.T, Z, A, Am, L)
        g = np.array(ca.Function("g", [tr.nlp["x"]], [tr.nlp["g"]])(x)).ravel()
        out.append((tr, x, g))
    (tr, x, g), (tr_e, x_e, _) = out
    assert tr.chain and not tr_e.chain and tr.sizes[5] == N + 1
    e = x[-(N + 1):]
    assert e[0] == 0.0 and np.all(np.diff(e) > 0)
    E = float(tr_e.J_fun(x_e))
    assert e[-1] * warm.T == pytest.approx(E, rel=1e-12)
    assert g[-1] == pytest.approx(e[-1], rel=1e-12)  # the bound's row is the chain's end
    np.testing.assert_allclose(g[-(N + 1):-1], 0.0, atol=1e-12)  # the chain rows hold
    jac = ca.Function("j", [tr.nlp["x"]], [ca.jacobian(tr.nlp["g"], tr.nlp["x"])])
    nnz_per_row = np.diff(jac.sparsity_out(0).get_crs()[0])
    assert nnz_per_row.max() < 0.2 * x.size


def _record_transcriptions(monkeypatch):
    """The (N, sweep) of every transcription collocate builds, in order."""
    seen = []
    orig = C._Transcription

    def spy(model, N, goal_theta, drop, mesh, clear, sweep):
        seen.append((N, bool(sweep), clear is not None))
        return orig(model, N, goal_theta, drop, mesh, clear, sweep)

    monkeypatch.setattr(C, "_Transcription", spy)
    return seen


@pytest.mark.parametrize("outruns", [False, True])
def test_a_first_mesh_outrun_between_its_points_is_solved_again_with_sweep_rows(
    monkeypatch, outruns
):
    """A first-mesh optimum that passes deep into an obstacle between its points (by the
    verification's collision check) is solved again on the same mesh with sweep rows, from
    itself, and so are its repairs; one that does not is not. The bang-bang straight drive,
    whose check is made to say so: the optimum is the same either way."""
    from tests.refine.test_collocation import straight_drive

    problem, warm, T_star = straight_drive()
    seen = _record_transcriptions(monkeypatch)
    checked = []

    def check(model, motion):
        checked.append(motion.T)
        return outruns

    monkeypatch.setattr(C, "_outruns", check)
    res = C.collocate(problem, warm, nodes=12, max_nodes=12)
    assert res.motion is not None and len(checked) == 1  # the first start's optimum, once
    first = [s for s in seen if s[0] == 12]
    assert first[:1] == [(12, False, False)]  # the arm-blended start converged: no other
    if outruns:
        assert first[1] == (12, True, True) and res.mesh[0][0] == 12
    else:
        assert not any(s[1] for s in first)
    assert abs(res.J - T_star) <= 5e-3 * T_star


@pytest.mark.slow
def test_p7_carry_first_mesh_with_sweep_rows_verifies():
    """p7-carry's arm outruns the first mesh's fixed 2 cm clearance between the points (its
    optimum collides, by the collision module's certified check); solved again with sweep rows
    it is clear, and the pipeline verifies the collocation (at 10 times its density, by the
    collision module and a forward simulation)."""
    import json
    from pathlib import Path

    from optimisers.refine import refine
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator("p7-carry")
    # the best candidate of the default reproduction's p7-carry search (cmaes, seed 0)
    sol = Path(__file__).parent / "data" / "p7-carry-x.json"
    x = np.array(json.loads(sol.read_text()))
    res = refine(ev, x, max_nodes=30)  # the first mesh (and its repairs) alone
    assert res.stage == "collocation", res.reason
    assert res.T < res.stages["retimed"].T
