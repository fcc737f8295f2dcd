"""A policy directory of ``train-policy``, written and read without running code from it.

A directory holds ``config.json`` (how the policy was trained, the environment it acts in and,
under ``policy``, its architecture as plain values) and ``policy.pt`` (the final weights) or
``checkpoint.pt`` (the last checkpoint): torch files of tensors only, read with
``weights_only=True``. Reading one therefore runs nothing of the file's: the architecture is
checked (:func:`optimisers.rl_options.architecture`) and built by the project's code, then the
tensors are loaded into it.

A stable-baselines3 archive (``model.zip``, ``checkpoint.zip``, which earlier versions wrote)
is different: its ``data`` member holds pickled Python objects, and unpickling them can run any
code its author chose. Such an archive is read only when the caller says it trusts its source
(``trust=True``, ``eval-policy --trust``), and even then only after its members' sizes are
checked, so a small archive cannot inflate to gigabytes.

Every file is read as untrusted input: regular files only (a FIFO would block), sizes bounded
before reading (:data:`MAX_CONFIG_BYTES`, :data:`MAX_WEIGHTS_BYTES`), and a malformed file is
a :class:`~experiments.errors.UserError` naming the file, field and what was expected.
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import Any

CONFIG = "config.json"
WEIGHTS = ("policy.pt", "checkpoint.pt")
"""The weight files of a policy directory, in the order eval-policy prefers them."""
ARCHIVES = ("model.zip", "checkpoint.zip")
"""stable-baselines3 archives (pickled data): read only with ``trust=True``."""
MAX_CONFIG_BYTES = 1 << 20
MAX_WEIGHTS_BYTES = 256 << 20
"""Largest weight file, and largest total uncompressed size of an archive's members."""
MAX_STRING = 4096

_ENV_CHECKS = {
    "action_mode": lambda v: v in ("absolute", "residual"),
    "residual_scale": lambda v: _is_number(v) and 0 < v <= 2,
    "reward": lambda v: v in ("cost", "shaped"),
    "pool_size": lambda v: _is_int(v) and v >= 1,
    "task_group": lambda v: _is_int(v) and v >= 1,
}
_ENV_EXPECTED = {
    "action_mode": "'absolute' or 'residual'",
    "residual_scale": "a number in (0, 2]",
    "reward": "'cost' or 'shaped'",
    "pool_size": "an integer >= 1",
    "task_group": "an integer >= 1",
}


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _error(message: str):
    from experiments.errors import UserError, one_line

    return UserError(one_line(message))


def read_config(directory: Path) -> dict[str, Any]:
    """``directory/config.json`` of a policy, checked: ``family`` (a string), ``algo`` ("ppo"
    or "sac"), ``env`` (the environment keywords the policy acts with: ``action_mode``,
    ``residual_scale``, ...) and, when present, ``policy`` (the architecture). Other fields
    are the training's record, kept as read."""
    from optimisers.rl_options import OptionError, architecture

    path = Path(directory) / CONFIG
    if not Path(directory).is_dir():
        raise _error(f"policy directory {str(directory)!r}: not a directory")
    if not path.exists():
        raise _error(f"{directory} is not a train-policy directory (no {CONFIG})")
    from wmm_gym.fields import FileFormatError, parse_json, read_regular

    try:  # the bounded reading of every input: a regular file, strict JSON, bounded nesting
        data = parse_json(read_regular(path, MAX_CONFIG_BYTES, "policy config"), str(path))
    except (OSError, FileFormatError) as exc:
        why = str(exc).removeprefix(f"{path}: ")
        raise _error(f"{path}: not a valid JSON policy config: {why}") from None
    if not isinstance(data, dict):
        raise _error(f"{path}: expected a JSON object (a train-policy config)")

    def need(field: str, ok: Any, expected: str) -> None:
        if field not in data or not ok(data[field]):
            shown = repr(data.get(field, "missing"))[:200]
            raise _error(f"{path}: field {field!r} is {shown}; expected {expected}")

    need("family", lambda v: isinstance(v, str) and 0 < len(v) <= MAX_STRING,
         "a family id or file")  # fmt: skip
    need("algo", lambda v: v in ("ppo", "sac"), "'ppo' or 'sac'")
    need("env", lambda v: isinstance(v, dict), "an object of environment keywords")
    for key, value in data["env"].items():
        if key not in _ENV_CHECKS:
            raise _error(f"{path}: field 'env.{key}' is not an environment keyword of a policy; "
                         f"expected some of {sorted(_ENV_CHECKS)}")  # fmt: skip
        if not _ENV_CHECKS[key](value):
            raise _error(f"{path}: field 'env.{key}' is {repr(value)[:200]}; expected "
                         f"{_ENV_EXPECTED[key]}")  # fmt: skip
    if "policy" in data:
        try:
            data["policy"] = architecture(data["policy"], f"{path}: field 'policy'")
        except OptionError as exc:
            raise _error(str(exc)) from None
        if data["policy"]["algo"] != data["algo"]:
            raise _error(f"{path}: field 'policy.algo' is {data['policy']['algo']!r} but "
                         f"'algo' is {data['algo']!r}; expected the same")  # fmt: skip
    return data


