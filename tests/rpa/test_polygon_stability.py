"""A convex-polygon ZMP stability region: the clipping's windows against a brute-force scan in T
of the ZMP-in-polygon condition (the ZMP of eq. (4) tested against the polygon's half-planes
directly), an inscribed polygon against the ellipse, the grading's violation against a scan in
u, the certified T on a dense replay, and the collocation's rows against the dynamics."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from wmm_gym.model import dynamics
from wmm_gym.rpa import constraints
from wmm_gym.rpa.certify import PHI_TOLERANCE, Certifier
from wmm_gym.rpa.clipping import Clipper
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import load_problem

T_SCAN = np.geomspace(0.3, 300.0, 1000)


def regular_polygon(k: int, radius: float, centre=(0.0, 0.0), turn: float = 0.3) -> np.ndarray:
    ang = turn + np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return np.c_[radius * np.cos(ang), radius * np.sin(ang)] + centre


@pytest.fixture(scope="module")
def base():
    """p4-zmp's evaluator (its parametrisation serves every stability region: the profiles
    do not depend on it)."""
    return Evaluator(load_problem("p4-zmp"))


def with_polygon(robot, poly):
    return replace(robot, stability_polygon=None if poly is None else np.asarray(poly, float))


def candidates(ev, n, seed, spread=0.4):
    rng = np.random.default_rng(seed)
    return np.clip(ev.initial_guess() + rng.normal(0.0, spread, (n, ev.dim)), -1, 1)


def grid_coefficients(ev, robot, X):
    prof = ev.parametrisation.profiles(X)
    return dynamics.coefficients(robot, prof.q, prof.q_xi, prof.q_xixi)


def edge_sides(poly, z):
    """(..., k) signed distances of the points z (..., 2) to the left of each edge of the
    counter-clockwise polygon (>= 0 on every edge: inside), from its vertices alone."""
    v = np.asarray(poly, float)
    w = np.roll(v, -1, axis=0)
    cross = (w[:, 0] - v[:, 0]) * (z[..., None, 1] - v[:, 1]) - (w[:, 1] - v[:, 1]) * (
        z[..., None, 0] - v[:, 0]
    )
    return cross / np.hypot(w[:, 0] - v[:, 0], w[:, 1] - v[:, 1])


def inside_oracle(poly, coef, T, msp):
    """(B,) whether the ZMP (eq. (4), relative to the MSP) is inside the polygon at every
    sample, with F_z > 0, at travel time T."""
    z = coef.zmp(T) + msp
    ok = (edge_sides(poly, z).min(axis=-1) >= 0.0) & (coef.force(T)[..., 2] > 0.0)
    return ok.all(axis=1)


def clip_stability(ev, robot, coef):
    clipper = Clipper(ev.parametrisation.xi, ev.problem.limits, ev.problem.cost)
    H = constraints.stability_terms(coef)
    return clipper(coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H,
                   H_scale=constraints.stability_scale(robot))  # fmt: skip


def in_windows(T, windows):
    """(B, m) whether each T of (m,) lies in one of each row's windows (B, K, 2)."""
    lo, hi = windows[..., 0][:, None, :], windows[..., 1][:, None, :]
    t = T[None, :, None]
    return np.any((t >= lo) & (t <= hi), axis=2)


SQUARE = np.array([[-0.22, -0.2], [0.28, -0.2], [0.28, 0.22], [-0.22, 0.22]])


def test_windows_match_a_scan_of_the_zmp_in_the_polygon(base):
    poly, robot = SQUARE, with_polygon(base.robot, SQUARE)
    coef = grid_coefficients(base, robot, candidates(base, 16, seed=1, spread=0.25))
    win = clip_stability(base, robot, coef).stability.windows
    msp = np.asarray(robot.msp, float)
    scan = np.stack([inside_oracle(poly, coef, T, msp) for T in T_SCAN], axis=1)  # (B, m)
    mine = in_windows(T_SCAN, win)
    # the answers differ at most at the scan points next to a window's end
    near_end = np.zeros_like(mine)
    for b in range(win.shape[0]):
        for lo, hi in win[b]:
            for e in (lo, hi):
                if np.isfinite(e):
                    near_end[b] |= np.abs(T_SCAN / e - 1.0) < 1.5e-2
    assert np.all((mine == scan) | near_end)
    assert scan.any(axis=1).sum() >= 3 and (~scan.all(axis=1)).sum() >= 3  # both regimes


