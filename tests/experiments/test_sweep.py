"""Tests of experiments.sweep: grid completeness, resuming, torn lines, parallel and Dask runs.

Oracles: the grid is compared key by key with the product problems x optimisers x seeds; every
row's T is checked against a fresh evaluation of its x; runs in worker processes (local or
Dask) must give exactly the rows of the same specs run here (the optimisers are seeded)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments import cli, sweep

BUDGET = 40


def _lines(path):
    return path.read_bytes().split(b"\n")[:-1]


def _keys(path):
    return [sweep.row_key(json.loads(line)) for line in _lines(path)]


@pytest.fixture(scope="module")
def p1_evaluator(evaluator):
    return evaluator("p1")


def test_parse_seeds_and_names():
    assert sweep.parse_seeds("3") == (0, 1, 2)
    assert sweep.parse_seeds("4,9") == (4, 9)
    assert sweep.parse_seeds("10-12") == (10, 11, 12)
    for bad in ("0", "-2", "a", "1,1", ""):
        with pytest.raises(ValueError, match="seeds"):
            sweep.parse_seeds(bad)
    assert sweep.parse_names(" p1, p2,p1 ,", "--problems") == ("p1", "p2")
    with pytest.raises(ValueError, match="--problems"):
        sweep.parse_names(" , ", "--problems")


def test_grid_runs_every_combination_once_and_rows_replay(tmp_path, p1_evaluator):
    specs = sweep.grid(["p1"], ["random", "cmaes"], [0, 1], BUDGET)
    summary = sweep.run_sweep(specs, tmp_path, workers=1, progress=False)
    assert (summary.ran, summary.skipped, summary.dropped, summary.failed) == (4, 0, 0, ())
    path = tmp_path / sweep.RUNS_FILE
    expected = {(o, s) for o in ("random", "cmaes") for s in (0, 1)}
    rows = [json.loads(line) for line in _lines(path)]
    assert {(r["optimiser"], r["seed"]) for r in rows} == expected
    assert sorted(_keys(path)) == sorted(s.key() for s in specs)
    for row in rows:
        assert {"problem", "optimiser", "seed", "budget", "T", "J", "feasible", "cost"} <= set(row)
        assert row["evaluations"] == BUDGET and row["budget"] == BUDGET
        assert 0 < row["cpu_time"] and 0 < row["wall_time"]
        h = row["history"]
        assert h["evaluations"][-1] == BUDGET and len(h["best_cost"]) == len(h["evaluations"])
        assert np.all(np.diff(h["best_cost"]) <= 0)  # best so far never rises
        ev = p1_evaluator.evaluate(np.array(row["x"]))  # oracle: re-evaluate the saved x
        assert bool(ev.feasible[0]) == row["feasible"]
        assert ev.cost[0] == pytest.approx(row["cost"], rel=1e-12)
        if row["feasible"]:
            assert ev.T[0] == pytest.approx(row["T"], rel=1e-12)
            assert h["best_cost"][-1] == pytest.approx(row["cost"], rel=1e-12)


def test_rerun_skips_finished_runs_and_only_adds_new_ones(tmp_path):
    specs = sweep.grid(["p1"], ["random"], [0, 1], BUDGET)
    sweep.run_sweep(specs, tmp_path, progress=False)
    path = tmp_path / sweep.RUNS_FILE
    before = path.read_bytes()
    again = sweep.run_sweep(specs, tmp_path, progress=False)
    assert (again.ran, again.skipped) == (0, 2)
    assert path.read_bytes() == before  # untouched
    more = sweep.run_sweep(
        sweep.grid(["p1"], ["random"], [0, 1, 2], BUDGET), tmp_path, progress=False
    )
    assert (more.ran, more.skipped) == (1, 2)
    assert path.read_bytes().startswith(before)
    keys = _keys(path)
    assert len(keys) == 3 == len(set(keys))


def test_torn_last_line_and_garbage_are_dropped_and_rerun(tmp_path):
    specs = sweep.grid(["p1"], ["random"], [0, 1, 2], BUDGET)
    sweep.run_sweep(specs, tmp_path, progress=False)
    path = tmp_path / sweep.RUNS_FILE
    lines = _lines(path)
    complete = {sweep.row_key(json.loads(line)) for line in lines[:2]}
    # a crash mid-write: the last line cut short, plus a stray invalid line before it
    path.write_bytes(
        lines[0] + b"\n{not json}\n" + lines[1] + b"\n" + lines[2][: len(lines[2]) // 2]
    )
    state = sweep.read_runs(path, repair=False)
    assert (state.dropped_partial, state.dropped_invalid, len(state.rows)) == (1, 1, 2)
    summary = sweep.run_sweep(specs, tmp_path, progress=False)
    assert (summary.ran, summary.skipped, summary.dropped) == (1, 2, 2)
    keys = _keys(path)  # every line is valid JSON again, one per run
    assert sorted(keys) == sorted(s.key() for s in specs)
    assert complete <= set(keys)
    assert path.read_bytes().endswith(b"\n")


def test_duplicate_rows_are_dropped_on_read(tmp_path):
    sweep.run_sweep(sweep.grid(["p1"], ["random"], [0], BUDGET), tmp_path, progress=False)
    path = tmp_path / sweep.RUNS_FILE
    line = _lines(path)[0]
    path.write_bytes(line + b"\n" + line + b"\n")
    state = sweep.read_runs(path)
    assert (len(state.rows), state.dropped_duplicates) == (1, 1)
    assert len(_lines(path)) == 1


@pytest.mark.slow
def test_local_processes_give_the_rows_of_a_serial_run(tmp_path):
    specs = sweep.grid(["p1"], ["random", "cmaes"], [3], BUDGET)
    sweep.run_sweep(specs, tmp_path / "serial", workers=1, progress=False)
    summary = sweep.run_sweep(specs, tmp_path / "pool", workers=2, progress=False)
    assert summary.ran == 2
    serial = {sweep.row_key(r): r for r in sweep.read_runs(tmp_path / "serial" / "runs.jsonl").rows}
    pooled = {sweep.row_key(r): r for r in sweep.read_runs(tmp_path / "pool" / "runs.jsonl").rows}
    assert serial.keys() == pooled.keys()
    for key, row in serial.items():
        assert pooled[key]["x"] == row["x"]
        assert pooled[key]["cost"] == row["cost"]
        assert pooled[key]["history"]["best_cost"] == row["history"]["best_cost"]


@pytest.mark.slow  # starts a Dask scheduler and worker process; the local pool test is fast
def test_runs_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = sweep.grid(["p1"], ["random", "cmaes"], [5], BUDGET)
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        summary = sweep.run_sweep(
            specs, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    assert (summary.ran, summary.failed) == (2, ())
    sweep.run_sweep(specs, tmp_path / "here", progress=False)
    remote = {sweep.row_key(r): r for r in sweep.read_runs(tmp_path / "dask" / "runs.jsonl").rows}
    local = {sweep.row_key(r): r for r in sweep.read_runs(tmp_path / "here" / "runs.jsonl").rows}
    assert remote.keys() == local.keys() == {s.key() for s in specs}
    for key in local:
        assert remote[key]["x"] == local[key]["x"] and remote[key]["cost"] == local[key]["cost"]


def test_sweep_command_and_its_user_errors(tmp_path, capsys):
    args = [
        "sweep",
        "--problems",
        "p1",
        "--optimisers",
        "random",
        "--seeds",
        "2",
        "--budget",
        str(BUDGET),
        "--workers",
        "1",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(args) == 0
    assert "2 runs done, 0 already there" in capsys.readouterr().out
    assert cli.main(args) == 0
    assert "0 runs done, 2 already there" in capsys.readouterr().out
    assert len(_lines(tmp_path / sweep.RUNS_FILE)) == 2
    bad = list(args)
    bad[bad.index("random")] = "random,nosuch"
    assert cli.main(bad) == 2
    err = capsys.readouterr().err
    assert "nosuch" in err and "cmaes" in err and "sa" in err and "Traceback" not in err
    bad = list(args)
    bad[bad.index("p1")] = "p1,p99"
    assert cli.main(bad) == 2
    err = capsys.readouterr().err
    assert "p99" in err and "p7" in err
    assert cli.main([*args, "--option", "nosuch=1"]) == 2
    assert "nosuch" in capsys.readouterr().err
    assert len(_lines(tmp_path / sweep.RUNS_FILE)) == 2  # nothing ran


def test_a_failing_run_is_reported_and_not_recorded(tmp_path, capsys):
    good = sweep.grid(["p1"], ["random"], [0], BUDGET)
    bad = sweep.grid(["p1"], ["random"], [1], BUDGET, options={"nosuch": 1})
    summary = sweep.run_sweep(good + bad, tmp_path, progress=False)
    assert summary.ran == 1 and len(summary.failed) == 1
    assert "nosuch" in summary.failed[0][1]
    assert _keys(tmp_path / sweep.RUNS_FILE) == [good[0].key()]


# --------------------------------------------------------------------------------------------
# Concurrent sweeps on one folder: claims
# --------------------------------------------------------------------------------------------


def _sweep_command(out, seeds, budget=20):
    import sys

    return [
        sys.executable,
        "-m",
        "experiments.cli",
        "sweep",
        "--problems",
        "p1",
        "--optimisers",
        "random",
        "--seeds",
        str(seeds),
        "--budget",
        str(budget),
        "--workers",
        "1",
        "--out",
        str(out),
    ]


@pytest.mark.slow
def test_two_concurrent_sweeps_share_the_grid_and_never_duplicate_a_run(tmp_path):
    import re
    import subprocess

    seeds = 12
    processes = [
        subprocess.Popen(
            _sweep_command(tmp_path, seeds), stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in processes]
    assert [p.returncode for p in processes] == [0, 0], outputs
    ran = [int(re.search(rb"(\d+) runs done", out).group(1)) for out, _ in outputs]
    assert sum(ran) == seeds, outputs  # each run by exactly one of the two
    keys = _keys(tmp_path / sweep.RUNS_FILE)
    expected = {s.key() for s in sweep.grid(["p1"], ["random"], range(seeds), 20)}
    assert len(keys) == seeds and set(keys) == expected
    rerun = subprocess.run(_sweep_command(tmp_path, seeds), capture_output=True, text=True)
    assert f"0 runs done, {seeds} already there" in rerun.stdout
    assert "corrupt" not in rerun.stdout and "duplicate" not in rerun.stdout


def test_a_claim_of_a_live_sweep_is_left_to_it_and_taken_over_when_it_dies(tmp_path):
    import signal
    import subprocess
    import sys

    specs = sweep.grid(["p1"], ["random"], [0, 1, 2], 20)
    held = specs[1]
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from experiments.claims import Claims; "
            "claim = Claims(sys.argv[1]).take(sys.argv[2]); print(claim is not None, flush=True); "
            "time.sleep(120)",
            str(tmp_path),
            held.key(),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "True"
        summary = sweep.run_sweep(specs, tmp_path, progress=False)
        assert (summary.ran, summary.elsewhere) == (2, (held.label,))
        assert held.key() not in _keys(tmp_path / sweep.RUNS_FILE)
    finally:
        holder.send_signal(signal.SIGKILL)  # dies holding the claim: no cleanup at all
        holder.wait()
    summary = sweep.run_sweep(specs, tmp_path, progress=False)
    assert (summary.ran, summary.skipped, summary.elsewhere) == (1, 2, ())
    assert sorted(_keys(tmp_path / sweep.RUNS_FILE)) == sorted(s.key() for s in specs)


def test_a_run_finished_meanwhile_is_skipped_and_a_stale_done_marker_is_ignored(tmp_path):
    specs = sweep.grid(["p1"], ["random"], [0], 20)
    sweep.run_sweep(specs, tmp_path, progress=False)
    # another sweep that read runs.jsonl before this run ended: it takes the claim, sees done
    from experiments.progress import Progress

    state = sweep._ClaimedRuns(specs, tmp_path, sweep._Serial())
    state.fill(Progress(1, enabled=False))
    assert (state.finished_elsewhere, len(state.running)) == (1, 0)
    assert len(_lines(tmp_path / sweep.RUNS_FILE)) == 1
    (tmp_path / sweep.RUNS_FILE).unlink()  # the results removed: the marker must not block
    summary = sweep.run_sweep(specs, tmp_path, progress=False)
    assert summary.ran == 1 and _keys(tmp_path / sweep.RUNS_FILE) == [specs[0].key()]


def test_duplicate_rows_are_reported_as_duplicates_not_corrupt_lines(tmp_path, capsys):
    args = _sweep_command(tmp_path, 1)[3:]
    assert cli.main(args) == 0
    path = tmp_path / sweep.RUNS_FILE
    line = _lines(path)[0]
    path.write_bytes(line + b"\n" + line + b"\n" + b"{torn")
    capsys.readouterr()
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "1 duplicate rows dropped" in out and "1 corrupt lines dropped" in out
    assert _lines(path) == [line]


def test_an_append_after_a_torn_line_stays_a_line_of_its_own(tmp_path):
    path = tmp_path / sweep.RUNS_FILE
    path.write_bytes(b'{"torn": ')
    sweep.append_row(path, {"a": 1})
    assert path.read_bytes() == b'{"torn": \n{"a":1}\n'
