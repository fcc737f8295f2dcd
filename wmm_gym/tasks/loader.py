"""Benchmark problems as TOML files, and their validating loader.

Each shipped problem (docs/problems.md) is one file beside this module, named by its id
(``p1.toml`` ... ``p3-et.toml`` ... ``p7.toml``); a user's file has the same format.
:func:`load_problem` reads either, checks everything once, and returns an immutable
:class:`~wmm_gym.tasks.problem.Problem` (SI units, angles in radians). Any mistake raises
:class:`~wmm_gym.fields.FileFormatError` (a ``ValueError``) naming the file, the field, the
value and what was expected. The geometric checks (start and goal free, an MPP goal reachable,
milestones clear) are :mod:`wmm_gym.tasks.checks`.

File format
-----------
Units: metres, seconds, newton-metres; **angles in degrees** (converted on load).
A configuration is ``[x, y, theta, qa_1, ..., qa_na]`` (m, m, deg, then deg for each revolute
joint and m for each prismatic one), 3 + na numbers for the file's robot, the arm joints in
the chain's order from the platform. Vectors "in tau order" have 2 + na entries: (right wheel,
left wheel, arm joint 1, ..., arm joint na). Keys not listed here are rejected (typos).

Top level (before any table)
    ``id`` (string, default: the file name without ``.toml``; 1 to 64 letters, digits, ``.``,
    ``_``, ``-``, starting with a letter or digit, no ``..``: it names output folders),
    ``description`` (string),
    ``robot``: a shipped robot (``"wmm1"``, ``"wmm2"``, ``"wmm3"``, ``"mm7"``) or the path of
    a robot file, relative to this file's folder, or a ``[robot]`` table describing a URDF
    robot (``urdf``, ``base``, ``wheels``, ``end_effector`` and overrides:
    :mod:`wmm_gym.model.urdf`, docs/robots.md); ``floor = [W, H]``: the workspace [0, W] x [0, H];
    ``stability``: true to keep the zero-moment point in the stable region (eq. 6h);
    ``start``: the start configuration; ``collision_tolerance`` (m, default 0.02): the most
    any body point may move between two checked configurations; ``milestones`` (optional)
    ``[[x, y], ...]``: a corridor through the free floor (section 5.6), start and goal
    excluded; computed by a roadmap when absent.

``[goal]``: exactly one of
    ``config = [...]``: a goal configuration (a GPP task), or
    ``ee = [x, y, z, yaw, pitch, roll]``: an end-effector state in W (an MPP task, eq. 13),
    with ``free = ["yaw", ...]`` (optional) naming components left free (their values in
    ``ee`` are then ignored; names x, y, z, yaw, pitch, roll; a free x or y is nominally the
    start's end-effector x or y, where the corridor then ends).

``[[obstacles]]`` (at most 256): a vertical prism, with exactly one of
    ``polygon = [[x, y], ...]``: a convex polygon of at most 64 vertices (either orientation;
    simple: no crossing or touching edges, no repeated vertex, no vertex on the line through its
    neighbours, positive area), or
    ``circle = { center = [x, y], radius = r }``;
    and at most one of ``height = h`` (from the floor up to h) or ``z = [z_min, z_max]``;
    without either the obstacle is taller than any robot. Obstacles lie inside the floor.

``[limits]`` (optional; bounds are ``[min, max]`` pairs, ``inf`` allowed where it makes sense)
    ``qa`` (or ``qa_deg``): na pairs, arm joint positions within the robot's joint range
    (default: it), deg (m for a prismatic joint);
    ``velocity`` (or ``velocity_deg_s``): 2 + na pairs in tau order (wheel rates, arm joint
    rates; deg/s, m/s for a prismatic joint), each with min <= 0 <= max (default: the robot's
    joint speed bounds, unbounded where it has none, as for the paper's robots);
    ``acceleration`` (or ``acceleration_deg_s2``): 2 + na pairs likewise (deg/s^2, m/s^2);
    ``torque``: 2 + na pairs in tau order (N m; N for a prismatic joint) within the robot's
    +-tau_max (default: those);
    ``curvature_max``: bound on the platform path's curvature (1/m, in [0.001, 1000]: turning
    radii from 1 mm to 1 km; default: none).

``[cost]`` (optional; eq. 7: J = (1 - alpha) T + alpha ((1 - beta) E + beta P))
    ``alpha`` in [0, 1) (default 0: minimum time), ``beta`` in [0, 1] (default 0; beta > 0
    needs finite velocity bounds on the weighted joints), ``w``: 2 + na weights in tau order
    (default all 1), ``et_max`` (optional): the bound E/T <= et_max of section 6.3.

``[discretisation]`` (optional; section 5.2, the paper's defaults)
    ``nm`` (3) free motion nodes, ``np`` (7) free platform nodes, ``na`` (5) free arm nodes,
    ``order`` (4) of the arm B-spline paths (na + 2 >= order), ``platform_order`` (5) of the
    platform path (np + 4 >= platform_order; 5 keeps the heading's second derivative, hence the
    torques, continuous), ``motion_degree`` (2) of the speed spline lambda'(xi), ``samples``
    (200) of the xi grid, ``collision_stride`` (2): collisions are checked on every
    stride-th sample (shapes grown by the motion in between), ``corridor_half_width``
    (1.0 m) of the box each platform node searches, ``decimate`` (false) the adaptive
    decimation of section 5.6 down to ``np_min`` (3) and ``na_min`` (2).

``[reference]`` (optional; the paper's result, for comparison tables only)
    ``T`` (s), ``J`` (s), ``note`` (string).

Limits (an untrusted file cannot exhaust memory or time): the file at most 1 MiB, nesting at
most 32 deep, keys of at most 32 dotted parts (:mod:`wmm_gym.fields`); floor sides at most
30 m; at most 1000 milestones; ``np``, ``na`` at most 200, ``nm`` at most 50, ``samples`` in
[3 c, 20000] with c the control points of the finest spline, ``collision_stride`` at most
(samples - 1) // 10; and the estimated memory of one evaluation of 64 candidates
(:func:`evaluation_bytes`) at most 1 GiB.

Checks beyond the types and ranges: start and goal have 3 + na entries, lie inside the floor
with every body, within the joint bounds, collision-free (obstacles and self) and at least
1 cm from every obstacle (a touching start cannot move away); a goal configuration differs
from the start (equal ones are refused: the answer would be T = 0, no motion); an MPP goal must
be reachable: some arm configuration within the joint bounds attains the target's z, pitch and
roll (random samples, refined by least squares) with a platform pose that is collision-free and
inside the floor (:func:`goal_configurations`).
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from wmm_gym.fields import Fields, FileFormatError, read_toml, resolve_named_file, shown_path
from wmm_gym.model.kinematics import ee_state
from wmm_gym.model.robot import ROBOTS_DIR, RobotModel, convex_polygon, load_robot
from wmm_gym.model.urdf import robot_from_table
from wmm_gym.tasks.checks import (
    MIN_CLEARANCE,  # noqa: F401  (the loader's limit, read where it is checked)
    check_free,
    check_milestones,
    check_reachable,
    fmt,
    goal_configurations,  # noqa: F401  (found here too, beside load_problem)
)
from wmm_gym.tasks.problem import (
    Cost,
    Discretisation,
    Goal,
    Limits,
    Obstacle,
    Problem,
    Reference,
)
from wmm_gym.tasks.self_collision import with_found_pairs

PROBLEMS_DIR = Path(__file__).resolve().parent / "problems"
EE_NAMES = ("x", "y", "z", "yaw", "pitch", "roll")
_TOL = 1e-9  # m: "inside the floor" tolerance for obstacle vertices

ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
"""A problem id: a letter or digit, then up to 63 letters, digits, '.', '_' or '-', no '..'
(ids name output folders, so they must be safe file names)."""
MAX_FLOOR = 30.0
"""Longest side (m) of a floor: the roadmap's fallback grid has a node every 0.1 m."""
MAX_OBSTACLES = 256
CURVATURE_RANGE = (1e-3, 1e3)
"""Accepted ``limits.curvature_max`` (1/m): turning radii from 1 mm to 1 km. Beyond it the
curvature margin ``(kmax - kappa) / kmax`` overflows to infinite costs."""
SAME_CONFIGURATION = 1e-6
"""Start and goal configurations closer than this in every coordinate (m, rad) are the same."""
MAX_POLYGON_VERTICES = 64
MAX_MILESTONES = 1000
MAX_SAMPLES = 20_000
MAX_NODES = 200
MAX_MOTION_NODES = 50
MAX_EVALUATION_BYTES = 1 << 30
"""Largest estimated memory of one evaluation of :data:`DEFAULT_BATCH` candidates (1 GiB)."""
DEFAULT_BATCH = 64
"""The batch the memory limit is checked at (twice cmaes's default population on the shipped
problems, and the initial guess's batch)."""


