"""Tests of optimisers.rl: ppo and sac as optimisers (budget, improvement, seeds, x0, the
ask/tell hand-over) and the SB3 VecEnv adapter over the batched environment."""

from __future__ import annotations

import re
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import optimisers
import wmm_gym  # noqa: F401  (registers the ids)
from optimisers.rl import REWARDS, SB3VecEnv, make_model
from wmm_gym.rpa.evaluator import Evaluator

RL = ("ppo", "sac")


class CountingEvaluator:
    """The p1 evaluator, logging the number of rows of every call."""

    def __init__(self, problem: str = "p1"):
        self.inner = Evaluator(problem)
        self.dim = self.inner.dim
        self.problem = self.inner.problem
        self.calls: list[int] = []

    def initial_guess(self):
        return self.inner.initial_guess()

    def evaluate(self, X):
        self.calls.append(len(X))
        return self.inner.evaluate(X)


@pytest.fixture(scope="module")
def p1():
    return Evaluator("p1")


@pytest.mark.parametrize("method", RL)
def test_budget_is_spent_exactly_one_call_per_batch(method):
    ev = CountingEvaluator()
    r = optimisers.minimize(method, ev, budget=37, seed=0, n_envs=8)
    assert r.evaluations == 37 == sum(ev.calls)
    assert ev.calls == [1, 8, 8, 8, 8, 4]  # x0 first, then the policy's batches, truncated
    assert r.history.evaluations.tolist() == np.cumsum(ev.calls).tolist()
    assert r.optimiser == method and r.problem_id == "p1"


@pytest.mark.parametrize("method", RL)
def test_a_run_leaves_no_log_folder_in_the_temp_directory(method, p1, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's default log folder's parent
    optimisers.minimize(method, p1, budget=20, seed=0, n_envs=4)
    assert list(tmp_path.glob("SB3-*")) == []


@pytest.mark.parametrize("method,budget", [("ppo", 161), ("sac", 161)])
def test_improves_on_its_first_evaluation_on_p1(method, budget, p1):
    r = optimisers.minimize(method, p1, budget=budget, seed=0)
    first = r.history.best_cost[0]
    assert first == pytest.approx(p1.evaluate(p1.initial_guess()).cost[0])  # x0 comes first
    assert r.feasible and r.cost < first - 1e-3
    assert r.cost == pytest.approx(p1.evaluate(r.x).cost[0], rel=1e-12)  # the result is real
    assert np.all(np.diff(r.history.best_cost) <= 0)


@pytest.mark.parametrize("method", RL)
def test_same_seed_same_run_other_seed_other_run(method, p1):
    a = optimisers.minimize(method, p1, budget=49, seed=3, n_envs=8)
    b = optimisers.minimize(method, p1, budget=49, seed=3, n_envs=8)
    c = optimisers.minimize(method, p1, budget=49, seed=4, n_envs=8)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history.best_cost, b.history.best_cost)
    assert not np.array_equal(a.history.best_cost, c.history.best_cost)


def _drive(opt, evaluator, rounds):
    costs = []
    for _ in range(rounds):
        X = opt.ask()
        c = evaluator.evaluate(X).cost
        opt.tell(X, c)
        costs.append(c)
    return np.concatenate(costs)


def test_interleaved_runs_stay_reproducible(p1):
    make = optimisers.get("ppo")
    alone = _drive(make(p1.dim, seed=1, budget=200, n_envs=4, n_steps=2), p1, 9)
    a = make(p1.dim, seed=1, budget=200, n_envs=4, n_steps=2)
    b = make(p1.dim, seed=2, budget=200, n_envs=4, n_steps=2)
    got = []
    for _ in range(9):  # alternate the two runs: each keeps its own random streams
        got.append(_drive(a, p1, 1))
        _drive(b, p1, 1)
    np.testing.assert_array_equal(np.concatenate(got), alone)
    a.close()
    b.close()


