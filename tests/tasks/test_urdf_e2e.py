"""The shipped URDF robot mm7 end to end: the evaluator's trajectory against Pinocchio's parse of
the URDF, the env and the vector env, the CLI's solve and its trajectory export."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from tests.model.test_urdf_oracle import UrdfOracle
from wmm_gym.rpa.evaluator import Evaluator

WHEELS = ("right_wheel_joint", "left_wheel_joint")


@pytest.fixture(scope="module")
def shelf():
    ev = Evaluator("mm7-shelf")
    x0 = ev.initial_guess()
    return ev, x0, ev.trajectory(x0)


def test_the_initial_guess_is_feasible_and_certified(shelf):
    ev, x0, tr = shelf
    p = ev.problem
    assert tr.feasible and np.isfinite(tr.T)
    np.testing.assert_allclose(tr.q[0], p.start, atol=1e-9)
    np.testing.assert_allclose(tr.q[-1], p.goal.q, atol=1e-9)
    cert = ev.certify(x0[None])
    assert cert.feasible[0] and cert.T[0] >= ev.evaluate(x0[None]).T[0] - 1e-12
    # within the torque bounds, the lift's force included, and the ZMP in the support polygon
    assert np.all(np.abs(tr.tau) <= p.limits.tau_max + 1e-9)
    poly = Polygon(p.robot.stability_polygon).buffer(1e-9)
    assert all(poly.contains(Point(*z)) for z in tr.zmp + p.robot.msp)


def test_trajectory_torques_zmp_and_end_effector_are_pinocchios(shelf):
    """Every 20th sample of the replayed trajectory against Pinocchio's model of mm7.urdf."""
    ev, _, tr = shelf
    robot = ev.problem.robot
    oracle = UrdfOracle(robot, "tool_link", WHEELS)
    rw, lw = robot.wheel_radius, robot.half_track
    for i in range(0, len(tr.t), 20):
        q, qd, qdd = tr.q[i], tr.qd[i], tr.qdd[i]
        c, s = np.cos(q[2]), np.sin(q[2])
        v, vd = qd[0] * c + qd[1] * s, qdd[0] * c + qdd[1] * s  # no lateral speed
        nu = np.r_[(v + lw * qd[2]) / rw, (v - lw * qd[2]) / rw, qd[3:]]
        nud = np.r_[(vd + lw * qdd[2]) / rw, (vd - lw * qdd[2]) / rw, qdd[3:]]
        np.testing.assert_allclose(tr.nu[i], nu, rtol=1e-9, atol=1e-9)
        tau = oracle.tau(q, nu, nud)
        np.testing.assert_allclose(tr.tau[i], tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())
        np.testing.assert_allclose(tr.zmp[i], oracle.zmp(q, nu, nud), atol=1e-9)
        _, p_ee = oracle.ee_pose(q)
        np.testing.assert_allclose(tr.ee[i, :3], p_ee, atol=1e-9)


@pytest.mark.slow
def test_env_and_vector_env_on_mm7():
    import gymnasium as gym

    from wmm_gym.envs.vector_env import WMMVectorEnv

    env = gym.make("RPA-WMM-v0", problem="mm7-shelf").unwrapped
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    ev = env.evaluator
    x0 = ev.initial_guess()
    _, r, terminated, _, info = env.step(x0.astype(np.float32))
    assert terminated and info["feasible"]
    np.testing.assert_allclose(-r, ev.evaluate(x0.astype(np.float32)[None]).cost[0], rtol=1e-12)
    venv = WMMVectorEnv(2, "mm7-shelf")
    venv.reset(seed=0)
    A = np.stack([x0, np.clip(x0 + 0.05, -1, 1)]).astype(np.float32)
    _, rewards, _, _, _ = venv.step(A)
    np.testing.assert_allclose(-rewards, ev.evaluate(A).cost, rtol=1e-12)
    # tasks of the mm7-shelf family: each env as the single env of the same seed
    from wmm_gym.envs.env import WMMEnv

    venv = WMMVectorEnv(2, "mm7-shelf", randomize=True)
    obs, _ = venv.reset(seed=3)
    A = np.zeros((2, venv.action_space.shape[1]), dtype=np.float32)
    _, rewards, _, _, _ = venv.step(A)
    for i in range(2):
        single = WMMEnv("mm7-shelf", randomize=True)
        o, _ = single.reset(seed=3 + i)
        np.testing.assert_array_equal(obs[i], o)
        assert single.step(A[i])[1] == rewards[i]
    assert venv.tasks[0].problem.start.tolist() != venv.tasks[1].problem.start.tolist()


@pytest.mark.slow
def test_cli_solve_without_refinement_writes_joint_names(tmp_path):
    from experiments import cli

    out = tmp_path / "s"
    code = cli.main(["solve", "mm7-shelf", "--budget", "128", "--no-refine", "--no-figures",
                     "--out", str(out)])
    assert code == 0
    data = json.loads((out / "solution.json").read_text())
    assert np.isfinite(data["rpa"]["T"])
    rows = list(csv.reader((out / "trajectory.csv").open()))
    names = ["lift_joint"] + [f"panda_joint{k}" for k in range(1, 8)]
    assert rows[0][1:12] == ["x", "y", "theta", *names]
    assert rows[0][-8:] == [f"tau_{n}" for n in names]
    last = np.array(rows[-1], dtype=float)
    from wmm_gym.tasks import load_problem

    np.testing.assert_allclose(last[1:12], load_problem("mm7-shelf").goal.q, atol=1e-8)


@pytest.mark.slow
def test_the_end_effector_problem_ends_on_its_target_by_pinocchio():
    """mm7-reach's initial guess (the nominal goal moved onto the target's z, pitch and roll):
    feasible, certified, and Pinocchio's tool pose at its last sample is the target's."""
    from wmm_gym.model.kinematics import euler_zyx

    ev = Evaluator("mm7-reach")
    x0 = ev.initial_guess()
    tr = ev.trajectory(x0)
    assert tr.feasible and ev.certify(x0[None]).feasible[0]
    R, p = UrdfOracle(ev.problem.robot, "tool_link", WHEELS).ee_pose(tr.q[-1])
    target = ev.problem.goal.ee
    np.testing.assert_allclose(p, target[:3], atol=1e-9)
    err = np.angle(np.exp(1j * (euler_zyx(R) - target[3:])))
    np.testing.assert_allclose(err, 0.0, atol=1e-9)