def available_problems() -> list[str]:
    """Ids of the shipped problems, sorted."""
    return sorted(p.stem for p in PROBLEMS_DIR.glob("*.toml"))


def load_problem(id_or_path: str | Path | Problem) -> Problem:
    """Load a shipped problem by id (``"p1"`` ... ``"p7"``, see :func:`available_problems`) or a
    problem file by path; a :class:`Problem` is returned as is.

    Raises ``ValueError`` (a :class:`FileFormatError` for a bad file) naming the file, field,
    value and what was expected; an unknown id lists the available ones.
    """
    if isinstance(id_or_path, Problem):
        return id_or_path
    path = resolve_named_file(id_or_path, PROBLEMS_DIR, "problem")
    return parse_problem(read_toml(path), path)


# -------------------------------------------------------------------------------------------
# Parsing
# -------------------------------------------------------------------------------------------
def _robot(t: Fields, file: Path | str) -> RobotModel:
    """``robot = "wmm2"`` (a shipped robot or a robot file's path) or a ``[robot]`` table
    describing a URDF robot (:mod:`wmm_gym.model.urdf`), paths relative to ``file``."""
    folder = file.parent if isinstance(file, Path) else None
    if isinstance(t.data.get("robot"), dict):
        return robot_from_table(t.table("robot"), folder)
    name = t.string("robot")
    try:
        if (ROBOTS_DIR / f"{name}.toml").is_file():
            return load_robot(name)
        path = Path(name).expanduser()
        if not path.is_absolute() and folder is not None:
            path = folder / path
        if path.is_dir():  # "" or "." among them: the problem file's mistake, not a robot file's
            raise ValueError(f"{str(path)!r} is a folder")
        return load_robot(path)
    except FileFormatError:
        raise
    except (ValueError, OSError) as exc:
        raise t.error(
            "robot", name, f"a shipped robot, the path of a robot file or a [robot] table ({exc})"
        ) from None


