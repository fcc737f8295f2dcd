"""What a user may set of a stable-baselines3 policy, checked before anything is built.

SB3's constructors take any keyword and any object (``policy_kwargs`` may name a class to
instantiate), and a replay or rollout buffer is allocated in full at construction: an option
typed by a user or read from a policy's ``config.json`` must be checked first. Here every
option is a plain value (numbers, booleans, short strings, lists of layer widths), within
ranges that keep the buffers and networks within :data:`MAX_BUFFER_BYTES` and
:data:`MAX_PARAMETERS`; activations are named (:data:`ACTIVATIONS`), never given as objects.
Nothing here imports torch, so the checks work (and fail fast) without the ``rl`` extra.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

MAX_BUFFER_BYTES = 1 << 30
"""Largest replay (SAC) or rollout (PPO) buffer an option may ask for: 1 GiB."""
MAX_PARAMETERS = 50_000_000
"""Most weights of a policy's networks (200 MB of float32)."""
MAX_LAYERS = 8
MAX_WIDTH = 4096
MAX_DIMENSION = 100_000
"""Largest observation or action dimension of a saved policy."""

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu")
"""Names of ``policy_kwargs["activation_fn"]`` (torch.nn's Tanh, ReLU, ELU, LeakyReLU, SiLU)."""


class OptionError(ValueError):
    """An SB3 option or a policy architecture out of what is accepted (the message says what)."""


def _number(where: str, v: Any, lo: float, hi: float, *, integer: bool = False,
            open_low: bool = False) -> float | int:  # fmt: skip
    kind = "an integer" if integer else "a number"
    ok = not isinstance(v, bool) and isinstance(v, int if integer else (int, float))
    if ok:
        ok = math.isfinite(v) and (lo < v if open_low else lo <= v) and v <= hi
    if not ok:
        low = "(" if open_low else "["
        raise OptionError(f"{where} is {v!r}; expected {kind} in {low}{lo:g}, {hi:g}]")
    return int(v) if integer else float(v)


def _int(lo: int, hi: int) -> Callable[[str, Any], int | float]:
    return lambda where, v: _number(where, v, lo, hi, integer=True)


def _real(lo: float, hi: float, open_low: bool = False) -> Callable[[str, Any], int | float]:
    return lambda where, v: _number(where, v, lo, hi, open_low=open_low)


def _ent_coef(where: str, v: Any) -> float | str:
    if isinstance(v, str):
        if v == "auto":
            return v
        head, _, tail = v.partition("_")
        try:
            value = float(tail)
        except ValueError:
            value = math.nan
        if head == "auto" and 0 < value <= 10:
            return v
        raise OptionError(f"{where} is {v!r}; expected a number in [0, 10], 'auto' or "
                          "'auto_<initial value in (0, 10]>'")  # fmt: skip
    return _number(where, v, 0.0, 10.0)


_SHARED = {
    "learning_rate": _real(0.0, 1.0, open_low=True),
    "batch_size": _int(1, 1_000_000),
    "gamma": _real(0.0, 1.0),
}
SB3_OPTIONS: dict[str, dict[str, Any]] = {
    "ppo": {
        **_SHARED,
        "n_steps": _int(1, 100_000),
        "n_epochs": _int(1, 1000),
        "gae_lambda": _real(0.0, 1.0),
        "ent_coef": _real(0.0, 10.0),
        "vf_coef": _real(0.0, 10.0),
        "clip_range": _real(0.0, 10.0, open_low=True),
        "max_grad_norm": _real(0.0, 1e6, open_low=True),
        "target_kl": _real(0.0, 10.0, open_low=True),
        "policy_kwargs": None,  # checked by policy_kwargs()
    },
    "sac": {
        **_SHARED,
        "buffer_size": _int(1, 100_000_000),
        "learning_starts": _int(0, 1_000_000_000),
        "tau": _real(0.0, 1.0, open_low=True),
        "train_freq": _int(1, 1_000_000),
        "gradient_steps": _int(1, 1000),
        "target_update_interval": _int(1, 1_000_000),
        "ent_coef": _ent_coef,
        "policy_kwargs": None,
    },
}
"""Per algorithm, the SB3 options a user may set and each one's check."""


