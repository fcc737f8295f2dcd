"""Gymnasium registration of the RPA environments: one loop over one list of ids.

``RPA-WMM-v0`` is the environment of any problem (``problem=`` a shipped id, a file path or a
:class:`~wmm_gym.tasks.Problem`; default ``"p2"``, or with ``family=`` the family's
problem); ``RPA-WMM-<id>-v0`` (``RPA-WMM-p2-v0``, ...) is the same environment bound to one
shipped problem. Every id has the single-environment entry point
:class:`wmm_gym.envs.env.WMMEnv` and the vector entry point
:class:`wmm_gym.envs.vector_env.WMMVectorEnv` (the default of ``gym.make_vec(id, num_envs=N)``).

Every id has ``max_episode_steps=1`` (an episode is one step; ``gym.make`` adds Gymnasium's
``TimeLimit``, which never truncates since every step terminates).

Vectorisation modes of ``gym.make_vec``: the default (the vector entry point) evaluates the N
candidates in one evaluator call and autoresets in the same step. ``vectorization_mode=
"sync"`` or ``"async"`` build Gymnasium's ``SyncVectorEnv`` / ``AsyncVectorEnv`` of N
``WMMEnv``, which autoreset on the *next* step by default: then every second step of a copy is
its reset (reward 0, no evaluation). ``vector_kwargs={"autoreset_mode":
gymnasium.vector.AutoresetMode.SAME_STEP}`` makes them agree with the default (and is what
``optimisers.rl.SB3VecEnv`` requires).

Gymnasium 1.x has no plugin entry points: ``import wmm_gym`` (or the id ``"wmm_gym:RPA-WMM-v0"``,
which imports it) runs :func:`register_envs`, which is idempotent. Entry points are strings, so
registering imports neither the evaluator nor any plotting or learning library.
"""

from __future__ import annotations

import gymnasium as gym

from wmm_gym.tasks import available_problems

BASE_ID = "RPA-WMM-v0"
"""The id whose ``problem=`` keyword selects the task."""

ENTRY_POINT = "wmm_gym.envs.env:WMMEnv"
VECTOR_ENTRY_POINT = "wmm_gym.envs.vector_env:WMMVectorEnv"


def problem_env_id(problem_id: str) -> str:
    """The environment id bound to the shipped problem ``problem_id`` (``"RPA-WMM-p2-v0"``)."""
    return f"RPA-WMM-{problem_id}-v0"


_SPECS: tuple[tuple[str, dict], ...] = (
    (BASE_ID, {}),
    *((problem_env_id(p), {"problem": p}) for p in available_problems()),
)

ENV_IDS: tuple[str, ...] = tuple(env_id for env_id, _ in _SPECS)
"""Every registered id: ``RPA-WMM-v0`` then one per shipped problem."""


def register_envs() -> tuple[str, ...]:
    """Register every id of :data:`ENV_IDS` not yet in Gymnasium's registry; return the ids."""
    for env_id, kwargs in _SPECS:
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=ENTRY_POINT,
                vector_entry_point=VECTOR_ENTRY_POINT,
                max_episode_steps=1,
                kwargs=dict(kwargs),
            )
    return ENV_IDS
