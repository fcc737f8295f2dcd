"""The collocation's mesh machinery: rows without a finite bound left out, the arm-blended warm
start, the clearances that decide which geometry rows a refined mesh leaves out, and the
optimum unchanged when they are left out.

Oracles: the bounds as given, finite differences of the blended motion, the exact distance of
a square to a circle and to the walls, and the closed-form bang-bang time of a straight drive.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from wmm_gym.refine import collocation as C
from wmm_gym.refine import transcription as Tr
from wmm_gym.refine.types import Motion
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.problem import Obstacle

from .test_collocation import straight_drive


def test_rows_without_a_finite_bound_are_left_out():
    e = ca.SX.sym("e", 4)
    rows = Tr._bounded(
        [
            (e, [-np.inf, 0.0, -np.inf, -1.0], [np.inf, np.inf, 2.0, 1.0], 7),
            (e[:2], -np.inf, np.inf, 3),  # no bound at all: gone
        ]
    )
    assert len(rows) == 1
    ex, lo, hi, group = rows[0]
    assert ex.numel() == 3 and group == 7
    np.testing.assert_array_equal(lo, [0.0, -np.inf, -1.0])
    np.testing.assert_array_equal(hi, [np.inf, 2.0, 1.0])
    f = ca.Function("f", [e], [ex])
    np.testing.assert_array_equal(np.array(f([1.0, 2.0, 3.0, 4.0])).ravel(), [2.0, 3.0, 4.0])


def _swinging_motion(n=801, T=3.0) -> Motion:
    """A platform driving a curve while the arm swings out and back (a wmm2 motion)."""
    t = np.linspace(0.0, T, n)
    w = 2 * np.pi / T
    q = np.zeros((n, 5))
    q[:, 0], q[:, 1] = 1.0 + t, 1.0 + 0.2 * np.sin(w * t)
    q[:, 2] = 0.3 * np.sin(w * t)
    q[:, 3], q[:, 4] = 1.5 * np.sin(w * t / 2) ** 2, -1.0 + 0.5 * t / T
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=np.zeros((n, 4)), T=T)


def test_arm_blended_keeps_the_platform_and_moves_the_arm_straight():
    warm = _swinging_motion()
    m = C.arm_blended(warm)
    np.testing.assert_array_equal(m.q[:, :3], warm.q[:, :3])
    np.testing.assert_array_equal(m.qd[:, :3], warm.qd[:, :3])
    np.testing.assert_allclose(m.q[[0, -1], 3:], warm.q[[0, -1], 3:], atol=1e-12)
    np.testing.assert_allclose(m.qd[[0, -1], 3:], 0.0, atol=1e-12)
    # straight: every arm joint on the segment from the first configuration to the last
    d = warm.q[-1, 3:] - warm.q[0, 3:]
    frac = (m.q[:, 3:] - warm.q[0, 3:]) / d
    np.testing.assert_allclose(frac[:, 0], frac[:, 1], atol=1e-12)
    assert np.all(np.diff(frac[:, 0]) >= 0)
    # the rates are the derivatives of the positions
    dt = m.t[1] - m.t[0]
    fd = (m.q[2:, 3:] - m.q[:-2, 3:]) / (2 * dt)
    np.testing.assert_allclose(m.qd[1:-1, 3:], fd, atol=1e-5)
    fdd = (m.qd[2:, 3:] - m.qd[:-2, 3:]) / (2 * dt)
    np.testing.assert_allclose(m.qdd[1:-1, 3:], fdd, atol=1e-4)


def _square_circle_distance(c, half, center, radius):
    """Exact distance of an axis-aligned square (centre c, half side) to a circle."""
    d = np.maximum(np.abs(np.asarray(center) - np.asarray(c)) - half, 0.0)
    return float(np.hypot(*d)) - radius


def test_clearances_of_the_row_groups():
    """Platform-circle gap within the 72 directions' error below the exact distance, floor gap
    exact, and a pair's rows are the ones a drop mask removes."""
    base = load_problem("p2")
    circle = Obstacle(kind="circle", vertices=None, center=np.array([4.0, 4.0]), radius=0.5)
    p = dataclasses.replace(base, obstacles=(circle,))
    model = Tr._Model(p, 0.02)
    xs = np.array([1.0, 2.0, 3.0, 6.0])
    Zc = np.zeros((model.nz, xs.size))
    Zc[0], Zc[1] = xs, 1.5  # heading 0, arm folded back over the platform
    Zc[3], Zc[4] = 2.35, -2.35
    _, gaps = Tr._line_guess(model, Zc)
    half = float(np.abs(p.robot.footprint).max())
    for k, x in enumerate(xs):
        exact = _square_circle_distance((x, 1.5), half, circle.center, circle.radius)
        gap = gaps[1 + model.na + 0, k]  # pair 0: the platform against the circle
        assert exact - 0.02 <= gap <= exact + 1e-12
        assert gaps[0, k] == pytest.approx(min(x - half, 1.5 - half, 8.0 - x - half), abs=1e-12)
    # dropping the platform-circle pair at every point removes exactly its rows there
    N = 4
    K = Tr._POINTS * N + 1
    full = Tr._Transcription(model, N, 0.0)
    drop = np.zeros((gaps.shape[0], K), bool)
    drop[1 + model.na] = True
    part = Tr._Transcription(model, N, 0.0, drop)
    per_point = int(np.sum(model.row_group == 1 + model.na))
    assert per_point == 4 + 1  # the footprint's 4 corners, the circle's centre
    assert full.lbg.size - part.lbg.size == per_point * K


def test_left_out_rows_do_not_change_the_optimum():
    """The bang-bang straight drive (see test_collocation) with a circle far off the line: the
    refined meshes leave the pair's rows out, and T stays the closed-form 2 sqrt(d / a_max)."""
    far = Obstacle(kind="circle", vertices=None, center=np.array([6.5, 1.5]), radius=0.4)
    problem, warm, T_star = straight_drive([far])
    res = C.collocate(problem, warm, nodes=24, max_nodes=48)
    assert res.motion is not None and len(res.mesh) == 2, res.message
    assert abs(res.J - T_star) <= 5e-3 * T_star, (res.J, T_star)
    # the far pair is left out of the refined mesh: the optimum's clearances say so
    model = Tr._Model(problem, 0.02)
    _, _, _, gaps = C._points_guess(model, 48, res.motion)
    assert np.all(gaps[1 + model.na :] > C._DROP_REFINE)
