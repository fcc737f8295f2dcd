"""Reproduction of the paper's section 6: its problems, a report and a table beside its scores.

``wmm-rpa reproduce`` runs every problem of PROBLEMS.md (:data:`PAPER_PROBLEMS`) and p7-carry
(:data:`REPRODUCED_PROBLEMS`) with one optimiser and seed, plus the paper's two-step variant of
Problem 2 (section 6.2), through the
sweep machinery (:mod:`experiments.sweep`): the runs go to ``DIR/runs.jsonl`` as they finish, so
a rerun skips the problems already solved. It then writes, for every run, ``DIR/<run>/``
(``solution.json`` and the solution figures, as ``wmm-rpa solve`` does), the reward curves
(:mod:`experiments.plots`), ``DIR/table.md`` and ``DIR/table.csv`` (our scores beside the
paper's, ``Problem.reference``) and ``DIR/report.md`` (the table and every figure).

The two-step variant (:func:`run_two_step`) searches sub-blocks of x (the layout of
:class:`wmm_gym.rpa.profiles.Layout`) through :class:`FixedBlocks`, an evaluator that holds the other
coordinates fixed: step 1 frees the motion profile and the platform nodes while the arms follow
the initial guess's arm path; step 2 frees the motion profile and the arm nodes along step 1's
platform path. The paper's step 1 plans the platform *alone* (no arms at all); this project's
models always carry the arms, so step 1 here moves the whole robot with the arms on their
initial path, and its T is not the paper's 4.05 s "platform alone" score.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments import sweep
from experiments.solution_io import (
    SOLUTION_FILE,
    json_number,
    load_problem,
    read_solution,
    reference_record,
    render_figures,
    render_refined_figure,
    replay_mismatch,
    solution_record,
    write_json,
)

PAPER_PROBLEMS = ("p1", "p2", "p3", "p3-et", "p4", "p4-zmp", "p5a", "p5b", "p6", "p7")
"""The problems of the paper's section 6, in its order (ids of PROBLEMS.md)."""

DEFAULT_OPTIMISER = "cmaes"
"""The method of the reproduction (and the default of ``wmm-rpa solve``)."""

REPRODUCED_PROBLEMS = (*PAPER_PROBLEMS, "p7-carry")
"""What ``wmm-rpa reproduce`` runs by default: the paper's problems and ``p7-carry``, the
project's feasible variant of p7 (p7's goal posture needs more torque at rest than wmm3 has)."""

MEASURED_RATES: dict[str, float] = {
    "p1": 1550.0,
    "p2": 834.0,
    "p3": 723.0,
    "p3-et": 834.0,
    "p4": 960.0,
    "p4-zmp": 768.0,
    "p5a": 826.0,
    "p5b": 814.0,
    "p6": 303.0,
    "p7": 384.0,
    "p7-carry": 708.0,
}
"""Evaluations per second of cmaes on each problem (3000 evaluations from the initial guess,
one process with about a whole core of the 2-core development machine, load 1.2 to 1.6)."""

TARGET_SECONDS: dict[str, float] = {
    "p1": 35.0,
    "p2": 50.0,
    "p3": 50.0,
    "p3-et": 50.0,
    "p4": 50.0,
    "p4-zmp": 50.0,
    "p5a": 55.0,
    "p5b": 55.0,
    "p6": 85.0,
    "p7": 55.0,
    "p7-carry": 55.0,
}
"""Planned search time of each problem (s, one worker with a whole core); the two-step variant
gets p2's. The sum is 640 s. Measured: budgets planned for 760 s took 15 min of wall time on the
2-core machine shared with other jobs (load 3 to 4; 929 s of CPU), so these take about 13 min
there and about 7 min on 2 free cores."""

DEFAULT_BUDGETS: dict[str, int] = {
    p: int(5000 * max(1, round(MEASURED_RATES[p] * TARGET_SECONDS[p] / 5000)))
    for p in REPRODUCED_PROBLEMS
}
"""Evaluations per problem of the default reproduction: the planned time at the measured rate,
rounded to a multiple of 5000 (``--budget-scale`` multiplies them)."""

FALLBACK_BUDGET = 50_000
"""Budget of a problem outside :data:`DEFAULT_BUDGETS` (a user's file given to ``--problems``)."""

TWO_STEP_PROBLEM = "p2"
"""The problem of the two-step variant (section 6.2)."""

STEP1_SHARE = 0.25
"""Share of the budget spent by step 1 of the two-step variant (the paper: 29 s of 29 + 92 s)."""

PAPER_TWO_STEP = {"platform": 4.05, "arms": 7.26}
"""The paper's scores of the two-step variant (section 6.2, s): the platform alone after step 1,
the whole robot after step 2. References for the table only."""


