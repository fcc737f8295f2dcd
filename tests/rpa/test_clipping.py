"""Clipping (section 5.5) against a brute-force scan in T.

The oracle evaluates every bound directly in T (velocities nu_xi / T, accelerations
nu_xixi / T^2, torques D / T^2 + Q, stability H0 + H2 / T^2 + H4 / T^4, E/T and J by the
trapezoid rule of their definitions, eq. (7)) on a fine log-spaced scan, and refines the scan's
transitions by bisection. The synthetic coefficient arrays are built so that each kind of bound
is active: velocity, acceleration, torque (bounded below and above in T), stability with two
admissible intervals per sample and several windows overall, E/T, and infeasible cases.
"""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.rpa.clipping import KINDS, Clipper, clip, cost_coefficients, cost_polynomial, j_of_T
from wmm_gym.tasks.problem import Cost, Limits

S, N = 24, 4
XI = np.linspace(0.0, 1.0, S) ** 1.3  # a non-uniform grid on [0, 1]
T_SCAN = np.geomspace(1e-2, 1e3, 4000)


def limits(v=np.inf, a=np.inf, tau=np.inf) -> Limits:
    """Symmetric bounds, or asymmetric ones given as (min, max) pairs."""

    def pair(x):
        if isinstance(x, tuple):
            return tuple(np.broadcast_to(np.asarray(y, float), (N,)).copy() for y in x)
        x = np.broadcast_to(np.asarray(x, float), (N,)).copy()
        return -x, x

    vmin, vmax = pair(v)
    amin, amax = pair(a)
    tmin, tmax = pair(tau)
    return Limits(
        qa_min=-np.ones(N - 2),
        qa_max=np.ones(N - 2),
        v_min=vmin,
        v_max=vmax,
        a_min=amin,
        a_max=amax,
        tau_min=tmin,
        tau_max=tmax,
    )


# ---------------------------------------------------------------------------------------------
# Synthetic cases


def rest_profile(rng, B):
    """Rest-to-rest quintic per joint: nu_xi, nu_xixi (B, S, N)."""
    d = rng.uniform(0.5, 2.0, (B, 1, N)) * rng.choice([-1.0, 1.0], (B, 1, N))
    x = XI[None, :, None]
    return d * 30 * x**2 * (1 - x) ** 2, d * 60 * x * (1 - x) * (1 - 2 * x)


def inertial(rng, nu_xi, nu_xixi):
    m = rng.uniform(0.5, 2.0, (nu_xi.shape[0], 1, N))
    return m * nu_xixi + 0.3 * nu_xi**2 + 0.05 * rng.normal(size=nu_xi.shape)


