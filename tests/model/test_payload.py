"""The platform alone (the arm a locked payload): for any platform motion with the arm held at
its posture, the locked robot's wheel torques and ZMP equal the whole robot's (computed by the
project's dynamics, itself checked against Pinocchio in test_dynamics); and the derived
problem and two-step evaluators share the platform path."""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.model import dynamics, load_robot
from wmm_gym.model.payload import locked_arm_robot


def _platform_motion(rng, B=4, S=30):
    """Random smooth platform paths with the heading along the tangent (nonholonomic)."""
    xi = np.linspace(0, 1, S)
    c = rng.normal(size=(B, 2, 4))
    pos = np.stack([sum(c[:, k, j, None] * xi**j for j in range(4)) for k in range(2)], -1)
    d1 = np.stack([sum(j * c[:, k, j, None] * xi ** max(j - 1, 0) for j in range(1, 4)) for k in range(2)], -1)  # noqa: E501
    d2 = np.stack([sum(j * (j - 1) * c[:, k, j, None] * xi ** max(j - 2, 0) for j in range(2, 4)) for k in range(2)], -1)  # noqa: E501
    theta = np.arctan2(d1[..., 1], d1[..., 0])
    speed2 = (d1**2).sum(-1)
    theta_xi = (d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / speed2
    # theta'' by finite differences of theta' (only consistency between the two robots matters)
    theta_xixi = np.gradient(theta_xi, xi, axis=1)
    q = np.concatenate([pos, theta[..., None]], -1)
    q1 = np.concatenate([d1, theta_xi[..., None]], -1)
    q2 = np.concatenate([d2, theta_xixi[..., None]], -1)
    return q, q1, q2


@pytest.mark.parametrize("name", ["wmm1", "wmm2", "wmm3"])
def test_locked_arm_has_the_whole_robots_wheel_torques_and_zmp(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    qa = rng.uniform(robot.qa_min, robot.qa_max)
    locked = locked_arm_robot(robot, qa)
    assert locked.na == 0
    assert locked.platform_mass == pytest.approx(
        robot.platform_mass + sum(lk.mass for lk in robot.links)
    )
    q, q1, q2 = _platform_motion(rng)
    B, S, _ = q.shape
    arm = np.broadcast_to(qa, (B, S, robot.na))
    zeros = np.zeros((B, S, robot.na))
    full = dynamics.coefficients(
        robot,
        np.concatenate([q, arm], -1),
        np.concatenate([q1, zeros], -1),
        np.concatenate([q2, zeros], -1),
    )
    alone = dynamics.coefficients(locked, q, q1, q2)
    for T in (2.0, 5.0):
        np.testing.assert_allclose(alone.tau(T), full.tau(T)[..., :2], rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(alone.zmp(T), full.zmp(T), rtol=1e-10, atol=1e-10)


def test_locked_arm_checks_the_posture():
    robot = load_robot("wmm2")
    with pytest.raises(ValueError, match=r"expected \(2,\)"):
        locked_arm_robot(robot, np.zeros(3))


def test_two_step_shares_the_platform_path(evaluator):
    from experiments import two_step

    ev = evaluator("p2")
    platform = two_step.platform_evaluator(ev)
    assert platform.problem.robot.na == 0
    rng = np.random.default_rng(0)
    x1 = np.clip(platform.initial_guess() + rng.normal(0, 0.2, platform.dim), -1, 1)
    xf = two_step.full_x(ev, platform, x1)
    a = platform.parametrisation.profiles(x1[None]).q[0]
    b = ev.parametrisation.profiles(xf[None]).q[0]
    np.testing.assert_array_equal(a[:, :3], b[:, :3])
