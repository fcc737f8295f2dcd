"""Saving a solved problem as JSON and replaying it: what ``wmm-rpa solve`` writes, ``show`` reads.

A solution file records what reproduces and checks the run: the problem (id and source file), the
optimiser, seed and budget, the decision vector ``x`` (d,) in [-1, 1], its travel time ``T`` (s),
cost ``J``, feasibility and every constraint margin (``wmm_gym.rpa.evaluator.CONSTRAINTS``), the
library version and the wall time. Non-finite numbers (an infeasible ``T``, an absent constraint's
infinite margin) are stored as ``null``, so the file is strict JSON.

Replaying rebuilds the evaluator from the problem (its source file when it still exists, else
its id) and evaluates ``x`` again: the evaluator is deterministic, so the replayed ``T`` equals
the stored one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

SOLUTION_FILE = "solution.json"
"""Name of the solution file inside a run directory."""

FORMAT = "wmm-rpa-solution/1"
"""Tag of the solution file format (key ``format``)."""


def json_number(value: Any) -> float | None:
    """``value`` as a float, ``None`` when it is not finite (strict JSON has no nan or inf)."""
    value = float(value)
    return value if math.isfinite(value) else None


def number(value: float | None) -> float:
    """Inverse of :func:`json_number`: ``None`` -> ``nan``."""
    return math.nan if value is None else float(value)


def atomic_write(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same folder, flushed and
    fsynced, then renamed over ``path``. An interruption leaves the old file or the new one,
    never half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a result file is for sharing
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: Path | str, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as indented strict JSON to ``path``, atomically (:func:`atomic_write`)."""
    return atomic_write(path, (json.dumps(data, indent=2, allow_nan=False) + "\n").encode())


def load_problem(spec: Any) -> Any:
    """The :class:`~wmm_gym.tasks.Problem` of an id (``"p2"``) or a problem file path.

    Raises the loader's ``ValueError`` (unknown id, listing the shipped ones; malformed file,
    naming file and field) or ``FileNotFoundError``.
    """
    from wmm_gym.tasks import load_problem as _load

    return _load(os.fspath(spec) if isinstance(spec, os.PathLike) else spec)


def problem_spec(problem: Any) -> str:
    """How to load ``problem`` again: its source file's absolute path if it has one, else its id."""
    source = getattr(problem, "source", "")
    return str(Path(source).resolve()) if source else str(problem.id)


def evaluation_record(evaluator: Any, x: Any) -> dict[str, Any]:
    """Evaluate ``x`` (d,) once: ``cost, T, J, feasible``, ``failed`` (names of the broken
    constraints) and ``margins`` (every constraint's slack, ``null`` when unbounded)."""
    row = evaluator.evaluate(x).row(0)
    return {
        "cost": json_number(row["cost"]),
        "T": json_number(row["T"]),
        "J": json_number(row["J"]),
        "feasible": bool(row["feasible"]),
        "failed": list(row["failed"]),
        "margins": {name: json_number(v) for name, v in row["margins"].items()},
    }


def solution_record(
    problem: Any,
    evaluator: Any,
    run: Mapping[str, Any],
    *,
    budget: int,
    interrupted: bool = False,
    **extra: Any,
) -> dict[str, Any]:
    """The JSON record of a run on ``problem``.

    ``run``: ``optimisers.Result.to_dict()`` or a row of a sweep (keys ``optimiser, options,
    seed, evaluations, x, T, J, cost, feasible, wall_time, history``). ``T``, ``J``, ``cost``
    and ``feasible`` are the optimiser's record of its best candidate; ``evaluation`` is a fresh
    evaluation of ``x`` with every constraint margin. ``extra`` keys are added as they are.
    """
    import numpy as np

    import wmm_gym

    return {
        "format": FORMAT,
        "problem": str(problem.id),
        "problem_source": problem_spec(problem),
        "description": getattr(problem, "description", ""),
        "optimiser": run["optimiser"],
        "options": run.get("options", {}),
        "seed": run["seed"],
        "budget": int(budget),
        "evaluations": run["evaluations"],
        "interrupted": bool(interrupted),
        **extra,
        "x": [float(v) for v in run["x"]],
        "T": run["T"],
        "J": run["J"],
        "cost": run["cost"],
        "feasible": bool(run["feasible"]),
        "evaluation": evaluation_record(evaluator, np.asarray(run["x"], dtype=float)),
        "reference": reference_record(problem),
        "wall_time": run["wall_time"],
        "version": wmm_gym.__version__,
        "history": run["history"],
    }


