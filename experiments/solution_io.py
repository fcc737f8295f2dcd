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
import re
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

SOLUTION_FILE = "solution.json"
"""Name of the solution file inside a run directory."""

MAX_SOLUTION_BYTES = 32 << 20
"""Largest solution file read (32 MiB; a run's history is a few bytes per evaluator call, its
trajectory a few MiB), so that a hostile file cannot make the parser take the machine's memory
(with :data:`wmm_gym.fields.MAX_JSON_CONTAINERS`: well under 1 GiB)."""

MAX_DIMENSION = 100_000
"""Longest decision vector ``x`` a solution file may hold."""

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
    """Write ``data`` to ``path`` atomically, replacing (never writing through) a link there:
    :func:`wmm_gym.files.atomic_write`. An interruption leaves the old file or the new one."""
    from wmm_gym.files import atomic_write as write

    return write(path, data)


def write_json(path: Path | str, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as indented strict JSON to ``path``, atomically (:func:`atomic_write`)."""
    return atomic_write(path, (json.dumps(data, indent=2, allow_nan=False) + "\n").encode())


def safe_name(text: object, limit: int = 100) -> str:
    """``text`` as one safe path component: characters other than ``A-Z a-z 0-9 . _ -``
    become ``_``, leading dots and dashes too (never ``.``, ``..``, a hidden name or one read
    as an option), at most ``limit`` characters, ``_`` if nothing is left. Output names built
    from a problem's id go through this, so no id (``"../x"``, ``"/tmp/x"``, control
    characters) writes outside the chosen folder."""
    name = re.sub(r"[^A-Za-z0-9._-]", "_", str(text))[:limit]
    name = re.sub(r"^[.-]+", lambda m: "_" * len(m.group()), name)
    return name or "_"


def check_writable(directory: Path | str, what: str = "--out") -> Path:
    """Create ``directory`` (and its parents) and probe that a file can be written there, so
    that an unwritable output folder is found before a long search, not after it.

    Raises :class:`~experiments.errors.UserError` naming ``what`` and the folder.
    """
    from experiments.errors import UserError, one_line

    path = Path(directory)
    if (path.exists() or path.is_symlink()) and not path.is_dir():
        raise UserError(
            one_line(f"{what} {str(path)!r} is a file, not a folder; expected an output folder")
        )
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wmm-rpa-probe.", dir=path)
        try:
            os.write(fd, b"probe")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise UserError(one_line(f"{what} {str(path)!r}: cannot write there ({reason})")) from None
    return path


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
    constraints) and ``margins`` (every constraint's slack, ``null`` when unbounded). T, J and
    cost are certified between samples when the evaluator can (``Evaluator.certify``)."""
    row = getattr(evaluator, "certify", evaluator.evaluate)(x).row(0)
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