# --------------------------------------------------------------------------------------------
# The two-step variant
# --------------------------------------------------------------------------------------------


def _indices(*blocks: slice) -> np.ndarray:
    return np.concatenate([np.arange(b.start, b.stop) for b in blocks]).astype(np.intp)


class FixedBlocks:
    """An evaluator over some coordinates of x, the others held at ``x_fixed``.

    Parameters
    ----------
    evaluator : the evaluator of the whole x (``dim``, ``evaluate``, ``problem``).
    free : (k,) indices of the coordinates searched, into x (d,).
    x_fixed : (d,) in [-1, 1], the values of the other coordinates; ``x_fixed[free]`` is the
        initial guess.

    ``evaluate(Z)`` with ``Z`` (B, k) evaluates ``embed(Z)`` (B, d): the same graded cost, T, J,
    feasibility and margins as the full evaluator at those points.
    """

    def __init__(self, evaluator: Any, free: np.ndarray, x_fixed: np.ndarray):
        self.base = evaluator
        self.problem = evaluator.problem
        self.free = np.asarray(free, dtype=np.intp)
        self.x_fixed = np.clip(np.asarray(x_fixed, dtype=float), -1.0, 1.0)
        if self.x_fixed.shape != (evaluator.dim,):
            raise ValueError(f"x_fixed has shape {self.x_fixed.shape}; expected ({evaluator.dim},)")
        if len(self.free) == 0 or len(set(self.free.tolist())) != len(self.free):
            raise ValueError(f"free must list distinct coordinates, got {self.free.tolist()}")
        self.dim = len(self.free)

    def initial_guess(self) -> np.ndarray:
        return self.x_fixed[self.free].copy()

    def embed(self, Z: np.ndarray) -> np.ndarray:
        """(B, d) points of the whole box for ``Z`` (B, k) (or (k,) -> (d,))."""
        Z = np.asarray(Z, dtype=float)
        X = np.repeat(self.x_fixed[None], len(np.atleast_2d(Z)), axis=0)
        X[:, self.free] = np.atleast_2d(Z)
        return X[0] if Z.ndim == 1 else X

    def evaluate(self, Z: np.ndarray) -> Any:
        return self.base.evaluate(self.embed(Z))


def two_step_blocks(layout: Any) -> tuple[np.ndarray, np.ndarray]:
    """Indices of x searched by step 1 (motion, platform nodes, MPP end-effector variables) and
    step 2 (motion, arm nodes, MPP final arm configuration)."""
    return (
        _indices(layout.motion, layout.platform, layout.goal_ee),
        _indices(layout.motion, layout.arm, layout.goal_arm),
    )


def _step_record(name: str, frees: str, result: Any, x: np.ndarray) -> dict[str, Any]:
    return {
        "step": name,
        "free": frees,
        "T": json_number(result.T),
        "J": json_number(result.J),
        "cost": json_number(result.cost),
        "feasible": bool(result.feasible),
        "evaluations": int(result.evaluations),
        "wall_time": float(result.wall_time),
        "x": [float(v) for v in x],
    }


def run_two_step(spec: sweep.RunSpec) -> dict[str, Any]:
    """Section 6.2's two-step variant as one sweep run (variant ``"two-step"``).

    Step 1 spends ``round(STEP1_SHARE * budget)`` evaluations on the motion profile and the
    platform path, the arms on the initial guess's path; step 2 the rest on the motion profile
    and the arm path, from step 1's best point, its platform path fixed. The row's result is
    step 2's (x the whole vector), its history the two steps end to end; ``steps`` holds each
    step's record.
    """
    import optimisers

    evaluator = sweep.cached_evaluator(spec.problem)
    budget1 = min(max(1, round(STEP1_SHARE * spec.budget)), spec.budget - 1)
    if budget1 < 1:
        raise ValueError(f"the two-step variant needs a budget >= 2, got {spec.budget}")
    free1, free2 = two_step_blocks(evaluator.parametrisation.layout)
    options = dict(spec.options)
    step1 = FixedBlocks(evaluator, free1, evaluator.initial_guess())
    result1 = optimisers.minimize(spec.optimiser, step1, budget=budget1, seed=spec.seed, **options)
    x1 = step1.embed(result1.x)
    step2 = FixedBlocks(evaluator, free2, x1)
    result2 = optimisers.minimize(
        spec.optimiser, step2, budget=spec.budget - budget1, seed=spec.seed, **options
    )
    x2 = step2.embed(result2.x)
    h1, h2 = result1.history, result2.history
    history = optimisers.History(
        evaluations=np.concatenate([h1.evaluations, h2.evaluations + result1.evaluations]),
        wall_time=np.concatenate([h1.wall_time, h2.wall_time + result1.wall_time]),
        best_cost=np.minimum.accumulate(np.concatenate([h1.best_cost, h2.best_cost])),
        best_T=np.concatenate([h1.best_T, h2.best_T]),
    )
    combined = optimisers.Result(
        x=x2,
        cost=result2.cost,
        T=result2.T,
        J=result2.J,
        feasible=result2.feasible,
        evaluations=result1.evaluations + result2.evaluations,
        wall_time=result1.wall_time + result2.wall_time,
        history=history,
        optimiser=spec.optimiser,
        seed=spec.seed,
        problem_id=result2.problem_id,
        options=result2.options,
    )
    steps = [
        _step_record("platform", "motion + platform nodes", result1, x1),
        _step_record("arms", "motion + arm nodes", result2, x2),
    ]
    return sweep.result_row(spec, combined, steps=steps)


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
    """Folder name of a run in the reproduction directory: the problem, with ``-two-step``."""
    stem = Path(str(row["problem"])).stem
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