@pytest.mark.parametrize("method", RL)
def test_policy_starts_centred_on_x0(method, p1):
    rng = np.random.default_rng(0)
    for x0 in (np.zeros(p1.dim), rng.uniform(-0.6, 0.6, p1.dim)):
        opt = optimisers.get(method)(p1.dim, x0=x0, seed=0, budget=100, n_envs=32)
        first = opt.ask()
        np.testing.assert_array_equal(first, x0[None])
        opt.tell(first, p1.evaluate(first).cost)
        X = opt.ask()
        assert X.shape == (32, p1.dim)
        # sigma0 <= 0.05: the sample mean of 32 is within 0.05 of x0; the spread is small
        assert np.max(np.abs(X.mean(axis=0) - x0)) < 0.05
        assert 0.005 < X.std(axis=0).mean() < 0.1
        opt.close()
        assert not opt._bridge.thread.is_alive()


def test_worker_thread_ends_with_the_budget(p1):
    opt = optimisers.get("ppo")(p1.dim, seed=0, budget=9, n_envs=4)
    _drive(opt, p1, 3)  # 1 + 4 + 4 = the budget
    assert opt.evaluations == 9 and not opt._bridge.thread.is_alive()


def test_partial_asks_serve_the_batch_in_pieces(p1):
    opt = optimisers.get("sac")(p1.dim, seed=0, budget=50, n_envs=6)
    X0 = opt.ask()
    opt.tell(X0, p1.evaluate(X0).cost)
    assert opt.batch_size == 6
    part = opt.ask(2)
    opt.tell(part, p1.evaluate(part).cost)
    assert opt.batch_size == 4
    with pytest.raises(ValueError, match="at most 4"):
        opt.ask(5)
    opt.close()


def test_options_are_checked():
    with pytest.raises(ValueError, match="unknown option 'gamma'"):
        optimisers.get("ppo")(4, gamma=0.9)
    with pytest.raises(ValueError, match="sigma0"):
        optimisers.get("sac")(4, sigma0=0.0)
    with pytest.raises(ValueError, match="reward"):
        optimisers.get("ppo")(4, reward="square")
    with pytest.raises(ValueError, match="net_arch"):
        optimisers.get("ppo")(4, net_arch=(0,))


def test_sb3_vec_env_over_the_vector_env_returns_rewards_and_terminal_observations():
    venv = gym.make_vec("RPA-WMM-v0", num_envs=4, problem="p1")
    env = SB3VecEnv(venv)
    env.seed(0)
    obs = env.reset()
    A = np.random.default_rng(0).uniform(-1, 1, (4, venv.single_action_space.shape[0]))
    nxt, rewards, dones, infos = env.step(A)
    ref = Evaluator("p1").certify(A)  # the vector env reports certified values
    np.testing.assert_allclose(rewards, -ref.cost.astype(np.float32), rtol=1e-6)
    assert dones.all() and nxt.shape == obs.shape == (4, venv.single_observation_space.shape[0])
    for i, info in enumerate(infos):
        np.testing.assert_array_equal(info["terminal_observation"], obs[i])
        assert info["TimeLimit.truncated"] is False
        assert info["feasible"] == bool(ref.feasible[i])
        assert info["cost"] == pytest.approx(ref.cost[i], rel=1e-12)
    logged = SB3VecEnv(venv, reward=REWARDS["log"])
    logged.reset()
    _, r_log, _, _ = logged.step(A)
    np.testing.assert_allclose(r_log, -np.log1p(ref.cost), rtol=1e-6)


def test_sb3_vec_env_needs_same_step_autoreset():
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    sync = SyncVectorEnv(
        [lambda: gym.make("RPA-WMM-p1-v0")], autoreset_mode=AutoresetMode.NEXT_STEP
    )
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(sync)


@pytest.mark.slow
def test_make_model_learns_across_randomized_tasks_on_the_batched_env():
    import torch

    torch.set_num_threads(1)
    venv = gym.make_vec("RPA-WMM-v0", num_envs=4, problem="p1", randomize=True)
    env = SB3VecEnv(venv, reward=REWARDS["log"])
    x0 = Evaluator("p1").initial_guess()
    model = make_model("ppo", env, seed=0, x0=x0, n_steps=4, batch_size=16, n_epochs=2)
    mean = model.policy.action_net.bias.detach().numpy()
    np.testing.assert_allclose(mean, x0, atol=1e-6)
    model.learn(total_timesteps=32)
    assert model.num_timesteps == 32
    obs = env.reset()
    assert len({tuple(o) for o in obs}) == 4  # four different tasks observed


