"""Reinforcement learning methods ``ppo`` and ``sac``: stable-baselines3 policies as optimisers.

The RPA task is a contextual bandit (``wmm_gym.envs.env``): an episode is one candidate, the
reward is minus its cost. An RL method here trains an SB3 policy whose actions are the
candidates and returns, like every other method, the best candidate it evaluated.

Two ways in:

- ``optimisers.minimize("ppo" | "sac", problem, budget=..., seed=..., x0=...)``: the same
  ask/tell contract, budget accounting and :class:`~optimisers.base.Result` as the other
  methods (:class:`PPOMethod`, :class:`SACMethod`). SB3's own ``learn()`` runs unchanged in a
  worker thread on :class:`SB3VecEnv` over a vector environment of ``n_envs`` one-step
  episodes whose ``step`` hands the batch of actions to ``ask`` and waits for ``tell``'s costs:
  each vector step is one evaluator call of ``n_envs`` evaluations, counted by ``minimize``.
  The hand-over is strictly sequential (one side runs at a time) and each side's global random
  states (torch, numpy, random) are saved and restored at every switch, so runs are
  reproducible from their seed even when interleaved. The task is fixed, so the observation
  is constant (a zero of shape (1,)): the policy learns a distribution over candidates.
- :func:`make_model` on ``SB3VecEnv(gym.make_vec("RPA-WMM-v0", num_envs=N, randomize=True))``:
  a policy learning across tasks from the observation (``model.learn(...)``), SB3 stepping
  :class:`wmm_gym.envs.vector_env.WMMVectorEnv` directly (one evaluator call per step).

``x0``: the policy starts centred on it: PPO's Gaussian mean is the bias of its action layer,
set to x0 (the layer's weights start at SB3's 0.01-gain orthogonal values), with standard
deviation ``sigma0``; SAC's pre-squash mean bias is ``atanh(x0)`` (clipped to |x0| <= 0.999),
its weights scaled by 0.01, and its log standard deviation bias ``log(sigma0)``. SAC explores
from its policy from the start (``learning_starts = 0``), not uniformly. The action is the
candidate itself (no residual), so the policy's mean is directly a candidate.

Reward given to SB3 (option ``reward``): ``"log"`` (default) ``-log(1 + cost)``, which keeps
the jump of 1000 between infeasible and feasible costs from swamping the value targets, or
``"cost"``: ``-cost``, the environment's reward. The result's costs are always the evaluator's.

Seeds: ``seed`` seeds SB3 (``random``, numpy, torch), the policy runs on the CPU with
``torch.use_deterministic_algorithms(True)`` and one torch thread during training (these
networks are small: on two busy cores, two threads made SAC 15 times slower). With
:func:`make_model`, call ``torch.set_num_threads(1)`` yourself.

Saving without pickles: :func:`architecture` (plain values: algorithm, sizes, ``policy_kwargs``
with activations by name) and :func:`weights_bytes` (a torch file of tensors) are all a
policy needs; :func:`build_policy` and :func:`load_weights` (``weights_only=True``) rebuild it
without unpickling anything (SB3's own ``model.zip`` pickles objects, so loading one can run
code). User options are checked by :mod:`optimisers.rl_options` before anything is built.

Requires the ``rl`` extra: ``pip install -e ".[rl]"`` (torch's CPU build first, from
:data:`TORCH_CPU_INDEX`).
"""

from __future__ import annotations

import math
import pickle
import random
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from optimisers import rl_options
from optimisers.base import Optimiser
from optimisers.bridge import Bridge
from optimisers.registry import register

RL_INSTALL = 'pip install -e ".[rl]"'
#: where pip finds torch's CPU build (PyPI's default torch is the multi-GB CUDA one)
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
RL_INSTALL_HINT = f"pip install torch --index-url {TORCH_CPU_INDEX} && {RL_INSTALL}"

try:
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        f"optimisers.rl (methods 'ppo', 'sac') needs stable-baselines3 and torch: {exc}; "
        f"install them with: {RL_INSTALL_HINT}"
    ) from exc