def write_run_outputs(row: Mapping[str, Any], out_dir: Path) -> RunOutputs:
    """``out_dir/<label>/solution.json`` and the solution figures of one row (skipped when the
    folder already holds the solution of the same x and its figures)."""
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
    record.update(_refinement(evaluator, row))
    write_json(directory / SOLUTION_FILE, record)
    trajectory = evaluator.trajectory(np.asarray(row["x"]))
    figures = tuple(render_figures(problem, trajectory, directory))
    if record["refined"]["stage"] != "rpa":
        figures += (render_refined_figure(evaluator.problem, record, directory),)
    index.write_text("\n".join(str(f.relative_to(directory)) for f in figures) + "\n")
    return RunOutputs(label, directory, figures, replay_mismatch(record), record["refined"])


def _refinement(evaluator: Any, row: Mapping[str, Any]) -> dict[str, Any]:
    """The ``rpa``, ``refined`` and ``trajectory`` keys of a row's record: the joint runs'
    feasible candidates refined (``optimisers.refine``), the others kept as they are."""
    import optimisers
    from experiments.solution_io import refinement_record, unrefined_record
    from wmm_gym.refine.pipeline import rpa_motion

    x = np.asarray(row["x"], dtype=float)
    if row["feasible"] and row.get("variant", "joint") == "joint":
        return refinement_record(optimisers.refine(evaluator, x))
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
        f"| step 1: motion + platform path (arms on the initial path) "
        f"| {_fmt(steps['platform']['T'])} | {steps['platform']['evaluations']} "
        f"| {_fmt(PAPER_TWO_STEP['platform'])} (platform alone, no arms) |\n"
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
            "Step 1 here moves the whole robot, its arms on the initial guess's path (this "
            "project's models always carry the arms); the paper's step 1 plans the platform "
            "alone (4.05 s).",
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
    """
    start = time.perf_counter()
    out = Path(out_dir)
    specs = reproduction_specs(problems, budget_scale=budget_scale, optimiser=optimiser, seed=seed)
    specs.sort(key=lambda s: -_planned_seconds(s))  # longest first: the best packing
    sweep.validate(specs)
    summary = sweep.run_sweep(specs, out, workers=workers, scheduler=scheduler, progress=progress)
    by_key = {sweep.row_key(r): r for r in sweep.read_runs(out / sweep.RUNS_FILE).rows}
    rows = tuple(by_key[s.key()] for s in _paper_order(specs) if s.key() in by_key)
    outputs = {}
    if figures:
        for result in _map(write_run_outputs, rows, out, workers=workers):
            outputs[result.label] = result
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


def _map(function: Any, rows: Sequence[Any], out: Path, *, workers: int) -> list[Any]:
    """``[function(row, out) for row in rows]``, in ``workers`` local processes when > 1."""
    if workers <= 1 or len(rows) <= 1:
        return [function(row, out) for row in rows]
    with sweep.single_threaded_children(), sweep.spawn_pool(min(workers, len(rows))) as pool:
        return list(pool.map(function, rows, [out] * len(rows)))


def _planned_seconds(spec: sweep.RunSpec) -> float:
    """Expected duration of a run (s) at :data:`MEASURED_RATES` (1000 evaluations/s if unknown)."""
    return spec.budget / MEASURED_RATES.get(Path(spec.problem).stem, 1000.0)


def _paper_order(specs: Sequence[sweep.RunSpec]) -> list[sweep.RunSpec]:
    order = {p: i for i, p in enumerate(PAPER_PROBLEMS)}
    return sorted(
        specs,
        key=lambda s: (order.get(Path(s.problem).stem, len(order)), s.variant != "joint"),
    )
