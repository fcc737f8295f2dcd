"""Plots and score tables of a sweep: reward curves over seeds, final scores per optimiser.

``wmm-rpa plot DIR`` reads ``DIR/runs.jsonl`` (:mod:`experiments.sweep`) and writes

- ``DIR/curves_evaluations.png``, ``DIR/curves_time.png``: the best cost so far against the
  evaluations and against the wall time, one panel per problem, one line per optimiser: the
  median over the seeds with the interquartile band. A finished run keeps its final value up to
  the longest run of its group. The cost axis is symmetric-log: linear over the feasible
  costs (J, seconds), logarithmic above, where the infeasible candidates' graded costs lie
  (``wmm_gym.rpa.constraints.INFEASIBLE_COST`` and up, dashed line).
- ``DIR/scores.md``: per problem and optimiser, the runs, the feasibility rate and the median,
  best and worst final score J of the feasible runs (J = T for minimum-time problems), the
  median T and run time.

Matplotlib is imported when a plot is drawn, with the Agg backend.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.sweep import RUNS_FILE, read_runs
from wmm_gym.rpa.constraints import INFEASIBLE_COST

GRID_POINTS = 200
"""Points of the common axis the curves of a group are resampled on."""

CURVES = {"evaluations": "evaluations", "time": "wall time (s)"}
"""The x axes of the reward curves: name -> axis label."""


def panel_name(row: Mapping[str, Any]) -> str:
    """The panel of a row: its problem (file stem of a path)."""
    return str(row.get("problem_id") or Path(str(row["problem"])).stem)


def line_name(row: Mapping[str, Any]) -> str:
    """The line of a row: its optimiser, with the variant when it is not ``"joint"``."""
    variant = row.get("variant", "joint")
    return str(row["optimiser"]) + ("" if variant == "joint" else f" ({variant})")


def groups(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, list[Mapping[str, Any]]]]:
    """``{panel: {line: [rows]}}`` in first-seen order."""
    out: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    for row in rows:
        out.setdefault(panel_name(row), {}).setdefault(line_name(row), []).append(row)
    return out


def _costs(history: Mapping[str, Any]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in history["best_cost"]], dtype=float)


def resample(x: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The step function ``y`` (K,) recorded at increasing ``x`` (K,), read at ``grid`` (G,):
    the last value recorded at or before each grid point (``nan`` before the first), the last
    value after the end."""
    index = np.searchsorted(np.asarray(x, dtype=float), grid, side="right") - 1
    out = np.asarray(y, dtype=float)[np.maximum(index, 0)]
    out[index < 0] = np.nan
    return out


def axis_grid(runs: Sequence[Mapping[str, Any]], axis: str) -> np.ndarray:
    """A common (G,) geometric axis from the first record of any run to the end of the longest."""
    key = "evaluations" if axis == "evaluations" else "wall_time"
    firsts = [float(r["history"][key][0]) for r in runs if r["history"][key]]
    lasts = [float(r["history"][key][-1]) for r in runs if r["history"][key]]
    low = max(min(firsts), 1.0 if axis == "evaluations" else 1e-4)
    high = max(max(lasts), low * (1 + 1e-9))
    return np.geomspace(low, high, GRID_POINTS)


def band(runs: Sequence[Mapping[str, Any]], axis: str) -> tuple[np.ndarray, np.ndarray]:
    """``grid (G,)`` and the ``(3, G)`` 25th, 50th and 75th percentiles of the runs' best costs
    (``nan`` where no run has a value yet)."""
    grid = axis_grid(runs, axis)
    key = "evaluations" if axis == "evaluations" else "wall_time"
    curves = np.array([resample(r["history"][key], _costs(r["history"]), grid) for r in runs])
    stats = np.full((3, len(grid)), np.nan)
    some = np.isfinite(curves).any(axis=0)
    if some.any():
        stats[:, some] = np.nanpercentile(curves[:, some], [25, 50, 75], axis=0)
    return grid, stats