def case(kind: str, seed: int = 0, B: int = 6):
    """Coefficient arrays, limits, H (or None) and H_scale of one synthetic case."""
    rng = np.random.default_rng(seed)
    nu_xi, nu_xixi = rest_profile(rng, B)
    D = inertial(rng, nu_xi, nu_xixi)
    Q = np.zeros_like(D)
    H, H_scale = None, None
    lim = limits(v=3.0, a=8.0, tau=20.0)
    if kind == "velocity":
        lim = limits(v=rng.uniform(0.3, 0.6), a=50.0, tau=200.0)
    elif kind == "acceleration":
        lim = limits(v=50.0, a=rng.uniform(0.2, 0.5), tau=200.0)
    elif kind == "torque":
        lim = limits(v=50.0, a=50.0, tau=rng.uniform(0.3, 0.8))
    elif kind in ("torque_window", "conflict"):
        # samples 3..6: gravity beyond the bound, cancelled by an opposing inertial term when
        # fast enough (u >= 0.1 / k); D elsewhere caps u <= 1 / kb: T in a bounded window
        k = rng.uniform(0.5, 2.0, (B, 1))
        kb = rng.uniform(0.05, 0.15, (B, 1))
        D = np.zeros_like(D)
        Q = np.zeros_like(D)
        Q[:, 3:7, 2] = 1.1
        D[:, 3:7, 2] = -k
        D[:, 10:14, 3] = kb * rng.uniform(0.5, 1.0, (B, 4))
        lim = limits(v=50.0, a=50.0, tau=1.0)
        if kind == "conflict":  # a velocity bound asking for T = 1.5 x the window's upper end
            Tmax = 1.0 / np.sqrt(0.1 / k[:, 0])
            nu_xi = nu_xi * (1.5 * Tmax / np.abs(nu_xi).max(axis=(1, 2)))[:, None, None]
            lim = limits(v=1.0, a=50.0, tau=1.0)
    elif kind == "torque_fast":  # torque alone fails, least near u = 0.35, velocity caps u
        D = np.zeros_like(D)
        Q = np.zeros_like(D)
        g = rng.uniform(0.9, 1.1, (B, 1))
        Q[:, 4, 2], D[:, 4, 2] = 1.5, -1.0 * g[:, 0]  # needs u >= 0.5 / g
        Q[:, 9, 3], D[:, 9, 3] = 0.8, 1.0  # needs u <= 0.2
        nu_xi = nu_xi * (np.sqrt(10.0) / np.abs(nu_xi).max(axis=(1, 2)))[:, None, None]
        lim = limits(v=1.0, a=50.0, tau=1.0)  # velocity: u <= 0.1
    elif kind == "asymmetric":  # asymmetric bounds, a gravity offset within them
        Q = np.broadcast_to(np.array([0.0, 0.0, 0.5, -0.2]), D.shape).copy()
        lim = limits(v=(-0.4, 0.9), a=(-3.0, 1.5), tau=((-0.6, -1, -0.5, -1.5), (1.5, 1, 2.0, 0.5)))
    elif kind == "odd_bounds":  # a_min > 0: no rest-to-rest profile can meet it
        lim = limits(v=5.0, a=(0.05, 10.0), tau=50.0)
    elif kind == "gravity":  # |Q| > tau_max with D = 0 at one sample: no T at all
        lim = limits(v=5.0, a=20.0, tau=1.0)
        D = D * 0.1
        Q[:, 5, 1] = rng.uniform(1.05, 1.5, B)
        D[:, 5, 1] = 0.0
    elif kind in ("stability", "stability_bad", "stability_static"):
        lim = limits(v=np.abs(nu_xi).max() * np.sqrt(8.0), a=50.0, tau=200.0)  # u <= 8
        H0 = 1.0 + rng.uniform(0.0, 1.0, (B, S))
        H2 = rng.uniform(0.0, 1.0, (B, S))
        H4 = np.zeros((B, S))
        # forbidden bands (r1, r2) of u: H = k (u - r1)(u - r2), two windows per sample
        bands = [(0.5, 0.8), (1.5, 2.0), (3.0, 4.0)]
        for j, (r1, r2) in enumerate(bands):
            for s in (2 + j, 12 + j):
                g = rng.uniform(0.95, 1.05, B)
                a1, a2 = r1 * g, r2 * g * rng.uniform(0.98, 1.02, B)
                kk = rng.uniform(0.5, 2.0, B)
                H0[:, s], H2[:, s], H4[:, s] = kk * a1 * a2, -kk * (a1 + a2), kk
        # a cap u <= rc: H = k (rc - u)(u + 1)
        rc = rng.uniform(5.0, 6.0, B)
        kk = rng.uniform(0.5, 2.0, B)
        H0[:, 20], H2[:, 20], H4[:, 20] = kk * rc, kk * (rc - 1.0), -kk
        if kind == "stability_bad":  # sample 7 allows u in [0.6, 0.7] only: inside band 1
            kk = rng.uniform(0.5, 2.0, B)
            H0[:, 7], H2[:, 7], H4[:, 7] = -kk * 0.6 * 0.7, kk * 1.3, -kk
        if kind == "stability_static":  # static deficit at sample 9, no dynamic help
            H0[:, 9] = -rng.uniform(0.05, 0.5, B)
            H2[:, 9] = 0.0
            H4[:, 9] = 0.0
        H = (H0, H2, H4)
        H_scale = np.full(B, 2.0)
    elif kind == "et":
        lim = limits(v=4.0, a=10.0, tau=20.0)
        Q = rng.normal(0.0, 2.0, D.shape)
    else:
        raise KeyError(kind)
    return dict(nu_xi=nu_xi, nu_xixi=nu_xixi, D=D, Q=Q, H=H, H_scale=H_scale, limits=lim)


