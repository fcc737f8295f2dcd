"""The verification accepts a good re-timed motion and rejects deliberately broken ones: a torque
spike between the mesh's samples, a corner clipped through an obstacle; the forward rollout."""

import dataclasses

import numpy as np
import pytest
import shapely.geometry as sg

from wmm_gym.model import dynamics
from wmm_gym.refine.forward import mass_matrix_and_bias, nu_of, rollout
from wmm_gym.refine.retime import GeometricPath, motion_of_path, retime
from wmm_gym.refine.verify import verify
from wmm_gym.rpa.evaluator import Evaluator


@pytest.fixture(scope="module")
def p1():
    ev = Evaluator("p1")
    path = GeometricPath(ev.parametrisation, ev.initial_guess())
    r = retime(ev.problem, path, grid=200, shrink=1e-3)
    return ev, path, r


@pytest.mark.slow
def test_good_motion_passes_and_rollout_follows(p1):
    ev, path, r = p1
    m = r.motion(2001)
    rep = verify(ev.problem, m, mesh_points=200)
    assert rep.ok, rep.reason
    assert rep.forward_deviation < 1e-3 and rep.feedback_share < 0.025
    # the rollout is sensitive: 3 % more torque drives the robot visibly off the plan open-loop,
    # and needs a feedback torque of more than 2.5 % of the plan's with the PD
    plain = rollout(ev.robot, m)
    off = rollout(ev.robot, dataclasses.replace(m, tau=1.03 * m.tau))
    assert off.max_deviation > 10 * plain.max_deviation
    off_pd = rollout(ev.robot, dataclasses.replace(m, tau=1.03 * m.tau), feedback=10.0)
    assert off_pd.feedback_share > 0.025
    bad = verify(ev.problem, dataclasses.replace(m, tau=1.03 * m.tau), mesh_points=200,
                 tau_rtol=0.05)
    assert not bad.ok and "feedback" in bad.reason


def test_too_sparse_is_rejected(p1):
    ev, _, r = p1
    rep = verify(ev.problem, r.motion(1000), mesh_points=200, forward=False)
    assert not rep.ok and "density" in rep.reason


def test_torque_spike_between_samples_is_caught(p1):
    ev, path, r = p1
    T, K = r.T, 200
    coarse = np.linspace(0.0, T, K)
    tc = 0.5 * (coarse[K // 2] + coarse[K // 2 + 1])  # between two samples of the mesh
    sig = (coarse[1] - coarse[0]) / 10.0
    eps = 0.05 * sig**2  # a bump of sdd 0.1 / s^2 at its peak, invisible in s

    def timing(t):
        s, sd, sdd = r.state(t)
        z = (t - tc) / sig
        g = eps * np.exp(-(z**2))
        return (s + g, sd - 2 * z / sig * g, sdd + (4 * z**2 - 2) / sig**2 * g)

    dense_t = np.linspace(0.0, T, 10 * K + 1)
    # sampled on the mesh only, the broken motion looks fine ...
    m_coarse = motion_of_path(path, ev.robot, coarse, *timing(coarse))
    assert verify(ev.problem, m_coarse, mesh_points=K, density=1, forward=False).margins[
        "torque"
    ] >= 0
    # ... densely sampled, its torque spike is rejected
    m = motion_of_path(path, ev.robot, dense_t, *timing(dense_t))
    rep = verify(ev.problem, m, mesh_points=K, forward=False)
    assert not rep.ok and rep.margins["torque"] < 0 and "torque" in rep.reason


def test_clipped_corner_through_an_obstacle_is_caught():
    ev = Evaluator("p4")
    path = GeometricPath(ev.parametrisation, ev.initial_guess())
    m = retime(ev.problem, path, grid=200, shrink=1e-3).motion(2001)
    ok = verify(ev.problem, m, mesh_points=200, forward=False)
    assert ok.margins["collision"] >= 0
    obstacles = [sg.Polygon(o.vertices) if o.kind == "polygon" else
                 sg.Point(o.center).buffer(o.radius) for o in ev.problem.obstacles]
    xy = m.q[:, :2]
    hit = None
    for L in (100, 200, 400, 800):  # the shortest chord that cuts through an obstacle (shapely)
        for i in range(0, len(m) - L, 10):
            chord = sg.LineString([xy[i], xy[i + L]])
            if any(chord.intersects(o) for o in obstacles):
                hit = (i, i + L)
                break
        if hit:
            break
    assert hit is not None
    i, j = hit
    q = m.q.copy()
    w = np.linspace(0.0, 1.0, j - i + 1)[:, None]
    q[i : j + 1, :2] = (1 - w) * xy[i] + w * xy[j]
    rep = verify(ev.problem, dataclasses.replace(m, q=q), mesh_points=200, forward=False)
    assert not rep.ok and rep.margins["collision"] < 0


@pytest.mark.parametrize("pid", ["p1", "p7-carry"])
def test_mass_matrix_reproduces_inverse_dynamics(pid):
    """tau = M(q) nudot + h(q, nu) against the inverse dynamics on a re-timed motion's samples;
    M symmetric positive definite (kinetic energy)."""
    ev = Evaluator(pid)
    path = GeometricPath(ev.parametrisation, ev.initial_guess())
    m = retime(ev.problem, path, grid=100).motion(50)
    nus, nuss = dynamics.actuated_rates(ev.robot, m.q[None], m.qd[None], m.qdd[None])
    for k in range(5, 45, 7):
        nu = nu_of(ev.robot, m.q[k], m.qd[k])
        np.testing.assert_allclose(nu, nus[0, k], atol=1e-12)
        M, h = mass_matrix_and_bias(ev.robot, m.q[k], nu)
        np.testing.assert_allclose(M @ nuss[0, k] + h, m.tau[k], atol=1e-9)
        np.testing.assert_allclose(M, M.T, atol=1e-9)
        assert np.linalg.eigvalsh(M).min() > 0