def _units(robot: RobotModel) -> list[str]:
    """Per arm joint, the unit of its positions in problem files: deg, or m (prismatic)."""
    return ["m" if lk.kind == "prismatic" else "deg" for lk in robot.links]


def _to_si(robot: RobotModel, qa: np.ndarray) -> np.ndarray:
    """Arm joint values (..., na) in the file's units (deg, or m) -> rad, or m."""
    scale = np.array([1.0 if u == "m" else np.pi / 180 for u in _units(robot)])
    return np.asarray(qa, dtype=float) * scale


def _from_si(robot: RobotModel, qa: np.ndarray) -> np.ndarray:
    scale = np.array([1.0 if u == "m" else 180 / np.pi for u in _units(robot)])
    return np.asarray(qa, dtype=float) * scale


def _floor(t: Fields) -> tuple[float, float]:
    floor = t.vector("floor", 2, lo=0.0)
    if np.any(floor <= 0) or np.any(floor > MAX_FLOOR):
        raise t.error(
            "floor", floor.tolist(), f"[W, H] with 0 < W, H <= {fmt(MAX_FLOOR)} (m)"
        )
    return float(floor[0]), float(floor[1])


def _configuration(t: Fields, key: str, robot: RobotModel, floor, qa_lo, qa_hi) -> np.ndarray:
    """A configuration in the file's units (m, m, deg, then deg per revolute joint and m per
    prismatic one) -> (3 + na,) in radians and metres."""
    value = t.raw(key)
    units = _units(robot)
    layout = "[x m, y m, theta deg" + "".join(
        f", {n} {u}" for n, u in zip(_joint_labels(robot), units, strict=True)
    ) + "]"
    if not isinstance(value, list) or len(value) != robot.nq:
        n = len(value) if isinstance(value, list) else "not an array"
        raise t.error(key, value, f"{robot.nq} numbers {layout} for robot {robot.name!r} (got {n})")
    q = t.vector(key, robot.nq)
    W, H = floor
    if not (0.0 <= q[0] <= W and 0.0 <= q[1] <= H):
        raise t.error(
            key,
            value,
            f"a platform position (x, y) inside the floor [0, {fmt(W)}] x [0, {fmt(H)}]",
        )
    if abs(q[2]) > 360.0:
        raise t.error(key, value, "a heading theta in [-360, 360] deg")
    lo_f, hi_f = _from_si(robot, qa_lo), _from_si(robot, qa_hi)
    for j, name in enumerate(_joint_labels(robot)):
        v, lo, hi, u = q[3 + j], lo_f[j], hi_f[j], units[j]
        if not (lo - 1e-9 <= v <= hi + 1e-9):
            raise t.error(
                key,
                value,
                f"{name} = {fmt(v)} {u} within the joint bounds [{fmt(lo)}, {fmt(hi)}] {u}",
            )
    out = q.copy()
    out[2] = np.deg2rad(q[2])
    out[3:] = _to_si(robot, q[3:])
    return out