def et_cost(c, alpha=0.0):
    """An E/T bound between the static value and the value at the fastest kinodynamic T."""
    w = np.array([0.5, 0.5, 1.0, 1.0])
    cl = Clipper(XI, c["limits"], Cost(alpha=0.0, w=w))
    E = cl.effort_coefficients(c["D"], c["Q"])
    r = clip(XI, c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["limits"], Cost())
    u = 1.0 / r.T**2
    et_fast = E[:, 0] + E[:, 1] * u + E[:, 2] * u**2
    tol = float(np.min(E[:, 0] + 0.5 * (et_fast - E[:, 0])))
    return Cost(alpha=alpha, w=w, et_max=tol)


# ---------------------------------------------------------------------------------------------
# The oracle: bounds evaluated directly in T


def ref(lo, hi):
    m = np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0), np.where(np.isfinite(hi), hi, 0))
    return np.where(m > 0, m, 1.0)


def direct_excess(c, cost, T):
    """{kind: (B, m) normalised excess (unclipped)} at travel times T (B, m)."""
    lim = c["limits"]
    Tb = T[:, :, None, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        v = c["nu_xi"][:, None] / Tb
        a = c["nu_xixi"][:, None] / Tb**2
        tau = c["D"][:, None] / Tb**2 + c["Q"][:, None]
    out = {}
    for kind, x, lo, hi in (
        ("velocity", v, lim.v_min, lim.v_max),
        ("acceleration", a, lim.a_min, lim.a_max),
        ("torque", tau, lim.tau_min, lim.tau_max),
    ):
        e = np.maximum(x - hi, lo - x) / ref(lo, hi)
        out[kind] = e.max(axis=(2, 3))
    if c["H"] is not None:
        H0, H2, H4 = (h[:, None] for h in c["H"])
        Tq = T[:, :, None]
        p = (H0 + H2 / Tq**2 + H4 / Tq**4) / np.reshape(c["H_scale"], (-1, 1, 1))
        out["stability"] = -p.min(axis=2)
    if cost.et_max is not None:
        out["et"] = (direct_E(c, cost, T) / T - cost.et_max) / cost.et_max
    return out


def direct_E(c, cost, T):
    lim = c["limits"]
    tr = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    tau = c["D"][:, None] / T[:, :, None, None] ** 2 + c["Q"][:, None]
    f = (cost.w * (tau / tr) ** 2).sum(-1)  # (B, m, S)
    return T * np.trapezoid(f, XI, axis=-1)


def direct_J(c, cost, T):
    """Eq. (7) by the trapezoid rule in xi (dt = T dxi) at travel times T (B, m)."""
    lim = c["limits"]
    tr = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    vr = np.maximum(np.abs(lim.v_min), np.abs(lim.v_max))
    Tb = T[:, :, None, None]
    tau = c["D"][:, None] / Tb**2 + c["Q"][:, None]
    qd = c["nu_xi"][:, None] / Tb
    E = T * np.trapezoid((cost.w * (tau / tr) ** 2).sum(-1), XI, axis=-1)
    P = T * np.trapezoid((cost.w * (qd * tau / (vr * tr)) ** 2).sum(-1), XI, axis=-1)
    return (1 - cost.alpha) * T + cost.alpha * ((1 - cost.beta) * E + cost.beta * P)


def admissible(c, cost, T, slack=0.0):
    ex = direct_excess(c, cost, T)
    return np.all([e <= slack for e in ex.values()], axis=0)


def rows_of(c, rows):
    """The sub-case of the given rows (repeats allowed)."""
    sub = dict(c)
    for k in ("nu_xi", "nu_xixi", "D", "Q"):
        sub[k] = c[k][rows]
    if c["H"] is not None:
        sub["H"] = tuple(h[rows] for h in c["H"])
        sub["H_scale"] = np.broadcast_to(c["H_scale"], (c["D"].shape[0],))[rows]
    return sub


def bisect(c, cost, rows, t_in, t_out, iters=60):
    """Boundaries between admissible t_in and inadmissible t_out (m,) of the rows (m,)."""
    sub = rows_of(c, rows)
    t_in, t_out = np.array(t_in, float), np.array(t_out, float)
    for _ in range(iters):
        mid = np.sqrt(t_in * t_out)
        ok = admissible(sub, cost, mid[:, None])[:, 0]
        t_in, t_out = np.where(ok, mid, t_in), np.where(ok, t_out, mid)
    return t_in


def scan_windows(c, cost):
    """Per row, the admissible windows of the scan, refined by bisection: list of (lo, hi)."""
    ok = admissible(c, cost, np.broadcast_to(T_SCAN, (c["D"].shape[0], T_SCAN.size)))
    assert not ok[:, 0].any(), "the scan must start below every admissible T"
    b, k = np.nonzero(ok[:, 1:] != ok[:, :-1])
    rising = ok[b, k + 1]
    t_in = np.where(rising, T_SCAN[k + 1], T_SCAN[k])
    ends = bisect(c, cost, b, t_in, np.where(rising, T_SCAN[k], T_SCAN[k + 1]))
    out = []
    for row in range(ok.shape[0]):
        e = list(ends[b == row])
        if ok[row, -1]:
            e.append(np.inf)
        out.append(list(zip(e[0::2], e[1::2], strict=True)))
    return out


def run(c, cost):
    args = (c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["limits"], cost, c["H"])
    return clip(XI, *args, H_scale=c["H_scale"])


FEASIBLE = ["velocity", "acceleration", "torque", "torque_window", "stability", "et", "asymmetric"]
INFEASIBLE = [
    "gravity",
    "conflict",
    "torque_fast",
    "odd_bounds",
    "stability_bad",
    "stability_static",
]


def cost_for(kind, c, alpha=0.0, beta=0.0):
    if kind == "et":
        return et_cost(c, alpha)
    return Cost(alpha=alpha, beta=beta, w=np.array([0.5, 0.5, 1.0, 1.0]))


# ---------------------------------------------------------------------------------------------
# Windows, minimum time, feasibility


@pytest.mark.parametrize("kind", FEASIBLE + INFEASIBLE)
def test_windows_match_scan(kind):
    c = case(kind, seed=1)
    cost = cost_for(kind, c)
    r = run(c, cost)
    scan = scan_windows(c, cost)
    for b, wins in enumerate(scan):
        got = r.windows[b][~np.isnan(r.windows[b, :, 0])]
        assert len(got) == len(wins), (b, got, wins)
        for (lo, hi), (glo, ghi) in zip(wins, got, strict=True):
            assert glo == pytest.approx(lo, rel=1e-9)
            if np.isinf(hi):
                assert np.isinf(ghi)
            else:
                assert ghi == pytest.approx(hi, rel=1e-9)
        assert bool(r.feasible[b]) == (len(wins) > 0)
    if kind in FEASIBLE:
        assert r.feasible.all()
    else:
        assert not r.feasible.any()
        assert np.isnan(r.T).all() and np.isnan(r.J).all()


def test_several_windows_and_bounded_torque_window():
    c = case("stability", seed=2)
    c["limits"] = limits(v=c["limits"].v_max[0], a=1e3, tau=1e3)
    r = run(c, Cost())
    n_win = (~np.isnan(r.windows[..., 0])).sum(axis=1)
    assert (n_win == 4).all()  # between the cap and band 3, between bands, beyond band 1
    assert np.isinf(r.windows[:, -1, 1]).all()
    np.testing.assert_allclose(r.windows[:, 0, 0], r.stability.T_lower, rtol=1e-12)
    assert (r.stability.T_lower > r.velocity.T_lower).all()  # the cap u <= rc < 8 is active
    c = case("torque_window", seed=2)
    r = run(c, Cost())
    assert np.isfinite(r.torque.T_upper).all() and (r.torque.T_upper > r.torque.T_lower).all()


@pytest.mark.parametrize("kind", FEASIBLE)
def test_minimum_time_is_smallest_admissible_T(kind):
    c = case(kind, seed=3)
    cost = cost_for(kind, c)
    r = run(c, cost)
    ok = admissible(c, cost, np.broadcast_to(T_SCAN, (c["D"].shape[0], T_SCAN.size)))
    k = np.argmax(ok, axis=1)
    assert ok[np.arange(k.size), k].all() and (k > 0).all()
    t_min = bisect(c, cost, np.arange(k.size), T_SCAN[k], T_SCAN[k - 1])
    np.testing.assert_allclose(r.T, t_min, rtol=1e-6)
    np.testing.assert_allclose(r.J, r.T, rtol=1e-12)
    assert np.all(admissible(c, cost, r.T[:, None], slack=1e-9))


def test_each_kind_can_be_the_active_one():
    for kind in ("velocity", "acceleration", "torque"):
        r = run(case(kind, seed=4), Cost())
        np.testing.assert_allclose(r.T, r.bound(kind).T_lower, rtol=1e-12)
        assert np.all(np.abs(r.bound(kind).margin) < 1e-9)
    c = case("et", seed=4)
    cost = et_cost(c)
    r = run(c, cost)
    np.testing.assert_allclose(r.T, r.et.T_lower, rtol=1e-12)
    assert np.all(np.abs(r.et.margin) < 1e-9) and (r.et.T_lower > r.velocity.T_lower).all()


# ---------------------------------------------------------------------------------------------
# Cost


@pytest.mark.parametrize("beta", [0.0, 0.4, 1.0])
@pytest.mark.parametrize(
    "kind", ["torque", "torque_window", "stability", "et", "velocity", "asymmetric"]
)
def test_cost_is_minimal_over_the_admissible_set(kind, beta):
    c = case(kind, seed=5)
    cost = cost_for(kind, c, alpha=0.6, beta=beta)
    if kind == "et":
        cost = Cost(alpha=0.6, beta=beta, w=cost.w, et_max=cost.et_max)
    r = run(c, cost)
    assert r.feasible.all()
    np.testing.assert_allclose(r.J, direct_J(c, cost, r.T[:, None])[:, 0], rtol=1e-9)
    assert np.all(admissible(c, cost, r.T[:, None], slack=1e-9))
    T = np.broadcast_to(T_SCAN, (r.T.size, T_SCAN.size))
    J = np.where(admissible(c, cost, T), direct_J(c, cost, T), np.inf)
    assert np.all(r.J <= J.min(axis=1) * (1 + 1e-9))
    # the scan's windows' ends (bisected) and a fine scan around the scan's best point
    for b, wins in enumerate(scan_windows(c, cost)):
        ends = np.array([t for w in wins for t in w if np.isfinite(t)])
        k = int(np.argmin(J[b]))
        fine = np.geomspace(T_SCAN[max(k - 1, 0)], T_SCAN[min(k + 1, T_SCAN.size - 1)], 2001)
        Tb = np.concatenate([ends, fine])[None]
        sub = rows_of(c, [b])
        ok = admissible(sub, cost, Tb, slack=1e-9)
        best = np.min(np.where(ok, direct_J(sub, cost, Tb), np.inf))
        assert r.J[b] <= best * (1 + 1e-9)
        assert r.J[b] == pytest.approx(best, rel=1e-7)


def test_eq16_interior_optimum_and_coefficients():
    c = case("torque", seed=6)
    c["limits"] = limits(v=50.0, a=50.0, tau=5.0)  # loose: Tm admissible for most rows
    cost = Cost(alpha=0.7, w=np.array([0.0, 0.0, 0.5, 0.5]))
    C0, C2, C4 = cost_coefficients(XI, c["D"], c["Q"], cost, c["limits"])
    T = np.geomspace(0.3, 30.0, 7)[None].repeat(C0.size, 0)
    J15 = T * (C0[:, None] + C2[:, None] / T**2 + C4[:, None] / T**4)  # eq. (15)
    np.testing.assert_allclose(J15, direct_J(c, cost, T), rtol=1e-12)
    Tm = np.sqrt((C2 + np.sqrt(C2**2 + 12 * C0 * C4)) / (2 * C0))  # eq. (16)
    r = run(c, cost)
    interior = Tm > r.windows[:, 0, 0]
    assert interior.sum() >= 3
    np.testing.assert_allclose(r.T[interior], Tm[interior], rtol=1e-12)
    np.testing.assert_allclose(r.T[~interior], r.windows[~interior, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(j_of_T(r.T, XI, c["nu_xi"], c["D"], c["Q"], cost, c["limits"]), r.J)


def test_eq16_with_negative_C2():
    """Gravity opposing inertia (C2 < 0): still one minimum, the formula's, in T > 0."""
    c = case("torque", seed=7)
    c["Q"] = -2.0 * c["D"]
    c["limits"] = limits(v=50.0, a=50.0, tau=50.0)
    cost = Cost(alpha=0.5, w=np.ones(N))
    C0, C2, C4 = cost_coefficients(XI, c["D"], c["Q"], cost, c["limits"])
    assert (C2 < 0).all()
    Tm = np.sqrt(6 * C4 / (np.sqrt(C2**2 + 12 * C0 * C4) - C2))  # eq. (16), second form
    T = np.geomspace(1e-2, 1e3, 20001)[None].repeat(C0.size, 0)
    J = direct_J(c, cost, T)
    k = J.argmin(axis=1)
    np.testing.assert_allclose(Tm, T[np.arange(C0.size), k], rtol=1e-3)
    r = run(c, cost)
    np.testing.assert_allclose(r.T, np.maximum(Tm, r.windows[:, 0, 0]), rtol=1e-12)


def test_polynomial_matches_direct_J_with_power():
    c = case("velocity", seed=8)
    cost = Cost(alpha=0.3, beta=0.7, w=np.array([1.0, 0.2, 0.5, 0.0]))
    T = np.geomspace(0.5, 20.0, 9)[None].repeat(c["D"].shape[0], 0)
    got = j_of_T(T, XI, c["nu_xi"], c["D"], c["Q"], cost, c["limits"])
    np.testing.assert_allclose(got, direct_J(c, cost, T), rtol=1e-12)
    A = cost_polynomial(XI, c["nu_xi"], c["D"], c["Q"], cost, c["limits"])
    assert A.shape == (c["D"].shape[0], 4)


# ---------------------------------------------------------------------------------------------
# Grading of infeasible candidates


def scan_violation(c, cost):
    """Least over the scan (and T -> inf) of the largest excess, refined by a fine scan around
    the scan's best point: {"total": (B,), kind: (B,)} for the kinds that are on."""
    B = c["D"].shape[0]
    T = np.concatenate([T_SCAN[::2], np.geomspace(1e3, 1e8, 100)])
    ex = {k: np.maximum(v, 0.0) for k, v in direct_excess(c, cost, np.tile(T, (B, 1))).items()}
    out = {}
    for name in ["total", *ex]:
        v = np.max(list(ex.values()), axis=0) if name == "total" else ex[name]
        out[name] = v.min(axis=1)
        if not (out[name] > 0).any():
            continue
        k = np.argmin(v, axis=1)
        lo, hi = T[np.maximum(k - 1, 0)], T[np.minimum(k + 1, T.size - 1)]
        fine = np.exp(np.linspace(np.log(lo), np.log(hi), 4001).T)
        exf = direct_excess(c, cost, fine)
        vf = np.max([np.maximum(exf[q], 0.0) for q in (ex if name == "total" else [name])], 0)
        out[name] = np.minimum(out[name], vf.min(axis=1))
    return out


@pytest.mark.parametrize("kind", FEASIBLE + INFEASIBLE)
def test_violation_against_scan(kind):
    c = case(kind, seed=9)
    cost = cost_for(kind, c)
    r = run(c, cost)
    assert np.all((r.violation == 0) == r.feasible)
    # never above the refined scan's least, and close to it (it is attained: see below)
    for k, v in scan_violation(c, cost).items():
        got = r.violation if k == "total" else r.bound(k).violation
        assert np.all(got <= v * (1 + 1e-6) + 1e-15) and np.all(got >= v * (1 - 1e-4)), k
        if k != "total":
            assert np.all((got > 0) == np.isnan(r.bound(k).windows[:, 0, 0])), k
    # the margins at T_eval are minus the excess there; the violation is attained there
    ex = direct_excess(c, cost, r.T_eval[:, None])
    worst = np.max([np.maximum(e[:, 0], 0.0) for e in ex.values()], axis=0)
    np.testing.assert_allclose(worst[~r.feasible], r.violation[~r.feasible], rtol=1e-9)
    for k in KINDS:
        want = -ex[k][:, 0] if k in ex else np.full(r.T.size, np.inf)
        np.testing.assert_allclose(r.bound(k).margin, want, rtol=1e-9, atol=1e-12, err_msg=k)


def test_violation_decreases_towards_feasibility():
    # gravity: excess independent of T, exactly (Q - tau_max) / tau_max
    c = case("gravity", seed=10, B=1)
    vals = []
    for q in (1.6, 1.4, 1.2, 1.05, 0.98):
        c["Q"][:, 5, 1] = q
        vals.append(run(c, Cost()).violation[0])
    np.testing.assert_allclose(vals[:4], [0.6, 0.4, 0.2, 0.05], rtol=1e-12)
    assert vals[4] == 0.0
    # stability static deficit: -H0 / H_scale
    c = case("stability_static", seed=10)
    r = run(c, Cost())
    np.testing.assert_allclose(r.stability.violation, -c["H"][0][:, 9] / 2.0, rtol=1e-12)
    # a velocity bound against a torque window: relax v_max step by step
    c = case("conflict", seed=10, B=3)
    v0 = c["limits"].v_max[0]
    seq = []
    for f in (1.0, 1.2, 1.4, 1.6, 3.0):
        c["limits"] = limits(v=v0 * f, a=50.0, tau=1.0)
        seq.append(run(c, Cost()).violation)
    seq = np.array(seq)
    assert np.all(seq[0] > 0) and np.all(seq[-1] == 0)
    assert np.all(np.diff(seq, axis=0) <= 0) and np.all((seq[:-1] > seq[1:]) | (seq[1:] == 0))


# ---------------------------------------------------------------------------------------------
# Input errors


def test_shape_and_nan_errors():
    c = case("velocity", seed=11, B=3)
    args = [c["nu_xi"], c["nu_xixi"], c["D"], c["Q"]]
    lim, cost = c["limits"], Cost()
    with pytest.raises(ValueError, match=r"nu_xi must have shape \(B, S, n\) = \(3, 24, 4\)"):
        clip(XI, args[0][:, :-1], *args[1:], lim, cost)
    with pytest.raises(ValueError, match=r"D_tau must have shape \(B, S, n\) = \(B, 23, 4\)"):
        clip(np.linspace(0.0, 1.0, S - 1), *args, lim, cost)
    with pytest.raises(ValueError, match=r"H2 must have shape \(B, S\) = \(3, 24\)"):
        H = (np.ones((3, S)), np.ones((3, S - 1)), np.ones((3, S)))
        clip(XI, *args, lim, cost, H)
    bad = c["D"].copy()
    bad[1, 4, 2] = np.nan
    with pytest.raises(ValueError, match=r"D_tau contains NaN or inf at index \(1, 4, 2\)"):
        clip(XI, args[0], args[1], bad, args[3], lim, cost)
    with pytest.raises(ValueError, match=r"xi must be strictly increasing"):
        clip(XI[::-1], *args, lim, cost)


def test_setup_errors():
    lim = limits(v=1.0, a=1.0, tau=1.0)
    with pytest.raises(ValueError, match=r"limits.v_max must have shape \(4,\)"):
        Clipper(XI, Limits(**{**lim.__dict__, "v_max": np.ones(3)}), Cost())
    with pytest.raises(ValueError, match=r"limits.a_min\[0\] = 2.0 exceeds"):
        Clipper(XI, Limits(**{**lim.__dict__, "a_min": np.full(N, 2.0)}), Cost())
    with pytest.raises(ValueError, match=r"velocity bound for the normalised power"):
        Clipper(XI, limits(tau=1.0), Cost(alpha=0.5, beta=0.5, w=np.ones(N)))
    with pytest.raises(ValueError, match=r"finite nonzero torque bound"):
        Clipper(XI, limits(v=1.0), Cost(alpha=0.5, w=np.ones(N)))
    with pytest.raises(ValueError, match=r"cost.alpha must lie in \[0, 1\]"):
        Clipper(XI, lim, Cost(alpha=1.5))
    with pytest.raises(ValueError, match=r"cost.w must have shape \(4,\)"):
        Clipper(XI, lim, Cost(alpha=0.5, w=np.ones(3)))
    # unweighted joints may be unbounded
    Clipper(XI, limits(v=1.0), Cost(alpha=0.5, w=np.zeros(N)))


def test_unbounded_optimum_and_default_stability_scale():
    # alpha = 1 without gravity: J = C4 / T^3 decreases for ever, the optimum is the limit T = inf
    c = case("torque", seed=12)
    cost = Cost(alpha=1.0, w=np.ones(N))
    r = run(c, cost)
    assert np.isinf(r.T).all() and (r.J == 0.0).all() and r.feasible.all()
    # the default H_scale is the candidate's largest |H0|
    c = case("stability", seed=12)
    r_default = clip(XI, c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["limits"], Cost(), c["H"])
    u = 1.0 / r_default.T**2
    H0, H2, H4 = c["H"]
    p = (H0 + H2 * u[:, None] + H4 * u[:, None] ** 2) / np.abs(H0).max(axis=1, keepdims=True)
    np.testing.assert_allclose(r_default.stability.margin, p.min(axis=1), rtol=1e-9, atol=1e-15)


def test_cost_function_errors():
    c = case("velocity", seed=13, B=2)
    args = (XI, c["nu_xi"], c["D"], c["Q"])
    with pytest.raises(ValueError, match=r"T must have shape \(B,\) or \(B, m\) with B = 2"):
        j_of_T(np.ones(3), *args, Cost(), c["limits"])
    with pytest.raises(ValueError, match=r"travel times T must be >= 0 s"):
        j_of_T(np.array([1.0, -1.0]), *args, Cost(), c["limits"])
    with pytest.raises(ValueError, match=r"eq. \(15\) holds for cost.beta = 0"):
        cost_coefficients(
            XI, c["D"], c["Q"], Cost(alpha=0.5, beta=0.5, w=np.ones(N)), limits(1, 1, 1)
        )


def test_result_reports_follow_the_registry():
    c = case("stability", seed=2, B=3)
    r = clip(XI, c["nu_xi"], c["nu_xixi"], c["D"], c["Q"], c["limits"], Cost(), c["H"])
    assert tuple(r.reports) == KINDS
    for k in KINDS:
        assert getattr(r, k) is r.bound(k) is r.reports[k]
    with pytest.raises(ValueError, match=r"unknown bound kind 'nope'"):
        r.bound("nope")
    with pytest.raises(AttributeError, match="nope"):
        r.nope  # noqa: B018
