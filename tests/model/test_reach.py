"""Meeting an end-effector target's height, pitch and roll with a spatial arm (the MPP goal's
final arm configuration): the Jacobian against finite differences, the Gauss-Newton steps
against the target, and the parametrisation's decoded goals of mm7-reach."""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.model import load_robot
from wmm_gym.model.kinematics import (
    arm_ee_state,
    height_pitch_roll_jacobian,
    platform_pose_for_ee,
    reach_target,
)


def test_the_jacobian_of_height_pitch_and_roll_against_central_differences():
    robot = load_robot("mm7")
    q = np.random.default_rng(4).uniform(robot.qa_min, robot.qa_max, (20, robot.na))
    F, J = height_pitch_roll_jacobian(robot, q)
    np.testing.assert_allclose(F, arm_ee_state(robot, q), atol=1e-15)
    h = 1e-6
    fd = np.stack([(arm_ee_state(robot, q + h * e) - arm_ee_state(robot, q - h * e)) / (2 * h)
                   for e in np.eye(robot.na)], -1)[:, [2, 4, 5]]  # fmt: skip
    smooth = np.all(np.abs(fd) < 1e3, axis=(1, 2))  # no angle wrapping within +-h
    assert smooth.sum() >= 15
    np.testing.assert_allclose(J[smooth], fd[smooth], atol=1e-6)


def test_reach_target_meets_the_fixed_components_within_the_bounds():
    robot = load_robot("mm7")
    lo, hi = robot.qa_min, robot.qa_max
    rng = np.random.default_rng(5)
    goal_q = rng.uniform(lo, hi, (32, robot.na))
    ee = arm_ee_state(robot, goal_q)  # reachable targets, one per row (in P: pose 0)
    start = np.clip(goal_q + rng.normal(0.0, 0.15, goal_q.shape), lo, hi)
    fixed = np.array([True, True, True])
    q = reach_target(robot, ee, start, fixed, lo, hi)
    assert np.all((q >= lo) & (q <= hi))
    res = np.abs(platform_pose_for_ee(robot, ee, q)[1])
    assert np.mean(res.max(axis=1) < 1e-12) >= 0.9
    # a row on the target stays exactly as it is; a free component is not touched
    np.testing.assert_array_equal(reach_target(robot, ee, goal_q, fixed, lo, hi), goal_q)
    only_z = reach_target(robot, ee, start, np.array([True, False, False]), lo, hi)
    z_res = np.abs(platform_pose_for_ee(robot, ee, only_z)[1][:, 0])
    assert np.mean(z_res < 1e-12) >= 0.9
    np.testing.assert_array_equal(reach_target(robot, ee, start, np.zeros(3, bool), lo, hi),
                                  start)


@pytest.mark.slow
def test_the_decoded_goals_of_mm7_reach_meet_the_target():
    """Random points of the search box decode to final configurations whose end-effector is
    the target's (x, y, yaw exactly by eq. 13, z, pitch, roll by the projection) for most."""
    from wmm_gym.model.kinematics import ee_state
    from wmm_gym.rpa.corridor import default_parametrisation
    from wmm_gym.tasks import load_problem

    p = load_problem("mm7-reach")
    par = default_parametrisation(p)
    x = np.random.default_rng(6).uniform(-1.0, 1.0, (64, par.dim))
    cp = par.decode(x)
    ok = np.max(np.abs(cp.residual), axis=1) <= 1e-9
    assert ok.mean() >= 0.6
    err = ee_state(p.robot, cp.goal_q[ok]) - p.goal.ee
    err[:, 3:] = np.angle(np.exp(1j * err[:, 3:]))
    np.testing.assert_allclose(err, 0.0, atol=1e-9)
