"""train-policy / eval-policy / solve-pool (experiments.policy): clean errors (exit 2, one
line), the scores against an oracle policy (the zero residual = the initial guess), a tiny
end-to-end training, and solve-pool's dataset."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments import cli, policy
from experiments.policy import _reach, score_policy
from wmm_gym.envs.task import TaskPool


def _error_line(capsys, argv):
    code = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and err.startswith(f"wmm-rpa {argv[0]}: error: "), err
    return err


def test_command_errors_are_one_line_exit_2(capsys, tmp_path):
    err = _error_line(capsys, ["train-policy", "--family", "nope", "--out", str(tmp_path / "o")])
    assert "unknown family 'nope'" in err
    err = _error_line(capsys, ["eval-policy", str(tmp_path), "--tasks", "2"])
    assert "no config.json" in err
    for bad in ("0", "-0.1", "inf", "nan", "x"):  # argparse's usage, then its error line
        with pytest.raises(SystemExit) as e:
            cli.main(["eval-policy", str(tmp_path), "--warm-sigma", bad])
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert e.value.code == 2 and "--warm-sigma" in last and repr(bad) in last, last
    err = _error_line(
        capsys,
        ["solve-pool", "--optimiser", "nope", "--tasks", "1", "--out", str(tmp_path / "r.jsonl")],
    )
    assert "unknown optimiser 'nope'" in err
    err = _error_line(
        capsys,
        ["train-policy", "--out", str(tmp_path / "o"), "--sb3", "learning_rate"],
    )
    assert "KEY=VALUE" in err
    with pytest.raises(SystemExit) as exit_info:  # argparse: usage and one error line, exit 2
        cli.main(["train-policy", "--out", str(tmp_path / "o"), "--lr-final", "2"])
    assert exit_info.value.code == 2
    assert "--lr-final: expected a number in [0, 1], got '2'" in capsys.readouterr().err


def test_step_schedule_falls_linearly_with_the_steps_or_the_deadline_first(monkeypatch):
    import experiments.policy as policy

    sched = policy.StepSchedule(1e-3, 0.1)  # SB3's progress remaining: 1 at the start, 0 at the end
    for left, want in [(1.0, 1e-3), (0.5, 0.55e-3), (0.0, 1e-4), (-0.2, 1e-4)]:
        assert sched(left) == pytest.approx(want, rel=1e-12), left
    now = [100.0]
    monkeypatch.setattr(policy.time, "monotonic", lambda: now[0])
    timed = policy.StepSchedule(1e-3, 0.1, start=100.0, deadline=200.0)
    now[0] = 150.0  # half the time gone, a tenth of the steps: the time's progress counts
    assert timed(0.9) == pytest.approx(0.55e-3, rel=1e-12)
    now[0] = 110.0  # a tenth of the time, half the steps: the steps' progress counts
    assert timed(0.5) == pytest.approx(0.55e-3, rel=1e-12)


class ZeroPolicy:
    """predict() -> the zero action: with residual actions, the initial guess of every task."""

    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 27), dtype=np.float32), None


def test_scores_of_the_zero_residual_policy_are_those_of_the_initial_guesses():
    tasks = list(TaskPool("p2", seed=31, size=2))
    config = {
        "family": "p2",
        "algo": "ppo",
        "env": {"action_mode": "residual", "residual_scale": 0.5},
    }
    # with the cold runs' step (cmaes's default, 0.3), a warm start from the initial guess is
    # the cold run itself
    s = score_policy(config, ZeroPolicy(), tasks, seed=0, budget=60, warm_tasks=1,
                     warm_sigma=0.3)
    feas = [t.evaluator.certify(t.evaluator.initial_guess()[None]).feasible[0] for t in tasks]
    assert s["feasible_rate"] == pytest.approx(np.mean(feas))
    ratios = [1.0 if f else math.inf for f in feas]
    assert s["median_T_ratio"] == np.median(ratios)
    # warm start from the initial guess is the cold run itself: the same evaluations
    for row in s["per_task"][:1]:
        assert row["warm_evaluations"] == row["cold_evaluations"] <= 60
        assert row["warm_T"] == row["cold_T"]
    assert "warm_evaluations" not in s["per_task"][1] and s["warm_tasks"] == 1


def test_warm_runs_take_the_warm_step_and_cold_runs_cmaes_default(monkeypatch):
    import optimisers
    from experiments import policy

    seen = []
    real = optimisers.minimize

    def spy(name, ev, **kw):
        seen.append(kw.get("sigma0"))
        return real(name, ev, **kw)

    monkeypatch.setattr(optimisers, "minimize", spy)
    tasks = list(TaskPool("p2", seed=31, size=1))
    config = {"family": "p2", "algo": "ppo", "env": {"action_mode": "residual"}}
    # a policy without a spread of its own: the fixed step
    s = score_policy(config, ZeroPolicy(), tasks, seed=0, budget=40)
    assert seen == [None, policy.WARM_SIGMA] and s["warm_sigma"] == "policy"
    assert s["median_warm_sigma0"] == policy.WARM_SIGMA
    seen.clear()
    s = score_policy(config, ZeroPolicy(), tasks, seed=0, budget=40, warm_sigma=0.02)
    assert seen == [None, 0.02] and s["warm_sigma"] == 0.02


@pytest.mark.slow
def test_the_warm_step_is_the_policys_own_spread_in_x():
    """A PPO policy with a known log std per coordinate: policy_spread gives exp(log std) at
    every observation, and warm_steps the step in x (times the residual scale 0.5): sigma0 its
    mean, CMA_stds each coordinate's ratio to it (clipped to WARM_STDS_RANGE)."""
    import gymnasium as gym
    import torch

    from experiments.policy import policy_spread, warm_steps
    from optimisers.rl import SB3VecEnv, make_model

    venv = gym.make_vec("RPA-WMM-v0", num_envs=2, family="p2", action_mode="residual")
    model = make_model("ppo", SB3VecEnv(venv), seed=0, sigma0=0.05)
    d = venv.single_action_space.shape[0]
    log_std = np.log(np.linspace(0.02, 0.3, d))
    log_std[0] = np.log(1e-6)  # a collapsed coordinate: clipped to a tenth of the step
    with torch.no_grad():
        model.policy.log_std.copy_(torch.as_tensor(log_std, dtype=torch.float32))
    tasks = list(TaskPool("p2", seed=31, size=3))
    std = policy_spread(model, np.stack([t.observation for t in tasks]))
    np.testing.assert_allclose(std, np.tile(np.exp(log_std), (3, 1)), rtol=1e-5)
    config = {"family": "p2", "env": {"action_mode": "residual", "residual_scale": 0.5}}
    steps = warm_steps(config, model, tasks)
    sx = 0.5 * np.exp(log_std)
    for st in steps:
        assert st["sigma0"] == pytest.approx(sx.mean(), rel=1e-5)
        want = np.clip(sx / sx.mean(), *policy.WARM_STDS_RANGE)
        np.testing.assert_allclose(st["cma_options"]["CMA_stds"], want, rtol=1e-5)
    assert steps[0]["cma_options"]["CMA_stds"][0] == policy.WARM_STDS_RANGE[0]
    assert warm_steps(config, model, tasks, 0.07) == [{"sigma0": 0.07}] * 3
    assert policy_spread(ZeroPolicy(), np.zeros((2, 5))) is None


