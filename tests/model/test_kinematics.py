"""Kinematics: docs/model.md's check, the inverse of eq. (13), and frames against Pinocchio."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.pinocchio_models import build
from wmm_gym.model import load_robot
from wmm_gym.model.kinematics import arm_ee_state, ee_state, platform_pose_for_ee, world_frames

ROBOTS = ["wmm1", "wmm2", "wmm3"]


def wrap(a):
    return np.angle(np.exp(1j * a))


def random_configurations(robot, rng, n):
    xy = rng.uniform(0.0, 8.0, (n, 2))
    th = rng.uniform(-np.pi, np.pi, (n, 1))
    qa = rng.uniform(robot.qa_min, robot.qa_max, (n, robot.na))
    return np.hstack([xy, th, qa])


def test_problem5_goal_is_problem4_end_effector():
    """docs/model.md: Omega_GOAL = (2.0, 7.0, 135 deg, 90 deg, -90 deg) of wmm2 puts the
    end-effector
    at (1.222, 7.071, 0.65) with yaw 135 deg, pitch = roll = 0 (the paper's Problem 5 goal)."""
    robot = load_robot("wmm2")
    q = np.array([2.0, 7.0, *np.deg2rad([135.0, 90.0, -90.0])])
    ee = ee_state(robot, q)
    np.testing.assert_allclose(ee[:3], [1.222, 7.071, 0.65], atol=1e-3)
    np.testing.assert_allclose(np.rad2deg(ee[3]), 135.0, atol=1e-3)
    np.testing.assert_allclose(ee[4:], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_platform_pose_for_ee_inverts_ee_state(name):
    robot = load_robot(name)
    q = random_configurations(robot, np.random.default_rng(10), 50)
    pose, residual = platform_pose_for_ee(robot, ee_state(robot, q), q[:, 3:])
    np.testing.assert_allclose(pose[:, :2], q[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap(pose[:, 2] - q[:, 2]), 0.0, atol=1e-12)
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    # and the pose it returns really puts the end-effector on the target
    back = ee_state(robot, np.hstack([pose, q[:, 3:]]))
    np.testing.assert_allclose(back[:, :3], ee_state(robot, q)[:, :3], atol=1e-12)


def test_platform_pose_for_ee_reports_unreachable_height():
    """wmm3: a target above what the arm configuration reaches shows up in the residual."""
    robot = load_robot("wmm3")
    q = random_configurations(robot, np.random.default_rng(11), 5)
    target = ee_state(robot, q)
    target[:, 2] += 0.1
    _, residual = platform_pose_for_ee(robot, target, q[:, 3:])
    np.testing.assert_allclose(residual[:, 0], 0.1, atol=1e-12)
    np.testing.assert_allclose(residual[:, 1:], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_world_frames_match_pinocchio(name):
    robot = load_robot(name)
    pr = build(robot)
    q = random_configurations(robot, np.random.default_rng(12), 20)
    R, p = world_frames(robot, q)
    for k in range(len(q)):
        R_ref, p_ref = pr.arm_placements(q[k])
        np.testing.assert_allclose(R[k], R_ref, atol=1e-12)
        np.testing.assert_allclose(p[k], p_ref, atol=1e-12)
        # end-effector: ee_offset in the last frame
        ee = ee_state(robot, q[k])
        np.testing.assert_allclose(ee[:3], p_ref[-1] + R_ref[-1] @ robot.ee_offset, atol=1e-12)


def test_arm_ee_state_of_planar_arm():
    """wmm2 in P: joint 1 at (0.1, 0, 0.65), two 0.5 m links, yaw qa1 + qa2 (closed form)."""
    robot = load_robot("wmm2")
    qa = np.random.default_rng(13).uniform(-2.3, 2.3, (30, 2))
    F = arm_ee_state(robot, qa)
    x = 0.1 + 0.5 * np.cos(qa[:, 0]) + 0.5 * np.cos(qa.sum(1))
    y = 0.5 * np.sin(qa[:, 0]) + 0.5 * np.sin(qa.sum(1))
    np.testing.assert_allclose(F[:, 0], x, atol=1e-12)
    np.testing.assert_allclose(F[:, 1], y, atol=1e-12)
    np.testing.assert_allclose(F[:, 2], 0.65, atol=1e-12)
    np.testing.assert_allclose(wrap(F[:, 3] - qa.sum(1)), 0.0, atol=1e-12)