def test_an_inscribed_polygon_admits_inside_the_ellipse(base):
    """A polygon inscribed in a stable circle (a = b = 0.3 m) admits fewer T: its windows lie
    inside the ellipse's; with many sides they close in on them."""
    r = replace(base.robot, zmp_a=0.3, zmp_b=0.3)
    X = candidates(base, 24, seed=2, spread=0.4)
    win_e = clip_stability(base, r, grid_coefficients(base, r, X)).stability.windows
    for k, close in ((6, None), (200, 2e-3)):
        rp = with_polygon(r, regular_polygon(k, r.zmp_a, r.msp))
        win_p = clip_stability(base, rp, grid_coefficients(base, rp, X)).stability.windows
        pts = win_p[~np.isnan(win_p[..., 0])]
        rows = np.nonzero(~np.isnan(win_p[..., 0]))[0]
        mid = np.where(np.isfinite(pts[:, 1]), np.sqrt(pts[:, 0] * pts[:, 1]), 2 * pts[:, 0])
        for T in (pts[:, 0] * (1 + 1e-9), mid):
            assert np.all(in_windows(T, win_e[rows]).diagonal())
        if close:
            lo_e, lo_p = win_e[:, 0, 0], win_p[:, 0, 0]
            both = np.isfinite(lo_e) & np.isfinite(lo_p)
            assert both.sum() > 10
            assert np.all(lo_p[both] >= lo_e[both] * (1 - 1e-12))
            np.testing.assert_allclose(lo_p[both], lo_e[both], rtol=close)


def test_grading_violation_matches_a_scan_in_u(base):
    """Rows that no T makes stable: their stability violation is the least over u of the
    largest edge excess, scanned on a fine grid."""
    small = with_polygon(base.robot, SQUARE * 0.25)  # a region too small for most motions
    coef = grid_coefficients(base, small, candidates(base, 24, seed=3, spread=0.6))
    clip = clip_stability(base, small, coef)
    bad = np.flatnonzero(clip.stability.violation > 0)[:6]
    assert bad.size >= 3
    scale = constraints.stability_scale(small)

    def largest(rows, u):  # (R, m) the largest edge excess at u (R, m)
        G = coef.G0[rows, None] + coef.G2[rows, None] * u[..., None, None]
        return np.maximum(-(G / scale).min(axis=(2, 3)), 0.0)

    u = np.tile(np.concatenate([[0.0], np.geomspace(1e-6, 1e3, 2000)]), (bad.size, 1))
    for _ in range(3):  # zoom on the two cells around the best point
        e = largest(bad, u)
        j = np.argmin(e, axis=1)[:, None]
        lo = np.take_along_axis(u, np.maximum(j - 1, 0), 1)
        hi = np.take_along_axis(u, np.minimum(j + 1, u.shape[1] - 1), 1)
        least = e.min(axis=1)
        u = lo + (hi - lo) * np.linspace(0.0, 1.0, 2001)
    least = np.minimum(least, largest(bad, u).min(axis=1))
    v = clip.stability.violation[bad]
    assert np.all(v <= least + 1e-9)  # never above the scan's least (a least found)
    np.testing.assert_allclose(v, least, rtol=2e-3, atol=1e-9)


def test_certified_T_is_stable_on_a_dense_replay(base):
    poly = regular_polygon(5, 0.4, turn=0.1)
    robot = with_polygon(base.robot, poly)
    certifier = Certifier(replace(base.problem, robot=robot), base.parametrisation,
                          constraints.stability_scale(robot))  # fmt: skip
    X = candidates(base, 16, seed=4, spread=0.2)
    cert = certifier(X)
    ok = np.flatnonzero(cert.feasible)
    assert ok.size >= 3
    assert np.any(cert.T[ok] > cert.T_grid[ok])  # peaks between samples moved some T
    prof = base.parametrisation.profiles(X[ok], xi=np.linspace(0.0, 1.0, 6001))
    coef = dynamics.coefficients(robot, prof.q, prof.q_xi, prof.q_xixi)
    phi = coef.phi(cert.T[ok])
    assert phi.min() >= -PHI_TOLERANCE
    # the index is the ZMP's distance inside the nearest edge over the region's size
    z = coef.zmp(cert.T[ok]) + np.asarray(robot.msp, float)
    side = edge_sides(poly, z).min(axis=-1)
    np.testing.assert_allclose(side / coef.edges.scale, phi, atol=1e-9)