def test_reach_counts_evaluations_until_the_target():
    from optimisers.base import History

    h = History(np.array([10, 20, 30]), np.zeros(3), np.array([5.0, 3.0, 3.0]), np.full(3, np.nan))
    assert _reach(h, 3.0) == 20 and _reach(h, 5.0) == 10 and _reach(h, 2.9) == math.inf


def test_solve_pool_writes_one_line_per_task_and_resumes(tmp_path, capsys):
    out = tmp_path / "refs.jsonl"
    argv = [
        "solve-pool",
        "--family",
        "p2",
        "--split",
        "41",
        "--tasks",
        "2",
        "--optimiser",
        "random",
        "--budget",
        "30",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    recs = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["index"] for r in recs] == [0, 1] and all(r["pool_seed"] == 41 for r in recs)
    pool = TaskPool("p2", seed=41, size=2)
    for r in recs:
        e = pool[r["index"]].evaluator.certify(np.array(r["x"])[None])  # rows: certified
        assert r["cost"] == pytest.approx(float(e.cost[0]), rel=1e-12)
    assert cli.main(argv) == 0  # resumed: nothing left to solve
    assert len(out.read_text().splitlines()) == 2


@pytest.mark.slow
def test_train_then_eval_policy_end_to_end(tmp_path, capsys):
    d = tmp_path / "pol"
    assert (
        cli.main(
            [
                "train-policy",
                "--family",
                "p2",
                "--algo",
                "ppo",
                "--steps",
                "512",
                "--pool-size",
                "8",
                "--out",
                str(d),
            ]
        )
        == 0
    )
    for name in ("policy.pt", "checkpoint.pt", "config.json", "log.csv", "reward_curve.png"):
        assert (d / name).is_file(), name
    j = tmp_path / "s.json"
    assert (
        cli.main(["eval-policy", str(d), "--tasks", "2", "--budget", "60", "--json", str(j)]) == 0
    )
    s = json.loads(j.read_text())
    assert s["tasks"] == 2 and 0 <= s["feasible_rate"] <= 1 and len(s["per_task"]) == 2
    out = capsys.readouterr().out
    assert "building the train pool: 8 of 8 tasks" in out and "training: 512 of 512 steps" in out
    assert "what the numbers mean:" in out and "  median_T_ratio: median over tasks" in out
    assert f"feasible_rate: {s['feasible_rate']:.4g}" in out


