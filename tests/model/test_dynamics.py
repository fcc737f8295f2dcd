"""Batched dynamics against Pinocchio, physics identities and input checks.

Tolerances: relative 1e-9 against Pinocchio (both are exact recursions in double precision; the
differences seen are ~1e-14), scaled by the largest magnitude of the compared quantity.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from experiments.pinocchio_models import build, random_states
from wmm_gym.model import dynamics as dyn
from wmm_gym.model import load_robot
from wmm_gym.model.kinematics import world_frames
from wmm_gym.model.robot import rot_z

ROBOTS = ["wmm1", "wmm2", "wmm3"]
RTOL = 1e-9


def close(actual, expected, rtol=RTOL, scale=None):
    expected = np.asarray(expected, dtype=float)
    scale = np.abs(expected).max() if scale is None else scale
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * max(scale, 1e-300))


def variant(robot):
    """A less symmetric robot of the same kind: MSP off the axle, a full platform inertia tensor,
    joint angle offsets, non-diagonal link inertias. Exercises what the shipped robots zero out."""
    links = tuple(
        dataclasses.replace(
            lk,
            origin_R=lk.origin_R @ rot_z(0.3 * (k + 1)),  # a joint angle offset
            com=lk.com + [0.01, -0.02, 0.015],
            inertia=lk.inertia
            + np.array([[0.01, 0.002, -0.001], [0.002, 0.012, 0.003], [-0.001, 0.003, 0.005]]),
        )
        for k, lk in enumerate(robot.links)
    )
    Ip = np.array([[1.2, 0.05, -0.1], [0.05, 1.5, 0.08], [-0.1, 0.08, 3.0]])
    return dataclasses.replace(
        robot,
        msp=np.array([0.05, -0.03]),
        platform_inertia=Ip,
        platform_com=np.array([0.1, 0.02, 0.2]),
        links=links,
    )


def all_robots():
    return [load_robot(n) for n in ROBOTS] + [variant(load_robot(n)) for n in ("wmm2", "wmm3")]


ROBOT_IDS = ROBOTS + ["wmm2-variant", "wmm3-variant"]


def pinocchio_reference(robot, q, truth, q_xi, q_xixi, T, wheel_angles):
    """tau, F (P axes), N about the MSP (P axes) from Pinocchio for every sample, at time T."""
    pr = build(robot)
    v, vd, thd, thdd = truth
    lead = q.shape[:-1]
    tau = np.empty(lead + (robot.ntau,))
    F, N = np.empty(lead + (3,)), np.empty(lead + (3,))
    for idx in np.ndindex(*lead):
        Tb = T[idx[0]] if np.ndim(T) else T
        nu = pr.nu_of(v[idx] / Tb, thd[idx] / Tb, q_xi[idx][3:] / Tb)
        nud = pr.nu_of(vd[idx] / Tb**2, thdd[idx] / Tb**2, q_xixi[idx][3:] / Tb**2)
        tau[idx] = pr.tau(q[idx], nu, nud, wheel_angles[idx])
        F[idx], N[idx] = pr.force_moment(q[idx], nu, nud, wheel_angles[idx])
    return tau, F, N


@pytest.mark.parametrize("robot", all_robots(), ids=ROBOT_IDS)
def test_torques_and_zmp_match_pinocchio(robot):
    rng = np.random.default_rng(1)
    B, S = 3, 6
    q, q_xi, q_xixi, truth = random_states(robot, rng, (B, S))
    wheel_angles = rng.uniform(-np.pi, np.pi, (B, S, 2))
    co = dyn.coefficients(robot, q, q_xi, q_xixi)
    a, b = robot.zmp_a, robot.zmp_b
    for T in (0.8, 2.5, np.array([0.6, 1.3, 4.0])):
        tau, F, N = pinocchio_reference(robot, q, truth, q_xi, q_xixi, T, wheel_angles)
        close(co.tau(T), tau)
        close(co.force(T), F)
        close(co.moment(T), N)
        x0, y0 = -N[..., 1] / F[..., 2], N[..., 0] / F[..., 2]
        close(co.zmp(T), np.stack([x0, y0], -1))
        phi = 1 - (x0 / a) ** 2 - (y0 / b) ** 2
        close(co.phi(T), phi, scale=np.abs(phi).max() + 1)
        u = (1.0 / np.asarray(T, dtype=float) ** 2).reshape(-1, 1)
        lhs = co.H0 + co.H2 * u + co.H4 * u**2  # eq. (20)
        close(
            lhs,
            phi * a**2 * b**2 * F[..., 2] ** 2,
            scale=np.abs(a**2 * b**2 * F[..., 2] ** 2).max(),
        )


@pytest.mark.parametrize("robot", all_robots(), ids=ROBOT_IDS)
def test_inertial_and_gravity_parts_separately(robot):
    """Q parts = Pinocchio at rest (gravity only); D parts = Pinocchio at T = 1 minus gravity."""
    rng = np.random.default_rng(2)
    q, q_xi, q_xixi, truth = random_states(robot, rng, (2, 4))
    wa = np.zeros((2, 4, 2))
    co = dyn.coefficients(robot, q, q_xi, q_xixi)
    zero = (np.zeros((2, 4)),) * 4
    tau_g, F_g, N_g = pinocchio_reference(robot, q, zero, 0 * q_xi, 0 * q_xixi, 1.0, wa)
    tau_1, F_1, N_1 = pinocchio_reference(robot, q, truth, q_xi, q_xixi, 1.0, wa)
    close(co.Q_tau, tau_g, scale=np.abs(tau_1).max())
    close(co.D_tau, tau_1 - tau_g, scale=np.abs(tau_1).max())
    close(co.Q_F, F_g)
    close(co.D_F, F_1 - F_g, scale=np.abs(F_1).max())
    close(co.Q_N, N_g)
    close(co.D_N, N_1 - N_g, scale=np.abs(N_1).max())
    a2, b2 = robot.zmp_a**2, robot.zmp_b**2
    DF, DN = F_1 - F_g, N_1 - N_g
    h = lambda f1, n1, f2, n2: (  # noqa: E731  eq. (20)
        a2 * b2 * f1[..., 2] * f2[..., 2]
        - a2 * n1[..., 0] * n2[..., 0]
        - b2 * n1[..., 1] * n2[..., 1]
    )
    scale = a2 * b2 * np.abs(F_1[..., 2]).max() ** 2
    close(co.H0, h(F_g, N_g, F_g, N_g), scale=scale)
    close(co.H2, 2 * h(DF, DN, F_g, N_g), scale=scale)
    close(co.H4, h(DF, DN, DF, DN), scale=scale)


@pytest.mark.parametrize("name", ROBOTS)
def test_actuated_rates(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    q, q_xi, q_xixi, (v, vd, thd, thdd) = random_states(robot, rng, (2, 5))
    nu_xi, nu_xixi = dyn.actuated_rates(robot, q, q_xi, q_xixi)
    rw, lw = robot.wheel_radius, robot.half_track
    close(nu_xi[..., 0], (v + lw * thd) / rw)  # rw phidot_R = v + Lw thetadot
    close(nu_xi[..., 1], (v - lw * thd) / rw)
    close(nu_xixi[..., 0], (vd + lw * thdd) / rw)
    close(nu_xixi[..., 1], (vd - lw * thdd) / rw)
    np.testing.assert_array_equal(nu_xi[..., 2:], q_xi[..., 3:])
    np.testing.assert_array_equal(nu_xixi[..., 2:], q_xixi[..., 3:])
    co = dyn.coefficients(robot, q, q_xi, q_xixi)  # the same, computed on the way
    np.testing.assert_array_equal(co.nu_xi, nu_xi)
    np.testing.assert_array_equal(co.nu_xixi, nu_xixi)


@pytest.mark.parametrize("robot", all_robots(), ids=ROBOT_IDS)
def test_static_zmp_is_ground_projection_of_com(robot):
    rng = np.random.default_rng(4)
    q, _, _, _ = random_states(robot, rng, (2, 5))
    zero = np.zeros_like(q)
    co = dyn.coefficients(robot, q, zero, zero)
    pr = build(robot)
    for idx in np.ndindex(2, 5):
        com = pr.com(q[idx])
        c, s = np.cos(q[idx][2]), np.sin(q[idx][2])
        R = np.array([[c, -s], [s, c]])
        msp = q[idx][:2] + R @ robot.msp
        expected = R.T @ (com[:2] - msp)
        for T in (0.5, 3.0):  # at rest T does not matter
            close(co.zmp(T)[idx], expected, scale=1.0)
    np.testing.assert_array_equal(co.D_tau, 0.0)
    np.testing.assert_array_equal(co.D_N, 0.0)
    np.testing.assert_allclose(co.Q_F[..., 2], robot.total_mass * dyn.G, rtol=1e-14)


@pytest.mark.parametrize("name", ["wmm1", "wmm2"])
def test_planar_robots_need_no_torque_at_rest(name):
    robot = load_robot(name)
    rng = np.random.default_rng(5)
    q, q_xi, q_xixi, _ = random_states(robot, rng, (2, 7))
    co = dyn.coefficients(robot, q, 0 * q_xi, 0 * q_xixi)
    for T in (0.5, 2.0):
        np.testing.assert_array_equal(co.tau(T), 0.0)
    # gravity does no work on vertical joint axes: no gravity part even when moving
    np.testing.assert_array_equal(dyn.coefficients(robot, q, q_xi, q_xixi).Q_tau, 0.0)
    np.testing.assert_array_equal(dyn.static_torques(robot, q), 0.0)


def potential_energy(robot, q):
    """sum m g z of the arm links' centres of mass, from the kinematics (platform and wheels at
    constant height add a constant). q: (..., 3 + na)."""
    R, p = world_frames(robot, q)
    z = 0.0
    for j, lk in enumerate(robot.links):
        z = z + lk.mass * (p[..., j, 2] + R[..., j, 2, :] @ lk.com)
    return dyn.G * z


def test_wmm3_static_torques_are_gravity_gradient():
    robot = load_robot("wmm3")
    rng = np.random.default_rng(6)
    q, _, _, _ = random_states(robot, rng, (10,))
    tau = dyn.static_torques(robot, q)
    assert tau.shape == (10, 5)
    np.testing.assert_array_equal(tau[:, :2], 0.0)  # flat floor: wheels hold nothing
    h = 1e-5  # central differences: truncation ~h^2 |V'''| ~ 1e-8, round-off ~1e-10 (N m)
    for j in range(robot.na):
        e = np.zeros(robot.nq)
        e[3 + j] = h
        grad = (potential_energy(robot, q + e) - potential_energy(robot, q - e)) / (2 * h)
        np.testing.assert_allclose(tau[:, 2 + j], grad, atol=1e-6)
    assert np.abs(tau[:, 3]).max() > 5.0  # the shoulder really carries a load
    close(dyn.coefficients(robot, q[None], 0 * q[None], 0 * q[None]).Q_tau[0], tau)


def rest_to_rest(robot, xi, dq_arm):
    """A smooth rest-to-rest motion: the platform drives a circular arc (heading along the
    tangent), the arm moves by ``dq_arm``, both on the quintic s(xi) = 10 xi^3 - 15 xi^4 + 6 xi^5.
    Returns q, q_xi, q_xixi (1, S, 3 + na) and nu_xi (1, S, 2 + na) from the exact v, thetadot."""
    s = 10 * xi**3 - 15 * xi**4 + 6 * xi**5
    s1 = 30 * xi**2 - 60 * xi**3 + 30 * xi**4
    s2 = 60 * xi - 180 * xi**2 + 120 * xi**3
    R, dphi, th0 = 1.5, 1.2, 0.4
    ph, ph1, ph2 = th0 + dphi * s, dphi * s1, dphi * s2
    c, sn = np.cos(ph), np.sin(ph)
    x, y = 1.0 + R * (sn - np.sin(th0)), 2.0 - R * (c - np.cos(th0))
    qa0 = 0.5 * (robot.qa_min + robot.qa_max) - 0.3 * dq_arm
    q = np.column_stack([x, y, ph, qa0 + np.outer(s, dq_arm)])
    q1 = np.column_stack([R * c * ph1, R * sn * ph1, ph1, np.outer(s1, dq_arm)])
    q2 = np.column_stack(
        [R * (c * ph2 - sn * ph1**2), R * (sn * ph2 + c * ph1**2), ph2, np.outer(s2, dq_arm)]
    )
    v, thd = R * ph1, ph1
    rw, lw = robot.wheel_radius, robot.half_track
    nu = np.column_stack([(v + lw * thd) / rw, (v - lw * thd) / rw, np.outer(s1, dq_arm)])
    return q[None], q1[None], q2[None], nu[None]


@pytest.mark.parametrize("name", ROBOTS)
def test_power_balance_rest_to_rest(name):
    """Integral of sum tau_i nu_i dt = change of potential energy (kinetic energy is zero at both
    ends; constraint forces do no work). With q(t) = Q(t / T), tau nu dt = (D_tau / T^2 + Q_tau)
    nu_xi dxi, so the inertial part integrates to 0 and the gravity part to Delta PE separately.
    Gauss-Legendre quadrature converges exponentially on these analytic integrands: relative to
    the integral of |D_tau . nu_xi|, the quadrature error of the gravity part measured 4e-10,
    7e-12, 1e-13 on 40, 80, 160 nodes (wmm3); 120 nodes leave the 1e-10 tolerance a margin."""
    robot = load_robot(name)
    dq_arm = {"wmm1": [1.1], "wmm2": [0.9, -1.4], "wmm3": [0.8, 0.9, -0.7]}[name]
    nodes, weights = np.polynomial.legendre.leggauss(120)
    xi, w = 0.5 * (nodes + 1), 0.5 * weights
    q, q1, q2, nu = rest_to_rest(robot, xi, np.array(dq_arm))
    co = dyn.coefficients(robot, q, q1, q2)
    close(dyn.actuated_rates(robot, q, q1, q2)[0], nu)
    inertial = np.sum(co.D_tau * nu, -1)[0]
    gravity = np.sum(co.Q_tau * nu, -1)[0]
    pr = build(robot)
    pe = [pin.computePotentialEnergy(pr.model, pr.data, pr.q_pin(qq)) for qq in (q[0, 0], q[0, -1])]
    scale = np.sum(w * np.abs(inertial))
    assert scale > 1.0  # a real motion
    assert abs(np.sum(w * inertial)) <= 1e-10 * scale
    np.testing.assert_allclose(np.sum(w * gravity), pe[1] - pe[0], atol=1e-10 * max(scale, 1.0))
    if name == "wmm3":
        assert abs(pe[1] - pe[0]) > 5.0  # the arm really lifts
    else:
        np.testing.assert_array_equal(gravity, 0.0)
    T = 2.0  # the whole power balance at one travel time, integrated in t = T xi
    tau_nu = np.sum(co.tau(T) * nu / T, -1)[0]
    np.testing.assert_allclose(np.sum(T * w * tau_nu), pe[1] - pe[0], atol=1e-10 * scale)


def test_wmm1_straight_line_wheel_torques():
    """docs/problems.md's sanity figure: driving straight with acceleration a, arm fixed along the
    platform, each wheel torque is 66 kg * a * 0.15 m / 2 and the arm needs no torque."""
    robot = load_robot("wmm1")
    assert robot.total_mass == pytest.approx(66.0)
    th, a, v = 0.7, 2.0, 0.8
    c, s = np.cos(th), np.sin(th)
    for qa in (0.0, np.pi, 0.6):
        q = np.array([[[1.0, 2.0, th, qa]]])
        q1 = np.array([[[v * c, v * s, 0.0, 0.0]]])
        q2 = np.array([[[a * c, a * s, 0.0, 0.0]]])
        tau = dyn.coefficients(robot, q, q1, q2).tau(1.0)[0, 0]
        np.testing.assert_allclose(tau[:2].mean(), 66.0 * a * 0.15 / 2, rtol=1e-12)
        # the link's centre of mass (m1 = 15 kg at 0.5 m) off the axis makes a yaw moment:
        # tau_R - tau_L = (rw / Lw) * N_z = (0.15 / 0.25) * (-(0.5 sin qa) * 15 a)
        np.testing.assert_allclose(
            tau[0] - tau[1], 0.6 * (-0.5 * np.sin(qa) * 15.0 * a), atol=1e-12
        )
        if qa in (0.0, np.pi):
            np.testing.assert_allclose(tau[:2], 66.0 * a * 0.15 / 2, rtol=1e-12)
            np.testing.assert_allclose(tau[2], 0.0, atol=1e-12)


def test_batch_blocks_agree_with_single_rows():
    """Results do not depend on the batch layout (blocks of samples, partial last block)."""
    robot = load_robot("wmm2")
    rng = np.random.default_rng(7)
    q, q1, q2, _ = random_states(robot, rng, (3, 1700))  # 5100 samples: a partial block
    co = dyn.coefficients(robot, q, q1, q2)
    for b in range(3):
        row = dyn.coefficients(robot, q[b : b + 1], q1[b : b + 1], q2[b : b + 1])
        for f in ("D_tau", "Q_tau", "D_F", "Q_F", "D_N", "Q_N", "H0", "H2", "H4", "nu_xi"):
            np.testing.assert_array_equal(getattr(co, f)[b], getattr(row, f)[0])
    T = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(co.tau(T)[1], co.tau(2.0)[1])
    assert co.D_tau.shape == (3, 1700, 4) and co.H0.shape == (3, 1700)


def test_inputs_not_modified():
    robot = load_robot("wmm3")
    q, q1, q2, _ = random_states(robot, np.random.default_rng(8), (2, 3))
    copies = [a.copy() for a in (q, q1, q2)]
    dyn.coefficients(robot, q, q1, q2)
    dyn.actuated_rates(robot, q, q1, q2)
    for a, c in zip((q, q1, q2), copies, strict=True):
        np.testing.assert_array_equal(a, c)


@pytest.mark.parametrize("func", [dyn.coefficients, dyn.actuated_rates])
def test_bad_inputs_raise(func):
    robot = load_robot("wmm2")
    good = np.zeros((2, 3, 5))
    bad_shapes = [np.zeros((3, 5)), np.zeros((2, 3, 4)), np.zeros((1, 2, 3, 5))]
    for bad in bad_shapes:
        with pytest.raises(ValueError, match=r"expected \(B, S, 3 \+ na\) = \(B, S, 5\)"):
            func(robot, bad, good, good)
    with pytest.raises(ValueError, match=r"q_xi has shape \(2, 4, 5\) but q has \(2, 3, 5\)"):
        func(robot, good, np.zeros((2, 4, 5)), good)
    for value in (np.nan, np.inf, -np.inf):
        bad = good.copy()
        bad[1, 2, 3] = value
        with pytest.raises(
            ValueError, match=r"q_xixi contains NaN or inf \(first at index \(1, 2, 3\)"
        ):
            func(robot, good, good, bad)
    with pytest.raises(ValueError, match="not a numeric array"):
        func(robot, [["a"]], good, good)


def test_bad_travel_times_raise():
    robot = load_robot("wmm1")
    q, q1, q2, _ = random_states(robot, np.random.default_rng(9), (2, 3))
    co = dyn.coefficients(robot, q, q1, q2)
    for T in (0.0, -1.0, np.nan, np.array([1.0, -2.0])):
        with pytest.raises(ValueError, match="expected finite travel times > 0"):
            co.tau(T)
    with pytest.raises(ValueError, match=r"expected a scalar or shape \(B,\) = \(2,\)"):
        co.zmp(np.ones(3))
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 3 \+ na\) = \(\.\.\., 4\)"):
        dyn.static_torques(robot, np.zeros(5))


@pytest.mark.parametrize("name", ROBOTS)
def test_traced_program_equals_eager_physics(name):
    """The traced, constant-folded program computes what ``_physics`` computes when run eagerly
    on whole numpy arrays (the path the CasADi dynamics take on symbols)."""
    robot = load_robot(name)
    rng = np.random.default_rng(11)
    q, q1, q2 = (rng.normal(size=(2, 30, robot.nq)) for _ in range(3))
    coef = dyn.coefficients(robot, q, q1, q2)
    cols = [[a[..., i] for i in range(robot.nq)] for a in (q, q1, q2)]
    eager = dyn._physics(robot, *cols)
    for field, comps in eager.items():
        want = getattr(coef, field)
        got = np.stack([np.broadcast_to(c, q.shape[:2]) for c in comps], -1)
        close(got if want.ndim == 3 else got[..., 0], want, rtol=1e-12)


def test_equal_robots_unpickled_are_one_object_sharing_one_traced_program():
    """Robots unpickled in a process (e.g. with each evaluator sent to a worker) are one object
    when equal: they reuse one traced program and give the original's numbers bit for bit; a
    robot with other values stays another object."""
    import pickle

    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator("p2")
    robot = ev.robot
    a_copy, b_copy = pickle.loads(pickle.dumps(robot)), pickle.loads(pickle.dumps(robot))
    assert a_copy is b_copy and a_copy is not robot
    prof = ev.parametrisation.profiles(ev.initial_guess()[None])
    a = dyn.coefficients(robot, prof.q, prof.q_xi, prof.q_xixi)
    b = dyn.coefficients(a_copy, prof.q, prof.q_xi, prof.q_xixi)
    n = len(dyn._PROGRAMS)
    dyn.coefficients(b_copy, prof.q, prof.q_xi, prof.q_xixi)
    assert len(dyn._PROGRAMS) == n
    for f in ("D_tau", "Q_tau", "H0", "nu_xi"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    heavier = dataclasses.replace(robot, platform_mass=robot.platform_mass + 1.0)
    assert pickle.loads(pickle.dumps(heavier)) is not a_copy