def _joint_labels(robot: RobotModel) -> list[str]:
    """How messages name the arm joints: qa_j, and the joint's name when it has its own."""
    return [
        f"qa_{j + 1}" + (f" ({n})" if n and n != f"joint_{j + 1}" else "")
        for j, n in enumerate(robot.joint_names)
    ]


def _obstacle(t: Fields, floor) -> Obstacle:
    W, H = floor
    inside = f"inside the floor [0, {fmt(W)}] x [0, {fmt(H)}]"
    if t.has("polygon") == t.has("circle"):
        raise FileFormatError(
            f"{shown_path(t.file)}: table '{t.prefix}' has "
            f"{'both' if t.has('polygon') else 'neither'} 'polygon' and 'circle'; "
            "expected exactly one of them"
        )
    if t.has("height") and t.has("z"):
        raise FileFormatError(
            f"{shown_path(t.file)}: table '{t.prefix}' has both 'height' and 'z'; "
            "expected at most one"
        )
    z_min, z_max = 0.0, math.inf
    if t.has("height"):
        z_max = t.number("height", lo=0.0, lo_open=True)
    elif t.has("z"):
        z = t.vector("z", 2, lo=0.0)
        if z[0] >= z[1]:
            raise t.error("z", z.tolist(), "[z_min, z_max] with 0 <= z_min < z_max (m)")
        z_min, z_max = float(z[0]), float(z[1])
    if t.has("polygon"):
        poly = convex_polygon(
            t.matrix("polygon", 2, min_rows=3, max_rows=MAX_POLYGON_VERTICES), t, "polygon"
        )
        if np.any(poly < -_TOL) or np.any(poly[:, 0] > W + _TOL) or np.any(poly[:, 1] > H + _TOL):
            raise t.error("polygon", poly.tolist(), f"vertices {inside}")
        poly.setflags(write=False)
        ob = Obstacle("polygon", vertices=poly, z_min=z_min, z_max=z_max)
    else:
        c = t.table("circle")
        center = c.vector("center", 2)
        radius = c.number("radius", lo=0.0, lo_open=True)
        c.done()
        if (
            center[0] - radius < -_TOL
            or center[1] - radius < -_TOL
            or center[0] + radius > W + _TOL
            or center[1] + radius > H + _TOL
        ):
            raise t.error("circle", t.data["circle"], f"a circle {inside}")
        center.setflags(write=False)
        ob = Obstacle("circle", center=center, radius=radius, z_min=z_min, z_max=z_max)
    t.done()
    return ob


def _pairs(t: Fields, key: str, n: int, default: np.ndarray, what: str) -> np.ndarray:
    """``n`` bounds ``[min, max]`` (``inf`` allowed) -> (n, 2); ``default`` (n, 2) when absent."""
    if not t.has(key):
        t.raw(key, None)
        return default.copy()
    value = t.raw(key)
    ok = (
        isinstance(value, list)
        and len(value) == n
        and all(
            isinstance(p, list)
            and len(p) == 2
            and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)
                for v in p
            )
            for p in value
        )
    )
    if not ok:
        raise t.error(key, value, f"{n} pairs [min, max] ({what})")
    out = np.array(value, dtype=float)
    if np.any(out[:, 0] >= out[:, 1]):
        raise t.error(key, value, f"pairs [min, max] with min < max ({what})")
    return out


