"""Progress of long jobs when the output is not a terminal (a log, CI): one line per finished
run with the overall count; and the reproduction's report rows come from every run of the
directory, not only those of the last call."""

from __future__ import annotations

import io

from experiments import reproduce
from experiments.progress import Progress


def test_a_line_per_finished_run_off_a_terminal():
    out = io.StringIO()  # not a terminal
    with Progress(3, stream=out) as bar:
        bar.done("p1-cmaes-s0", "J=3.153")
        bar.failed("p2-cmaes-s0", "boom")
        bar.done("p4-cmaes-s0", "infeasible")
    lines = out.getvalue().splitlines()
    assert len(lines) == 3
    assert lines[0].startswith("[1/3] p1-cmaes-s0: J=3.153 (elapsed ")
    assert lines[1].startswith("[2/3] p2-cmaes-s0 failed: boom")
    assert lines[2].startswith("[3/3] p4-cmaes-s0: infeasible") and lines[2].endswith("done)")


def test_disabled_progress_prints_nothing():
    out = io.StringIO()
    with Progress(2, enabled=False, stream=out) as bar:
        bar.done("a", "J=1")
    assert out.getvalue() == ""


def _row(problem, optimiser="cmaes", seed=0, variant="joint", T=1.0):
    return {"problem": problem, "optimiser": optimiser, "seed": seed, "variant": variant, "T": T}


def test_report_rows_keep_every_problem_latest_first_in_paper_order():
    rows = [
        _row("p2"),
        _row("p1", T=3.3),
        _row("p7-carry"),
        _row("p2", variant="two-step"),
        _row("p1", T=3.2),  # a later run of p1 replaces the earlier one
    ]
    out = reproduce.report_rows(rows)
    assert [(r["problem"], r["variant"]) for r in out] == [
        ("p1", "joint"),
        ("p2", "joint"),
        ("p2", "two-step"),
        ("p7-carry", "joint"),
    ]
    assert out[0]["T"] == 3.2


def test_the_search_prints_a_line_now_and_then_off_a_terminal_and_none_on_one(monkeypatch):
    from experiments import progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(progress, "PIPED_EVERY", 0.0)  # a line at every report
    log, tty = io.StringIO(), Terminal()
    for stream in (log, tty):
        say = progress.search_printer("search", 300, stream)
        say(100, "best T=5.2s")
        say(300, "best T=5.1s")
    lines = log.getvalue().splitlines()
    assert [line.split(" (elapsed")[0] for line in lines] == [
        "search: 100/300 evaluations, best T=5.2s", "search: 300/300 evaluations, best T=5.1s"]
    assert tty.getvalue() == ""
    monkeypatch.setattr(progress, "PIPED_EVERY", 1e9)  # within the interval: nothing more
    say = progress.search_printer("search", 300, log)
    say(1, "x")
    assert log.getvalue().splitlines() == lines
