"""General joints (any origin and axis, prismatic joints, full inertias) against Pinocchio.

Oracles: Pinocchio's recursions on a model built from the same description (revolute and
prismatic joints, aligned or unaligned, placed at each joint origin), and descriptions of one
robot in two forms (modified DH against general origins, a joint axis along z against the same
joint written with its axis along another direction) which must give the same numbers.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from experiments.pinocchio_models import build, random_states
from tests.model.general_robots import panda_on_lift, random_robot, random_rotation
from tests.model.test_dynamics import close, pinocchio_reference
from wmm_gym.geometry.chain import arm_chain, capsule_endpoints
from wmm_gym.geometry.motion import reach_coefficients, steps
from wmm_gym.model import dynamics as dyn
from wmm_gym.model import load_robot
from wmm_gym.model.kinematics import (
    arm_ee_state,
    ee_state,
    platform_pose_for_ee,
    rot_z,
    world_frames,
)
from wmm_gym.model.robot import Link

ROBOTS = [random_robot(np.random.default_rng(100 + na), na) for na in range(1, 8)]
IDS = [f"random-{r.na}" for r in ROBOTS]


def euler_rotation(yaw_pitch_roll) -> np.ndarray:
    yaw, pitch, roll = yaw_pitch_roll
    cy, sy, cp, sp, cr, sr = (f(a) for a in (yaw, pitch, roll) for f in (np.cos, np.sin))
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def check_against_pinocchio(robot, seed: int, shape=(2, 4)) -> None:
    """Torques, force, moment about the MSP, ZMP, link frames and end-effector pose."""
    rng = np.random.default_rng(seed)
    q, q_xi, q_xixi, truth = random_states(robot, rng, shape)
    wheel_angles = rng.uniform(-np.pi, np.pi, shape + (2,))
    co = dyn.coefficients(robot, q, q_xi, q_xixi)
    for T in (0.7, np.linspace(0.5, 3.0, shape[0])):
        tau, F, N = pinocchio_reference(robot, q, truth, q_xi, q_xixi, T, wheel_angles)
        close(co.tau(T), tau)
        close(co.force(T), F)
        close(co.moment(T), N)
        close(co.zmp(T), np.stack([-N[..., 1] / F[..., 2], N[..., 0] / F[..., 2]], -1))
    pr = build(robot)
    W_R, W_p = world_frames(robot, q)
    U = ee_state(robot, q)
    for idx in np.ndindex(*shape):
        R_ref, p_ref = pr.arm_placements(q[idx])
        close(W_R[idx], R_ref, scale=1.0)
        close(W_p[idx], p_ref, scale=np.abs(p_ref).max())
        R_ee, p_ee = pr.ee_placement(q[idx])
        close(U[idx][:3], p_ee, scale=np.abs(p_ee).max())
        close(euler_rotation(U[idx][3:]), R_ee, scale=1.0)


@pytest.mark.parametrize("robot", ROBOTS, ids=IDS)
def test_random_general_robots_match_pinocchio(robot):
    assert {lk.kind for r in ROBOTS for lk in r.links} == {"revolute", "prismatic"}
    check_against_pinocchio(robot, seed=robot.na)


def test_panda_on_a_lift_matches_pinocchio():
    robot = panda_on_lift()
    assert robot.na == 8 and robot.links[0].kind == "prismatic"
    check_against_pinocchio(robot, seed=8, shape=(3, 5))


def test_prismatic_lift_holds_the_outboard_weight():
    """At rest, a vertical lift's force is the weight of everything it carries."""
    robot = panda_on_lift()
    q, _, _, _ = random_states(robot, np.random.default_rng(9), (6,))
    tau = dyn.static_torques(robot, q)
    outboard = sum(lk.mass for lk in robot.links)
    np.testing.assert_allclose(tau[:, 2], outboard * dyn.G, rtol=1e-14)


def test_platform_pose_for_ee_inverts_ee_state_on_general_robots():
    for robot in (ROBOTS[-1], panda_on_lift()):
        q, _, _, _ = random_states(robot, np.random.default_rng(10), (12,))
        pose, residual = platform_pose_for_ee(robot, ee_state(robot, q), q[:, 3:])
        np.testing.assert_allclose(pose[:, :2], q[:, :2], atol=1e-12)
        np.testing.assert_allclose(np.angle(np.exp(1j * (pose[:, 2] - q[:, 2]))), 0, atol=1e-12)
        np.testing.assert_allclose(residual, 0.0, atol=1e-12)


MDH = {  # alpha (deg), d, r, theta_offset (deg) per link, as the robot files give them
    "wmm1": [(0.0, 0.0, 0.65, 0.0)],
    "wmm2": [(0.0, 0.1, 0.65, 0.0), (0.0, 0.5, 0.0, 0.0)],
    "wmm3": [(0.0, 0.1, 1.0, 0.0), (-90.0, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0)],
}