def _symlog_limits(values: np.ndarray) -> dict[str, float] | None:
    """symlog parameters: linear up to just above the feasible costs, log above; None when the
    panel has no feasible cost (then a plain log axis)."""
    finite = values[np.isfinite(values)]
    feasible = finite[finite < INFEASIBLE_COST]
    if feasible.size == 0:
        return None
    low, high = float(feasible.min()), float(feasible.max())
    pad = max(0.08 * (high - low), 0.02 * high, 1e-3)
    bottom, linthresh = max(low - pad, 0.0), high + pad
    top = float(finite.max())
    decades = math.log10(top / linthresh) if top > linthresh else 0.0
    visible = 1.0 - bottom / linthresh
    linscale = max(1.0, 1.5 * decades) / max(visible, 1e-3)
    return {
        "bottom": bottom,
        "top": max(top * 1.3, linthresh * 1.05),
        "linthresh": linthresh,
        "linscale": linscale,
    }


def _cost_axis(ax: Any, values: np.ndarray) -> None:
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator

    limits = _symlog_limits(values)
    finite = values[np.isfinite(values)]
    if limits is None:
        if finite.size and finite.min() > 0:
            ax.set_yscale("log")
        return
    ax.set_yscale("symlog", linthresh=limits["linthresh"], linscale=limits["linscale"])
    ax.set_ylim(limits["bottom"], limits["top"])
    linear = MaxNLocator(nbins=5).tick_values(limits["bottom"], limits["linthresh"])
    linear = [t for t in linear if limits["bottom"] <= t <= limits["linthresh"]]
    decades = [
        10.0**k
        for k in range(
            math.ceil(math.log10(limits["linthresh"] * 1.5)),
            math.floor(math.log10(limits["top"])) + 1,
        )
    ]
    ax.yaxis.set_major_locator(FixedLocator(linear + decades))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(_tick_label))
    if limits["top"] > INFEASIBLE_COST:
        ax.axhline(INFEASIBLE_COST, color="0.5", lw=0.8, ls="--")
        ax.annotate(
            "infeasible above",
            (0.99, INFEASIBLE_COST),
            xycoords=("axes fraction", "data"),
            ha="right",
            va="top",
            fontsize=7,
            color="0.4",
        )


def cost_unit(row: Mapping[str, Any]) -> str:
    """The unit of a run's cost axis: ``"T, s"`` for a minimum-time problem (alpha = 0), ``"J of
    eq. (7)"`` otherwise (a weighted sum of time and effort); ``"J"`` when the problem cannot be
    loaded any more."""
    from experiments.solution_io import load_problem

    try:
        alpha = load_problem(str(row["problem"])).cost.alpha
    except (ValueError, OSError):
        return "J"
    return "T, s" if alpha == 0 else "J of eq. (7)"


def _tick_label(value: float, _: Any = None) -> str:
    """Plain numbers on log axes: 1, 10, 100, 1000, 1e+04 ... and 0.01 s."""
    return f"{value:g}"


def plot_curves(rows: Sequence[Mapping[str, Any]], path: Path | str, axis: str) -> Path:
    """Draw the reward curves of ``rows`` against ``axis`` (``"evaluations"`` or ``"time"``)
    into the PNG ``path``: one panel per problem, median and interquartile band per line."""
    import matplotlib.pyplot as plt

    fig = curves_figure(rows, axis)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def curves_figure(rows: Sequence[Mapping[str, Any]], axis: str) -> Any:
    """The figure of :func:`plot_curves` (pyplot, Agg backend; the caller closes it)."""
    if axis not in CURVES:
        raise ValueError(f"unknown curve axis {axis!r}; available: {', '.join(CURVES)}")
    from experiments.solution_io import use_agg

    use_agg()
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter

    panels = groups(rows)
    lines = list(dict.fromkeys(line_name(r) for r in rows))
    colours = {name: plt.get_cmap("tab10")(i % 10) for i, name in enumerate(lines)}
    n = len(panels)
    cols = min(n, 3)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(4.6 * cols, 3.5 * nrows), squeeze=False, constrained_layout=True
    )
    for ax, (panel, by_line) in zip(axes.flat, panels.items(), strict=False):
        values = []
        for name, runs in by_line.items():
            grid, (q25, q50, q75) = band(runs, axis)
            colour = colours[name]
            if len(runs) > 1:
                ax.fill_between(grid, q25, q75, color=colour, alpha=0.2, lw=0, step="post")
            ax.step(grid, q50, where="post", color=colour, lw=1.6, label=f"{name} (n={len(runs)})")
            values.append(np.concatenate([q25, q50, q75]))
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(FuncFormatter(_tick_label))
        ax.xaxis.set_minor_formatter(NullFormatter())
        _cost_axis(ax, np.concatenate(values))
        ax.set_title(panel)
        ax.set_xlabel(CURVES[axis])
        ax.set_ylabel(f"best cost so far ({cost_unit(next(iter(by_line.values()))[0])})")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    seeds = max(len(runs) for by_line in panels.values() for runs in by_line.values())
    fig.suptitle(
        f"best cost against {CURVES[axis]}: "
        + ("median over seeds, interquartile band" if seeds > 1 else "one run per line")
    )
    return fig