def _alias(t: Fields, keys: tuple[str, str]) -> str:
    """Which of two names of one field the file uses (the short one, or the old ``_deg`` one
    kept for existing files); both is an error."""
    if t.has(keys[0]) and t.has(keys[1]):
        raise t.error(keys[1], t.data[keys[1]], f"either '{keys[0]}' or '{keys[1]}', not both")
    return keys[0] if t.has(keys[0]) else keys[1]


def _limits(t: Fields, robot: RobotModel) -> Limits:
    """Bounds in the file's units: arm joints in deg (rates deg/s, deg/s^2) or, prismatic, in m
    (m/s, m/s^2); wheel rates in deg/s. Each field has a short name (``qa``, ``velocity``,
    ``acceleration``) and the ``_deg`` one of the revolute-only robots."""
    na, nt = robot.na, robot.ntau
    units = _units(robot)
    robot_qa = np.column_stack([_from_si(robot, robot.qa_min), _from_si(robot, robot.qa_max)])
    qa_key = _alias(t, ("qa", "qa_deg"))
    qa = _pairs(t, qa_key, na, robot_qa, f"{na} arm joints, {', '.join(units)}")
    if qa_key != "qa":
        t.raw("qa", None)
    if np.any(qa[:, 0] < robot_qa[:, 0] - 1e-9) or np.any(qa[:, 1] > robot_qa[:, 1] + 1e-9):
        raise t.error(
            qa_key, qa.tolist(), f"bounds within the robot's joint range {robot_qa.tolist()} "
            f"({', '.join(units)})"
        )
    free = np.column_stack([np.full(nt, -np.inf), np.full(nt, np.inf)])
    qd = np.r_[np.inf, np.inf, _from_si(robot, np.array([lk.qd_max for lk in robot.links]))]
    speeds = np.column_stack([-qd, qd])  # the robot's joint speed bounds (URDF <limit velocity>)
    tau_order = "tau order: right wheel, left wheel, arm joints"
    rates = []
    for keys, unit, default in ((("velocity", "velocity_deg_s"), "/s", speeds),
                                (("acceleration", "acceleration_deg_s2"), "/s^2", free)):
        key = _alias(t, keys)
        shown_units = ", ".join(u + unit for u in ["deg", "deg", *units])
        arr = _pairs(t, key, nt, default, f"{tau_order}; {shown_units}")
        t.raw(keys[0] if key != keys[0] else keys[1], None)
        if np.any(arr[:, 0] > 0) or np.any(arr[:, 1] < 0):
            raise t.error(
                key, arr.tolist(), "pairs with min <= 0 <= max (the motion starts and ends at rest)"
            )
        arr = arr.copy()
        arr[:2] = np.deg2rad(arr[:2])
        arr[2:] = _to_si(robot, arr[2:].T).T
        rates.append(arr)
    v_r, a_r = rates
    robot_tau = np.column_stack([-robot.tau_max, robot.tau_max])
    tau = _pairs(t, "torque", nt, robot_tau, f"{tau_order}; N m, or N for a prismatic joint")
    if np.any(tau[:, 0] < robot_tau[:, 0] - 1e-9) or np.any(tau[:, 1] > robot_tau[:, 1] + 1e-9):
        raise t.error(
            "torque",
            tau.tolist(),
            f"bounds within the robot's +-tau_max {robot.tau_max.tolist()} N m",
        )
    curvature = math.inf
    if t.has("curvature_max"):
        curvature = t.number("curvature_max", lo=CURVATURE_RANGE[0], hi=CURVATURE_RANGE[1])
    t.done()
    qa_r = _to_si(robot, qa.T).T
    return Limits(
        qa_min=qa_r[:, 0],
        qa_max=qa_r[:, 1],
        v_min=v_r[:, 0],
        v_max=v_r[:, 1],
        a_min=a_r[:, 0],
        a_max=a_r[:, 1],
        tau_min=tau[:, 0],
        tau_max=tau[:, 1],
        curvature_max=float(curvature),
    )