REWARDS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "log": lambda cost: -np.log1p(np.maximum(cost, 0.0)),
    "cost": lambda cost: -cost,
}
"""Reward transforms: cost (B,) -> reward (B,) given to SB3."""


# --------------------------------------------------------------------------------------------
# SB3's VecEnv over a Gymnasium vector environment
# --------------------------------------------------------------------------------------------
def _flat_dim(space: spaces.Space[Any]) -> int:
    """Number of components of a Box space (the product of its shape)."""
    if space.shape is None:
        raise ValueError(f"expected a Box space with a shape, got {space!r}")
    return int(np.prod(space.shape))


def _item(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def _unbatch(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Row i of a Gymnasium vector info dict (``_key`` masks dropped, masked-out keys left out)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        out[key] = _unbatch(value, i) if isinstance(value, dict) else _item(value[i])
    return out


class SB3VecEnv(VecEnv):
    """stable-baselines3's ``VecEnv`` over a Gymnasium ``VectorEnv`` in ``SAME_STEP`` mode.

    Parameters
    ----------
    env : a Gymnasium vector environment whose ``metadata["autoreset_mode"]`` is
        ``AutoresetMode.SAME_STEP`` (e.g. :class:`wmm_gym.envs.vector_env.WMMVectorEnv`).
    reward : None (the environment's reward) or a function of the costs ``-reward`` (N,)
        returning the rewards given to SB3, e.g. ``REWARDS["log"]``.
    monitor : True (default) records episode statistics as SB3's ``VecMonitor`` does: each
        finished episode's info gets ``episode = {"r": reward, "l": 1, "t": seconds since the
        adapter was made}``, so SB3 logs ``rollout/ep_rew_mean``, and ``is_success`` (the
        candidate is feasible) feeds ``rollout/success_rate``.

    ``step_wait`` returns SB3's ``(obs, rewards, dones, infos)``: the observations of the next
    episodes, ``dones = terminated | truncated`` and per-env infos: the finished episode's
    ``final_info`` row plus ``terminal_observation`` and ``TimeLimit.truncated``. Attributes
    and methods (``get_attr``, ``env_method``) are those of the vector environment, shared by
    all its copies.
    """

    def __init__(
        self,
        env: VectorEnv,
        reward: Callable[[np.ndarray], np.ndarray] | None = None,
        monitor: bool = True,
    ):
        mode = env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnv needs a vector environment with metadata['autoreset_mode'] = "
                f"AutoresetMode.SAME_STEP, got {mode!r}"
            )
        self.env = env
        self.reward = reward
        self.monitor = bool(monitor)
        self._t0 = time.monotonic()
        self._actions: np.ndarray | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        # VectorEnv.reset is annotated with one int seed, but the vector environments
        # (SyncVectorEnv, AsyncVectorEnv, WMMVectorEnv) take one seed per copy
        obs, info = cast(Any, self.env).reset(seed=seeds)
        self.reset_infos = [_unbatch(info, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return np.asarray(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        dones = np.logical_or(terminated, truncated)
        final_info = info.get("final_info", {})
        final_obs = info.get("final_obs")
        infos = []
        for i in range(self.num_envs):
            row = _unbatch(final_info, i) if dones[i] else {}
            if dones[i]:
                if final_obs is None:
                    raise ValueError("the vector environment ended an episode without "
                                     "info['final_obs']")  # fmt: skip
                row["terminal_observation"] = final_obs[i]
                row["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos.append(row)
        reward = np.asarray(reward, dtype=float)
        if self.reward is not None:
            reward = self.reward(-reward)
        if self.monitor:  # one-step episodes: the episode's return is the step's reward
            t = round(time.monotonic() - self._t0, 6)
            for i in map(int, np.flatnonzero(dones)):
                infos[i]["episode"] = {"r": float(reward[i]), "l": 1, "t": t}
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:  # fmt: skip
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]],
                       indices: VecEnvIndices = None) -> list[bool]:  # fmt: skip
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[Any]:
        frames = self.env.render()
        return list(frames) if frames is not None else [None] * self.num_envs


# --------------------------------------------------------------------------------------------
# Policies centred on x0
# --------------------------------------------------------------------------------------------
def _check_x0(x0: Any, dim: int) -> np.ndarray:
    x = np.zeros(dim) if x0 is None else np.asarray(x0, dtype=float)
    if x.shape != (dim,) or not np.all(np.isfinite(x)) or np.abs(x).max(initial=0) > 1:
        raise ValueError(f"x0 must be a finite (d,) = ({dim},) array in [-1, 1], got {x!r}")
    return x


def _torch_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` of plain values (:func:`optimisers.rl_options.policy_kwargs`) as SB3
    takes them: the activation's name replaced by its torch.nn class."""
    classes = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU,
               "leaky_relu": torch.nn.LeakyReLU, "silu": torch.nn.SiLU}  # fmt: skip
    out = dict(policy_kwargs)
    if "activation_fn" in out:
        out["activation_fn"] = classes[out["activation_fn"]]
    return out


def make_model(
    method: str,
    env: VecEnv,
    *,
    seed: int | None = None,
    x0: Any = None,
    sigma0: float = 0.05,
    net_arch: tuple[int, ...] = (64, 64),
    policy_kwargs: dict[str, Any] | None = None,
    **sb3_options: Any,
) -> BaseAlgorithm:
    """An SB3 ``PPO`` or ``SAC`` model on ``env`` (an SB3 ``VecEnv`` of Box spaces), with the
    policy centred on ``x0`` (d,) (default 0) and spread ``sigma0`` (see the module docstring).

    ``sb3_options`` go to the SB3 constructor (``learning_rate``, ``n_steps``, ...);
    ``policy_kwargs``: plain values checked by :func:`optimisers.rl_options.policy_kwargs`
    (its ``net_arch`` replaces ``net_arch``). Runs on the CPU; ``seed`` seeds SB3. The
    model's :func:`architecture` rebuilds its policy without it (:func:`build_policy`).
    """
    if method not in ("ppo", "sac"):
        raise ValueError(f"method must be 'ppo' or 'sac', got {method!r}")
    if not (isinstance(sigma0, (int, float)) and 0 < sigma0 <= 2):
        raise ValueError(f"sigma0 must be a number in (0, 2], got {sigma0!r}")
    dim = _flat_dim(env.action_space)
    x0 = _check_x0(x0, dim)
    kw = {"net_arch": [int(n) for n in net_arch],
          **rl_options.policy_kwargs(method, dict(policy_kwargs or {}))}  # fmt: skip
    # the policies' layers are torch modules reached by attribute: Any to mypy
    model: BaseAlgorithm
    policy: Any
    if method == "ppo":
        kw["log_std_init"] = math.log(sigma0)
        model = PPO("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs=_torch_kwargs(kw),
                    **sb3_options)  # fmt: skip
        policy = model.policy
        with torch.no_grad():
            policy.action_net.bias.copy_(torch.as_tensor(x0, dtype=torch.float32))
    else:
        sb3_options.setdefault("learning_starts", 0)
        model = SAC("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs=_torch_kwargs(kw),
                    **sb3_options)  # fmt: skip
        policy = model.policy
        actor = policy.actor
        with torch.no_grad():
            actor.mu.weight.mul_(0.01)
            actor.mu.bias.copy_(
                torch.as_tensor(np.arctanh(np.clip(x0, -0.999, 0.999)), dtype=torch.float32)
            )
            actor.log_std.weight.mul_(0.01)
            actor.log_std.bias.fill_(math.log(sigma0))
    vars(model)["_wmm_policy_kwargs"] = kw  # the plain values, for architecture()
    # SB3's default logger makes an empty SB3-<date> folder in the temp directory at every
    # learn(); the values it records are reported by our own callbacks, so log nowhere
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


# --------------------------------------------------------------------------------------------
# Policies saved as tensors: weights without pickles
# --------------------------------------------------------------------------------------------
def architecture(model: BaseAlgorithm) -> dict[str, Any]:
    """What rebuilds ``model``'s policy (a model of :func:`make_model`), as plain values: the
    ``policy`` block of a policy's ``config.json`` (:func:`optimisers.rl_options.architecture`)."""
    return {
        "algo": "ppo" if isinstance(model, PPO) else "sac",
        "observation_dim": _flat_dim(model.observation_space),
        "action_dim": _flat_dim(model.action_space),
        "policy_kwargs": dict(_policy_kwargs(model)),
    }


def _policy_kwargs(model: Any) -> dict[str, Any]:
    """The plain ``policy_kwargs`` :func:`make_model` kept on ``model``."""
    kw = getattr(model, "_wmm_policy_kwargs", None)
    if not isinstance(kw, dict):
        raise ValueError("the model was not made by optimisers.rl.make_model")
    return kw


def build_policy(arch: dict[str, Any]) -> Any:
    """A fresh SB3 policy (``ActorCriticPolicy`` or ``SACPolicy``, on the CPU, in eval mode) of
    a checked architecture; its weights are then loaded by :func:`load_weights`."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    obs = spaces.Box(-1.0, 1.0, (arch["observation_dim"],), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, (arch["action_dim"],), dtype=np.float32)
    cls = ActorCriticPolicy if arch["algo"] == "ppo" else SACPolicy
    policy = cls(obs, act, lambda _: 0.0, **_torch_kwargs(arch["policy_kwargs"]))
    return policy.to("cpu").eval()


def weights_bytes(model: BaseAlgorithm) -> bytes:
    """``model``'s policy weights as a torch file of tensors only (read back by
    :func:`load_weights` with ``weights_only=True``)."""
    import io

    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().clone() for k, v in model.policy.state_dict().items()}, buf)
    return buf.getvalue()


def load_weights(policy: Any, path: Any) -> None:
    """Load the tensors of ``path`` into ``policy`` (:func:`build_policy`): ``torch.load`` with
    ``weights_only=True`` (no pickled objects, so no code runs); ``ValueError`` when the file
    is not such a file or its tensors do not fit the architecture."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:  # weights_only met something else than tensors
        raise ValueError(f"{path}: holds more than tensors, refused ({exc})") from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a file of policy weights ({exc})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: expected a mapping of names to tensors")
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ValueError(
            f"{path}: its tensors do not fit the architecture of config.json ({exc})"
        ) from None


# --------------------------------------------------------------------------------------------
# ask/tell over SB3's learn(): a worker thread and a hand-over
# --------------------------------------------------------------------------------------------
def _rng_state() -> tuple[Any, ...]:
    # SB3 draws from the legacy global numpy state, so that is the state to save
    return torch.get_rng_state(), np.random.get_state(), random.getstate()  # noqa: NPY002


def _set_rng_state(state: tuple[Any, ...]) -> None:
    torch.set_rng_state(state[0])
    np.random.set_state(state[1])  # noqa: NPY002
    random.setstate(state[2])


class _AskTellVectorEnv(VectorEnv):
    """Vector environment of one-step episodes whose costs come through a
    :class:`~optimisers.bridge.Bridge`.

    Observation: a constant zero (1,) (the task is fixed); action: Box(-1, 1, (d,)).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, dim: int, bridge: Bridge):
        self.num_envs = num_envs
        self.render_mode = None
        self.bridge = bridge
        self.single_observation_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs = np.zeros((num_envs, 1), dtype=np.float32)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        return self._obs.copy(), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        X = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        cost = self.bridge.exchange(X)
        final_obs = np.empty(self.num_envs, dtype=object)
        for i in range(self.num_envs):
            final_obs[i] = self._obs[i].copy()
        done = np.ones(self.num_envs, dtype=bool)
        info = {"final_obs": final_obs, "_final_obs": done, "final_info": {}, "_final_info": done}
        return self._obs.copy(), -cost, done, np.zeros(self.num_envs, dtype=bool), info


@dataclass(frozen=True)
class _TrainSpec:
    """Everything the worker needs (no reference to the optimiser, so it can be collected)."""

    method: str
    dim: int
    n_envs: int
    total: int
    seed: int | None
    x0: np.ndarray
    reward: str
    model_options: dict[str, Any]

    def __call__(self, bridge: Bridge) -> None:
        deterministic = torch.are_deterministic_algorithms_enabled()
        threads = torch.get_num_threads()
        torch.use_deterministic_algorithms(True)
        torch.set_num_threads(1)  # small networks: extra threads only contend (15x slower on 2)
        try:
            env = SB3VecEnv(
                _AskTellVectorEnv(self.n_envs, self.dim, bridge), reward=REWARDS[self.reward]
            )
            model = make_model(self.method, env, seed=self.seed, x0=self.x0, **self.model_options)
            model.learn(total_timesteps=self.total)
        finally:
            torch.use_deterministic_algorithms(deterministic)
            torch.set_num_threads(threads)


class _SB3Method(Optimiser):
    """Base of :class:`PPOMethod` and :class:`SACMethod` (ask/tell over a worker thread).

    The first ``ask`` returns ``x0`` alone (as every method's first point; its cost is not
    given to SB3); then ``ask`` serves the rows of the policy's current batch of ``n_envs``
    actions (a shorter ask serves part of it; :attr:`batch_size` is what is left of it); when
    every row is told, the costs go to SB3, which steps, maybe trains, and samples the next
    batch. When ``budget`` evaluations are told, the worker is stopped; it is also stopped when
    the optimiser is garbage-collected.
    """

    method: ClassVar[str] = ""
    sb3_keys: ClassVar[tuple[str, ...]] = ()

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        self._n_envs = self._int_option("n_envs")
        self._float_option("sigma0", 0.0, 2.0, open_low=True)
        self._choice_option("reward", tuple(REWARDS))
        arch = self.options["net_arch"]
        if not (
            isinstance(arch, (tuple, list))
            and all(isinstance(n, (int, np.integer)) and n >= 1 for n in arch)
        ):
            raise ValueError(
                f"option 'net_arch' of optimiser {self.name!r} must be a sequence of layer "
                f"widths >= 1, got {arch!r}"
            )
        self._bridge: Bridge | None = None
        self._x0_pending = True  # the first evaluation is x0 itself, not given to SB3
        self._batch: np.ndarray | None = None
        self._costs = np.zeros(self._n_envs)
        self._cursor = 0

    def _spec(self) -> _TrainSpec:
        o = self.options
        budget = self.budget - 1 if self.budget is not None else 10**9
        total = max(-(-budget // self._n_envs), 1) * self._n_envs
        sb3 = {k: o[k] for k in self.sb3_keys}
        return _TrainSpec(
            method=self.method,
            dim=self.dim,
            n_envs=self._n_envs,
            total=int(total),
            seed=self.seed,
            x0=np.array(self.x0),
            reward=o["reward"],
            model_options={"sigma0": float(o["sigma0"]), "net_arch": tuple(o["net_arch"]), **sb3},
        )

    def _batch_size(self) -> int:
        return 1 if self._x0_pending else self._n_envs - self._cursor

    def _max_ask(self) -> int | None:
        return self._batch_size()

    def _ask(self, n: int) -> np.ndarray:
        if self._x0_pending:
            return self.x0[None, :].copy()
        if self._bridge is None:
            self._bridge = Bridge("sb3-learn", _rng_state, _set_rng_state)
            weakref.finalize(self, self._bridge.stop)
            self._batch = self._bridge.start(self._spec())
        if self._batch is None:
            raise RuntimeError(f"optimiser {self.name!r}: the training thread gave no actions")
        return self._batch[self._cursor : self._cursor + n]

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        n = len(X)
        if self._x0_pending:
            self._x0_pending = False
            return
        if self._bridge is None:
            raise RuntimeError(f"optimiser {self.name!r}: tell before any ask of the policy")
        self._costs[self._cursor : self._cursor + n] = costs
        self._cursor += n
        if self.budget is not None and self.evaluations + n >= self.budget:
            self._bridge.stop()
            return
        if self._cursor == self._n_envs:
            self._cursor = 0
            self._batch = self._bridge.reply(self._costs.copy())

    def close(self) -> None:
        """Stop the training thread now (it is stopped at the budget anyway)."""
        if self._bridge is not None:
            self._bridge.stop()


class PPOMethod(_SB3Method):
    """Proximal policy optimisation (SB3 ``PPO``) of a Gaussian policy over candidates.

    Options
    -------
    n_envs : int, default 16
        Candidates per vector step (per evaluator call).
    n_steps : int, default 4
        Vector steps per rollout: the policy is updated every ``n_envs * n_steps`` evaluations.
    batch_size : int, default 32
        Minibatch size of the PPO update (at most ``n_envs * n_steps``).
    n_epochs : int, default 5
        Passes over each rollout.
    learning_rate : float, default 1e-3
    clip_range : float, default 0.2
    ent_coef : float, default 0.0
    sigma0 : float, default 0.05
        Initial standard deviation of the policy around x0.
    net_arch : tuple of int, default (64, 64)
        Hidden layers of the policy and value networks.
    reward : "log" or "cost", default "log"
        Reward given to SB3 (module docstring).
    """

    name = "ppo"
    method = "ppo"
    sb3_keys = ("n_steps", "batch_size", "n_epochs", "learning_rate", "clip_range", "ent_coef")
    defaults = {
        "n_envs": 16,
        "n_steps": 4,
        "batch_size": 32,
        "n_epochs": 5,
        "learning_rate": 1e-3,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "sigma0": 0.05,
        "net_arch": (64, 64),
        "reward": "log",
    }

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        for key in ("n_steps", "batch_size", "n_epochs"):
            self._int_option(key)
        self._float_option("learning_rate", 0.0, 1.0, open_low=True)
        self._float_option("clip_range", 0.0, 1.0, open_low=True)
        self._float_option("ent_coef", 0.0)

    def _spec(self) -> _TrainSpec:
        spec = super()._spec()
        rollout = self._n_envs * self.options["n_steps"]  # a minibatch is at most one rollout
        options = {**spec.model_options, "batch_size": min(self.options["batch_size"], rollout)}
        return _TrainSpec(**{**spec.__dict__, "model_options": options})


class SACMethod(_SB3Method):
    """Soft actor-critic (SB3 ``SAC``) with a squashed Gaussian policy over candidates.

    Options
    -------
    n_envs : int, default 8
        Candidates per vector step (per evaluator call).
    batch_size : int, default 64
        Minibatch size of the updates (sampled from every evaluation so far).
    gradient_steps : int, default 4
        Gradient steps after each vector step.
    learning_rate : float, default 1e-3
    tau : float, default 0.02
        Soft update coefficient of the target networks.
    ent_coef : float or str, default "auto_0.01"
        Entropy coefficient (SB3: ``"auto_<initial value>"`` tunes it).
    sigma0 : float, default 0.02
        Initial standard deviation (before the tanh squashing) around x0.
    net_arch : tuple of int, default (64, 64)
        Hidden layers of the actor and critics.
    reward : "log" or "cost", default "log"
        Reward given to SB3 (module docstring).
    """

    name = "sac"
    method = "sac"
    sb3_keys = ("batch_size", "gradient_steps", "learning_rate", "tau", "ent_coef")
    defaults = {
        "n_envs": 8,
        "batch_size": 64,
        "gradient_steps": 4,
        "learning_rate": 1e-3,
        "tau": 0.02,
        "ent_coef": "auto_0.01",
        "sigma0": 0.02,
        "net_arch": (64, 64),
        "reward": "log",
    }

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        for key in ("batch_size", "gradient_steps"):
            self._int_option(key)
        self._float_option("learning_rate", 0.0, 1.0, open_low=True)
        self._float_option("tau", 0.0, 1.0, open_low=True)

    def _spec(self) -> _TrainSpec:
        spec = super()._spec()
        buffer = max(spec.total, self.options["batch_size"]) + self._n_envs
        return _TrainSpec(
            **{
                **spec.__dict__,
                "model_options": {
                    **spec.model_options,
                    "buffer_size": int(buffer),
                    "train_freq": 1,
                },
            }
        )


register(PPOMethod.name, PPOMethod)
register(SACMethod.name, SACMethod)