def reference_record(problem: Any) -> dict[str, Any]:
    """The paper's score of ``problem`` (``T``, ``J`` in s, ``note``), ``null`` where absent."""
    ref = getattr(problem, "reference", None)
    if ref is None:
        return {"T": None, "J": None, "note": ""}
    as_number = lambda v: None if v is None else json_number(v)  # noqa: E731
    return {"T": as_number(ref.T), "J": as_number(ref.J), "note": str(ref.note)}


def replay_mismatch(record: Mapping[str, Any], evaluation: Mapping[str, Any] | None = None) -> str:
    """Why a fresh evaluation of ``record["x"]`` disagrees with the recorded run, or ``""``.

    ``evaluation``: a fresh :func:`evaluation_record` (default: ``record["evaluation"]``, made
    when the record was written). The evaluator is deterministic, so a difference means the
    library changed since the run (or a bug): the saved T is then not what ``show`` draws.
    """
    fresh = record["evaluation"] if evaluation is None else evaluation
    if bool(fresh["feasible"]) != bool(record["feasible"]):
        return (
            f"the run found a {'feasible' if record['feasible'] else 'infeasible'} point, its "
            f"replay is {'feasible' if fresh['feasible'] else 'infeasible'}"
        )
    for key in ("T", "J", "cost"):
        saved, now = number(record[key]), number(fresh[key])
        if math.isfinite(saved) and not math.isclose(saved, now, rel_tol=1e-9, abs_tol=1e-12):
            return f"the run recorded {key} = {saved:.6g}, its replay gives {now:.6g}"
    return ""


def read_solution(directory: Path | str) -> dict[str, Any]:
    """The record in ``directory/solution.json`` (or in the file ``directory`` itself).

    Raises ``FileNotFoundError`` when it is missing and ``ValueError`` when it is not a
    solution file (invalid JSON, or keys ``problem_source`` and ``x`` missing).
    """
    path = Path(directory)
    if path.is_dir():
        path = path / SOLUTION_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no solution file {str(path)!r} (run 'wmm-rpa solve' first)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a valid JSON solution file: {exc}") from None
    missing = [k for k in ("problem", "problem_source", "x") if k not in data]
    if not isinstance(data, dict) or missing:
        raise ValueError(f"{path}: not a wmm-rpa solution file (missing keys {missing})")
    return data


def replay(record: Mapping[str, Any], samples: int | None = None) -> tuple[Any, Any, Any]:
    """``(problem, evaluator, trajectory)`` of a solution record: the evaluator rebuilt from the
    problem's source file (or its id if the file is gone) and ``x`` replayed at its ``T``.

    ``samples``: points of the replayed trajectory (default: the problem's grid).
    """
    from wmm_gym.rpa.evaluator import Evaluator

    source = str(record["problem_source"])
    problem = load_problem(source if Path(source).is_file() else record["problem"])
    evaluator = Evaluator(problem)
    trajectory = evaluator.trajectory(record["x"], samples=samples)
    return problem, evaluator, trajectory


def use_agg() -> None:
    """Select matplotlib's file-only Agg backend, unless pyplot is already in use."""
    import sys

    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")


def render_figures(problem: Any, trajectory: Any, out_dir: Path | str) -> list[Path]:
    """The solution figures of ``trajectory`` in ``out_dir`` (``wmm_gym.envs.render``), their paths."""
    use_agg()
    from wmm_gym.envs import render

    return [Path(p) for p in render.plot_solution_figures(problem, trajectory, Path(out_dir))]


TRAJECTORY_CSV = "trajectory.csv"
"""Name of the refined trajectory's CSV file inside a run directory."""


def trajectory_record(motion: Any) -> dict[str, Any]:
    """``{"t", "q", "qd", "qdd", "tau"}`` of a motion as lists (MODEL.md's column orders)."""
    return {k: getattr(motion, k).tolist() for k in ("t", "q", "qd", "qdd", "tau")}


