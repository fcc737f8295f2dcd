"""The CasADi dynamics and kinematics on robots of general joints equal the numpy ones (which
tests/model checks against Pinocchio)."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.pinocchio_models import random_states
from tests.model.general_robots import panda_on_lift, random_robot
from wmm_gym.model import dynamics
from wmm_gym.model.kinematics import ee_state, world_frames
from wmm_gym.refine import symbolic

ROBOTS = [random_robot(np.random.default_rng(200 + na), na) for na in (1, 3, 5, 7)]
ROBOTS.append(panda_on_lift())


def euler_rotation(yaw, pitch, roll) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = (f(a) for a in (yaw, pitch, roll) for f in (np.cos, np.sin))
    return (
        np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    )


@pytest.mark.parametrize("robot", ROBOTS, ids=[r.name for r in ROBOTS])
def test_symbolic_dynamics_and_kinematics_equal_numpy_on_general_joints(robot):
    S = 12
    q, qd, qdd, _ = random_states(robot, np.random.default_rng(robot.na), (S,))
    coef = dynamics.coefficients(robot, q[None], qd[None], qdd[None])
    f = symbolic.dynamics_function(robot).map(S)
    tau, F, N = (np.array(x).T for x in f(q.T, qd.T, qdd.T))
    for got, want in ((tau, coef.tau(1.0)[0]), (F, coef.force(1.0)[0]), (N, coef.moment(1.0)[0])):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())

    kin = symbolic.kinematics_function(robot)
    W_R, W_p = world_frames(robot, q)
    U = ee_state(robot, q)
    for k in range(S):
        caps, _, ee, R = (np.array(x) for x in kin(q[k]))
        want = [
            W_p[k, j] + W_R[k, j] @ point
            for j, lk in enumerate(robot.links)
            for body in lk.bodies
            for point in (body.start, body.end)
        ]
        np.testing.assert_allclose(caps.T, want, atol=1e-12)
        np.testing.assert_allclose(ee.ravel(), U[k, :3], atol=1e-12)
        np.testing.assert_allclose(R, euler_rotation(*U[k, 3:]), atol=1e-12)
