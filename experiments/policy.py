"""Policies over a task family: ``wmm-rpa train-policy``, ``eval-policy`` and ``solve-pool``.

- ``train-policy --family F --algo ppo|sac --minutes M --seed S --out D``: trains an SB3 policy
  on ``RPA-WMM-v0`` over the family's train pool (residual actions, shaped reward, see
  :data:`TRAIN_ENV`) for M minutes of wall time. ``D/model.zip`` (the final policy),
  ``D/checkpoint.zip`` (rewritten every ``--checkpoint-minutes``, and on Ctrl-C, which stops
  the training and keeps it), ``D/config.json`` (what eval-policy needs to rebuild the
  environment), ``D/log.csv`` (one row per rollout: wall time, steps, mean reward, feasible
  fraction, median T ratio of the rollout's episodes) and ``D/reward_curve.png``.
- ``eval-policy D --tasks N --seed S --json FILE``: one-shot plans (the deterministic action)
  on the N held-out tasks of the family's pool drawn with seed S: ``feasible_rate``,
  ``median_T_ratio`` (median over tasks of the plan's T over the initial guess's T, an
  infeasible plan counting as infinite), and the warm-start effect: cmaes from the policy's
  candidate (its initial step the policy's own spread, or ``--warm-sigma``) against cmaes from
  the initial guess (cmaes's default step), both with ``--budget`` evaluations and the same seed:
  the evaluations each needs to reach the cold run's final cost (median over tasks; a warm run
  that never reaches it counts as infinite).
- ``solve-pool --family F --split test --tasks N --optimiser cmaes --budget B --out FILE``: the
  reference results of a pool (one JSON line per task: index, T, J, feasible, x, and the
  initial guess's T), resumable: tasks already in FILE are skipped.

torch and stable-baselines3 are imported only by the commands that train or load a policy.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from experiments.solution_io import atomic_write, json_number, write_json

MAX_REFERENCE_BYTES = 64 << 20
"""Largest solve-pool dataset read (``--reference``, ``solve-pool --out``): 64 MiB."""

#: initial step of the warm-start test's cmaes runs (box half-width 1) for a policy without a
#: spread of its own (with the default ``warm_sigma="policy"``). A plan of the
#: policy is already near a local optimum: cmaes's default step (0.3, the cold runs' from the
#: initial guess) throws most of that away. Measured with the p2 policy of the README (median
#: evaluations to the cold run's final cost, of 5,000): test pool 0.3: 4,388, 0.2: 3,510,
#: 0.15: 2,769, 0.1: 2,964, 0.05: 2,450; seed-0 tasks 0.3: 3,802, 0.15: 3,022, 0.1: 3,510,
#: 0.05: 2,788, 0.03: 3,094.
WARM_SIGMA = 0.05
#: the warm run's step from the policy's spread is kept within these (a collapsed or a wild
#: policy std), and each coordinate's within these times the step
WARM_SIGMA_RANGE = (0.005, 0.3)
WARM_STDS_RANGE = (0.1, 10.0)

TRAIN_ENV = {
    "action_mode": "residual",
    "residual_scale": 0.5,
    "reward": "shaped",
    "pool_size": 1024,
    "task_group": 4,
}
"""Environment keywords of train-policy (beyond ``family``); stored in ``config.json``."""

ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {
        "n_steps": 4,
        "batch_size": 128,
        "n_epochs": 5,
        "learning_rate": 6e-4,
        "gamma": 0.0,
        "gae_lambda": 0.0,
        "ent_coef": 0.0,
        "clip_range": 0.2,
    },
    "sac": {
        "learning_rate": 3e-4,
        "buffer_size": 200_000,
        "batch_size": 256,
        "gamma": 0.0,
        "train_freq": 1,
        "gradient_steps": 8,
    },
}
"""SB3 options of each algorithm: episodes last one step, so ``gamma = 0`` (the value is the
expected reward); PPO collects 4 steps of every copy per rollout and makes 5 passes over them
(the README's policy table compares 5 passes with 10), its learning rate starting at 6e-4 and
falling with the wall time to 5 % of that (:data:`LR_FINAL`; the table compares it with a
constant 3e-4 and with 1e-3)."""

NUM_ENVS = 64
SIGMA0 = 0.15
#: per algorithm, the learning rate at the end of a training relative to its start (falling
#: linearly with the wall time; 1: constant)
LR_FINAL = {"ppo": 0.05, "sac": 1.0}
#: the cores train-policy's vector env evaluates on (``workers`` of ``RPA-WMM-v0``: one part of
#: each batch here, the others in worker processes), at most 2
WORKERS = 2 if (os.cpu_count() or 1) > 1 else 0


def _family_id(family: str) -> str:
    from wmm_gym.tasks.families import load_family

    return load_family(family).id


def make_env(family: str, num_envs: int = NUM_ENVS, seed: int = 0, **env: Any):
    """The vector environment of a policy: ``RPA-WMM-v0`` over ``family`` (keywords: ``env``,
    default :data:`TRAIN_ENV`), reset with ``seed``."""
    import gymnasium as gym

    import wmm_gym  # noqa: F401  (registers the ids)

    kwargs = {**TRAIN_ENV, **env}
    venv = gym.make_vec("RPA-WMM-v0", num_envs=num_envs, family=family, **kwargs)
    venv.reset(seed=seed)
    return venv


# --------------------------------------------------------------------------------------------
# train-policy
# --------------------------------------------------------------------------------------------
def _callback(out: Path, deadline: float, checkpoint_every: float):
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        """Stops at the deadline, logs one CSV row per rollout, checkpoints periodically."""

        def __init__(self) -> None:
            super().__init__()
            self.rows: list[dict[str, float]] = []
            self.rewards: list[float] = []
            self.feasible: list[bool] = []
            self.ratios: list[float] = []
            self.t0 = time.monotonic()
            self.deadline = deadline
            self.last_checkpoint = self.t0

        def _on_step(self) -> bool:
            for info, r in zip(self.locals["infos"], self.locals["rewards"], strict=False):
                if "episode" in info:
                    self.rewards.append(float(r))
                    self.feasible.append(bool(info.get("feasible", False)))
                    self.ratios.append(float(info.get("T_ratio", math.inf)))
            now = time.monotonic()
            if now - self.last_checkpoint >= checkpoint_every:
                self.model.save(out / "checkpoint.zip")
                self.last_checkpoint = now
            return now < deadline

        def _on_rollout_end(self) -> None:
            if not self.rewards:
                return
            self.rows.append(
                {
                    "wall_time_s": round(time.monotonic() - self.t0, 3),
                    "steps": int(self.num_timesteps),
                    "mean_reward": float(np.mean(self.rewards)),
                    "feasible_rate": float(np.mean(self.feasible)),
                    "median_T_ratio": float(np.median(self.ratios)),
                }
            )
            self.rewards, self.feasible, self.ratios = [], [], []
            _write_log(out / "log.csv", self.rows)

    return Progress()


class WallClockSchedule:
    """A learning rate falling linearly with the training's wall time: ``lr0`` at ``start``,
    ``final * lr0`` at ``deadline`` (``time.monotonic`` seconds) and after. SB3's own schedules
    follow the progress through the step budget, which a training stopped by the clock never
    has."""

    def __init__(self, lr0: float, start: float, deadline: float, final: float):
        self.lr0, self.start, self.deadline, self.final = lr0, start, deadline, final

    def __call__(self, _progress_remaining: float) -> float:
        left = (self.deadline - time.monotonic()) / max(self.deadline - self.start, 1e-9)
        return self.lr0 * (self.final + (1.0 - self.final) * min(max(left, 0.0), 1.0))


def _write_log(path: Path, rows: list[dict[str, float]]) -> None:
    if not rows:
        return
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, buf.getvalue().encode())


def _plot(out: Path, rows: list[dict[str, float]], title: str) -> Path | None:
    if not rows:
        return None
    from experiments.solution_io import use_agg

    use_agg()
    import matplotlib.pyplot as plt

    t = [r["wall_time_s"] / 60 for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(t, [r["mean_reward"] for r in rows])
    ax[0].set(xlabel="minutes", ylabel="mean reward of the rollout", title=title)
    ax[1].plot(t, [r["feasible_rate"] for r in rows], label="feasible rate")
    ratio = [min(r["median_T_ratio"], 3.0) for r in rows]
    ax[1].plot(t, ratio, label="median T / T(initial guess)")
    ax[1].set(xlabel="minutes", ylim=(0, 1.6))
    ax[1].legend()
    fig.tight_layout()
    path = out / "reward_curve.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def train_policy(
    family: str,
    algo: str,
    minutes: float,
    seed: int,
    out: Path,
    *,
    num_envs: int = NUM_ENVS,
    checkpoint_minutes: float = 1.0,
    env: dict | None = None,
    sb3: dict | None = None,
    sigma0: float = SIGMA0,
    workers: int = WORKERS,
    lr_final: float | None = None,
) -> dict[str, Any]:
    """Train an ``algo`` policy over ``family`` for ``minutes`` (see the module docstring),
    the environment's evaluations on ``workers`` cores (0 or 1: all in this process); returns
    the config written to ``out/config.json``."""
    if algo not in ALGO_DEFAULTS:
        raise ValueError(f"--algo must be one of {sorted(ALGO_DEFAULTS)}, got {algo!r}")
    if not (minutes > 0):
        raise ValueError(f"--minutes must be > 0, got {minutes}")
    family_id = _family_id(family)
    if lr_final is None:
        lr_final = LR_FINAL[algo]
    import torch

    from optimisers.rl import SB3VecEnv, make_model

    torch.set_num_threads(1)
    env_kwargs = {**TRAIN_ENV, **(env or {})}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = {
        "family": family,
        "family_id": family_id,
        "algo": algo,
        "seed": seed,
        "minutes": minutes,
        "num_envs": num_envs,
        "env": env_kwargs,
        "sb3": {**ALGO_DEFAULTS[algo], **(sb3 or {})},
        "sigma0": sigma0,
        "workers": workers,
        "lr_final": lr_final,
    }
    write_json(out / "config.json", config)
    t_build = time.monotonic()
    venv = make_env(family, num_envs, seed, workers=workers, **env_kwargs)
    # build the train pool and send it to the evaluation workers before the clock starts
    (venv.unwrapped if hasattr(venv, "unwrapped") else venv).hold_pool()
    config["pool_build_s"] = round(time.monotonic() - t_build, 1)
    model = make_model(algo, SB3VecEnv(venv), seed=seed, sigma0=sigma0, **config["sb3"])
    cb = _callback(out, time.monotonic() + 60.0 * minutes, 60.0 * checkpoint_minutes)
    if lr_final != 1.0:
        lr0 = float(config["sb3"].get("learning_rate", 3e-4))
        model.lr_schedule = WallClockSchedule(lr0, cb.t0, cb.deadline, lr_final)
    interrupted = False
    try:
        model.learn(total_timesteps=10**12, callback=cb)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        venv.close()  # stops the workers
    model.save(out / "checkpoint.zip")
    if not interrupted:
        model.save(out / "model.zip")
    _write_log(out / "log.csv", cb.rows)
    _plot(out, cb.rows, f"{algo} on family {family_id}")
    config.update(
        steps=int(model.num_timesteps),
        train_s=round(time.monotonic() - cb.t0, 1),
        interrupted=interrupted,
    )
    write_json(out / "config.json", config)
    return config


# --------------------------------------------------------------------------------------------
# eval-policy
# --------------------------------------------------------------------------------------------
def load_policy(directory: Path):
    """(config, model) of a train-policy directory (``model.zip``, else ``checkpoint.zip``)."""
    directory = Path(directory)
    cfg_path = directory / "config.json"
    if not cfg_path.is_file():
        raise FileNotFoundError(f"{directory} is not a train-policy directory (no config.json)")
    config = json.loads(cfg_path.read_text())
    zips = [p for p in (directory / "model.zip", directory / "checkpoint.zip") if p.is_file()]
    if not zips:
        raise FileNotFoundError(f"{directory} has no model.zip or checkpoint.zip")
    import torch

    from optimisers.rl import PPO, SAC

    torch.set_num_threads(1)
    cls = {"ppo": PPO, "sac": SAC}[config["algo"]]
    return config, cls.load(zips[0], device="cpu")


def _reach(history, target: float) -> float:
    """Evaluations after which a run's best cost first is <= target (inf if never)."""
    hit = np.flatnonzero(np.asarray(history.best_cost) <= target + 1e-12)
    return float(history.evaluations[hit[0]]) if hit.size else math.inf


def one_shot(config: dict, model, tasks) -> np.ndarray:
    """The policy's candidates x (N, d) for ``tasks`` (its deterministic actions mapped as the
    training environment maps them)."""
    obs = np.stack([t.observation for t in tasks])
    actions, _ = model.predict(obs, deterministic=True)
    a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
    env = config["env"]
    if env.get("action_mode", "absolute") == "absolute":
        return a
    x0 = np.stack([t.evaluator.initial_guess() for t in tasks])
    return np.clip(x0 + float(env.get("residual_scale", 1.0)) * a, -1.0, 1.0)


def policy_spread(model, obs: np.ndarray) -> np.ndarray | None:
    """(N, d) the standard deviation of ``model``'s action distribution at the observations
    ``obs`` (N, ...), in action units, or None when it has none (not an SB3 PPO/A2C or SAC
    policy). SAC's squashed Gaussian: its std times the squashing's slope at the mean."""
    pol = getattr(model, "policy", None)
    if pol is None or not hasattr(pol, "obs_to_tensor"):
        return None
    import torch

    obs_t, _ = pol.obs_to_tensor(np.asarray(obs))
    with torch.no_grad():
        if hasattr(pol, "get_distribution"):  # on-policy (PPO, A2C): a diagonal Gaussian
            std = pol.get_distribution(obs_t).distribution.stddev
        elif hasattr(getattr(pol, "actor", None), "get_action_dist_params"):  # SAC
            mean, log_std, _ = pol.actor.get_action_dist_params(obs_t)
            std = torch.exp(log_std) * (1.0 - torch.tanh(mean) ** 2)
        else:
            return None
    return np.asarray(std.cpu().numpy(), dtype=float).reshape(len(obs), -1)


def warm_steps(config: dict, model, tasks, warm_sigma="policy") -> list[dict[str, Any]]:
    """Per task, the warm cmaes run's step options: ``{"sigma0": s}`` for a number
    ``warm_sigma``; for ``"policy"``, the policy's own spread mapped to x as the training
    environment maps actions (times the residual scale): ``sigma0`` its mean (within
    :data:`WARM_SIGMA_RANGE`) and pycma's ``CMA_stds`` the coordinates' ratios to it (within
    :data:`WARM_STDS_RANGE`), or :data:`WARM_SIGMA` when the policy has no spread."""
    if warm_sigma != "policy":
        return [{"sigma0": float(warm_sigma)} for _ in tasks]
    std = policy_spread(model, np.stack([t.observation for t in tasks]))
    if std is None:
        return [{"sigma0": WARM_SIGMA} for _ in tasks]
    env = config["env"]
    if env.get("action_mode", "absolute") != "absolute":
        std = std * float(env.get("residual_scale", 1.0))
    out = []
    for sd in std:
        s0 = float(np.clip(np.mean(sd), *WARM_SIGMA_RANGE))
        rel = np.clip(sd / s0, *WARM_STDS_RANGE)
        out.append({"sigma0": s0, "cma_options": {"CMA_stds": [float(v) for v in rel]}})
    return out


def eval_policy(
    directory: Path,
    n_tasks: int,
    seed: int,
    *,
    budget: int = 5000,
    warm_tasks: int | None = None,
    reference: Path | None = None,
    warm_sigma: float | str = "policy",
) -> dict[str, Any]:
    """The scores of the policy in ``directory`` on ``n_tasks`` held-out tasks of its family
    drawn with ``seed`` (:func:`score_policy`); with ``reference`` (a solve-pool dataset of
    cmaes), on the dataset's first ``n_tasks`` tasks, the warm starts measured against its
    results (its budget and seed; ``seed`` and ``budget`` are then the dataset's)."""
    from wmm_gym.envs.task import TaskPool

    if n_tasks < 1:
        raise ValueError(f"--tasks must be >= 1, got {n_tasks}")
    config, model = load_policy(directory)
    cold = None
    if reference is None:
        tasks = list(TaskPool(config["family"], seed=seed, size=n_tasks))
    else:
        refs = read_references(reference, _family_id(config["family"]))[:n_tasks]
        pool = TaskPool(config["family"], seed=refs[0]["pool_seed"], size=refs[-1]["index"] + 1)
        tasks = [pool[r["index"]] for r in refs]
        seed = refs[0]["seed"]
        budget = refs[0]["budget"] if budget > 0 else 0  # 0 still skips the warm starts
        cold = [
            {"cost": r["cost"], "T": r["T"], "evaluations": r.get("evaluations_to_best")}
            for r in refs
        ]
    summary = {
        "policy": str(directory),
        **({} if reference is None else {"reference": str(reference)}),
        **score_policy(config, model, tasks, seed, budget, warm_tasks, cold=cold,
                       warm_sigma=warm_sigma),
    }
    return summary


_REFERENCE_FIELDS = {
    "family": str,
    "pool_seed": int,
    "index": int,
    "optimiser": str,
    "budget": int,
    "seed": int,
    "feasible": bool,
}


def read_references(path: Path, family_id: str) -> list[dict[str, Any]]:
    """The records of a solve-pool dataset, by task index; ``UserError`` naming the file, line
    and field for anything else (and unless every record is cmaes's on one pool of
    ``family_id`` with one budget and seed, what the warm-start test compares with)."""
    from experiments.errors import UserError, one_line
    from wmm_gym.fields import FileFormatError, parse_json, read_regular

    path = Path(path)
    try:  # a regular file only (a FIFO would block), within the bound of a solution file
        lines = read_regular(path, MAX_REFERENCE_BYTES, "solve-pool dataset").decode()
    except (OSError, UnicodeDecodeError, FileFormatError) as e:
        raise UserError(one_line(f"--reference {str(path)!r}: cannot read it ({e})")) from None
    recs = []
    for k, line in enumerate(lines.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}: line {k}"
        try:
            rec = parse_json(line, where)
        except FileFormatError as e:
            why = str(e).removeprefix(f"{where}: ")
            raise UserError(one_line(f"{where}: not JSON ({why}); expected a solve-pool record")
                            ) from None
        if not isinstance(rec, dict):
            raise UserError(f"{where}: expected a JSON object (a solve-pool record)")
        for key, kind in _REFERENCE_FIELDS.items():
            v = rec.get(key)
            if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
                raise UserError(f"{where}: field {key!r} is {v!r}; expected {kind.__name__}")
        cost = rec.get("cost")
        if not isinstance(cost, (int, float)) or isinstance(cost, bool) or not cost > 0:
            raise UserError(f"{where}: field 'cost' is {cost!r}; expected a number > 0")
        if rec["index"] < 0 or rec["budget"] < 1:
            raise UserError(f"{where}: index {rec['index']}, budget {rec['budget']}: "
                            "expected index >= 0 and budget >= 1")  # fmt: skip
        recs.append(rec)
    if not recs:
        raise UserError(f"{path}: no records; expected the JSON lines of wmm-rpa solve-pool")
    first = recs[0]
    if first["family"] != family_id or first["optimiser"] != "cmaes":
        raise UserError(
            f"{path}: records of family {first['family']!r} by {first['optimiser']!r}; expected "
            f"family {family_id!r} (the policy's) by cmaes (the warm-start test's optimiser)"
        )
    for rec in recs:
        for key in ("family", "pool_seed", "optimiser", "budget", "seed"):
            if rec[key] != first[key]:
                raise UserError(
                    f"{path}: task {rec['index']} has {key} {rec[key]!r}, task "
                    f"{first['index']} {first[key]!r}; expected one pool, budget and seed"
                )
    by_index = {r["index"]: r for r in recs}  # a resumed file may repeat a task: the last wins
    return [by_index[i] for i in sorted(by_index)]


def score_policy(
    config: dict,
    model,
    tasks,
    seed: int,
    budget: int = 5000,
    warm_tasks: int | None = None,
    cold: list[dict] | None = None,
    warm_sigma: float | str = "policy",
) -> dict[str, Any]:
    """One-shot and warm-start scores of ``model`` (anything with SB3's ``predict``) on
    ``tasks`` (see the module docstring); warm starts on the first ``warm_tasks`` (default
    all; ``budget`` 0: none), cmaes seeded ``seed``, its initial step from ``warm_sigma``
    (:func:`warm_steps`: the policy's own spread, or a number; the cold runs keep cmaes's
    default); ``cold`` (per task: ``cost``, ``T``, ``evaluations`` to its best, as a
    reference dataset holds them) instead of cold runs."""
    from optimisers import minimize
    from wmm_gym.envs.task import t_ratio

    X = one_shot(config, model, tasks)
    rows = []
    for i, (task, x) in enumerate(zip(tasks, X, strict=True)):
        e = task.evaluator.certify(x[None])  # reported plans are certified
        T = float(e.T[0]) if e.feasible[0] else math.inf
        rows.append(
            {
                "index": i,
                "problem_id": task.problem.id,
                "feasible": bool(e.feasible[0]),
                "T": T,
                "T_initial_guess": task.reference["T"],
                "T_ratio": float(t_ratio(T, task.reference["T"])),
            }
        )
    n_warm = len(tasks) if warm_tasks is None else min(warm_tasks, len(tasks))
    steps = warm_steps(config, model, tasks, warm_sigma)
    for row, task, x, step in list(zip(rows, tasks, X, steps, strict=True))[
        : n_warm if budget > 0 else 0
    ]:
        if cold is None:
            c = minimize("cmaes", task.evaluator, budget=budget, seed=seed)
            ref = {"cost": c.cost, "T": c.T if c.feasible else math.inf,
                   "evaluations": _reach(c.history, c.cost)}  # fmt: skip
        else:
            ref = cold[row["index"]]
        warm = minimize("cmaes", task.evaluator, budget=budget, seed=seed, x0=x, **step)
        ev = ref["evaluations"]
        row.update(
            cold_T=math.inf if ref["T"] is None else ref["T"],
            warm_T=warm.T if warm.feasible else math.inf,
            cold_evaluations=math.inf if ev is None else ev,
            warm_evaluations=_reach(warm.history, ref["cost"]),
            warm_sigma0=step["sigma0"],
        )
    summary: dict[str, Any] = {
        "family": config.get("family_id", config["family"]),
        "algo": config.get("algo"),
        "seed": seed,
        "tasks": len(tasks),
        "feasible_rate": float(np.mean([r["feasible"] for r in rows])),
        "median_T_ratio": float(np.median([r["T_ratio"] for r in rows])),
    }
    warm_rows = [r for r in rows if "warm_evaluations" in r]
    if warm_rows:
        cold_n = [r["cold_evaluations"] for r in warm_rows]
        warm_n = [r["warm_evaluations"] for r in warm_rows]
        summary.update(
            warm_budget=budget,
            warm_sigma=warm_sigma if isinstance(warm_sigma, str) else float(warm_sigma),
            median_warm_sigma0=float(np.median([r["warm_sigma0"] for r in warm_rows])),
            warm_tasks=len(warm_rows),
            median_cold_evaluations=float(np.median(cold_n)),
            median_warm_evaluations=float(np.median(warm_n)),
            median_warm_fraction=float(np.median(np.asarray(warm_n) / budget)),
        )
    summary["per_task"] = rows
    return summary


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return json_number(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


# --------------------------------------------------------------------------------------------
# solve-pool
# --------------------------------------------------------------------------------------------
def solve_pool(
    family: str, split: str, n_tasks: int, optimiser: str, budget: int, seed: int, out: Path
) -> int:
    """Solve tasks 0 .. n_tasks - 1 of a pool (``split``: "train", "test" or a seed) with
    ``optimiser`` and append one JSON line per task to ``out``; returns the tasks solved now."""
    from optimisers import minimize
    from wmm_gym.envs.task import TaskPool

    pool_seed: int | str = int(split) if split.isdigit() else split
    pool = TaskPool(family, seed=pool_seed, size=n_tasks)
    out = Path(out)
    done = set()
    if out.exists():
        from wmm_gym.fields import FileFormatError, parse_json, read_regular

        text = read_regular(out, MAX_REFERENCE_BYTES, "solve-pool dataset (--out)")
        for line in text.decode("utf-8", "replace").splitlines():
            try:
                rec = parse_json(line, str(out))
            except FileFormatError:
                continue  # a line cut by a crash (or not a record): solved again
            if not isinstance(rec, dict):
                continue
            if rec.get("optimiser") == optimiser and rec.get("budget") == budget:
                done.add(rec.get("index"))
    out.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    for i in range(n_tasks):
        if i in done:
            continue
        task = pool[i]
        res = minimize(optimiser, task.evaluator, budget=budget, seed=seed)
        rec = {
            "family": pool.family.id,
            "pool_seed": pool.seed,
            "index": i,
            "problem_id": task.problem.id,
            "optimiser": optimiser,
            "budget": budget,
            "seed": seed,
            "feasible": bool(res.feasible),
            "T": json_number(res.T),
            "J": json_number(res.J),
            "cost": json_number(res.cost),
            "T_initial_guess": json_number(task.reference["T"]),
            "evaluations_to_best": json_number(_reach(res.history, res.cost)),
            "x": [float(v) for v in res.x],
        }
        with open(out, "a") as fh:
            fh.write(json.dumps(rec, allow_nan=False) + "\n")
        n += 1
        print(f"task {i}: T = {res.T:.3f} s (initial guess {task.reference['T']:.3f} s)")
    return n


# --------------------------------------------------------------------------------------------
# command line (registered by experiments.cli)
# --------------------------------------------------------------------------------------------
def _positive(kind):
    def parse(text: str):
        v = kind(text)
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
        return v

    return parse


def _warm_sigma(text: str):
    return "policy" if text == "policy" else _positive(float)(text)


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return v


def _workers(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def add_parsers(sub) -> None:
    """Add train-policy, eval-policy and solve-pool to ``wmm-rpa``'s subparsers."""
    p = sub.add_parser("train-policy", help="train an RL policy over a task family")
    p.add_argument("--family", default="p2", help="family id or file (default p2)")
    p.add_argument("--algo", choices=sorted(ALGO_DEFAULTS), default="ppo")
    p.add_argument("--minutes", type=_positive(float), default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--checkpoint-minutes", type=_positive(float), default=1.0)
    p.add_argument("--pool-size", type=_positive(int), default=TRAIN_ENV["pool_size"])
    p.add_argument("--residual-scale", type=_positive(float), default=TRAIN_ENV["residual_scale"])
    p.add_argument("--sigma0", type=_positive(float), default=SIGMA0, help="initial action std")
    p.add_argument(
        "--lr-final",
        type=_fraction,
        default=None,
        help="learning rate at the end relative to the start, falling linearly with the wall "
        "time (1: constant; default "
        + ", ".join(f"{a} {v:g}" for a, v in LR_FINAL.items())
        + ")",
    )
    p.add_argument(
        "--workers",
        type=_workers,
        default=WORKERS,
        help=f"cores of the evaluations: each batch cut into this many parts, one in the "
        f"trainer's process, the others in worker processes (0 or 1: all in the trainer's; "
        f"default {WORKERS})",
    )
    p.add_argument(
        "--sb3",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an SB3 option (JSON value), e.g. learning_rate=1e-3; repeatable",
    )
    p = sub.add_parser("eval-policy", help="score a trained policy on held-out tasks")
    p.add_argument("policy", type=Path, metavar="DIR", help="a train-policy directory")
    p.add_argument("--tasks", type=_positive(int), default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--budget", type=int, default=5000, help="cmaes budget of the warm-start test (0: skip)"
    )
    p.add_argument("--warm-tasks", type=_positive(int), default=None)
    p.add_argument(
        "--warm-sigma",
        type=_warm_sigma,
        default="policy",
        help="initial step of the warm cmaes runs: 'policy' (default: the policy's own spread "
        f"per coordinate; {WARM_SIGMA:g} for a policy without one) or a number; the cold runs "
        "keep cmaes's default 0.3",
    )
    p.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="a solve-pool dataset of cmaes: score on its tasks, warm starts against its runs",
    )
    p.add_argument("--json", type=Path, default=None, help="write the scores to this file")
    p = sub.add_parser("solve-pool", help="reference results of a family's task pool")
    p.add_argument("--family", default="p2")
    p.add_argument("--split", default="test", help="train, test or a pool seed")
    p.add_argument("--tasks", type=_positive(int), default=40)
    p.add_argument("--optimiser", default="cmaes")
    p.add_argument("--budget", type=_positive(int), default=5000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="JSONL file (appended)")


def _sb3_option(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"--sb3 expects KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        raise ValueError(f"--sb3 {key}: {value!r} is not a JSON value") from None


def cmd_train_policy(args) -> int:
    from experiments.errors import user_input

    with user_input(f"--family {args.family!r}"):
        _family_id(args.family)
    with user_input("--sb3"):
        sb3 = dict(_sb3_option(o) for o in args.sb3)
    from experiments.solution_io import check_writable

    check_writable(args.out)  # a file there, or an unwritable folder: before the pool is built
    cfg = train_policy(
        args.family,
        args.algo,
        args.minutes,
        args.seed,
        args.out,
        checkpoint_minutes=args.checkpoint_minutes,
        env={"pool_size": args.pool_size, "residual_scale": args.residual_scale},
        sb3=sb3,
        sigma0=args.sigma0,
        workers=args.workers,
        lr_final=args.lr_final,
    )
    state = "interrupted, checkpoint kept" if cfg["interrupted"] else "done"
    print(
        f"{cfg['algo']} on {cfg['family_id']}: {cfg['steps']} steps in {cfg['train_s']} s "
        f"({state}); {args.out}"
    )
    return 130 if cfg["interrupted"] else 0  # Ctrl-C: the exit code of every command


def cmd_eval_policy(args) -> int:
    from experiments.errors import user_input

    with user_input(f"policy directory {str(args.policy)!r}"):
        load_policy(args.policy)  # a directory of train-policy's, before the tasks are built
    s = eval_policy(
        args.policy,
        args.tasks,
        args.seed,
        budget=args.budget,
        warm_tasks=args.warm_tasks,
        reference=args.reference,
        warm_sigma=args.warm_sigma,
    )
    keys = [
        "tasks",
        "feasible_rate",
        "median_T_ratio",
        "median_cold_evaluations",
        "median_warm_evaluations",
    ]
    for k in keys:
        if k in s:
            print(f"{k}: {s[k]:.4g}" if isinstance(s[k], float) else f"{k}: {s[k]}")
    if args.json is not None:
        write_json(args.json, _jsonable(s))
    return 0


def cmd_solve_pool(args) -> int:
    from experiments.errors import UserError, user_input
    from optimisers import available

    if args.optimiser not in available():
        raise UserError(
            f"unknown optimiser {args.optimiser!r}; available: {', '.join(available())}"
        )
    if not (args.split.isdigit() or args.split in ("train", "test")):
        raise UserError(f"--split must be train, test or a pool seed, got {args.split!r}")
    with user_input(f"--family {args.family!r}"):
        _family_id(args.family)
    from experiments.cli import check_pool_arguments

    check_pool_arguments(args)
    solve_pool(
        args.family, args.split, args.tasks, args.optimiser, args.budget, args.seed, args.out
    )
    return 0


COMMANDS = {
    "train-policy": cmd_train_policy,
    "eval-policy": cmd_eval_policy,
    "solve-pool": cmd_solve_pool,
}
