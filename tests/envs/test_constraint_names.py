"""Both environments report exactly the registry's constraints, with the same values.

The single environment's ``info["margins"]`` / ``info["violations"]`` and the vector
environment's ``info["final_info"]["margins"]`` / ``["violations"]`` (less their ``_name`` masks)
must carry the same names, those of :data:`wmm_gym.rpa.constraints.NAMES` (they drifted once:
the vector env lacked ``rest`` and ``duration``), and the same values for the same actions.
"""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.envs.env import WMMEnv
from wmm_gym.envs.vector_env import WMMVectorEnv
from wmm_gym.rpa import constraints


def _names(d: dict) -> list[str]:
    return [k for k in d if not k.startswith("_")]


@pytest.mark.parametrize("pid", ["p2", "p4-zmp"])
def test_vector_env_info_has_exactly_the_single_env_constraints(pid):
    n = 4
    venv = WMMVectorEnv(n, pid)
    env = WMMEnv(pid)
    venv.reset(seed=0)
    env.reset(seed=0)
    x0 = env.unwrapped.evaluator.initial_guess()
    rng = np.random.default_rng(3)
    # a feasible-looking row, perturbed ones and far-off ones (infeasible: every kind graded)
    A = np.clip(x0 + rng.normal(0.0, [[0.0], [0.05], [0.5], [2.0]], (n, x0.size)), -1, 1)
    A = A.astype(np.float32)
    *_, vinfo = venv.step(A)
    final = vinfo["final_info"]
    for key in ("margins", "violations"):
        assert _names(final[key]) == list(constraints.NAMES), key
        assert all(final[key][f"_{k}"].all() for k in constraints.NAMES), key
    for i in range(n):
        env.reset(seed=0)
        *_, info = env.step(A[i])
        for key in ("margins", "violations"):
            assert list(info[key]) == list(constraints.NAMES), key
            for k in constraints.NAMES:
                np.testing.assert_allclose(
                    final[key][k][i], info[key][k], rtol=1e-9, atol=1e-12, err_msg=f"{key} {k}"
                )
        assert list(final["failed"][i]) == info["failed"]
    assert not final["feasible"][-1]  # the far-off row is infeasible, so violations are graded
