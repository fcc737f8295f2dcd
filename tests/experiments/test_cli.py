"""Tests of the ``wmm-rpa`` command line: solve, show, reproduce (with the two-step variant),
interruption and the user errors.

Oracles: a fresh evaluator's evaluation of the saved x (it must give the saved T, J, cost and
margins), the layout of x (the two-step variant must leave the fixed blocks untouched), the
problems' references (the paper's scores in the table), byte-identical figures on replay."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import cli, reproduce, sweep, two_step
from experiments.solution_io import SOLUTION_FILE, load_problem, read_solution
from wmm_gym.rpa.evaluator import CONSTRAINTS, Evaluator

FIGURES = ("p1_scene.png", "p1_velocities.png", "p1_torques.png", "p1_zmp.png")


def _command(*args):
    """``wmm-rpa ARGS`` as a subprocess command (the console script when installed)."""
    script = shutil.which("wmm-rpa")
    return [script, *args] if script else [sys.executable, "-m", "experiments.cli", *args]


def _non_blank_png(path):
    import matplotlib.image as mpimg

    image = mpimg.imread(path)[..., :3]
    return image.shape[0] > 100 and image.shape[1] > 100 and image.std() > 0.02


@pytest.fixture(scope="module")
def solved(p1_solution):
    """The shared solved run of p1 (conftest: cmaes, 60 evaluations, seed 1, figures)."""
    return p1_solution


def test_solve_writes_a_solution_that_a_fresh_evaluator_confirms(solved, evaluator):
    record = json.loads((solved / SOLUTION_FILE).read_text())
    assert (record["problem"], record["optimiser"], record["seed"]) == ("p1", "cmaes", 1)
    assert record["budget"] == record["evaluations"] == 60 and not record["interrupted"]
    assert Path(record["problem_source"]).name == "p1.toml"
    assert record["reference"]["T"] == load_problem("p1").reference.T
    import wmm_gym

    assert record["version"] == wmm_gym.__version__ and record["wall_time"] > 0
    evaluation = evaluator("p1").certify(np.array(record["x"]))  # replayed: certified values
    assert bool(evaluation.feasible[0]) == record["feasible"] is True
    assert evaluation.T[0] == pytest.approx(record["T"], rel=1e-12)
    assert evaluation.J[0] == pytest.approx(record["J"], rel=1e-12)
    assert evaluation.cost[0] == pytest.approx(record["cost"], rel=1e-12)
    margins = record["evaluation"]["margins"]
    assert set(margins) == set(evaluation.margins) >= set(CONSTRAINTS)
    for name in evaluation.margins:
        value = float(evaluation.margins[name][0])
        if np.isfinite(value):
            assert margins[name] == pytest.approx(value, rel=1e-12, abs=1e-15)
        else:
            assert margins[name] is None
    assert len(record["history"]["evaluations"]) == len(record["history"]["best_cost"])


def test_solve_writes_non_blank_figures(solved):
    for name in FIGURES:
        assert _non_blank_png(solved / name), name


@pytest.mark.slow
def test_show_replays_the_solution_into_identical_figures(solved, tmp_path, capsys):
    shutil.copy(solved / SOLUTION_FILE, tmp_path / SOLUTION_FILE)
    assert cli.main(["show", str(tmp_path)]) == 0
    printed, err = capsys.readouterr()
    assert "warning" not in err
    printed = printed.split()
    drawn = sorted(p.name for p in solved.iterdir() if p.suffix in (".png", ".gif"))
    assert set(FIGURES) | {"motion.gif"} <= set(drawn)  # every figure and the animation
    assert sorted(Path(p).name for p in printed) == drawn
    for name in drawn:  # the same record replays to the same figures, pixel for pixel
        assert (tmp_path / name).read_bytes() == (solved / name).read_bytes(), name


@pytest.mark.slow
def test_show_warns_when_the_replay_disagrees_with_the_saved_run(solved, tmp_path, capsys):
    record = json.loads((solved / SOLUTION_FILE).read_text())
    record["T"] += 0.5  # as if an older library had scored this x differently
    (tmp_path / SOLUTION_FILE).write_text(json.dumps(record))
    assert cli.main(["show", str(tmp_path), "--out", str(tmp_path / "figs")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and f"{record['T']:.6g}" in err


def test_a_stopped_solve_saves_the_best_point_so_far(tmp_path, evaluator):
    calls = []
    out, record = cli.solve(
        "p1",
        budget=10_000,
        seed=2,
        out=tmp_path,
        figures=False,
        progress=False,
        stop=lambda: calls.append(1) or len(calls) >= 3,
    )
    saved = read_solution(out)
    assert saved == record and saved["interrupted"]
    assert saved["evaluations"] < 10_000 and saved["budget"] == 10_000
    assert saved["evaluations"] == saved["history"]["evaluations"][-1]
    evaluation = evaluator("p1").certify(np.array(saved["x"]))
    assert evaluation.cost[0] == pytest.approx(saved["cost"], rel=1e-12)
    assert min(saved["history"]["best_cost"]) == pytest.approx(saved["cost"], rel=1e-12)


@pytest.mark.slow
def test_ctrl_c_stops_the_search_and_writes_the_best_solution(tmp_path, evaluator):
    out = tmp_path / "interrupted"
    process = subprocess.Popen(
        _command("solve", "p1", "--budget", "100000000", "--no-figures", "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(3.0)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == cli.EXIT_INTERRUPTED, stderr
    assert "Traceback" not in stderr and "saved the best solution so far" in stdout
    record = read_solution(out)
    assert record["interrupted"] and 0 < record["evaluations"] < 100000000
    evaluation = evaluator("p1").certify(np.array(record["x"]))  # saved values are certified
    assert evaluation.cost[0] == pytest.approx(record["cost"], rel=1e-12)


def test_unknown_problem_or_optimiser_exits_2_listing_the_choices(tmp_path, capsys):
    assert cli.main(["solve", "p99", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "p99" in err
    assert all(p in err for p in ("p1", "p4-zmp", "p7"))
    assert cli.main(["solve", "p1", "--optimiser", "nosuch", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert all(name in err for name in ("nosuch", "cmaes", "sa", "random"))
    assert not (tmp_path / SOLUTION_FILE).exists()


def test_console_script_reports_user_errors_without_traceback():
    result = subprocess.run(_command("solve", "nosuch-problem"), capture_output=True, text=True)
    assert result.returncode == 2
    assert "nosuch-problem" in result.stderr and "p1" in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_bad_problem_file_exits_2_with_the_loaders_message(tmp_path, capsys):
    text = (Path(load_problem("p1").source)).read_text()
    bad = tmp_path / "broken.toml"
    bad.write_text(text.replace("floor = [", "floor = [-1, ", 1))
    assert cli.main(["solve", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "broken.toml" in err and "floor" in err and "Traceback" not in err
    assert cli.main(["solve", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err
    assert cli.main(["show", str(tmp_path / "nothing-here")]) == 2
    assert "solution" in capsys.readouterr().err


@pytest.mark.parametrize("command", [None, *cli.COMMANDS])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([command, "--help"] if command else ["--help"])
    assert exit_info.value.code == 0
    assert f"usage: wmm-rpa {command or ''}".strip() in capsys.readouterr().out


@pytest.mark.slow
def test_reproduce_writes_the_table_beside_the_papers_and_resumes(tmp_path, capsys):
    scale = 40 / reproduce.DEFAULT_BUDGETS["p1"]
    args = [
        "reproduce",
        "--problems",
        "p1,p2",
        "--budget-scale",
        str(scale),
        "--workers",
        "1",
        "--no-figures",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(args) == 0
    rows = sweep.read_runs(tmp_path / sweep.RUNS_FILE).rows
    assert sorted((Path(r["problem"]).stem, r["variant"]) for r in rows) == [
        ("p1", "joint"),
        ("p2", "joint"),
        ("p2", "two-step"),
    ]
    table = (tmp_path / "table.csv").read_text().splitlines()
    header = table[0].split(",")
    lines = [dict(zip(header, line.split(","), strict=False)) for line in table[1:]]
    assert [(x["problem"], x["variant"]) for x in lines] == [
        ("p1", "joint"),
        ("p2", "joint"),
        ("p2", "two-step"),
    ]
    for line, row in zip(lines, rows_in_order(rows), strict=True):
        problem = load_problem(line["problem"])
        assert float(line["T"]) == pytest.approx(row["T"], rel=1e-9)
        if line["variant"] == "joint":
            assert float(line["paper_T"]) == problem.reference.T
        evaluation = Evaluator(problem).certify(np.array(row["x"]))  # rows report certified T
        assert evaluation.T[0] == pytest.approx(row["T"], rel=1e-12)
    report = (tmp_path / "report.md").read_text()
    assert "two-step" in report and "| p1 |" in report
    assert cli.main(args) == 0
    assert "0 runs done, 3 already there" in capsys.readouterr().out
    assert len(sweep.read_runs(tmp_path / sweep.RUNS_FILE).rows) == 3


def rows_in_order(rows):
    order = {("p1", "joint"): 0, ("p2", "joint"): 1, ("p2", "two-step"): 2}
    return sorted(rows, key=lambda r: order[(Path(r["problem"]).stem, r["variant"])])


def test_two_step_variant_searches_only_its_blocks():
    spec = sweep.RunSpec("p2", "cmaes", 0, 60, "two-step")
    row = two_step.run_two_step(spec)
    evaluator = sweep.cached_evaluator("p2")
    layout = evaluator.parametrisation.layout
    x0 = evaluator.initial_guess()
    step1, step2 = (np.array(s["x"]) for s in row["steps"])
    assert [s["evaluations"] for s in row["steps"]] == [15, 45]
    np.testing.assert_array_equal(step1[layout.arm], x0[layout.arm])  # arms fixed in step 1
    np.testing.assert_array_equal(step2[layout.platform], step1[layout.platform])  # and path
    np.testing.assert_array_equal(np.array(row["x"]), step2)
    # step 1 is the platform alone: its cost is the platform evaluator's at step 1's blocks
    platform = two_step.platform_evaluator(evaluator)
    lay1 = platform.parametrisation.layout
    x_platform = np.empty(platform.dim)
    x_platform[lay1.motion] = step1[layout.motion]
    x_platform[lay1.platform] = step1[layout.platform]
    cost1 = platform.certify(x_platform).cost[0]  # results hold certified values
    assert cost1 == pytest.approx(row["steps"][0]["cost"], rel=1e-12)
    assert evaluator.certify(step2).cost[0] == pytest.approx(row["steps"][1]["cost"], rel=1e-12)
    assert row["cost"] == row["steps"][1]["cost"] and row["evaluations"] == 60
    assert row["history"]["evaluations"][-1] == 60
    assert np.all(np.diff(row["history"]["best_cost"]) <= 0)


def test_fixed_blocks_evaluator_matches_the_full_evaluator():
    evaluator = sweep.cached_evaluator("p2")
    rng = np.random.default_rng(0)
    x_fixed = rng.uniform(-1, 1, evaluator.dim)
    free = np.array([0, 3, 5, evaluator.dim - 1])
    sub = two_step.FixedBlocks(evaluator, free, x_fixed)
    Z = rng.uniform(-1, 1, (6, 4))
    X = np.repeat(x_fixed[None], 6, axis=0)
    X[:, free] = Z
    np.testing.assert_array_equal(sub.evaluate(Z).cost, evaluator.evaluate(X).cost)
    np.testing.assert_array_equal(sub.initial_guess(), x_fixed[free])
    with pytest.raises(ValueError, match="distinct"):
        two_step.FixedBlocks(evaluator, np.array([1, 1]), x_fixed)
    assert os.path.basename(sweep.canonical_problem("p2")) == "p2"


def test_the_refinement_phase_reports_each_run_as_it_is_written(tmp_path):
    done = reproduce.RunOutputs("p4", tmp_path, (), "", {"T": 4.44891, "stage": "collocation"})
    kept = reproduce.RunOutputs("p7", tmp_path, (), "", {"T": None, "stage": "rpa"})
    assert reproduce._refined_line(3, 12, done, 61.4) == (
        "[3/12] p4: refined T = 4.449 s (collocation) (elapsed 61 s)"
    )
    assert reproduce._refined_line(4, 12, kept, 70.0) == "[4/12] p7: not refined (elapsed 70 s)"
    got = list(reproduce._map(lambda row, out: (row, out), [1, 2, 3], tmp_path, workers=1))
    assert got == [(1, tmp_path), (2, tmp_path), (3, tmp_path)]


def test_ctrl_c_in_the_refinement_saves_the_searchs_best_as_interrupted(tmp_path, monkeypatch):
    """A Ctrl-C that reaches the refinement (a KeyboardInterrupt from its stages, or the
    collocation's CollocationInterrupted) ends the solve as interrupted with the search's
    best, unrefined and certified, and the stop-on-request flag of IPOPT cleared."""
    import optimisers
    from wmm_gym.refine import nlp
    from wmm_gym.refine.collocation import CollocationInterrupted

    def refine(*args, **kwargs):
        nlp.interrupt()  # as _StopFlag does on Ctrl-C in the refinement
        raise CollocationInterrupted(None)

    monkeypatch.setattr(optimisers, "refine", refine)
    out, record = cli.solve("p1", budget=200, seed=0, out=tmp_path, figures=False,
                            progress=False)  # fmt: skip
    saved = read_solution(out)
    assert saved["interrupted"] and saved["evaluations"] == 200
    assert saved["refined"]["stage"] == "rpa" and "interrupted" in saved["refined"]["reason"]
    assert saved["refined"]["T"] == saved["T"] and not nlp.interrupted()


def test_ctrl_c_after_a_verified_stage_saves_that_stage_as_interrupted(tmp_path, monkeypatch):
    """A Ctrl-C that comes once the re-timed motion is verified keeps that motion (better than
    the search's), not the search's best: the best verified so far, under a name saying so."""
    import optimisers

    real = optimisers.refine
    seen = []

    def refine(*args, keep=None, **kwargs):
        def told(v):
            seen.append(v)
            keep(v)

        def report(text):
            if "re-timed T =" in text:  # the re-timing verified: Ctrl-C now
                raise KeyboardInterrupt
        kwargs["report"] = report
        return real(*args, keep=told, **kwargs)

    monkeypatch.setattr(optimisers, "refine", refine)
    out, record = cli.solve("p1", budget=200, seed=0, out=tmp_path, figures=False,
                            progress=False)  # fmt: skip
    saved = read_solution(out)
    assert [v.stage for v in seen] == ["retimed"]
    assert saved["interrupted"] and saved["refined"]["stage"] == "retimed"
    assert "interrupted" in saved["refined"]["reason"]
    assert saved["refined"]["T"] == seen[0].T < saved["rpa"]["T"] == saved["T"]
    assert saved["trajectory"]["t"][-1] == pytest.approx(seen[0].T, rel=1e-12)
    assert np.array_equal(np.asarray(saved["trajectory"]["q"]), seen[0].motion.q)


def test_the_stop_flag_interrupts_the_refinement_at_the_first_ctrl_c():
    """During the search the first Ctrl-C only stops it (its best is then saved); once
    refining, the first one raises at once and asks IPOPT to stop at its next iteration."""
    from wmm_gym.refine import nlp

    flag = cli._StopFlag()
    flag._handle(signal.SIGINT, None)
    assert flag() and not nlp.interrupted()
    flag = cli._StopFlag()
    flag.refining = True
    with pytest.raises(KeyboardInterrupt):
        flag._handle(signal.SIGINT, None)
    assert flag() and nlp.interrupted()
    nlp.clear_interrupt()