def test_solve_pool_rejects_a_bad_split(capsys, tmp_path):
    err = _error_line(capsys, ["solve-pool", "--split", "valid", "--out", str(tmp_path / "r")])
    assert "--split" in err


@pytest.mark.slow
def test_scores_against_a_reference_dataset_equal_those_of_fresh_cold_runs(tmp_path):
    """eval-policy --reference: the dataset's cmaes runs stand for the cold runs, so the
    warm-start scores equal those of score_policy running them afresh (same seed, budget)."""
    from experiments.policy import read_references, solve_pool

    out = tmp_path / "refs.jsonl"
    solve_pool("p2", "41", 2, "cmaes", 80, 0, out)
    refs = read_references(out, "p2")
    assert [r["index"] for r in refs] == [0, 1]
    tasks = list(TaskPool("p2", seed=41, size=2))
    config = {"family": "p2", "algo": "ppo", "env": {"action_mode": "residual"}}
    fresh = score_policy(config, ZeroPolicy(), tasks, seed=0, budget=80)
    cold = [{"cost": r["cost"], "T": r["T"], "evaluations": r["evaluations_to_best"]} for r in refs]
    ref = score_policy(config, ZeroPolicy(), tasks, seed=0, budget=80, cold=cold)
    for key in ("cold_T", "cold_evaluations", "warm_T", "warm_evaluations"):
        assert [r[key] for r in ref["per_task"]] == [r[key] for r in fresh["per_task"]], key
    assert ref["median_warm_evaluations"] == fresh["median_warm_evaluations"]