def mdh_by_hand(robot, offsets):
    """The robot's links typed as general fields from its MDH parameters, with joint angle
    offsets ``offsets`` (rad) added; and the same links from :meth:`Link.from_mdh`."""
    hand, from_mdh = [], []
    for lk, (al, d, r, th), off in zip(robot.links, MDH[robot.name], offsets, strict=True):
        a, th = np.deg2rad(al), np.deg2rad(th) + off
        ca, sa = np.cos(a), np.sin(a)
        Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        fields = {f.name: getattr(lk, f.name) for f in dataclasses.fields(Link)}
        for k in ("kind", "origin_R", "origin_p", "axis"):
            del fields[k]
        from_mdh.append(Link.from_mdh(a, d, r, th, **fields))
        hand.append(
            Link(
                kind="revolute",
                origin_R=Rx @ rot_z(th),
                origin_p=np.array([d, -r * sa, r * ca]),
                axis=np.array([0.0, 0.0, 1.0]),
                **fields,
            )
        )
    return tuple(dataclasses.replace(robot, links=tuple(x)) for x in (hand, from_mdh))


def reaxed(robot, rotations):
    """The same robot with every link frame turned by a constant rotation Q_j (random when
    ``rotations`` is a generator): axis, centre of mass, inertia and the next joint's origin
    re-expressed in it."""
    links, Q_prev = [], np.eye(3)
    for j, lk in enumerate(robot.links):
        Q = (
            random_rotation(rotations)
            if isinstance(rotations, np.random.Generator)
            else rotations[j]
        )
        links.append(
            dataclasses.replace(
                lk,
                origin_R=Q_prev.T @ lk.origin_R @ Q,
                origin_p=Q_prev.T @ lk.origin_p,
                axis=Q.T @ lk.axis,
                com=Q.T @ lk.com,
                inertia=Q.T @ lk.inertia @ Q,
            )
        )
        Q_prev = Q
    return dataclasses.replace(
        robot,
        links=tuple(links),
        ee_offset=Q_prev.T @ robot.ee_offset,
        ee_rotation=Q_prev.T @ robot.ee_rotation,
    )


def coefficient_arrays(robot, q, q1, q2) -> dict:
    co = dyn.coefficients(robot, q, q1, q2)
    out = {f: getattr(co, f) for f in ("D_tau", "Q_tau", "D_F", "Q_F", "D_N", "Q_N", "H0", "H4")}
    out["ee"] = ee_state(robot, q)
    return out


@pytest.mark.parametrize("name", ["wmm1", "wmm2", "wmm3"])
def test_modified_dh_robots_in_general_form_give_the_same_numbers(name):
    """Shipped robots: typed from their MDH parameters as general fields, and with every link
    frame turned so that the joint axes are no longer z: the same dynamics and kinematics."""
    robot = load_robot(name)
    q, q1, q2, _ = random_states(robot, np.random.default_rng(11), (3, 7))
    ref = coefficient_arrays(robot, q, q1, q2)
    hand_robot, mdh_robot = mdh_by_hand(robot, np.zeros(robot.na))
    by_hand = coefficient_arrays(hand_robot, q, q1, q2)
    for k, v in coefficient_arrays(mdh_robot, q, q1, q2).items():
        np.testing.assert_array_equal(by_hand[k], v)  # typed by hand = Link.from_mdh
    # joint angle offsets in the placement equal offsets added to the joint angles
    offsets = 0.2 * np.arange(1, robot.na + 1)
    hand_off, _ = mdh_by_hand(robot, offsets)
    shifted = q.copy()
    shifted[..., 3:] += offsets
    ref_shifted = coefficient_arrays(robot, shifted, q1, q2)
    for k, v in coefficient_arrays(hand_off, q, q1, q2).items():
        np.testing.assert_allclose(v, ref_shifted[k], rtol=0, atol=1e-12 * np.abs(v).max())
    turned_robot = reaxed(robot, np.random.default_rng(12))
    assert not any(np.array_equal(lk.axis, [0, 0, 1]) for lk in turned_robot.links)
    turned = coefficient_arrays(turned_robot, q, q1, q2)
    for k, v in ref.items():
        scale = np.abs(v).max() + 1e-300
        np.testing.assert_array_equal(by_hand[k], v)  # bit for bit
        np.testing.assert_allclose(turned[k], v, rtol=0, atol=1e-12 * scale)
    R_ref, _ = world_frames(robot, q)
    R_turned, _ = world_frames(turned_robot, q)
    axes = np.array([lk.axis for lk in turned_robot.links])
    np.testing.assert_allclose(  # the joint axes in W: z of the MDH frames
        np.einsum("...ij,...j->...i", R_turned, axes), R_ref[..., :, :, 2], atol=1e-12
    )


