"""``wmm-rpa solve`` refines by default and writes both scores, the trajectory (>= 1,000 samples
uniform in t) and trajectory.csv; ``--no-refine`` gives the paper's method alone."""

import csv
import json

import numpy as np
import pytest

from experiments import cli


@pytest.mark.slow
def test_solve_writes_refined_trajectory(tmp_path):
    out, rec = cli.solve("p1", optimiser="cmaes", budget=1500, out=tmp_path / "r",
                         figures=False, progress=False)
    data = json.loads((out / "solution.json").read_text())
    assert data["rpa"]["T"] == rec["T"]
    ref = data["refined"]
    assert ref["stage"] in ("retimed", "collocation", "rpa")
    assert ref["J"] <= data["rpa"]["J"]
    if ref["stage"] == "retimed":
        assert ref["T"] < data["rpa"]["T"] and ref["stages"]["retimed"]["ok"]
    tr = {k: np.asarray(v) for k, v in data["trajectory"].items()}
    assert tr["t"].size >= 1000 and np.allclose(np.diff(tr["t"]), tr["t"][-1] / (tr["t"].size - 1))
    assert tr["q"].shape == (tr["t"].size, 4) and tr["tau"].shape == (tr["t"].size, 3)
    assert tr["t"][-1] == ref["T"] if ref["stage"] != "rpa" else True
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0][:5] == ["t", "x", "y", "theta", "joint_1"]  # robot.joint_names
    assert rows[0][-3:] == ["tau_R", "tau_L", "tau_joint_1"]
    np.testing.assert_allclose(np.array(rows[1:], dtype=float)[:, 1:5], tr["q"], atol=1e-8)


def test_no_refine_keeps_the_rpa_result(tmp_path):
    args = cli.build_parser().parse_args(["solve", "p1", "--budget", "300", "--no-refine",
                                          "--no-figures", "--out", str(tmp_path / "n")])
    assert args.no_refine
    out, rec = cli.solve("p1", optimiser="cmaes", budget=300, out=tmp_path / "n",
                         figures=False, progress=False, refine=False)
    data = json.loads((out / "solution.json").read_text())
    assert data["refined"]["stage"] == "rpa" and data["refined"]["T"] == data["rpa"]["T"]
    assert len(data["trajectory"]["t"]) == 1000