def test_a_bad_reference_dataset_is_refused_naming_file_line_and_field(tmp_path):
    from experiments.errors import UserError
    from experiments.policy import read_references

    good = {"family": "p2", "pool_seed": 2000, "index": 0, "optimiser": "cmaes", "budget": 5000,
            "seed": 0, "feasible": True, "cost": 5.1, "T": 5.1}  # fmt: skip
    cases = {
        "not JSON": ["{", "line 1: not JSON"],
        "field": [json.dumps({**good, "budget": "many"}), "line 1: field 'budget' is 'many'"],
        "cost": [json.dumps({**good, "cost": -1}), "field 'cost' is -1"],
        "family": [json.dumps({**good, "family": "p4-zmp"}), "expected family 'p2'"],
        "optimiser": [json.dumps({**good, "optimiser": "sa"}), "by cmaes"],
        "mixed": [json.dumps(good) + "\n" + json.dumps({**good, "index": 1, "budget": 10}),
                  "task 1 has budget 10"],  # fmt: skip
        "empty": ["", "no records"],
        "array": ["[1, 2]", "expected a JSON object"],
    }
    for name, (text, message) in cases.items():
        path = tmp_path / f"{name}.jsonl"
        path.write_text(text)
        with pytest.raises(UserError, match=message) as e:
            read_references(path, "p2")
        assert str(path) in str(e.value), name
    with pytest.raises(UserError, match="cannot read"):
        read_references(tmp_path / "missing.jsonl", "p2")
    path = tmp_path / "resumed.jsonl"  # a task solved twice: the last record counts
    path.write_text("\n".join(json.dumps({**good, "cost": c}) for c in (6.0, 5.5)))
    assert [r["cost"] for r in read_references(path, "p2")] == [5.5]


def test_the_shipped_reference_dataset_replays_on_its_tasks():
    """experiments/references/p2-test-cmaes5000.jsonl: 40 tasks of p2's test pool solved by
    cmaes; each stored x, certified again on its task, gives the stored cost (first three)."""
    from pathlib import Path

    from experiments.policy import read_references

    path = Path(__file__).parents[2] / "experiments" / "references" / "p2-test-cmaes5000.jsonl"
    refs = read_references(path, "p2")
    assert [r["index"] for r in refs] == list(range(40))
    assert {(r["pool_seed"], r["budget"], r["seed"]) for r in refs} == {(2000, 5000, 0)}
    pool = TaskPool("p2", seed="test", size=3)
    for r in refs[:3]:
        task = pool[r["index"]]
        e = task.evaluator.certify(np.array(r["x"])[None])
        assert r["feasible"] and bool(e.feasible[0])
        assert r["cost"] == pytest.approx(float(e.cost[0]), rel=1e-9)
        assert r["T_initial_guess"] == pytest.approx(task.reference["T"], rel=1e-9)


# -- policy directories: read without running code ---------------------------------------------
def _evil_pickle(marker):
    """Pickled bytes that create ``marker`` when unpickled (what a crafted file can do)."""
    import pickle

    class Touch:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    return pickle.dumps(Touch())


def _policy_dir(path, **config):
    path.mkdir(parents=True, exist_ok=True)
    base = {"family": "p2", "algo": "ppo", "env": {"action_mode": "residual"}}
    (path / "config.json").write_text(json.dumps({**base, **config}))
    return path


def test_a_crafted_sb3_archive_runs_nothing_without_trust(tmp_path, capsys):
    """model.zip's 'data' holds a pickle that creates a file: eval-policy without --trust
    refuses it and nothing is created; with --trust the pickle does run (so the test's archive
    really is dangerous)."""
    import base64
    import zipfile

    marker = tmp_path / "created-by-the-pickle"
    d = _policy_dir(tmp_path / "pol")
    payload = base64.b64encode(_evil_pickle(marker)).decode()
    with zipfile.ZipFile(d / "model.zip", "w") as zf:
        zf.writestr("data", json.dumps({"policy_class": {":type:": "x", ":serialized:": payload}}))
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1"])
    assert "model.zip is a stable-baselines3 archive" in err and "--trust" in err
    assert "can run any code" in err and not marker.exists()
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1", "--trust"])
    assert marker.exists() and "cannot be loaded as a ppo model" in err