def _net_arch(where: str, v: Any, algo: str) -> list[int] | dict[str, list[int]]:
    def widths(w: str, layers: Any) -> list[int]:
        if not isinstance(layers, list) or len(layers) > MAX_LAYERS:
            raise OptionError(f"{w} is {layers!r}; expected a list of at most {MAX_LAYERS} "
                              f"layer widths in [1, {MAX_WIDTH}]")  # fmt: skip
        return [int(_number(f"{w}[{i}]", n, 1, MAX_WIDTH, integer=True))
                for i, n in enumerate(layers)]  # fmt: skip

    if isinstance(v, dict):
        keys = ("pi", "vf") if algo == "ppo" else ("pi", "qf")
        if set(v) != set(keys):
            raise OptionError(f"{where} has keys {sorted(v)}; expected a list of widths or "
                              f"{{{', '.join(repr(k) for k in keys)}: [widths]}}")  # fmt: skip
        return {k: widths(f"{where}[{k!r}]", v[k]) for k in keys}
    return widths(where, v)


def policy_kwargs(algo: str, value: Any, where: str = "policy_kwargs") -> dict[str, Any]:
    """The ``policy_kwargs`` a user may give, as plain values: ``net_arch`` (a list of layer
    widths, or PPO's ``{"pi": [...], "vf": [...]}`` / SAC's ``{"pi": [...], "qf": [...]}``),
    ``activation_fn`` (a name of :data:`ACTIVATIONS`), ``ortho_init`` (PPO), ``n_critics``
    (SAC); ``OptionError`` for anything else."""
    allowed = {"net_arch", "activation_fn"} | ({"ortho_init"} if algo == "ppo" else {"n_critics"})
    if not isinstance(value, dict):
        raise OptionError(f"{where} is {value!r}; expected an object with keys {sorted(allowed)}")
    out: dict[str, Any] = {}
    for key, v in value.items():
        w = f"{where}[{key!r}]"
        if key not in allowed:
            raise OptionError(f"{where}: key {key!r} is not accepted; expected some of "
                              f"{sorted(allowed)} (plain values, no objects)")  # fmt: skip
        if key == "net_arch":
            out[key] = _net_arch(w, v, algo)
        elif key == "activation_fn":
            if v not in ACTIVATIONS:
                raise OptionError(f"{w} is {v!r}; expected one of {list(ACTIVATIONS)}")
            out[key] = v
        elif key == "ortho_init":
            if not isinstance(v, bool):
                raise OptionError(f"{w} is {v!r}; expected true or false")
            out[key] = v
        else:
            out[key] = _number(w, v, 1, 10, integer=True)
    return out


def sb3_options(algo: str, options: dict[str, Any], *, observation_dim: int, action_dim: int,
                num_envs: int, where: str = "--sb3") -> dict[str, Any]:  # fmt: skip
    """``options`` checked for ``algo`` (:data:`SB3_OPTIONS`; ``OptionError`` naming the
    option, its value and what is expected), the buffers they imply within
    :data:`MAX_BUFFER_BYTES` for observations and actions of these sizes in ``num_envs``
    copies, and PPO's ``batch_size`` within a rollout."""
    if algo not in SB3_OPTIONS:
        raise OptionError(f"algorithm {algo!r}; expected one of {sorted(SB3_OPTIONS)}")
    checks = SB3_OPTIONS[algo]
    out: dict[str, Any] = {}
    for key, v in options.items():
        if key not in checks:
            raise OptionError(f"{where} {key}: not an option of {algo} accepted here; expected "
                              f"one of {sorted(checks)}")  # fmt: skip
        check = checks[key]
        out[key] = (policy_kwargs(algo, v, f"{where} {key}") if check is None
                    else check(f"{where} {key}", v))  # fmt: skip
    row = 4 * (2 * observation_dim + action_dim + 4)  # float32 obs, next obs, action, r, done
    if algo == "sac":
        rows = out.get("buffer_size", 1_000_000)
        what = "buffer_size"
    else:
        rows = out.get("n_steps", 2048) * num_envs
        what = f"n_steps x {num_envs} copies"
        if out.get("batch_size", 64) > rows:
            raise OptionError(f"{where} batch_size {out.get('batch_size')} is more than a "
                              f"rollout's {rows} steps (n_steps x copies)")  # fmt: skip
    if rows * row > MAX_BUFFER_BYTES:
        raise OptionError(
            f"{where} {what} = {rows} steps would need a {rows * row / 2**30:.1f} GiB buffer "
            f"({row} bytes a step); expected at most {MAX_BUFFER_BYTES // 2**30} GiB, i.e. "
            f"{MAX_BUFFER_BYTES // row} steps"
        )
    return out