def check_archive(path: Path, limit: int | None = None, what: str = "policy archive") -> None:
    """Refuse ``path`` unless it is a regular file (:func:`wmm_gym.fields.open_regular`: a
    FIFO would block its reader) and a zip archive of at most ``limit`` bytes (default
    :data:`MAX_WEIGHTS_BYTES`) whose members inflate to at most ``limit`` bytes in total (read
    from its directory, before any member is decompressed)."""
    from wmm_gym.fields import FileFormatError, open_regular

    limit = MAX_WEIGHTS_BYTES if limit is None else limit
    try:
        fh = open_regular(path, what)
    except (FileFormatError, FileNotFoundError) as exc:
        raise _error(f"{what} {str(path)!r}: {exc}") from None
    with fh:
        size = os.fstat(fh.fileno()).st_size
        if size > limit:
            raise _error(f"{what} {str(path)!r}: {size} bytes; expected at most {limit}")
        try:
            with zipfile.ZipFile(fh) as zf:
                total = sum(info.file_size for info in zf.infolist())
        except (zipfile.BadZipFile, OSError, ValueError) as exc:
            raise _error(f"{path}: not a readable zip archive ({exc})") from None
    if total > limit:
        raise _error(f"{path}: its members inflate to {total} bytes; expected at most {limit} "
                     "(refused before decompressing)")  # fmt: skip


def _found(directory: Path, names: tuple[str, ...]) -> Path | None:
    return next((directory / n for n in names if (directory / n).exists()), None)


def load_policy(directory: Path | str, trust: bool = False) -> tuple[dict[str, Any], Any]:
    """``(config, model)`` of a train-policy directory; ``model`` has SB3's ``predict`` and
    ``policy``. The weights (``policy.pt``, else ``checkpoint.pt``) are loaded as tensors into
    the architecture of ``config.json``. Without them, a stable-baselines3 archive
    (``model.zip``, else ``checkpoint.zip``) is loaded only with ``trust=True``: it unpickles
    Python objects, which can run code (the module docstring). ``UserError`` otherwise."""
    directory = Path(directory)
    config = read_config(directory)
    weights = _found(directory, WEIGHTS)
    if weights is not None:
        if "policy" not in config:
            raise _error(f"{directory / CONFIG}: no field 'policy' (the architecture of "
                         f"{weights.name}); expected the config train-policy writes")  # fmt: skip
        check_archive(weights, what="policy weights")  # torch's format is a zip
        from optimisers import rl

        policy = rl.build_policy(config["policy"])
        try:
            rl.load_weights(policy, weights)
        except ValueError as exc:
            raise _error(str(exc)) from None
        return config, SavedPolicy(policy)
    archive = _found(directory, ARCHIVES)
    if archive is None:
        raise _error(f"{directory} has no policy weights ({' or '.join(WEIGHTS)})")
    if not trust:
        raise _error(
            f"{archive} is a stable-baselines3 archive: loading it unpickles Python objects, "
            "which can run any code its author put there; if you trust where it comes from, "
            "pass --trust (eval-policy) or trust=True (load_policy)"
        )
    check_archive(archive)
    from optimisers.rl import PPO, SAC

    cls = {"ppo": PPO, "sac": SAC}[config["algo"]]
    try:
        return config, cls.load(archive, device="cpu")
    except (ValueError, KeyError, OSError, zipfile.BadZipFile, RuntimeError) as exc:
        raise _error(f"{archive}: cannot be loaded as a {config['algo']} model ({exc})") from None


class SavedPolicy:
    """A policy rebuilt from its weights, with what eval-policy uses of an SB3 model:
    ``predict(obs, deterministic=...)`` and ``policy``."""

    def __init__(self, policy: Any):
        self.policy = policy

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[Any, None]:
        actions, _ = self.policy.predict(observation, deterministic=deterministic)
        return actions, None