def test_an_archive_inflating_past_the_limit_is_refused_before_decompressing(
    tmp_path, capsys, monkeypatch
):
    """Members of 3 MiB of zeros (a few KB compressed) against a limit of 1 MiB: refused from
    the zip's directory, SB3's loader never called, with or without --trust; the same check
    guards policy.pt (torch's format is a zip)."""
    import zipfile

    from experiments import policy_io
    from optimisers import rl

    monkeypatch.setattr(policy_io, "MAX_WEIGHTS_BYTES", 1 << 20)
    monkeypatch.setattr(rl.PPO, "load", lambda *a, **k: pytest.fail("the archive was read"))
    d = _policy_dir(tmp_path / "pol")
    with zipfile.ZipFile(d / "model.zip", "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("data", b"\0" * (3 << 20))
    assert (d / "model.zip").stat().st_size < 20_000
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1", "--trust"])
    assert f"inflate to {3 << 20} bytes; expected at most {1 << 20}" in err
    (d / "model.zip").rename(d / "policy.pt")
    _policy_dir(d, policy={"algo": "ppo", "observation_dim": 4, "action_dim": 2,
                           "policy_kwargs": {}})  # fmt: skip
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1"])
    assert "policy.pt: its members inflate" in err


def test_weights_holding_more_than_tensors_are_refused_and_run_nothing(tmp_path, capsys):
    import torch

    marker = tmp_path / "created-by-the-pickle"
    d = _policy_dir(tmp_path / "pol", policy={"algo": "ppo", "observation_dim": 4,
                                              "action_dim": 2, "policy_kwargs": {}})  # fmt: skip

    class Touch:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    torch.save({"log_std": Touch()}, d / "policy.pt")
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1"])
    assert "policy.pt: holds more than tensors, refused" in err and not marker.exists()
    torch.save({"log_std": torch.zeros(3)}, d / "policy.pt")  # tensors, of another network
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1"])
    assert "do not fit the architecture of config.json" in err


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_saved_weights_reload_into_a_policy_acting_exactly_as_the_model(tmp_path, algo):
    """A model of make_model (its weights perturbed: not the initial ones), saved as
    train-policy saves it, and reloaded without unpickling: the same deterministic actions and
    the same spread, bit for bit, as the live model."""
    import gymnasium as gym
    import torch

    from experiments import policy_io
    from experiments.policy import policy_spread
    from experiments.solution_io import atomic_write
    from optimisers.rl import SB3VecEnv, architecture, make_model, weights_bytes

    venv = gym.make_vec("RPA-WMM-v0", num_envs=2, problem="p1")
    kw = {"net_arch": [32, 16], "activation_fn": "relu"}
    sb3 = {"buffer_size": 100} if algo == "sac" else {"n_steps": 4, "batch_size": 8}
    model = make_model(algo, SB3VecEnv(venv), seed=3, sigma0=0.1, policy_kwargs=kw, **sb3)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=gen))
    d = _policy_dir(tmp_path / "pol", algo=algo, policy=architecture(model))
    atomic_write(d / "policy.pt", weights_bytes(model))
    config, loaded = policy_io.load_policy(d)
    obs = np.random.default_rng(1).uniform(-1, 1, (5, venv.single_observation_space.shape[0]))
    obs = obs.astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(policy_spread(loaded, obs), policy_spread(model, obs))
    assert config["policy"]["policy_kwargs"]["activation_fn"] == "relu"