def _finite(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an integer beyond float's range
        return False


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _numbers(value: Any) -> bool:
    return isinstance(value, list) and all(v is None or _finite(v) for v in value)


_CHECKS: dict[str, tuple[Any, str]] = {
    "string": (lambda v: isinstance(v, str) and len(v) <= 10_000, "a string"),
    "number": (_finite, "a finite number"),
    "number?": (lambda v: v is None or _finite(v), "a finite number or null"),
    "count": (_count, "an integer >= 0"),
    "count?": (lambda v: v is None or _count(v), "an integer >= 0 or null"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "object": (lambda v: isinstance(v, dict), "a JSON object"),
    "strings": (
        lambda v: isinstance(v, list) and all(isinstance(s, str) for s in v),
        "a list of strings",
    ),
    "numbers": (_numbers, "a list of finite numbers or nulls"),
    "margins": (
        lambda v: isinstance(v, dict) and all(m is None or _finite(m) for m in v.values()),
        "an object of finite numbers or nulls",
    ),
}
"""Kinds of field of a solution file: ``kind -> (test, what is expected)``."""

SCHEMA: dict[str, tuple[str, bool]] = {
    "format": ("string", False),
    "problem": ("string", True),
    "problem_source": ("string", True),
    "description": ("string", False),
    "optimiser": ("string", False),
    "options": ("object", False),
    "seed": ("count?", False),
    "budget": ("count", False),
    "evaluations": ("count", False),
    "interrupted": ("bool", False),
    "T": ("number?", True),
    "J": ("number?", True),
    "cost": ("number?", True),
    "feasible": ("bool", True),
    "evaluation": ("object", False),
    "reference": ("object", False),
    "wall_time": ("number", False),
    "version": ("string", False),
    "history": ("object", False),
}
"""The fields of a solution file ``name -> (kind, required)``; ``x`` (a list of numbers in
[-1, 1]) is checked on its own. Other keys are allowed (later versions add fields)."""

EVALUATION_SCHEMA: dict[str, tuple[str, bool]] = {
    "cost": ("number?", True),
    "T": ("number?", True),
    "J": ("number?", True),
    "feasible": ("bool", True),
    "failed": ("strings", True),
    "margins": ("margins", True),
}
"""The fields of a solution's ``evaluation`` (:func:`evaluation_record`)."""

HISTORY_SCHEMA = {
    name: ("numbers", True) for name in ("evaluations", "wall_time", "best_cost", "best_T")
}
"""The fields of a solution's ``history`` (``optimisers.History.to_dict``)."""


def _shown(value: Any) -> str:
    text = json.dumps(value) if not isinstance(value, (dict, list)) else type(value).__name__
    return text if len(text) <= 40 else text[:37] + "..."


def field_problem(data: Mapping[str, Any], schema: Mapping[str, tuple[str, bool]],
                  prefix: str = "") -> str | None:
    """What is wrong with the first field of ``data`` that breaks ``schema`` (``name ->
    (kind of _CHECKS, required)``), e.g. ``"field 'T' = \"3\": expected a finite number or
    null"``; ``None`` when every field fits."""
    for name, (kind, required) in schema.items():
        field = f"{prefix}{name}"
        if name not in data:
            if required:
                return f"field {field!r} is missing"
            continue
        test, expected = _CHECKS[kind]
        if not test(data[name]):
            return f"field {field!r} = {_shown(data[name])}: expected {expected}"
    return None


def _check_fields(path: Path, data: dict, schema: dict, prefix: str = "") -> None:
    from experiments.errors import UserError, one_line

    problem = field_problem(data, schema, prefix)
    if problem is not None:
        raise UserError(one_line(f"{path}: {problem}"))


def check_solution(path: Path | str, data: Any) -> dict[str, Any]:
    """``data`` (a parsed solution file) checked against :data:`SCHEMA`; returned unchanged.

    Raises :class:`~experiments.errors.UserError` naming ``path``, the first bad field, its
    value and what was expected: a document that is not an object, a required field missing,
    a field of the wrong type, a non-finite number, ``x`` not a list of at most
    :data:`MAX_DIMENSION` numbers in [-1, 1]. Whether ``x`` has the problem's dimension is
    checked by :func:`replay`, which knows the problem.
    """
    from experiments.errors import UserError, one_line

    path = Path(path)
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object (a wmm-rpa solution), got {_shown(data)}")
    if "format" in data and data["format"] != FORMAT:
        raise UserError(
            one_line(f"{path}: field 'format' = {_shown(data['format'])}: expected {FORMAT!r}")
        )
    _check_fields(path, data, SCHEMA)
    if "evaluation" in data:
        _check_fields(path, data["evaluation"], EVALUATION_SCHEMA, "evaluation.")
    if "history" in data:
        _check_fields(path, data["history"], HISTORY_SCHEMA, "history.")
    x = data.get("x")
    if not isinstance(x, list) or not 0 < len(x) <= MAX_DIMENSION:
        what = "missing" if x is None and "x" not in data else f"= {_shown(x)}"
        raise UserError(
            f"{path}: field 'x' {what}: expected a list of 1 to {MAX_DIMENSION} numbers in [-1, 1]"
        )
    for i, v in enumerate(x):
        if not _finite(v) or abs(float(v)) > 1.0:
            raise UserError(
                one_line(f"{path}: field 'x[{i}]' = {_shown(v)}: expected a number in [-1, 1]")
            )
    return data


def read_solution(directory: Path | str) -> dict[str, Any]:
    """The record in ``directory/solution.json`` (or in the file ``directory`` itself),
    validated by :func:`check_solution`.

    Raises :class:`~experiments.errors.UserError` (a ``ValueError``) naming the file: missing,
    over :data:`MAX_SOLUTION_BYTES`, not UTF-8, not JSON, nested too deeply, or not a solution
    (the field named).
    """
    from experiments.errors import UserError, one_line
    from wmm_gym.fields import FileFormatError, read_json

    path = Path(directory)
    if path.is_dir():
        path = path / SOLUTION_FILE
    if not path.exists():
        raise UserError(f"no solution file {str(path)!r} (run 'wmm-rpa solve' first)")
    try:
        data = read_json(path, MAX_SOLUTION_BYTES, "solution file", non_finite=True)
    except (FileFormatError, OSError) as exc:
        raise UserError(one_line(exc)) from None
    return check_solution(path, data)


def replay(record: Mapping[str, Any], samples: int | None = None) -> tuple[Any, Any, Any]:
    """``(problem, evaluator, trajectory)`` of a solution record: the evaluator rebuilt from the
    problem's source file (or its id if the file is gone) and ``x`` replayed at its ``T``.

    ``samples``: points of the replayed trajectory (default: the problem's grid).
    """
    from experiments.errors import UserError, one_line, user_input
    from wmm_gym.rpa.evaluator import Evaluator

    source = str(record["problem_source"])
    spec = source if Path(source).is_file() else str(record["problem"])
    with user_input(f"the solution's problem {spec!r}"):
        problem = load_problem(spec)
    evaluator = Evaluator(problem)
    if len(record["x"]) != evaluator.dim:
        raise UserError(
            one_line(
                f"the solution's field 'x' has {len(record['x'])} values; problem "
                f"{problem.id!r} has dimension {evaluator.dim}"
            )
        )
    trajectory = evaluator.trajectory(record["x"], samples=samples)
    return problem, evaluator, trajectory


def use_agg() -> None:
    """Select matplotlib's file-only Agg backend, unless pyplot is already in use."""
    import sys

    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")


def render_figures(
    problem: Any, trajectory: Any, out_dir: Path | str, *, search: Any = None,
    stage: str | None = None,
) -> list[Path]:
    """Draw the solution figures of ``trajectory`` in ``out_dir`` (``wmm_gym.envs.render``),
    named after the problem's id made safe (:func:`safe_name`); ``search``: the search's
    candidate drawn faint beside it; ``stage``: what produced ``trajectory``. Returns the
    paths.

    The figures are drawn in a private folder and moved into ``out_dir`` when all are done
    (:func:`wmm_gym.files.staged`): a link planted in ``out_dir`` under a figure's name is
    replaced, not written through, and a failed drawing changes nothing there."""
    use_agg()
    from wmm_gym.envs import motion_figures
    from wmm_gym.files import staged

    out_dir = Path(out_dir)
    with staged(out_dir) as private:
        figures = motion_figures.plot_solution_figures(
            problem, trajectory, private, prefix=safe_name(problem.id), search=search,
            stage=stage,
        )
    return [out_dir / Path(p).name for p in figures]


ANIMATION_FILE = "motion.gif"
"""Name of the delivered motion's animation inside a run directory (``motion.mp4`` beside it
where ffmpeg is installed)."""

OVERVIEW_FILE = "refined.png"
"""Name of the overview of a refined run (the delivered motion against the search's)."""


def delivered(problem: Any, evaluator: Any, record: Mapping[str, Any]) -> tuple[Any, Any, str]:
    """``(drawn, search, stage)`` of a solution record: the delivered motion as a trajectory
    (``record["trajectory"]`` when a refinement was accepted, else the search's candidate
    replayed), the search's candidate when it differs (else None) and the delivered stage."""
    import numpy as np

    from experiments.errors import UserError, one_line
    from wmm_gym.envs import render

    search = evaluator.trajectory(np.asarray(record["x"], dtype=float))
    refined = record.get("refined", {})
    stage = refined.get("stage", "rpa") if isinstance(refined, Mapping) else None
    if stage not in ("rpa", "retimed", "collocation"):
        raise UserError(one_line(
            f"the solution's field 'refined' = {_shown(refined)}: expected an object whose "
            "'stage' is 'rpa', 'retimed' or 'collocation'"
        ))
    if stage == "rpa" or "trajectory" not in record:
        return search, None, "rpa"
    J = refined.get("J")
    drawn = render.motion_trajectory(problem, delivered_motion(problem, record),
                                     J=float(J) if _finite(J) else math.nan)
    return drawn, search, stage


def delivered_motion(problem: Any, record: Mapping[str, Any]) -> Any:
    """The record's ``trajectory`` as a :class:`wmm_gym.refine.types.Motion`, checked: a
    :class:`~experiments.errors.UserError` naming the field when it is not one of ``problem``'s
    robot (arrays t, q, qd, qdd, tau of matching lengths, 3 + na and 2 + na columns, finite,
    t increasing from 0)."""
    import numpy as np

    from experiments.errors import UserError, one_line
    from wmm_gym.refine.types import Motion

    data = record.get("trajectory")
    nq = 3 + problem.robot.na
    try:
        if not isinstance(data, Mapping):
            raise ValueError("expected an object of arrays t, q, qd, qdd, tau")
        arrays = {k: np.asarray(data[k], dtype=float) for k in ("t", "q", "qd", "qdd", "tau")}
        if arrays["q"].ndim != 2 or arrays["q"].shape[1] != nq:
            raise ValueError(f"q has shape {arrays['q'].shape}; the robot needs {nq} columns")
        return Motion(**arrays, T=float(arrays["t"][-1]) if arrays["t"].size else 0.0)
    except (KeyError, TypeError, ValueError, IndexError, OverflowError) as exc:
        raise UserError(one_line(f"the solution's field 'trajectory': {exc}")) from None


def replay_record(problem: Any, record: Mapping[str, Any], evaluator: Any = None) -> dict:
    """The ``replay`` entry of a solution record: the delivered motion (its ``trajectory``, or
    ``x`` replayed by ``evaluator`` in an older record without one) driven through the pymunk
    scene of ``problem`` (:func:`wmm_gym.refine.replay.replay`): contacts (body, obstacle, first
    time, depth), the least separation from the obstacles and where, the step used, and
    ``summary``, one line for a person."""
    from wmm_gym.refine.replay import replay

    if "trajectory" in record:
        motion = delivered_motion(problem, record)
    else:
        from wmm_gym.refine.pipeline import rpa_motion

        motion = rpa_motion(evaluator, record["x"])
    report = replay(problem, motion)
    return {**report.to_dict(), "summary": report.summary()}


def render_solution(
    problem: Any, evaluator: Any, record: Mapping[str, Any], out_dir: Path | str, *,
    animation: bool = True, progress: Callable[[str], None] | None = None,
) -> list[Path]:
    """Every figure of a solution record in ``out_dir``, all of the delivered motion
    (:func:`delivered`): :func:`render_figures`, the overview ``refined.png`` of a refined run,
    and (``animation``) ``motion.gif`` (and ``motion.mp4`` where ffmpeg is installed).
    ``progress`` is told (one line) before each of the slow parts: drawing takes seconds.
    Returns the paths written."""
    use_agg()
    from wmm_gym.envs import motion_figures
    from wmm_gym.files import staged

    say = progress or (lambda line: None)
    out_dir = Path(out_dir)
    drawn, search, stage = delivered(problem, evaluator, record)
    say(f"the figures of the delivered motion ({stage}) in {out_dir}")
    paths = render_figures(problem, drawn, out_dir, search=search, stage=stage)
    with staged(out_dir) as private:
        more = []
        if search is not None:
            more.append(motion_figures.plot_overview(
                problem, drawn, private / OVERVIEW_FILE, search=search, stage=stage))
        if animation:
            say(f"the animation {ANIMATION_FILE} ({motion_figures.ANIMATION_FRAMES} frames)")
            more += motion_figures.animate(problem, drawn, private / ANIMATION_FILE, stage=stage)
    return paths + [out_dir / p.name for p in more]


TRAJECTORY_CSV = "trajectory.csv"
"""Name of the refined trajectory's CSV file inside a run directory."""


def trajectory_record(motion: Any) -> dict[str, Any]:
    """``{"t", "q", "qd", "qdd", "tau"}`` of a motion as lists (docs/model.md's column orders)."""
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
            # the candidates refined (route, T per stage, accepted or why not), and the x of
            # the accepted one (the search's own x unless another start was better)
            "starts": summary.get("starts", []),
            "x": [float(v) for v in refined.x],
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


def interrupted_record(motion: Any, T: float, J: float,
                       verified: Sequence[Any]) -> dict[str, Any]:
    """:func:`refinement_record`'s keys for a refinement interrupted after the stages
    ``verified`` (:class:`wmm_gym.refine.pipeline.Verified`): the one of least J when it is
    below the search's ``J`` (its ``motion``, ``T`` and ``J`` otherwise), the reason saying so.
    """
    best = min((v for v in verified if v.J < J), key=lambda v: v.J, default=None)
    if best is None:
        return unrefined_record(motion, T, J, "not refined: interrupted during the refinement")
    why = (f"interrupted during the refinement: the best stage verified so far "
           f"({best.stage} of the start '{best.start}')")
    rec = unrefined_record(best.motion, best.T, best.J, why)
    rec["rpa"] = {"T": json_number(T), "J": json_number(J)}
    rec["refined"]["stage"] = best.stage
    return rec


def write_trajectory_csv(path: Path | str, motion: Any, joints: int | Sequence[str]) -> Path:
    """Write :func:`trajectory_csv` of the motion to ``path`` (atomically)."""
    return atomic_write(path, trajectory_csv(motion, joints))


def trajectory_csv(motion: Any, joints: int | Sequence[str]) -> bytes:
    """The motion as CSV with a header: ``t``, then q, qd, qdd (x, y, theta, then the arm
    joints by name: ``robot.joint_names``, or qa1.. when ``joints`` is their number) and tau
    (tau_R, tau_L, then tau_ and each joint's name), one row per sample (SI units, radians)."""
    import csv
    import io

    import numpy as np

    names = [f"qa{j + 1}" for j in range(joints)] if isinstance(joints, int) else list(joints)
    qn = ["x", "y", "theta"] + names
    head = ["t"] + qn + [f"d_{c}" for c in qn] + [f"dd_{c}" for c in qn]
    head += ["tau_R", "tau_L"] + [f"tau_{n}" for n in names]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(head)  # quotes a name holding a comma
    data = np.column_stack([motion.t, motion.q, motion.qd, motion.qdd, motion.tau])
    lines = [buf.getvalue().rstrip("\n")]
    lines += [",".join(f"{v:.10g}" for v in row) for row in data]
    return ("\n".join(lines) + "\n").encode()


# --------------------------------------------------------------------------------------------
# A run's folder: what a rerun keeps
# --------------------------------------------------------------------------------------------

PREVIOUS_DIR = "previous"
"""Where a complete rerun moves the files of the run it replaces (``DIR/previous/``)."""

INTERRUPTED_DIR = "interrupted"
"""Where an interrupted rerun writes its best solution when ``DIR`` holds a complete one."""

RUN_PATTERNS = (SOLUTION_FILE, TRAJECTORY_CSV, "*.png", "*.gif", "*.mp4")
"""The files of a run folder that belong to its run: a rerun moves them aside together, so no
figure of an earlier run stays beside a new solution."""


def run_files(folder: Path | str) -> list[Path]:
    """The files of the run in ``folder`` (:data:`RUN_PATTERNS`; links included, not followed)."""
    folder = Path(folder)
    found = {p for pattern in RUN_PATTERNS for p in folder.glob(pattern)}
    return sorted(p for p in found if p.is_symlink() or p.is_file())


def holds_complete_solution(folder: Path | str) -> bool:
    """Whether ``folder/solution.json`` is a valid solution of a run that was not interrupted."""
    from experiments.errors import UserError

    try:
        return not read_solution(folder).get("interrupted", False)
    except UserError:
        return False


def _empty_folder(folder: Path) -> None:
    """``folder`` as an empty folder (a link or file in its place is removed, not followed)."""
    if folder.is_symlink() or folder.is_file():
        folder.unlink()
    elif folder.is_dir():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)


def write_run(
    out: Path | str,
    record: Mapping[str, Any],
    trajectory_csv: bytes,
    draw: Callable[[Path], object] | None = None,
) -> Path:
    """Write a solve's ``solution.json`` and ``trajectory.csv``, then its figures (``draw(folder)``
    draws them into the folder it is given), so that no rerun loses a complete solution.

    - a complete run (``record["interrupted"]`` false), or one in a folder without a complete
      solution: its files replace the earlier run's, which move to ``out/previous/`` (replacing
      what was there; an ``out/interrupted/`` of an earlier rerun goes there too) at the moment
      the new solution arrives;
    - an interrupted run in a folder that holds a complete solution: that one stays, and the
      new files go to ``out/interrupted/``.

    Every file is written in a private folder and moved into place (:func:`wmm_gym.files.staged`):
    links planted in ``out`` are replaced, never written through. The solution is in place
    before the figures are drawn, so a full disk while drawing keeps it: the error
    (:class:`~experiments.errors.UserError`) says so. Returns the folder written.
    """
    from experiments.errors import UserError, one_line
    from wmm_gym.files import is_disk_full, staged

    out = Path(out)
    keep = bool(record.get("interrupted")) and holds_complete_solution(out)
    target = out / INTERRUPTED_DIR if keep else out
    try:
        if keep:
            _empty_folder(target)
        with staged(target) as private:
            write_json(private / SOLUTION_FILE, record)
            atomic_write(private / TRAJECTORY_CSV, trajectory_csv)
            earlier = [] if keep else run_files(out)
            stale = out / INTERRUPTED_DIR  # an interrupted rerun's, superseded by this run
            if not keep and (stale.is_dir() or stale.is_symlink()):
                earlier.append(stale)
            if earlier:
                aside = out / PREVIOUS_DIR
                _empty_folder(aside)
                for path in earlier:
                    os.replace(path, aside / path.name)
    except OSError as exc:
        if not is_disk_full(exc):
            raise
        raise UserError(one_line(
            f"{target}: no room to write the solution ({exc.strerror}: the disk is full or a "
            "file-size limit was reached); the folder's earlier files are unchanged"
        )) from None
    if draw is not None:
        try:
            draw(target)
        except OSError as exc:
            if not is_disk_full(exc):
                raise
            raise UserError(one_line(
                f"{target}: no room for the figures ({exc.strerror}: the disk is full or a "
                f"file-size limit was reached); {SOLUTION_FILE} and {TRAJECTORY_CSV} are "
                f"written; 'wmm-rpa show {target}' draws the figures later"
            )) from None
    return target
