"""Tests of experiments.plots: the resampled curves, the percentile bands, the score table and
the PNG files, on synthetic sweep rows whose statistics numpy computes independently."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from experiments import cli, plots
from experiments.sweep import RUNS_FILE, append_row


def _row(problem, optimiser, seed, rng, *, feasible=True, budget=500):
    """A synthetic row: a decreasing best-cost curve, infeasible (>= 1000) for its first part."""
    k = int(rng.integers(5, 30))
    evaluations = np.sort(rng.choice(np.arange(1, budget + 1), size=k, replace=False))
    evaluations[-1] = budget
    wall = np.cumsum(rng.uniform(0.001, 0.02, size=k))
    final = float(rng.uniform(3.0, 9.0))
    cost = final + np.sort(rng.uniform(0.0, 5.0, size=k))[::-1]
    cost[-1] = final
    switch = int(rng.integers(0, k // 2 + 1))
    cost[:switch] = 1000.0 + np.sort(rng.uniform(0, 800, size=switch))[::-1]
    if not feasible:
        cost = 1000.0 + np.sort(rng.uniform(1.0, 900.0, size=k))[::-1]
    best_T = np.where(cost < 1000.0, cost, np.nan)
    return {
        "problem": problem,
        "optimiser": optimiser,
        "seed": seed,
        "budget": budget,
        "variant": "joint",
        "requested_options": {},
        "T": final if feasible else None,
        "J": final if feasible else None,
        "cost": float(cost[-1]),
        "feasible": feasible,
        "evaluations": budget,
        "wall_time": float(wall[-1]),
        "x": [0.0, 0.0],
        "history": {
            "evaluations": evaluations.tolist(),
            "wall_time": wall.tolist(),
            "best_cost": cost.tolist(),
            "best_T": [None if not math.isfinite(v) else float(v) for v in best_T],
        },
    }


@pytest.fixture
def rows():
    rng = np.random.default_rng(7)
    out = []
    for problem in ("p1", "p2"):
        for optimiser in ("cmaes", "sa", "random"):
            for seed in range(5):
                feasible = not (optimiser == "random" and seed < 2 + (problem == "p2"))
                out.append(_row(problem, optimiser, seed, rng, feasible=feasible))
    return out


def test_resample_is_the_step_function_read_by_brute_force():
    rng = np.random.default_rng(0)
    x = np.sort(rng.choice(np.arange(1, 1000), size=40, replace=False)).astype(float)
    y = rng.normal(size=40)
    grid = rng.uniform(0, 1100, size=300)
    expected = []
    for g in grid:  # the last value recorded at or before g
        before = [v for xi, v in zip(x, y, strict=True) if xi <= g]
        expected.append(before[-1] if before else np.nan)
    np.testing.assert_array_equal(plots.resample(x, y, grid), np.array(expected))


def test_band_is_numpy_percentiles_of_the_resampled_runs(rows):
    runs = [r for r in rows if r["problem"] == "p1" and r["optimiser"] == "sa"]
    grid, stats = plots.band(runs, "evaluations")
    assert grid[0] == min(r["history"]["evaluations"][0] for r in runs)
    assert grid[-1] == pytest.approx(500)
    for j in range(0, len(grid), 37):
        values = []
        for r in runs:  # brute force: scan each history for the value at grid[j]
            h = r["history"]
            seen = [
                c for e, c in zip(h["evaluations"], h["best_cost"], strict=True) if e <= grid[j]
            ]
            values.append(seen[-1] if seen else np.nan)
        values = np.array(values)
        if np.isfinite(values).any():
            np.testing.assert_allclose(stats[:, j], np.nanpercentile(values, [25, 50, 75]))
        else:
            assert np.isnan(stats[:, j]).all()


def _parse_scores(text):
    table = {}
    for line in text.splitlines():
        cells = [c.strip().strip("*") for c in line.strip().strip("|").split("|")]
        if len(cells) == 10 and cells[0] in ("p1", "p2"):
            table[(cells[0], cells[1])] = cells
    return table


def test_scores_table_medians_best_worst_and_rates_match_numpy(rows):
    table = _parse_scores(plots.scores_markdown(rows))
    assert len(table) == 6
    for (problem, optimiser), cells in table.items():
        group = [r for r in rows if r["problem"] == problem and r["optimiser"] == optimiser]
        J = np.array([r["J"] for r in group if r["feasible"]], dtype=float)
        assert cells[3] == str(len(group))
        assert cells[4].startswith(f"{J.size}/{len(group)}")
        assert float(cells[5]) == pytest.approx(np.median(J), abs=5e-4)
        assert float(cells[6]) == pytest.approx(J.min(), abs=5e-4)
        assert float(cells[7]) == pytest.approx(J.max(), abs=5e-4)


def test_a_group_without_feasible_runs_has_no_scores():
    rng = np.random.default_rng(3)
    group = [_row("p1", "random", s, rng, feasible=False) for s in range(3)]
    (line,) = plots.score_rows(group)
    assert line["feasible"] == 0 and line["rate"] == 0.0
    assert math.isnan(line["median"]) and math.isnan(line["best"])
    assert "| 0/3 (0%) | - | - | - |" in plots.scores_markdown(group)


def _png_is_drawn(path):
    import matplotlib.image as mpimg

    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300
    colours = np.unique(image[..., :3].reshape(-1, 3).round(2), axis=0)
    return len(colours) > 20


@pytest.mark.slow
def test_plot_command_writes_curves_and_scores_from_runs_file(rows, tmp_path, capsys):
    for row in rows:
        append_row(tmp_path / RUNS_FILE, row)
    assert cli.main(["plot", str(tmp_path)]) == 0
    written = capsys.readouterr().out.split()
    expected = [tmp_path / n for n in ("curves_evaluations.png", "curves_time.png", "scores.md")]
    assert [str(p) for p in expected] == written
    assert _png_is_drawn(expected[0]) and _png_is_drawn(expected[1])
    assert expected[2].read_text() == plots.scores_markdown(rows)


def test_symlog_axis_is_linear_over_feasible_costs_and_covers_the_infeasible():
    values = np.array([3.2, 4.0, 7.5, 1200.0, 5000.0, np.nan])
    limits = plots._symlog_limits(values)
    assert limits["bottom"] < 3.2 and 7.5 < limits["linthresh"] < 1000.0
    assert limits["top"] > 5000.0
    assert plots._symlog_limits(np.array([1500.0, 2000.0])) is None


def test_plot_of_a_directory_without_runs_is_a_clear_error(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "runs.jsonl" in err and "Traceback" not in err
    (tmp_path / RUNS_FILE).write_text(json.dumps({"not": "a row"}) + "\n")
    assert cli.main(["plot", str(tmp_path)]) == 2
    assert re.search(r"no finished runs", capsys.readouterr().err)


# -- the figures of a solution: the delivered motion ---------------------------------------------


@pytest.mark.slow
def test_show_redraws_every_figure_of_the_delivered_motion(p1_solution, tmp_path, capsys):
    from experiments import solution_io

    record = json.loads((p1_solution / solution_io.SOLUTION_FILE).read_text())
    assert record["refined"]["stage"] != "rpa"  # the shared run is refined
    (tmp_path / solution_io.SOLUTION_FILE).write_text(json.dumps(record))
    assert cli.main(["show", str(tmp_path), "--no-animation"]) == 0
    out, err = capsys.readouterr()
    names = sorted(p.split("/")[-1] for p in out.split())
    assert names == sorted(["p1_scene.png", "p1_velocities.png", "p1_torques.png",
                            "p1_zmp.png", "refined.png"])
    assert record["replay"]["summary"] in err  # the pymunk replay, as solve recorded it
    problem, evaluator, _ = solution_io.replay(record)
    drawn, search, stage = solution_io.delivered(problem, evaluator, record)
    assert stage == record["refined"]["stage"]
    np.testing.assert_array_equal(drawn.t, record["trajectory"]["t"])
    np.testing.assert_array_equal(drawn.q, record["trajectory"]["q"])
    assert drawn.t[-1] == pytest.approx(record["refined"]["T"], rel=1e-9)
    assert search.T == pytest.approx(record["T"], rel=1e-12)


def test_a_record_that_was_not_refined_draws_the_search_alone(p1_solution):
    from experiments import solution_io

    record = json.loads((p1_solution / solution_io.SOLUTION_FILE).read_text())
    record["refined"]["stage"] = "rpa"
    problem, evaluator, _ = solution_io.replay(record)
    drawn, search, stage = solution_io.delivered(problem, evaluator, record)
    assert search is None and stage == "rpa" and drawn.T == pytest.approx(record["T"])


@pytest.mark.parametrize(
    "damage",
    [lambda tr: tr.update(t=tr["t"][::-1]), lambda tr: tr.update(q=[row[:3] for row in tr["q"]])],
)
def test_a_malformed_trajectory_is_a_clear_error(p1_solution, tmp_path, capsys, damage):
    from experiments import solution_io

    record = json.loads((p1_solution / solution_io.SOLUTION_FILE).read_text())
    damage(record["trajectory"])
    (tmp_path / solution_io.SOLUTION_FILE).write_text(json.dumps(record))
    assert cli.main(["show", str(tmp_path), "--no-animation"]) == 2
    err = capsys.readouterr().err
    assert "'trajectory'" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