def test_a_malformed_policy_config_is_one_line_exit_2_naming_file_and_field(tmp_path, capsys):
    import os

    arch = {"algo": "ppo", "observation_dim": 4, "action_dim": 2, "policy_kwargs": {}}
    cases = {
        "not JSON": ("{", "not a valid JSON policy config"),
        "array": ("[1]", "expected a JSON object"),
        "no family": ({"algo": "ppo", "env": {}}, "field 'family' is 'missing'"),
        "algo": ({"algo": "dqn"}, "field 'algo' is 'dqn'; expected 'ppo' or 'sac'"),
        "env key": ({"env": {"render_size": [9, 9]}}, "field 'env.render_size' is not"),
        "env value": ({"env": {"residual_scale": 1e9}}, "'env.residual_scale' is 1000000000.0"),
        "huge int": ('{"family": "p2", "algo": "ppo", "env": {}, "seed": ' + "9" * 5000 + "}",
                     "not a valid JSON policy config"),  # fmt: skip
        "deep": ("[" * 100_000 + "]" * 100_000, "policy config"),
        "width": ({"policy": {**arch, "policy_kwargs": {"net_arch": [10**6]}}},
                  "net_arch'][0] is 1000000; expected an integer in [1, 4096]"),  # fmt: skip
        "object": ({"policy": {**arch, "policy_kwargs": {"activation_fn": "os.system"}}},
                   "activation_fn'] is 'os.system'; expected one of"),  # fmt: skip
        "class": ({"policy": {**arch, "policy_kwargs": {"features_extractor_class": "x"}}},
                  "key 'features_extractor_class' is not accepted"),  # fmt: skip
        "dimension": ({"policy": {**arch, "observation_dim": 10**9}},
                      "observation_dim is 1000000000; expected an integer in [1, 100000]"),
        "size": (" " * (2 << 20), "larger than 1048576 bytes"),
    }
    for name, (content, message) in cases.items():
        d = tmp_path / name.replace(" ", "_")
        if isinstance(content, dict):
            _policy_dir(d, **content)
            if "no family" == name:
                (d / "config.json").write_text(json.dumps(content))
        else:
            d.mkdir()
            (d / "config.json").write_text(content)
        (d / "policy.pt").write_bytes(b"")
        err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1"])
        assert message in err and "config.json" in err, (name, err)
    d = tmp_path / "fifo"
    d.mkdir()
    os.mkfifo(d / "config.json")  # a FIFO would block its reader for ever
    err = _error_line(capsys, ["eval-policy", str(d), "--tasks", "1"])
    assert "config.json: not a valid JSON policy config: is a FIFO, not a regular file" in err


def test_train_policy_refuses_bad_options_before_building_anything(tmp_path, capsys, monkeypatch):
    from wmm_gym.envs import task

    monkeypatch.setattr(task.TaskPool, "__init__", lambda *a, **k: pytest.fail("pool built"))
    out = str(tmp_path / "o")
    cases = [
        (["--sb3", "n_steps=0"], "--sb3 n_steps is 0; expected an integer in [1, 100000]"),
        (["--sb3", "gamma=2"], "--sb3 gamma is 2; expected a number in [0, 1]"),
        (["--sb3", "n_steps=1e999"], "--sb3 n_steps is inf"),
        (["--sb3", "n_steps=100000"], "n_steps x 64 copies = 6400000 steps would need"),
        (["--algo", "sac", "--sb3", "buffer_size=100000000"], "GiB buffer"),
        (["--sb3", "device=\"cuda\""], "--sb3 device: not an option of ppo accepted here"),
        (["--sb3", 'policy_kwargs={"features_extractor_class": "os.system"}'],
         "key 'features_extractor_class' is not accepted"),  # fmt: skip
        (["--sb3", 'policy_kwargs={"activation_fn": "builtins.eval"}'],
         "activation_fn'] is 'builtins.eval'; expected one of"),  # fmt: skip
        (["--sb3", 'policy_kwargs={"net_arch": [64, 99999]}'], "net_arch'][1] is 99999"),
        (["--sb3", "policy_kwargs=[1]"], "expected an object with keys"),
        (["--pool-size", "1000000000"], "--pool-size must be an integer in [1, 4096]"),
        (["--steps", "10000000000"], "--steps must be an integer in [1, 1e+09]"),
    ]
    for extra, message in cases:
        err = _error_line(capsys, ["train-policy", "--out", out, *extra])
        assert message in err, (extra, err)
    # the defaults fit: SAC's buffer sized with p2's own observations (301) and actions (27)
    from experiments.policy import NUM_ENVS, TRAIN_ENV, check_training

    assert check_training("sac", 10, None, NUM_ENVS, TRAIN_ENV, None, "p2")["buffer_size"] > 0
    (tmp_path / "file").write_text("x")
    err = _error_line(capsys, ["train-policy", "--out", str(tmp_path / "file")])
    assert "--out" in err and "an existing file; expected a directory" in err