def parameters(arch: dict[str, Any]) -> int:
    """Weights of the networks of a checked architecture (:func:`architecture`)."""
    obs, act = arch["observation_dim"], arch["action_dim"]
    net = arch["policy_kwargs"].get("net_arch", [64, 64])
    second = "vf" if arch["algo"] == "ppo" else "qf"
    pi, other = (net["pi"], net[second]) if isinstance(net, dict) else (net, net)

    def mlp(sizes: list[int]) -> int:
        return sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))

    copies = 1 if arch["algo"] == "ppo" else 2 * arch["policy_kwargs"].get("n_critics", 2)
    head = 2 * act  # mean and log std
    critic_in = obs if arch["algo"] == "ppo" else obs + act
    actor = mlp([obs, *pi]) + (pi[-1] if pi else obs) * head
    return int(actor + copies * mlp([critic_in, *other, 1]))


def architecture(data: Any, where: str) -> dict[str, Any]:
    """The ``policy`` block of a policy's ``config.json``, checked: ``algo`` ("ppo" or "sac"),
    ``observation_dim`` and ``action_dim`` (1 to :data:`MAX_DIMENSION`), ``policy_kwargs``
    (:func:`policy_kwargs`, plus PPO's ``log_std_init`` in [-20, 2]), networks of at most
    :data:`MAX_PARAMETERS` weights. ``OptionError`` naming ``where`` and the field."""
    if not isinstance(data, dict):
        raise OptionError(f"{where} is {data!r}; expected an object (the policy's architecture)")
    keys = {"algo", "observation_dim", "action_dim", "policy_kwargs"}
    if set(data) != keys:
        raise OptionError(f"{where} has keys {sorted(data)}; expected {sorted(keys)}")
    algo = data["algo"]
    if algo not in SB3_OPTIONS:
        raise OptionError(f"{where}.algo is {algo!r}; expected one of {sorted(SB3_OPTIONS)}")
    out: dict[str, Any] = {"algo": algo}
    for key in ("observation_dim", "action_dim"):
        out[key] = _number(f"{where}.{key}", data[key], 1, MAX_DIMENSION, integer=True)
    kw = dict(data["policy_kwargs"]) if isinstance(data["policy_kwargs"], dict) else None
    if kw is None:
        raise OptionError(f"{where}.policy_kwargs is {data['policy_kwargs']!r}; expected an object")
    log_std = kw.pop("log_std_init", None)
    out["policy_kwargs"] = policy_kwargs(algo, kw, f"{where}.policy_kwargs")
    if log_std is not None:
        if algo != "ppo":
            raise OptionError(f"{where}.policy_kwargs: 'log_std_init' is PPO's, not {algo}'s")
        out["policy_kwargs"]["log_std_init"] = _number(
            f"{where}.policy_kwargs['log_std_init']", log_std, -20.0, 2.0
        )
    n = parameters(out)
    if n > MAX_PARAMETERS:
        raise OptionError(f"{where}: networks of {n} weights; expected at most {MAX_PARAMETERS}")
    return out