def _cost(t: Fields, robot: RobotModel, limits: Limits) -> Cost:
    alpha = t.number("alpha", 0.0, lo=0.0, hi=1.0)
    if alpha >= 1.0:
        raise t.error("alpha", alpha, "a number in [0, 1): alpha = 1 needs a fixed travel time")
    beta = t.number("beta", 0.0, lo=0.0, hi=1.0)
    w = t.vector("w", robot.ntau, default=[1.0] * robot.ntau, lo=0.0)
    et_max = t.number("et_max", lo=0.0, lo_open=True) if t.has("et_max") else None
    t.done()
    if beta > 0:
        vmax = np.maximum(-limits.v_min, limits.v_max)
        bad = [i for i in range(robot.ntau) if w[i] > 0 and not np.isfinite(vmax[i])]
        if bad:
            raise t.error(
                "beta",
                beta,
                "0 unless limits.velocity_deg_s bounds every weighted joint "
                f"(the power P of eq. 7 divides by qdot_max; unbounded: tau index {bad})",
            )
    return Cost(alpha=alpha, beta=beta, w=w, et_max=et_max)


def _discretisation(t: Fields) -> Discretisation:
    d = Discretisation()
    out = Discretisation(
        nm=t.integer("nm", d.nm, lo=1, hi=MAX_MOTION_NODES),
        platform_nodes=t.integer("np", d.platform_nodes, lo=0, hi=MAX_NODES),
        arm_nodes=t.integer("na", d.arm_nodes, lo=0, hi=MAX_NODES),
        order=t.integer("order", d.order, lo=2, hi=10),
        platform_order=t.integer("platform_order", d.platform_order, lo=3, hi=10),
        motion_degree=t.integer("motion_degree", d.motion_degree, lo=1, hi=5),
        samples=t.integer("samples", d.samples, lo=20, hi=MAX_SAMPLES),
        collision_stride=t.integer("collision_stride", d.collision_stride, lo=1, hi=1000),
        corridor_half_width=t.number(
            "corridor_half_width", d.corridor_half_width, lo=0.0, lo_open=True
        ),
        decimate=t.boolean("decimate", d.decimate),
        platform_nodes_min=t.integer("np_min", d.platform_nodes_min, lo=0, hi=MAX_NODES),
        arm_nodes_min=t.integer("na_min", d.arm_nodes_min, lo=0, hi=MAX_NODES),
    )
    t.done()
    _check_sampling(t, out)
    for key, value, extra, k in (
        ("np", out.platform_nodes, 4, out.platform_order),
        ("na", out.arm_nodes, 2, out.order),
        ("np_min", out.platform_nodes_min, 4, out.platform_order),
        ("na_min", out.arm_nodes_min, 2, out.order),
    ):
        if value + extra < k:
            raise t.error(
                key,
                value,
                f"at least order - {extra} = {k - extra} (a B-spline of order "
                f"{k} needs {k} control points; {key} + {extra} are used)",
            )
    if out.platform_nodes_min > out.platform_nodes:
        raise t.error("np_min", out.platform_nodes_min, f"at most np = {out.platform_nodes}")
    if out.arm_nodes_min > out.arm_nodes:
        raise t.error("na_min", out.arm_nodes_min, f"at most na = {out.arm_nodes}")
    return out