def test_train_policy_out_a_file_is_refused_before_torch_is_imported(tmp_path):
    import subprocess
    import sys

    (tmp_path / "file").write_text("x")
    code = ("import sys; from experiments.cli import main; "
            f"rc = main(['train-policy', '--out', {str(tmp_path / 'file')!r}]); "
            "print(rc, 'torch' in sys.modules)")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.split() == ["2", "False"], done.stderr
    assert "an existing file; expected a directory" in done.stderr


def test_train_policy_without_the_rl_extra_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.delitem(sys.modules, "optimisers.rl", raising=False)
    monkeypatch.setitem(sys.modules, "torch", None)  # as if torch were not installed
    err = _error_line(capsys, ["train-policy", "--out", str(tmp_path / "o")])
    assert 'pip install -e ".[rl]"' in err and "download.pytorch.org/whl/cpu" in err


def test_the_same_training_twice_gives_the_same_weights_bit_for_bit(tmp_path):
    """Two PPO trainings of 64 steps with the same seed (tiny: 8 copies over a pool of 2 tasks):
    the same policy.pt tensors, bit for bit; they report the pool and the training as they
    go, and the run says it stopped at its step budget."""
    import io

    import torch

    from experiments.policy import Progress, train_policy

    runs = []
    for k in range(2):
        said = io.StringIO()
        cfg = train_policy("p2", "ppo", 64, 0, tmp_path / f"run{k}", num_envs=8, workers=0,
                           env={"pool_size": 2, "task_group": 4},
                           sb3={"batch_size": 16}, say=Progress(stream=said),
                           figures=False)  # fmt: skip
        assert cfg["steps"] == 64 and cfg["stopped_by"] == "steps"
        lines = said.getvalue().splitlines()
        assert lines[0].startswith("building the train pool: ") and "2 of 2 tasks" in lines[1]
        assert lines[-1].startswith("training: 64 of 64 steps, mean reward ")
        runs.append(torch.load(tmp_path / f"run{k}" / "policy.pt", weights_only=True))
    assert runs[0].keys() == runs[1].keys() and len(runs[0]) > 4
    for key in runs[0]:
        assert torch.equal(runs[0][key], runs[1][key]), key


def test_a_genuine_sb3_archive_still_loads_with_trust(tmp_path):
    """A directory of an earlier train-policy (SB3's model.zip, a config without the
    architecture) loads with trust=True and acts as the saved model; without, it is refused."""
    import gymnasium as gym

    from experiments import policy_io
    from experiments.errors import UserError
    from optimisers.rl import SB3VecEnv, make_model

    venv = gym.make_vec("RPA-WMM-v0", num_envs=2, problem="p1")
    model = make_model("ppo", SB3VecEnv(venv), seed=0, n_steps=4, batch_size=8)
    d = _policy_dir(tmp_path / "old", minutes=10.0, steps=599_808)
    model.save(d / "model.zip")
    with pytest.raises(UserError, match="pass --trust"):
        policy_io.load_policy(d)
    _, loaded = policy_io.load_policy(d, trust=True)
    obs = np.random.default_rng(0).uniform(-1, 1, (3, venv.single_observation_space.shape[0]))
    obs = obs.astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])  # fmt: skip
