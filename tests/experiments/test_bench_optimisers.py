"""The optimiser benchmark's bookkeeping: budgets per problem and method, the anytime "best T
within 60 s" and the table (the runs themselves are the optimisers' tests)."""

from __future__ import annotations

import math

import pytest

from experiments import bench_optimisers as bench


def test_budgets_problem_wide_method_specific_and_rl_share():
    budgets = bench.parse_budgets(["p2=1000", "p2:de=500,4000"], base={"p1": (40000,)})
    assert bench.budgets_for(budgets, "p2", "cmaes") == (1000,)
    assert bench.budgets_for(budgets, "p2", "de") == (500, 4000)
    assert bench.budgets_for(budgets, "p2", "ppo") == (250,)  # a quarter for RL
    assert bench.budgets_for(budgets, "p1", "sac") == (10000,)
    assert bench.budgets_for(budgets, "p5a", "sa") == (bench.UNLISTED_BUDGET,)
    defaults = bench.parse_budgets([])
    assert bench.budgets_for(defaults, "p1", "de") == (40000, 200000)
    assert bench.budgets_for(defaults, "p1", "cmaes") == (40000,)
    assert bench.budgets_for(defaults, "p1", "sa") == (40000, 120000)


@pytest.mark.parametrize("item", ["p1", "p1=", "p1=x", "=100", "p1=100,-5", "p1:de=1,,2"])
def test_malformed_budget_is_a_clear_error(item):
    with pytest.raises(SystemExit, match=r"--budget .*expected PROBLEM=N or PROBLEM:METHOD="):
        bench.parse_budgets([item])


def test_best_within_reads_the_anytime_history():
    history = {
        "evaluations": [10, 20, 30, 40],
        "wall_time": [5.0, 30.0, 59.9, 61.0],
        "best_T": [None, 4.0, 3.5, 3.1],
    }
    assert bench.best_within(history, 60.0) == 3.5
    assert bench.best_within(history, 70.0) == 3.1
    assert math.isnan(bench.best_within(history, 4.0))


def _row(method, seed, budget, T, feasible=True, within=None):
    return {
        "problem": "p1",
        "method": method,
        "seed": seed,
        "budget": budget,
        "T": T,
        "J": T,
        "feasible": feasible,
        "wall_time": 10.0 * (seed + 1),
        "T_fine": T + 0.01,
        "T_within_limit": T if within is None else within,
        "alpha": 0.0,
        "reference_T": 3.16,
        "reference_J": None,
    }


def test_table_one_line_per_budget_medians_and_only_the_asked_runs():
    rows = [
        _row("de", 0, 100, 3.3),
        _row("de", 1, 100, 3.1),
        _row("de", 2, 100, 3.2, within=3.25),
        _row("de", 0, 900, 3.0),
        _row("de", 1, 900, 9.9, feasible=False, within=math.nan),
        _row("sa", 0, 100, 4.0),  # not asked for: left out
        _row("cmaes", 0, 100, 3.05),  # asked for first: listed first
    ]
    keys = [("p1", "cmaes", 0, 100)]
    keys += [("p1", "de", s, 100) for s in (0, 1, 2)] + [("p1", "de", s, 900) for s in (0, 1)]
    lines = bench.table(rows, keys).splitlines()
    assert len(lines) == 5 and not any("| sa |" in line for line in lines)
    assert lines[2].startswith("| p1 | cmaes | 100 | 3.050 |")
    lines = lines[:2] + lines[3:]
    cells = [c.strip() for c in lines[2].split("|")[1:-1]]
    assert cells[:7] == ["p1", "de", "100", "3.300, 3.100, 3.200", "3.200", "3/3", "3.250"]
    assert cells[7:] == ["3.210", "20.0", "3.16"]
    cells = [c.strip() for c in lines[3].split("|")[1:-1]]
    assert cells[2:7] == ["900", "3.000, -", "3.000", "1/2", "-"]  # within: one run infeasible
