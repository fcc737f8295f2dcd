"""The collocation on long spatial chains: a UR5-like 6-joint arm (modified DH) on wmm2's
platform through p4's triangles (tests/refine/data/ur5m*.toml).

Oracle: the pipeline's verification (the project's dynamics and the collision module's
certified margins at ten times the collocation's density, and a forward simulation).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


@pytest.mark.slow
def test_a_six_joint_arm_collocates_and_verifies():
    from optimisers.refine import refine
    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(str(DATA / "ur5m-obstacles.toml"))
    assert ev.problem.robot.na == 6 and not ev.problem.robot.is_planar
    # the best candidate of a cmaes search (seed 0, 30,000 evaluations)
    x = np.array(json.loads((DATA / "ur5m-obstacles-x.json").read_text()))
    res = refine(ev, x, max_nodes=30, starts=1)  # the first mesh, of the search best alone
    assert res.stage == "collocation", res.reason
    assert res.stages["collocation"].ok and res.T < res.stages["retimed"].T
