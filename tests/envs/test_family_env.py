"""The environments over task families: residual actions, the plan in the observation, the
shaped reward, is_success, reset(options), pools, and the multi-task vector step against
single environments."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import wmm_gym  # noqa: F401
from wmm_gym.envs.env import WMMEnv
from wmm_gym.envs.task import observation_fields
from wmm_gym.envs.vector_env import WMMVectorEnv

POOL = {"family": "p2", "pool": 21, "pool_size": 6}


def test_zero_residual_action_is_the_initial_guess_in_every_task():
    venv = WMMVectorEnv(6, action_mode="residual", residual_scale=0.7, **POOL)
    venv.reset(seed=0, options={"tasks": list(range(6))})
    d = venv.single_action_space.shape[0]
    _, reward, _, _, info = venv.step(np.zeros((6, d), dtype=np.float32))
    fi = info["final_info"]
    for i in range(6):
        task = venv.pool[i]
        np.testing.assert_array_equal(fi["x"][i], task.evaluator.initial_guess())
        ref = task.evaluator.certify(task.evaluator.initial_guess()[None])  # rewards: certified
        assert reward[i] == -ref.cost[0]
        assert fi["T_ratio"][i] == 1.0 and fi["is_success"][i] == ref.feasible[0]
    # a non-zero residual moves by residual_scale * a, clipped to the box
    a = np.full((6, d), 0.5, dtype=np.float32)
    venv.reset(options={"tasks": list(range(6))})
    _, _, _, _, info = venv.step(a)
    x0 = np.stack([venv.pool[i].evaluator.initial_guess() for i in range(6)])
    np.testing.assert_allclose(
        info["final_info"]["x"], np.clip(x0 + 0.35, -1, 1), rtol=0, atol=1e-7
    )


def test_observation_carries_corridor_boxes_and_initial_guess():
    env = WMMEnv(**POOL)
    env.reset(seed=1, options={"task": 3})
    task = env.task
    par = task.evaluator.parametrisation
    f = observation_fields(task.problem.robot, nodes=par.np_, dim=par.dim)
    obs = task.observation.astype(float)
    assert obs.shape == env.observation_space.shape == (f["initial_guess"].stop,)
    W, H = task.problem.floor
    L = max(W, H) / 2
    boxes = obs[f["corridor"]].reshape(-1, 4)
    np.testing.assert_allclose(
        boxes[:, :2] * L + [W / 2, H / 2], (par.box_lo + par.box_hi) / 2, atol=1e-5
    )
    np.testing.assert_allclose(boxes[:, 2:] * L, (par.box_hi - par.box_lo) / 2, atol=1e-5)
    np.testing.assert_allclose(obs[f["initial_guess"]], task.evaluator.initial_guess(), atol=1e-6)


def test_shaped_reward_and_is_success_against_the_evaluator():
    env = WMMEnv(reward="shaped", **POOL)
    rng = np.random.default_rng(3)
    seen = set()
    for k in range(12):
        env.reset(options={"task": k % 6})
        ev = env.task.evaluator
        x = np.clip(ev.initial_guess() + rng.normal(0, 0.1 + 0.1 * k, ev.dim), -1, 1)
        _, r, term, trunc, info = env.step(x.astype(np.float32))
        e = ev.certify(x.astype(np.float32).astype(float)[None])  # rewards: certified
        J0 = ev.certify(ev.initial_guess()[None]).J[0]
        if e.feasible[0]:
            assert r == pytest.approx(-math.log(e.J[0] / J0), rel=1e-12)
        else:
            assert r == pytest.approx(-2.0 - math.log1p(e.cost[0] - 1000.0), rel=1e-12)
        assert info["is_success"] is bool(e.feasible[0]) and term and not trunc
        seen.add(bool(e.feasible[0]))
    assert seen == {True, False}


def test_reset_options_and_defaults():
    env = gym.make("RPA-WMM-v0")
    assert env.spec.max_episode_steps == 1
    assert env.unwrapped.problem.id == "p2"  # the default problem
    env.reset(options={"task": "p2"})
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"tsk": 1})
    with pytest.raises(ValueError, match="pool index"):
        env.reset(options={"task": 0})
    with pytest.raises(ValueError, match="action dimension"):
        env.reset(options={"task": "p1"})
    fam = WMMEnv(**POOL)
    assert fam.randomize and fam.pool is not None and len(fam.pool) == 6
    fam.reset(options={"task": 4})
    assert fam.task is fam.pool[4]
    with pytest.raises(ValueError, match="action_mode"):
        WMMEnv(action_mode="delta")
    with pytest.raises(ValueError, match="reward"):
        WMMEnv(reward="log")


def test_family_vector_step_equals_single_envs_on_the_same_tasks():
    n = 8
    venv = gym.make_vec("RPA-WMM-v0", num_envs=n, task_group=2, action_mode="residual", **POOL)
    obs, _ = venv.reset(seed=4)
    tasks = list(venv.tasks)
    assert all(tasks[2 * i] is tasks[2 * i + 1] for i in range(n // 2))  # task_group = 2
    rng = np.random.default_rng(0)
    A = rng.normal(0, 0.3, (n, venv.single_action_space.shape[0])).astype(np.float32)
    _, reward, _, _, info = venv.step(A)
    single = WMMEnv(action_mode="residual", **POOL)
    for i in range(n):
        o, _ = single.reset(options={"task": tasks[i]})
        np.testing.assert_array_equal(o, obs[i])
        _, r, _, _, inf = single.step(A[i])
        assert r == reward[i]
        assert (
            inf["T"] == info["final_info"]["T"][i]
            and inf["failed"] == info["final_info"]["failed"][i]
        )
    # seeded copies draw the same pool tasks again
    venv2 = gym.make_vec("RPA-WMM-v0", num_envs=n, task_group=2, action_mode="residual", **POOL)
    venv2.reset(seed=4)
    assert [t.problem.id for t in venv2.tasks] == [t.problem.id for t in tasks]
    with pytest.raises(ValueError, match="task_group"):
        WMMVectorEnv(6, task_group=4, **POOL)


def test_make_vec_modes_behave_as_documented():
    from gymnasium.vector import AutoresetMode

    A = np.tile(WMMEnv("p2").evaluator.initial_guess().astype(np.float32), (2, 1))
    default = gym.make_vec("RPA-WMM-v0", num_envs=2)
    default.reset(seed=0)
    r_default = [default.step(A)[1] for _ in range(2)]
    next_step = gym.make_vec("RPA-WMM-v0", num_envs=2, vectorization_mode="sync")
    next_step.reset(seed=0)
    r_next = [next_step.step(A)[1] for _ in range(2)]
    same = gym.make_vec(
        "RPA-WMM-v0",
        num_envs=2,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
    )
    same.reset(seed=0)
    r_same = [same.step(A)[1] for _ in range(2)]
    assert np.all(r_default[0] < 0) and np.array_equal(r_default[0], r_default[1])
    np.testing.assert_array_equal(r_next[0], r_default[0])
    np.testing.assert_array_equal(r_next[1], [0.0, 0.0])  # the reset step
    np.testing.assert_array_equal(r_same[1], r_default[1])