def test_collocation_rows_equal_the_edge_terms():
    """The collocation's rows on F and N at u = 1 are the per-edge terms G0 + G2 over the
    scale (numbers in place of CasADi symbols); the ellipse's the H form."""
    for poly in (regular_polygon(7, 0.3), None):
        p = load_problem("p4-zmp")
        robot = replace(p.robot, stability_polygon=poly)
        rng = np.random.default_rng(5)
        q = rng.normal(size=(1, 20, robot.nq))
        c = dynamics.coefficients(robot, q, rng.normal(size=q.shape), rng.normal(size=q.shape))
        F, N = c.force(1.0)[0], c.moment(1.0)[0]
        rows, lo, hi = constraints.get("stability").collocation_rows(robot, F.T, N.T)
        rows = np.stack(rows, -1)
        scale = constraints.stability_scale(robot)
        if poly is None:
            H = (c.H0 + c.H2 + c.H4)[0] / scale
            np.testing.assert_allclose(rows[:, 0], H, rtol=1e-9, atol=1e-12)
        else:
            np.testing.assert_allclose(rows, (c.G0 + c.G2)[0] / scale, rtol=1e-9, atol=1e-12)
        assert lo == [0.0] * len(lo) and hi == [np.inf] * len(hi)


def test_a_robot_file_states_its_polygon(tmp_path):
    """``[stability] polygon`` in a robot TOML: loaded counter-clockwise, a and b optional; a
    polygon that is not convex is refused naming the file and field."""
    from wmm_gym.fields import FileFormatError
    from wmm_gym.model.robot import ROBOTS_DIR, load_robot

    text = (ROBOTS_DIR / "wmm2.toml").read_text()
    start = text.index("[stability]")
    end = text.index("\n[", start + 1)
    square = "[[0.3, -0.25], [0.3, 0.25], [-0.2, 0.25], [-0.2, -0.25]]"
    path = tmp_path / "square.toml"
    path.write_text(text[:start] + f"[stability]\npolygon = {square}\n"
                    + text[end:])  # fmt: skip
    robot = load_robot(path)
    assert robot.stability_polygon is not None and robot.stability_polygon.shape == (4, 2)
    edges = dynamics.polygon_edges(robot)
    np.testing.assert_allclose(sorted(edges.h), [0.2, 0.25, 0.25, 0.3])
    assert robot.zmp_a == pytest.approx(edges.scale)
    path.write_text(text[:start] + "[stability]\npolygon = [[0, 0], [1, 0], [0.2, 0.2], [0, 1]]\n"
                    + text[end:])  # fmt: skip
    with pytest.raises(FileFormatError, match=r"square.toml.*polygon"):
        load_robot(path)


def test_retiming_keeps_the_zmp_in_the_polygon():
    """TOPP-RA's re-timing with a polygon region: its edges bound the ZMP (the index >= 0 on a
    dense sampling, and some edge active)."""
    from wmm_gym.refine.retime import GeometricPath, retime

    p = load_problem("p7-carry")
    poly = regular_polygon(6, 0.28, p.robot.msp, turn=0.2)
    ev = Evaluator(replace(p, robot=with_polygon(p.robot, poly)))
    path = GeometricPath(ev.parametrisation, ev.initial_guess())
    m = retime(ev.problem, path, grid=300).motion(3001)
    c = dynamics.coefficients(ev.robot, m.q[None], m.qd[None], m.qdd[None])
    phi = c.phi(1.0)
    assert phi.min() >= -1e-5
    z = c.zmp(1.0)[0] + np.asarray(ev.robot.msp, float)
    assert edge_sides(poly, z).min() >= -1e-5 * c.edges.scale
    assert phi.min() < 0.05  # the region binds somewhere