def test_general_robot_turned_gives_the_same_numbers():
    robot = ROBOTS[5]
    q, q1, q2, _ = random_states(robot, np.random.default_rng(13), (2, 5))
    ref = coefficient_arrays(robot, q, q1, q2)
    turned = coefficient_arrays(reaxed(robot, np.random.default_rng(14)), q, q1, q2)
    for k, v in ref.items():
        np.testing.assert_allclose(turned[k], v, rtol=0, atol=1e-11 * (np.abs(v).max() + 1e-300))


def test_arm_ee_state_uses_the_end_effector_rotation():
    robot = ROBOTS[2]
    qa = random_states(robot, np.random.default_rng(15), (4,))[0][:, 3:]
    plain = dataclasses.replace(robot, ee_rotation=np.eye(3))
    R_link = euler_rotation(arm_ee_state(plain, qa)[0, 3:])
    np.testing.assert_allclose(
        euler_rotation(arm_ee_state(robot, qa)[0, 3:]), R_link @ robot.ee_rotation, atol=1e-12
    )


SIGNED_PERMUTATIONS = [
    np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # axis Q^T e_z = e_y
    np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),  # -e_x
    np.diag([1.0, -1.0, -1.0]),  # -e_z
]


def test_traced_program_folds_axis_aligned_constants():
    """Joints about y, -x or -z cost no more operations than about z: the alignment rotation
    is a signed permutation and every constant folds; an arbitrary axis costs more."""
    robot = load_robot("wmm3")

    base = len(dyn._program(robot, dyn._physics)[0].steps)
    permuted = reaxed(robot, SIGNED_PERMUTATIONS)
    axes = [lk.axis.tolist() for lk in permuted.links]
    assert axes == [[0, 1, 0], [-1, 0, 0], [0, 0, -1]]
    assert len(dyn._program(permuted, dyn._physics)[0].steps) == base
    arbitrary = reaxed(robot, np.random.default_rng(0))
    assert len(dyn._program(arbitrary, dyn._physics)[0].steps) > base


@pytest.mark.parametrize(
    "robot", [ROBOTS[3], ROBOTS[6], panda_on_lift()], ids=["r4", "r7", "panda"]
)
def test_collision_chain_follows_general_joints(robot):
    """geometry.chain's lean per-component chain: the capsule ends are the link frames' points."""
    q, _, _, _ = random_states(robot, np.random.default_rng(16), (3, 4))
    a, b = capsule_endpoints(robot, q)
    W_R, W_p = world_frames(robot, q)
    starts = np.array([lk.bodies[0].start for lk in robot.links])
    ends = np.array([lk.bodies[0].end for lk in robot.links])
    np.testing.assert_allclose(a, W_p + np.einsum("...jik,jk->...ji", W_R, starts), atol=1e-12)
    np.testing.assert_allclose(b, W_p + np.einsum("...jik,jk->...ji", W_R, ends), atol=1e-12)


@pytest.mark.parametrize(
    "robot", [ROBOTS[2], ROBOTS[4], ROBOTS[6], panda_on_lift()], ids=["r3", "r5", "r7", "panda"]
)
def test_collision_motion_bounds_cover_dense_motion_of_general_joints(robot):
    """geometry.motion's step bounds: no capsule end or mid point travels farther between two
    samples (q moving linearly) than the bound, in W and relative to the platform."""
    rng = np.random.default_rng(17)
    n = 40
    q0, _, _, _ = random_states(robot, rng, (n,))
    q1 = q0 + np.column_stack([rng.normal(0, 0.3, (n, 2)), rng.normal(0, 0.5, (n, 1 + robot.na))])
    q = np.stack([q0, q1], 1)
    q3 = np.ascontiguousarray(np.moveaxis(q, 2, 0))
    chain = arm_chain(robot, q3.reshape(q3.shape[0], -1)[3:])
    step, step_rel = steps(reach_coefficients(robot), q3, chain)  # (1 + na, n, 1), (na, n, 1)
    t = np.linspace(0, 1, 301)[None, :, None]
    dense = q0[:, None] + (q1 - q0)[:, None] * t
    fixed = dense.copy()
    fixed[..., :3] = 0.0  # the same arm motion on a fixed platform
    a, b = capsule_endpoints(robot, dense)
    a0, b0 = capsule_endpoints(robot, fixed)
    for f in (0.0, 0.5, 1.0):
        moving = ((a + (b - a) * f, step[1:, :, 0]), (a0 + (b0 - a0) * f, step_rel[:, :, 0]))
        for pts, bound in moving:
            length = np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(axis=1)  # (n, na)
            assert np.all(length <= bound.T + 1e-9)