def _check_sampling(t: Fields, d: Discretisation) -> None:
    """The xi grid must resolve the splines and the collision test must check enough samples.

    ``samples`` >= 3 per control point of the finest spline (Np + 4 platform, Na + 2 arm,
    nm + motion_degree + 1 motion), so every basis function is seen on several samples;
    ``collision_stride`` <= (samples - 1) // 10, so at least 10 checked intervals: with fewer,
    the shapes grown by the motion between checked samples cover most of the floor and no
    collision-free initial guess exists.
    """
    ctrl = max(d.platform_nodes + 4, d.arm_nodes + 2, d.nm + d.motion_degree + 1)
    if d.samples < 3 * ctrl:
        raise t.error(
            "samples",
            d.samples,
            f"an integer in [{3 * ctrl}, {MAX_SAMPLES}]: at least 3 samples per control point of "
            f"the finest spline ({ctrl} control points)",
        )
    most = max(1, (d.samples - 1) // 10)
    if d.collision_stride > most:
        raise t.error(
            "collision_stride",
            d.collision_stride,
            f"an integer in [1, {most}]: (samples - 1) // 10 with samples = {d.samples}, so "
            "that collisions are checked on at least 10 intervals",
        )


def evaluation_bytes(problem: Problem, batch: int) -> int:
    """Estimated peak memory (bytes) of evaluating ``batch`` candidates of ``problem``.

    An upper estimate fitted to tracemalloc peaks of
    :class:`~wmm_gym.rpa.evaluator.Evaluator` construction and of one ``evaluate`` on the
    shipped problems with varied samples, nodes and batch (it lies above each): the evaluation
    takes ``150 nq + 6 d + 50 n_obstacles + 200`` bytes per candidate and checked row (nq = 3 + na
    coordinates, d the dimension of x, rows = samples + d for the grid and the knots), and the
    construction ``2 d^2`` bytes per sample plus ``64 * 50 nq`` per row (the initial guess tries
    64 candidates at once). Returns the larger of the two. Use it to bound a batch option (a
    population size) so that one evaluation stays within memory.
    """
    d = problem.discretisation
    nq = problem.robot.nq
    dim = 2 * d.platform_nodes + d.arm_nodes * problem.robot.na + d.nm + 6
    rows = d.samples + dim
    per = 150 * nq + 6 * dim + 50 * len(problem.obstacles) + 200
    evaluation = int(batch) * rows * per
    construction = d.samples * 2 * dim * dim + rows * 64 * 50 * nq
    return int(max(evaluation, construction))


def _check_memory(problem: Problem, t: Fields) -> None:
    need = evaluation_bytes(problem, DEFAULT_BATCH)
    if need > MAX_EVALUATION_BYTES:
        d = problem.discretisation
        raise t.error(
            "discretisation",
            {"samples": d.samples, "np": d.platform_nodes, "na": d.arm_nodes, "nm": d.nm},
            f"sizes whose evaluation of {DEFAULT_BATCH} candidates needs at most "
            f"{MAX_EVALUATION_BYTES >> 20} MiB (estimated {need >> 20} MiB: "
            "evaluation_bytes); fewer samples or nodes",
        )


def _goal(t: Fields, robot: RobotModel, floor, limits: Limits, start: np.ndarray) -> Goal:
    if t.has("config") == t.has("ee"):
        raise FileFormatError(
            f"{shown_path(t.file)}: table 'goal' has "
            f"{'both' if t.has('config') else 'neither'} 'config' and 'ee'; expected exactly one "
            "of them (a goal configuration, or an end-effector state)"
        )
    if t.has("config"):
        if t.has("free"):
            raise t.error("free", t.data["free"], "no 'free' with a goal configuration")
        q = _configuration(t, "config", robot, floor, limits.qa_min, limits.qa_max)
        t.done()
        if np.max(np.abs(q - start)) < SAME_CONFIGURATION:
            raise t.error(
                "config",
                t.data["config"],
                "a goal other than the start (they are the same configuration: the answer is "
                "T = 0 with no motion, nothing to plan)",
            )
        return Goal("config", q=q)
    ee = t.vector("ee", 6)
    free_names = t.raw("free", [])
    if (
        not isinstance(free_names, list)
        or not all(isinstance(v, str) and v in EE_NAMES for v in free_names)
        or len(set(free_names)) != len(free_names)
    ):
        raise t.error("free", free_names, f"a list of distinct names among {list(EE_NAMES)}")
    t.done()
    free = np.array([n in free_names for n in EE_NAMES])
    W, H = floor
    value = t.data["ee"]
    if (not free[0] and not 0 <= ee[0] <= W) or (not free[1] and not 0 <= ee[1] <= H):
        raise t.error(
            "ee", value, f"an end-effector (x, y) inside the floor [0, {fmt(W)}] x [0, {fmt(H)}]"
        )
    for i, lim in ((3, 360.0), (4, 90.0), (5, 180.0)):
        if not free[i] and abs(ee[i]) > lim:
            raise t.error("ee", value, f"{EE_NAMES[i]} in [-{fmt(lim)}, {fmt(lim)}] deg")
    ee = ee.copy()
    ee[3:] = np.deg2rad(ee[3:])
    ee[free] = 0.0
    # a free x or y is nominally the start's: the corridor needs a target inside the floor
    ee[:2] = np.where(free[:2], ee_state(robot, start)[:2], ee[:2])
    return Goal("ee", ee=ee, free=free)


def _reference(t: Fields) -> Reference:
    ref = Reference(
        T=t.number("T", lo=0.0) if t.has("T") else None,
        J=t.number("J", lo=0.0) if t.has("J") else None,
        note=t.string("note", ""),
    )
    t.done()
    return ref


def _warn_radians(file, start: np.ndarray, goal: Goal, robot: RobotModel) -> None:
    """Angles in a file are degrees; warn when they all look like radians."""
    revolute = [True] + [u == "deg" for u in _units(robot)]  # theta, then the arm joints
    angles = list(start[2:][revolute])
    if goal.kind == "config":
        angles += list(goal.q[2:][revolute])
    else:
        angles += [a for a, f in zip(goal.ee[3:], goal.free[3:], strict=True) if not f]
    angles = np.rad2deg(angles)  # back to the file's numbers
    if np.all(np.abs(angles) <= math.pi) and np.any(np.abs(angles - np.round(angles)) > 1e-6):
        warnings.warn(
            f"{shown_path(file)}: every angle of 'start' and 'goal' lies within +-pi and some "
            f"are not whole degrees ({np.round(angles, 4).tolist()}): are they radians? "
            "Problem files use degrees",
            UserWarning,
            stacklevel=3,
        )


def parse_problem(data: dict[str, Any], source: str | Path) -> Problem:
    """Build and validate a :class:`Problem` from a parsed TOML table; errors name ``source``."""
    top = Fields(data, source)
    stem = Path(str(source)).stem
    pid = top.string("id", stem)
    if not ID_PATTERN.fullmatch(pid) or ".." in pid:
        raise top.error(
            "id",
            pid,
            "1 to 64 letters, digits, '.', '_' or '-', starting with a letter or digit, without "
            "'..' (an id names output folders)" + ("; rename the file or give 'id'" if pid == stem
                                                   and not top.has("id") else ""),
        )
    description = top.string("description", "")
    robot = with_found_pairs(_robot(top, source))
    floor = _floor(top)
    stability = top.boolean("stability")
    tolerance = top.number("collision_tolerance", 0.02, lo=0.0, lo_open=True)
    limits = _limits(top.table("limits", {}), robot)
    start = _configuration(top, "start", robot, floor, limits.qa_min, limits.qa_max)
    goal = _goal(top.table("goal"), robot, floor, limits, start)
    obstacles = tuple(
        _obstacle(t, floor) for t in top.tables("obstacles", max_len=MAX_OBSTACLES)
    )
    cost = _cost(top.table("cost", {}), robot, limits)
    disc = _discretisation(top.table("discretisation", {}))
    milestones = (
        top.matrix("milestones", 2, max_rows=MAX_MILESTONES)
        if top.has("milestones")
        else top.raw("milestones", None)
    )
    reference = _reference(top.table("reference", {}))
    top.done()
    for arr in (start, goal.q, goal.ee, goal.free, milestones):
        if arr is not None:
            arr.setflags(write=False)

    problem = Problem(
        id=pid,
        description=description,
        robot=robot,
        floor=floor,
        obstacles=obstacles,
        start=start,
        goal=goal,
        limits=limits,
        stability=stability,
        cost=cost,
        discretisation=disc,
        milestones=milestones,
        collision_tolerance=tolerance,
        reference=reference,
        source=str(source),
    )
    _check_memory(problem, top)
    _warn_radians(source, start, goal, robot)
    check_free(problem, top, "start", start, data["start"])
    if goal.kind == "config":
        check_free(
            problem, Fields(data["goal"], source, "goal"), "config", goal.q, data["goal"]["config"]
        )
    else:
        check_reachable(problem, Fields(data["goal"], source, "goal"))
    if milestones is not None:
        check_milestones(problem, top, milestones)
    return problem