@pytest.mark.slow
def test_importing_optimisers_does_not_import_torch_and_missing_sb3_says_how_to_install():
    code = (
        "import sys\n"
        "import optimisers\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "sys.modules['stable_baselines3'] = None\n"
        "try:\n"
        "    import optimisers.rl\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert 'pip install -e ".[rl]"' in out.stdout


def test_sb3_vec_env_records_episode_statistics_and_success_like_vec_monitor():
    venv = gym.make_vec("RPA-WMM-v0", num_envs=4, problem="p2")
    env = SB3VecEnv(venv, reward=REWARDS["log"])
    env.reset()
    ev = Evaluator("p2")
    A = np.tile(ev.initial_guess(), (4, 1))
    A[2:] = np.random.default_rng(1).uniform(-1, 1, (2, ev.dim))  # wild: infeasible
    _, rewards, dones, infos = env.step(A)
    ref = ev.evaluate(A)
    assert dones.all() and not ref.feasible.all() and ref.feasible.any()
    for i, info in enumerate(infos):
        assert info["episode"]["l"] == 1 and info["episode"]["r"] == pytest.approx(rewards[i])
        assert info["is_success"] == bool(ref.feasible[i])
    assert "episode" not in SB3VecEnv(venv, monitor=False).step(A)[3][0]


def test_policy_kwargs_are_plain_values_made_into_the_network_they_name():
    """activation_fn by name becomes that torch class in the built network; net_arch the
    layer widths; the architecture of the model rebuilds a policy of the same weight shapes."""
    import torch

    from optimisers.rl import architecture, build_policy

    venv = gym.make_vec("RPA-WMM-v0", num_envs=2, problem="p1")
    model = make_model("ppo", SB3VecEnv(venv), seed=0, n_steps=4, batch_size=8,
                       policy_kwargs={"net_arch": [16, 8], "activation_fn": "elu"})  # fmt: skip
    acts = {type(m) for m in model.policy.mlp_extractor.modules()}
    assert torch.nn.ELU in acts and torch.nn.Tanh not in acts
    widths = [m.out_features for m in model.policy.mlp_extractor.policy_net
              if isinstance(m, torch.nn.Linear)]  # fmt: skip
    assert widths == [16, 8]
    rebuilt = build_policy(architecture(model))
    assert {k: v.shape for k, v in rebuilt.state_dict().items()} == {
        k: v.shape for k, v in model.policy.state_dict().items()
    }


def test_sb3_options_are_checked_against_their_ranges_and_the_buffer_memory():
    from optimisers.rl_options import MAX_BUFFER_BYTES, OptionError, sb3_options

    dims = {"observation_dim": 301, "action_dim": 27, "num_envs": 64}
    assert sb3_options("sac", {"buffer_size": 200_000, "ent_coef": "auto_0.1"}, **dims) == {
        "buffer_size": 200_000, "ent_coef": "auto_0.1"}  # fmt: skip
    row = 4 * (2 * 301 + 27 + 4)
    sb3_options("sac", {"buffer_size": MAX_BUFFER_BYTES // row}, **dims)  # just fits
    bad = [
        ("sac", {"buffer_size": MAX_BUFFER_BYTES // row + 1}, "GiB buffer"),
        ("ppo", {"n_steps": 0}, "n_steps is 0"),
        ("ppo", {"n_steps": True}, "n_steps is True"),
        ("ppo", {"learning_rate": 0}, "learning_rate is 0; expected a number in (0, 1]"),
        ("ppo", {"batch_size": 512, "n_steps": 4}, "more than a rollout's 256 steps"),
        ("sac", {"ent_coef": "auto_x"}, "'auto_<initial value"),
        ("ppo", {"policy_kwargs": {"net_arch": {"pi": [8]}}}, "expected a list of widths"),
        ("ppo", {"policy_kwargs": {"n_critics": 2}}, "key 'n_critics' is not accepted"),
        ("sac", {"policy_kwargs": {"n_critics": 50}}, "n_critics'] is 50"),
    ]
    for algo, options, message in bad:
        with pytest.raises(OptionError, match=re.escape(message)):
            sb3_options(algo, options, **dims)