def refinement_record(refined: Any) -> dict[str, Any]:
    """The keys ``rpa``, ``refined`` and ``trajectory`` of a solution record.

    ``refined``: a :class:`wmm_gym.refine.pipeline.Refined` (``optimisers.refine``'s result).
    ``rpa``: the search's own T and J; ``refined``: T, J, the accepted ``stage``
    ("collocation", "retimed" or "rpa"), the one-line ``reason`` later stages were not
    accepted, and per-stage T, J, verification and seconds; ``trajectory``: the accepted motion
    at uniform times.
    """
    summary = refined.summary()
    stages = {
        name: {k: (json_number(v) if isinstance(v, float) else v) for k, v in s.items()}
        for name, s in summary["stages"].items()
    }
    return {
        "rpa": {"T": json_number(refined.rpa_T), "J": json_number(refined.rpa_J)},
        "refined": {
            "T": json_number(refined.T),
            "J": json_number(refined.J),
            "stage": refined.stage,
            "reason": refined.reason,
            "stages": stages,
        },
        "trajectory": trajectory_record(refined.motion),
    }


def unrefined_record(motion: Any, T: float, J: float, reason: str) -> dict[str, Any]:
    """:func:`refinement_record`'s keys for a run that was not refined (``reason`` says why)."""
    return {
        "rpa": {"T": json_number(T), "J": json_number(J)},
        "refined": {"T": json_number(T), "J": json_number(J), "stage": "rpa", "reason": reason,
                    "stages": {}},
        "trajectory": trajectory_record(motion),
    }


def write_trajectory_csv(path: Path | str, motion: Any, na: int) -> Path:
    """The motion as CSV with a header: ``t``, then q, qd, qdd (x, y, theta, qa1..) and tau
    (tau_R, tau_L, tau_a1..) columns, one row per sample (SI units, radians)."""
    import numpy as np

    qn = ["x", "y", "theta"] + [f"qa{j + 1}" for j in range(na)]
    head = ["t"] + qn + [f"d_{c}" for c in qn] + [f"dd_{c}" for c in qn]
    head += ["tau_R", "tau_L"] + [f"tau_a{j + 1}" for j in range(na)]
    data = np.column_stack([motion.t, motion.q, motion.qd, motion.qdd, motion.tau])
    lines = [",".join(head)] + [",".join(f"{v:.10g}" for v in row) for row in data]
    return atomic_write(path, ("\n".join(lines) + "\n").encode())


def render_refined_figure(problem: Any, record: Mapping[str, Any], out_dir: Path | str) -> Path:
    """``out_dir/refined.png``: the refined trajectory's platform path and torques (solid) with
    the RPA one faintly beside them, from a record's ``trajectory`` and its ``x``'s replay."""
    import numpy as np

    use_agg()
    import matplotlib.pyplot as plt

    from wmm_gym.rpa.evaluator import Evaluator

    ev = Evaluator(problem)
    rpa = ev.trajectory(np.asarray(record["x"], dtype=float), samples=1000)
    tr = {k: np.asarray(v, dtype=float) for k, v in record["trajectory"].items()}
    ref = record.get("refined", {})
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 5))
    for ob in problem.obstacles:
        if ob.kind == "polygon":
            ax0.fill(*np.asarray(ob.vertices).T, color="0.6")
        else:
            ax0.add_patch(plt.Circle(ob.center, ob.radius, color="0.6"))
    W, H = problem.floor
    ax0.plot([0, W, W, 0, 0], [0, 0, H, H, 0], "k-", lw=0.8)
    ax0.plot(rpa.q[:, 0], rpa.q[:, 1], color="C0", alpha=0.3, label=f"RPA, T = {rpa.T:.3f} s")
    ax0.plot(tr["q"][:, 0], tr["q"][:, 1], color="C1",
             label=f"{ref.get('stage', 'refined')}, T = {tr['t'][-1]:.3f} s")
    ax0.set_aspect("equal")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    ax0.set_title(f"{problem.id}: platform path")
    ax0.legend(loc="best", fontsize=8)
    lim = problem.limits
    for j in range(tr["tau"].shape[1]):
        ax1.plot(rpa.t, rpa.tau[:, j], color=f"C{j}", alpha=0.25)
        ax1.plot(tr["t"], tr["tau"][:, j], color=f"C{j}", label=f"tau {j + 1}")
        for b in (lim.tau_min[j], lim.tau_max[j]):
            if np.isfinite(b):
                ax1.axhline(b, color=f"C{j}", ls=":", lw=0.8)
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("torque (N m)")
    ax1.set_title(f"{problem.id}: torques (refined solid, RPA faint)")
    ax1.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path = Path(out_dir) / "refined.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