def _finals(runs: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    return np.array(
        [float(r[key]) for r in runs if r["feasible"] and r[key] is not None], dtype=float
    )


def score_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per problem and line: ``runs``, ``feasible`` count, ``rate``, the ``median``, ``best`` and
    ``worst`` final J of the feasible runs (``nan`` if none), ``median_T`` and the median run
    time ``median_wall_time`` (s)."""
    out = []
    for panel, by_line in groups(rows).items():
        for name, runs in by_line.items():
            J = _finals(runs, "J")
            T = _finals(runs, "T")
            wall = np.array([float(r.get("wall_time") or np.nan) for r in runs])
            out.append(
                {
                    "problem": panel,
                    "optimiser": name,
                    "runs": len(runs),
                    "feasible": int(J.size),
                    "rate": J.size / len(runs),
                    "median": float(np.median(J)) if J.size else math.nan,
                    "best": float(J.min()) if J.size else math.nan,
                    "worst": float(J.max()) if J.size else math.nan,
                    "median_T": float(np.median(T)) if T.size else math.nan,
                    "median_wall_time": float(np.nanmedian(wall))
                    if np.isfinite(wall).any()
                    else math.nan,
                    "budget": sorted({int(r["budget"]) for r in runs}),
                }
            )
    return out


def _cell(value: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(value) else f"{value:.{digits}f}"


def scores_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The final-score table (see :func:`score_rows`) as markdown; the best median per problem
    in bold."""
    table = score_rows(rows)
    best = {}
    for line in table:
        if math.isfinite(line["median"]):
            best[line["problem"]] = min(best.get(line["problem"], math.inf), line["median"])
    text = [
        "| problem | optimiser | budget | runs | feasible | median J | best J | worst J "
        "| median T (s) | median run time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for line in table:
        median = _cell(line["median"])
        if math.isfinite(line["median"]) and line["median"] == best[line["problem"]]:
            median = f"**{median}**"
        text.append(
            f"| {line['problem']} | {line['optimiser']} "
            f"| {', '.join(map(str, line['budget']))} | {line['runs']} "
            f"| {line['feasible']}/{line['runs']} ({100 * line['rate']:.0f}%) | {median} "
            f"| {_cell(line['best'])} | {_cell(line['worst'])} | {_cell(line['median_T'])} "
            f"| {_cell(line['median_wall_time'], 1)} |"
        )
    note = (
        "\nScores are the final J of the feasible runs (J = T for minimum-time problems); "
        "median, best and worst over those runs. Bold: the best median of each problem.\n"
    )
    return "\n".join(text) + "\n" + note


def plot_runs(
    rows: Sequence[Mapping[str, Any]],
    out_dir: Path | str,
    *,
    curves: Sequence[str] = tuple(CURVES),
) -> list[Path]:
    """Write ``curves_<axis>.png`` for each axis of ``curves`` and ``scores.md`` into
    ``out_dir``; return their paths."""
    if not rows:
        raise ValueError("no finished runs to plot")
    out = Path(out_dir)
    paths = [plot_curves(rows, out / f"curves_{axis}.png", axis) for axis in curves]
    scores = out / "scores.md"
    scores.write_text(scores_markdown(rows))
    return [*paths, scores]


def plot_sweep(directory: Path | str) -> list[Path]:
    """The plots and score table of the sweep in ``directory`` (its ``runs.jsonl``)."""
    directory = Path(directory)
    path = directory / RUNS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no sweep results {str(path)!r} (run 'wmm-rpa sweep' first)")
    rows = read_runs(path, repair=False).rows
    if not rows:
        raise ValueError(f"{path}: no finished runs to plot")
    return plot_runs(rows, directory)
