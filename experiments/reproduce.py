"""Reproduction of the paper's section 6: its problems, a report and a table beside its scores.

``wmm-rpa reproduce`` runs every problem of PROBLEMS.md (:data:`PAPER_PROBLEMS`) and p7-carry
(:data:`REPRODUCED_PROBLEMS`) with one optimiser and seed, plus the paper's two-step variant of
Problem 2 (section 6.2), through the
sweep machinery (:mod:`experiments.sweep`): the runs go to ``DIR/runs.jsonl`` as they finish, so
a rerun skips the problems already solved. It then writes, for every run, ``DIR/<run>/``
(``solution.json`` and the solution figures, as ``wmm-rpa solve`` does), the reward curves
(:mod:`experiments.plots`), ``DIR/table.md`` and ``DIR/table.csv`` (our scores beside the
paper's, ``Problem.reference``) and ``DIR/report.md`` (the table and every figure).

The two-step variant is :mod:`experiments.two_step`: step 1 plans the platform alone (its arm a
locked payload), step 2 the arms along that platform path.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments import sweep
from experiments.defaults import (
    DEFAULT_BUDGETS,
    DEFAULT_OPTIMISER,
    FALLBACK_BUDGET,
    MEASURED_RATES,
    PAPER_PROBLEMS,
    REPRODUCED_PROBLEMS,
)
from experiments.solution_io import (
    SOLUTION_FILE,
    load_problem,
    read_solution,
    reference_record,
    render_solution,
    replay_mismatch,
    safe_name,
    solution_record,
    write_json,
)

TWO_STEP_PROBLEM = "p2"
"""The problem of the two-step variant (section 6.2)."""


PAPER_TWO_STEP = {"platform": 4.05, "arms": 7.26}
"""The paper's scores of the two-step variant (section 6.2, s): the platform alone after step 1,
the whole robot after step 2. References for the table only."""


# --------------------------------------------------------------------------------------------
# The reproduction
# --------------------------------------------------------------------------------------------


def scaled_budget(problem: str, scale: float) -> int:
    """The default budget of ``problem`` times ``scale``, at least 2 evaluations."""
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"budget scale must be a positive number, got {scale}")
    return max(2, round(DEFAULT_BUDGETS.get(problem, FALLBACK_BUDGET) * scale))


def reproduction_specs(
    problems: Sequence[str] = REPRODUCED_PROBLEMS,
    *,
    budget_scale: float = 1.0,
    optimiser: str = DEFAULT_OPTIMISER,
    seed: int = 0,
) -> list[sweep.RunSpec]:
    """One joint run per problem, plus the two-step variant when p2 is among them."""
    specs = [
        sweep.RunSpec(sweep.canonical_problem(p), optimiser, seed, scaled_budget(p, budget_scale))
        for p in problems
    ]
    if TWO_STEP_PROBLEM in problems:
        budget = scaled_budget(TWO_STEP_PROBLEM, budget_scale)
        specs.append(sweep.RunSpec(TWO_STEP_PROBLEM, optimiser, seed, budget, "two-step"))
    return specs


def run_label(row: Mapping[str, Any]) -> str:
    """Folder name of a run in the reproduction directory: the problem, with ``-two-step``
    (made safe: a row of a tampered ``runs.jsonl`` never names a folder outside)."""
    stem = safe_name(Path(str(row["problem"])).stem)
    return stem if row.get("variant", "joint") == "joint" else f"{stem}-{row['variant']}"


@dataclass(frozen=True)
class RunOutputs:
    """What :func:`write_run_outputs` wrote for one row: its folder, figure paths and, when a
    fresh evaluation of its x disagrees with the run (the library changed), why."""

    label: str
    directory: Path
    figures: tuple[Path, ...]
    replay_note: str = ""
    refined: dict[str, Any] | None = None  # the record's "refined" scores (T, J, stage, reason)


def write_run_outputs(row: Mapping[str, Any], out_dir: Path, *,
                      max_seconds: float | None = None, progress: bool = False) -> RunOutputs:
    """``out_dir/<label>/solution.json`` and the solution figures of one row (skipped when the
    folder already holds the solution of the same x and its figures). ``max_seconds``: a
    wall-clock cap on the refinement (default none); ``progress``: a line per refinement step
    on stderr."""
    label = run_label(row)
    directory = out_dir / label
    index = directory / "figures.txt"
    if (directory / SOLUTION_FILE).is_file() and index.is_file():
        try:
            saved = read_solution(directory)
        except (ValueError, FileNotFoundError):
            saved = {"x": None}
        figures = tuple(directory / name for name in index.read_text().split())
        if saved["x"] == row["x"] and all(f.is_file() for f in figures) and "refined" in saved:
            return RunOutputs(
                label, directory, figures, replay_mismatch(saved), saved.get("refined")
            )
    from wmm_gym.rpa.evaluator import Evaluator

    problem = load_problem(row["problem"])
    evaluator = Evaluator(problem)
    extra = {"variant": row.get("variant", "joint")}
    if "steps" in row:
        extra["steps"] = row["steps"]
    record = solution_record(problem, evaluator, row, budget=row["budget"], **extra)
    report = None
    if progress:
        from experiments.progress import step_printer

        report = step_printer(f"{label} refine")
    record.update(_refinement(evaluator, row, max_seconds=max_seconds, report=report))
    write_json(directory / SOLUTION_FILE, record)
    figures = tuple(render_solution(problem, evaluator, record, directory, animation=False))
    index.write_text("\n".join(str(f.relative_to(directory)) for f in figures) + "\n")
    return RunOutputs(label, directory, figures, replay_mismatch(record), record["refined"])


def _refinement(evaluator: Any, row: Mapping[str, Any], *, max_seconds: float | None = None,
                report: Any = None) -> dict[str, Any]:
    """The ``rpa``, ``refined`` and ``trajectory`` keys of a row's record: the joint runs'
    feasible candidates refined (``optimisers.refine``), the others kept as they are."""
    import optimisers
    from experiments.solution_io import refinement_record, unrefined_record
    from wmm_gym.refine.pipeline import rpa_motion

    x = np.asarray(row["x"], dtype=float)
    if row["feasible"] and row.get("variant", "joint") == "joint":
        return refinement_record(optimisers.refine(evaluator, x, max_seconds=max_seconds,
                                                   report=report))
    why = "not refined: infeasible" if not row["feasible"] else "not refined: two-step variant"
    return unrefined_record(rpa_motion(evaluator, x), row["T"] or math.nan,
                            row["J"] or math.nan, why)


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{float(value):.{digits}f}"


def table_rows(
    rows: Sequence[Mapping[str, Any]], refined: Mapping[str, Any] | None = None
) -> list[dict[str, Any]]:
    """One line per run, ours beside the paper's: the data of ``table.md`` / ``table.csv``.

    ``refined``: {run label: the record's "refined" scores} (RunOutputs.refined): the refined
    T, J and accepted stage beside the RPA search's.
    """
    out = []
    refined = refined or {}
    for row in rows:
        ref_scores = refined.get(run_label(row)) or {}
        problem = load_problem(row["problem"])
        ref = reference_record(problem)
        variant = row.get("variant", "joint")
        out.append(
            {
                "problem": str(problem.id),
                "variant": variant,
                "robot": problem.robot.name,
                "feasible": bool(row["feasible"]),
                "T": row["T"],
                "J": row["J"],
                "refined_T": ref_scores.get("T"),
                "refined_J": ref_scores.get("J"),
                "refined_stage": ref_scores.get("stage"),
                "paper_T": ref["T"] if variant == "joint" else PAPER_TWO_STEP["arms"],
                "paper_J": ref["J"] if variant == "joint" else None,
                "evaluations": row.get("evaluations"),
                "wall_time": row.get("wall_time"),
                "optimiser": row["optimiser"],
                "seed": row["seed"],
                "paper_note": ref["note"] if variant == "joint" else "two-step variant, 29 + 92 s",
            }
        )
    return out


def table_markdown(lines: Sequence[Mapping[str, Any]]) -> str:
    """The comparison table as markdown."""
    head = (
        "| problem | robot | feasible | RPA T (s) | RPA J | refined T (s) | refined J | stage "
        "| paper T (s) | paper J | evaluations | run time (s) | paper's note |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {line['problem']}{'' if line['variant'] == 'joint' else ' ' + line['variant']} "
        f"| {line['robot']} | {'yes' if line['feasible'] else 'no'} | {_fmt(line['T'])} "
        f"| {_fmt(line['J'])} | {_fmt(line.get('refined_T'), 3)} "
        f"| {_fmt(line.get('refined_J'), 3)} | {line.get('refined_stage') or '-'} "
        f"| {_fmt(line['paper_T'])} | {_fmt(line['paper_J'])} "
        f"| {line['evaluations']} | {_fmt(line['wall_time'], 1)} | {line['paper_note']} |\n"
        for line in lines
    )
    return head + body


def table_csv(lines: Sequence[Mapping[str, Any]]) -> str:
    """The comparison table as CSV (empty cells for missing numbers)."""
    buffer = io.StringIO()
    fields = list(lines[0]) if lines else ["problem"]
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for line in lines:
        writer.writerow({k: "" if v is None else v for k, v in line.items()})
    return buffer.getvalue()


def two_step_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """Section 6.2's comparison: the two steps' T and the joint search's, beside the paper's."""
    two = [r for r in rows if r.get("variant") == "two-step"]
    joint = [
        r
        for r in rows
        if r.get("variant", "joint") == "joint" and Path(str(r["problem"])).stem == "p2"
    ]
    if not two:
        return ""
    steps = {s["step"]: s for s in two[0]["steps"]}
    ours_joint = joint[0]["T"] if joint else None
    paper_joint = reference_record(load_problem(TWO_STEP_PROBLEM))["T"]
    return (
        "| search of Problem 2 | T (s) | evaluations | paper T (s) |\n|---|---|---|---|\n"
        f"| step 1: the platform alone (arm a locked payload) "
        f"| {_fmt(steps['platform']['T'])} | {steps['platform']['evaluations']} "
        f"| {_fmt(PAPER_TWO_STEP['platform'])} (platform alone) |\n"
        f"| step 2: motion + arm path (step 1's platform path) | {_fmt(steps['arms']['T'])} "
        f"| {steps['arms']['evaluations']} | {_fmt(PAPER_TWO_STEP['arms'])} |\n"
        f"| joint search (all of x) | {_fmt(ours_joint)} "
        f"| {joint[0]['evaluations'] if joint else '-'} | {_fmt(paper_joint)} |\n"
    )


def report_markdown(
    rows: Sequence[Mapping[str, Any]],
    outputs: Mapping[str, RunOutputs],
    out_dir: Path,
    *,
    elapsed: float | None,
    curves: Sequence[Path] = (),
) -> str:
    """``report.md``: the setting, the table, the two-step comparison, the curves and, for every
    run, its figures."""
    import wmm_gym

    total_time = sum(float(r.get("wall_time") or 0.0) for r in rows)
    total_cpu = sum(float(r.get("cpu_time") or 0.0) for r in rows)
    lines = [
        "# Reproduction of the paper's section 6",
        "",
        f"wmm-gym {wmm_gym.__version__}; optimiser(s) "
        f"{', '.join(sorted({str(r['optimiser']) for r in rows}))}; "
        f"seed(s) {', '.join(sorted({str(r['seed']) for r in rows}))}; "
        f"{len(rows)} runs, {total_time:.0f} s of search in total ({total_cpu:.0f} s of CPU)"
        + (f", {elapsed:.0f} s wall time for this invocation" if elapsed is not None else "")
        + f"; {os.cpu_count()} cores.",
        "",
        "Only Problem 1 is an exact replica of the paper's; the other layouts are inferred "
        "(PROBLEMS.md), so their paper scores are ballpark references. The paper's run times "
        "are on a 1.6 GHz Centrino Duo.",
        "",
        "## Scores",
        "",
        table_markdown(table_rows(rows, {k: o.refined for k, o in outputs.items()})),
    ]
    stale = [f"{label} ({o.replay_note})" for label, o in outputs.items() if o.replay_note]
    if stale:
        lines += [
            "**Warning**: the current library does not reproduce these runs' scores (it changed "
            f"since they ran): {'; '.join(stale)}. Rerun into a fresh directory.",
            "",
        ]
    two = two_step_markdown(rows)
    if two:
        lines += [
            "## Problem 2: the two-step variant (section 6.2)",
            "",
            two,
            "Step 1 plans the platform alone: the robot without arm joints, its arm a rigid "
            "payload locked at the start posture (the links' masses and inertias lumped into "
            "the platform body; the arm's collision shapes dropped). The paper's "
            "platform alone (4.05 s) may leave the arm's mass out.",
            "",
        ]
    if curves:
        lines += ["## Best cost against evaluations", ""]
        lines += [f"![{c.stem}]({c.relative_to(out_dir).as_posix()})" for c in curves] + [""]
    for row in rows:
        label = run_label(row)
        if label not in outputs:
            continue
        problem = load_problem(row["problem"])
        lines += [
            f"## {label}: {problem.description}",
            "",
            f"T = {_fmt(row['T'])} s, J = {_fmt(row['J'])}, "
            f"{'feasible' if row['feasible'] else 'INFEASIBLE'}, {row.get('evaluations')} "
            f"evaluations in {_fmt(row.get('wall_time'), 1)} s. "
            f"Solution: [{label}/{SOLUTION_FILE}]({label}/{SOLUTION_FILE}).",
            "",
        ]
        if outputs[label].replay_note:
            lines += [
                f"**The replay differs**: {outputs[label].replay_note}; the library changed "
                "since this run (the figures show the replay). Rerun into a fresh directory.",
                "",
            ]
        lines += refinement_lines(outputs[label].refined)
        lines += [
            f"![{f.stem}]({f.relative_to(out_dir).as_posix()})" for f in outputs[label].figures
        ]
        lines.append("")
    return "\n".join(lines)


@dataclass(frozen=True)
class Reproduction:
    """What :func:`reproduce` wrote: the report, the tables and the sweep's summary."""

    report: Path
    table_md: Path
    table_csv: Path
    summary: sweep.SweepSummary
    rows: tuple[dict[str, Any], ...]


def reproduce(
    out_dir: Path | str,
    *,
    problems: Sequence[str] = REPRODUCED_PROBLEMS,
    budget_scale: float = 1.0,
    optimiser: str = DEFAULT_OPTIMISER,
    seed: int = 0,
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    figures: bool = True,
    max_seconds: float | None = None,
) -> Reproduction:
    """Run the paper's problems (those not yet in ``out_dir/runs.jsonl``) and write the report.

    Parameters
    ----------
    out_dir : the reproduction directory (created; rerunning resumes it).
    problems : problem ids or files (default: :data:`REPRODUCED_PROBLEMS`).
    budget_scale : factor on :data:`DEFAULT_BUDGETS`.
    optimiser, seed : the method and its seed.
    workers, scheduler : as :func:`experiments.sweep.run_sweep`.
    progress : show a progress bar.
    figures : render every run's figures (the report links them).
    max_seconds : a wall-clock cap on each refinement (default none: the refinement's work
        budgets alone, so the report is the same on any machine).
    """
    start = time.perf_counter()
    out = Path(out_dir)
    specs = reproduction_specs(problems, budget_scale=budget_scale, optimiser=optimiser, seed=seed)
    specs.sort(key=lambda s: -_planned_seconds(s))  # longest first: the best packing
    sweep.validate(specs)
    summary = sweep.run_sweep(specs, out, workers=workers, scheduler=scheduler, progress=progress)
    rows = report_rows(sweep.read_runs(out / sweep.RUNS_FILE).rows)
    outputs = {}
    if figures:
        if progress:
            print(f"refining and writing the figures of {len(rows)} runs ...", file=sys.stderr,
                  flush=True)
        t_fig = time.perf_counter()
        write = functools.partial(write_run_outputs, max_seconds=max_seconds,
                                  progress=progress)
        for k, result in enumerate(_map(write, rows, out, workers=workers), 1):
            outputs[result.label] = result
            if progress:
                line = _refined_line(k, len(rows), result, time.perf_counter() - t_fig)
                print(line, file=sys.stderr, flush=True)
    from experiments import plots

    written = plots.plot_runs(list(rows), out, curves=("evaluations",)) if rows else []
    curves = [p for p in written if p.suffix == ".png"]
    lines = table_rows(rows, {k: o.refined for k, o in outputs.items()})
    table_md = out / "table.md"
    table_md.write_text(table_markdown(lines) + "\n" + two_step_markdown(rows))
    table_path = out / "table.csv"
    table_path.write_text(table_csv(lines))
    report = out / "report.md"
    report.write_text(
        report_markdown(rows, outputs, out, elapsed=time.perf_counter() - start, curves=curves)
    )
    return Reproduction(report, table_md, table_path, summary, rows)


def _map(function: Any, rows: Sequence[Any], out: Path, *, workers: int):
    """``function(row, out)`` of every row, in ``workers`` local processes when > 1, yielded
    as each finishes (in ``rows``' order in one process)."""
    if workers <= 1 or len(rows) <= 1:
        for row in rows:
            yield function(row, out)
        return
    from concurrent.futures import as_completed

    with sweep.single_threaded_children(), sweep.spawn_pool(min(workers, len(rows))) as pool:
        for done in as_completed([pool.submit(function, row, out) for row in rows]):
            yield done.result()


_STAGE_NAMES = {"rpa": "the RPA candidate", "retimed": "the re-timed motion",
                "collocation": "the collocation"}


def refinement_lines(refined: Mapping[str, Any] | None) -> list[str]:
    """report.md's lines on a run's refinement: the stage accepted and its T, why each later
    stage was not accepted, and the starts refined (route, T per stage, accepted or why not)."""
    if not refined:
        return []
    stage = refined.get("stage", "rpa")
    T = refined.get("T")
    text = f"Refinement: {_STAGE_NAMES.get(stage, stage)} accepted"
    text += f" (T = {T:.4f} s)." if isinstance(T, (int, float)) else "."
    order = list(_STAGE_NAMES)
    later = order[order.index(stage) + 1:] if stage in order else []
    stages = refined.get("stages") or {}
    for name in later:
        why = (stages.get(name) or {}).get("reason")
        if name in stages:
            text += f" {_STAGE_NAMES[name].capitalize()} not accepted: {why or 'no reason given'}."
    if not stages and refined.get("reason"):
        text += f" {refined['reason']}."
    lines = [text, ""]
    starts = refined.get("starts") or []
    if len(starts) > 1:
        lines += ["| start | RPA T (s) | re-timed T (s) | collocation T (s) | accepted |",
                  "|---|---|---|---|---|"]
        for st in starts:
            cells = [_fmt(st.get(f"T_{k}"), 4) for k in ("rpa", "retimed", "collocation")]
            yes = "yes" if st.get("accepted") else f"no: {st.get('reason') or '-'}"
            lines.append(f"| {st.get('start')} | {' | '.join(cells)} | {yes} |")
        lines.append("")
    return lines


def _refined_line(k: int, n: int, result: RunOutputs, seconds: float) -> str:
    """The progress line of a run whose solution and figures are written."""
    r = result.refined or {}
    T = r.get("T")
    score = "not refined" if T is None or r.get("stage") in (None, "rpa") else (
        f"refined T = {T:.3f} s ({r['stage']})")
    return f"[{k}/{n}] {result.label}: {score} (elapsed {seconds:.0f} s)"


def _planned_seconds(spec: sweep.RunSpec) -> float:
    """Expected duration of a run (s) at :data:`MEASURED_RATES` (1000 evaluations/s if unknown)."""
    return spec.budget / MEASURED_RATES.get(Path(spec.problem).stem, 1000.0)


def report_rows(rows: Sequence[Mapping[str, Any]]) -> tuple[Mapping[str, Any], ...]:
    """The rows the report shows: every run of the directory's ``runs.jsonl`` (not only this
    call's, so ``--problems p1`` adds p1 to the report instead of replacing it), the last row
    of each (problem, variant, optimiser, seed), in the paper's order of problems, then others."""
    latest: dict[tuple, Mapping[str, Any]] = {}
    for row in rows:
        latest[(row["problem"], row.get("variant", "joint"), row["optimiser"], row["seed"])] = row
    order = {p: i for i, p in enumerate(PAPER_PROBLEMS)}

    def rank(row: Mapping[str, Any]) -> tuple:
        stem = Path(str(row["problem"])).stem
        return (order.get(stem, len(order)), stem, row.get("variant", "joint") != "joint")

    return tuple(sorted(latest.values(), key=rank))
