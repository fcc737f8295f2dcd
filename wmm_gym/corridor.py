"""The corridor: milestones, node boxes, adaptive decimation and the initial guess (section 5.6).

A pre-processing phase of geometric calculations only, which biases the stochastic search:

1. :func:`milestones`: a broken line start -> milestones -> goal through the free floor, given by
   the problem or computed by a roadmap (visibility graph over obstacles inflated by the
   platform's circumscribed radius plus a margin, shortest path; a grid graph as fallback).
2. :func:`node_centres`: Np points evenly spread by arc length along that broken line, the centres
   of the boxes the platform nodes search (:class:`wmm_gym.profiles.Parametrisation`).
3. :func:`decimate`: the paper's adaptive decimation of Np and Na.
4. :func:`initial_guess`: a collision-free corridor-following x, and for MPP tasks
   :func:`nominal_goal` (the nominal final arm configuration, eq. (13)).

:func:`plan` chains them. Collision tests are callables, so this module knows no collision code:
``is_free(q (B, S, 3 + na)) -> (B,) bool`` (the whole sampled path of each candidate is free) and
``config_free(q (..., 3 + na)) -> (...) bool`` (single configurations).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union

from wmm_gym.kinematics import platform_pose_for_ee
from wmm_gym.problems.problem import Problem
from wmm_gym.profiles import (
    ControlPoints,
    Parametrisation,
    arm_bounds,
    default_goal_arm,
    mpp_free_variables,
    platform_greville,
)

PathFree = Callable[[np.ndarray], np.ndarray]
ConfigFree = Callable[[np.ndarray], np.ndarray]

#: clearance (m) added to the platform's circumscribed radius when inflating obstacles
MARGIN = 0.05
#: segments per quarter circle of the inflated obstacles' vertices (the roadmap's nodes)
_QUAD_SEGS = 3


@dataclass(frozen=True)
class NominalGoal:
    """The nominal end of an MPP task: ``qa`` (na,) final arm configuration, ``ee`` (6,) the
    end-effector target with its free components chosen, ``q`` (3 + na,) the configuration of
    eq. (13)."""

    qa: np.ndarray
    ee: np.ndarray
    q: np.ndarray


@dataclass(frozen=True)
class Corridor:
    """Everything :func:`plan` found: ``milestones`` (k, 2), ``centres`` (Np, 2), ``nominal``
    (MPP tasks, else None), ``problem`` (with the decimated Np and Na), ``parametrisation`` and
    the collision-free initial guess ``x0`` (d,)."""

    milestones: np.ndarray
    centres: np.ndarray
    nominal: NominalGoal | None
    problem: Problem
    parametrisation: Parametrisation
    x0: np.ndarray


# -- geometry ---------------------------------------------------------------------------------
def platform_radius(problem: Problem) -> float:
    """Circumscribed radius (m) of the platform footprint about P's origin."""
    return float(np.max(np.linalg.norm(problem.robot.footprint, axis=1)))


def _platform_obstacles(problem: Problem, radius: float, quad_segs: int = 16) -> list:
    """Footprints of the obstacles the platform body can hit, inflated by ``radius`` (shapely).

    The polygons circumscribe the exact inflated shapes: each rounded arc of radius R is
    approximated by chords at distance R from its centre (vertices at R / cos(pi / (4 quad_segs))).
    """
    top = problem.robot.platform_height[1]
    grow = 1.0 / np.cos(np.pi / (4 * quad_segs))
    shapes = []
    for ob in problem.obstacles:
        if ob.z_min >= top or ob.z_max <= 0.0:
            continue
        if ob.kind == "circle":
            r = (ob.radius + radius) * grow
            shapes.append(Point(ob.center).buffer(r, quad_segs=quad_segs))
        else:
            shapes.append(Polygon(ob.vertices).buffer(radius * grow, quad_segs=quad_segs))
    return shapes


def inflated_obstacles(problem: Problem, radius: float):
    """Union (shapely geometry) of the platform obstacles inflated by ``radius`` (m)."""
    return unary_union(_platform_obstacles(problem, radius))


def goal_position(problem: Problem, nominal: NominalGoal | None = None) -> np.ndarray:
    """(2,) the platform's final position: the goal's, or eq. (13)'s for an MPP task (with the
    ``nominal`` goal, default the mid-range arm configuration)."""
    if not problem.is_mpp:
        return np.asarray(problem.goal.q[:2], dtype=float)
    if nominal is not None:
        return np.asarray(nominal.q[:2], dtype=float)
    pose, _ = platform_pose_for_ee(problem.robot, problem.goal.ee, default_goal_arm(problem))
    return pose[:2]


class _Free:
    """The floor region where the platform's origin keeps ``radius`` from obstacles and walls."""

    def __init__(self, problem: Problem, radius: float):
        W, H = problem.floor
        self.radius = radius
        self.inner = box(radius, radius, W - radius, H - radius)
        self.blocked = inflated_obstacles(problem, radius)
        shapely.prepare(self.inner)
        shapely.prepare(self.blocked)

    def point_ok(self, p: np.ndarray) -> bool:
        return bool(self.inner.covers(Point(p)) and not self.blocked.intersects(Point(p)))

    def segment_ok(self, a: np.ndarray, b: np.ndarray, trim_a: bool, trim_b: bool) -> bool:
        """The segment a-b is free; ``trim_*``: ignore its first ``radius`` from that end (for a
        start or goal inside the inflated region: the robot is known to be free there)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        length = float(np.linalg.norm(b - a))
        cut = self.radius * (trim_a + trim_b)
        if length <= cut:
            return True
        u = (b - a) / length if length > 0 else np.zeros(2)
        a2 = a + u * self.radius if trim_a else a
        b2 = b - u * self.radius if trim_b else b
        seg = LineString([a2, b2]) if length > 0 else Point(a)
        return bool(self.inner.covers(seg) and not self.blocked.intersects(seg))


def _shortest(graph: nx.Graph) -> list[int] | None:
    try:
        return nx.shortest_path(graph, 0, 1, weight="weight")
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return None


def _visibility_path(problem, free: _Free, start, goal) -> list[np.ndarray] | None:
    """Shortest path over the visibility graph of the inflated obstacles' vertices."""
    # vertices of polygons circumscribing the inflated region (slightly grown): chords between
    # neighbours clear it, and vertices are not on the blocked region's boundary
    grown = _platform_obstacles(problem, free.radius + 0.01, _QUAD_SEGS)
    verts = [np.asarray(c) for s in grown for c in s.exterior.coords[:-1]]
    pts = [start, goal] + [v for v in verts if free.point_ok(v)]
    trim = [not free.point_ok(start), not free.point_ok(goal)] + [False] * (len(pts) - 2)
    g = nx.Graph()
    g.add_nodes_from(range(len(pts)))
    for i, j in itertools.combinations(range(len(pts)), 2):
        if free.segment_ok(pts[i], pts[j], trim[i], trim[j]):
            g.add_edge(i, j, weight=float(np.linalg.norm(pts[i] - pts[j])))
    path = _shortest(g)
    return None if path is None else [pts[i] for i in path]


def _grid_path(problem, free: _Free, start, goal, step: float = 0.1) -> list[np.ndarray] | None:
    """Shortest 8-connected path over a grid of free points, then shortcut by visibility."""
    W, H = problem.floor
    xs, ys = np.arange(step / 2, W, step), np.arange(step / 2, H, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    ok = shapely.contains_xy(free.inner, gx, gy) & ~shapely.intersects_xy(free.blocked, gx, gy)
    g = nx.Graph()
    idx = {}
    pts: list[np.ndarray] = [start, goal]
    for i, j in zip(*np.nonzero(ok), strict=True):
        idx[i, j] = len(pts)
        pts.append(np.array([gx[i, j], gy[i, j]]))
    for (i, j), n in idx.items():
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            m = idx.get((i + di, j + dj))
            if m is not None:
                g.add_edge(n, m, weight=step * np.hypot(di, dj))
    trim = [not free.point_ok(start), not free.point_ok(goal)]
    grid = np.array(pts[2:]) if len(pts) > 2 else np.zeros((0, 2))
    for end in (0, 1):
        near = np.argsort(np.linalg.norm(grid - pts[end], axis=1))[:64] + 2
        for n in near:
            if free.segment_ok(pts[end], pts[n], trim[end], False):
                g.add_edge(end, int(n), weight=float(np.linalg.norm(pts[n] - pts[end])))
    path = _shortest(g)
    if path is None:
        return None
    # string pulling: from each kept point jump to the farthest visible point of the path
    flags = [trim[0]] + [False] * (len(path) - 2) + [trim[1]]
    out, i = [0], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not free.segment_ok(pts[path[i]], pts[path[j]], flags[i], flags[j]):
            j -= 1
        out.append(j)
        i = j
    return [pts[path[k]] for k in out]


def milestones(
    problem: Problem, goal_xy: np.ndarray | None = None, *, margin: float = MARGIN
) -> np.ndarray:
    """Interior milestone points (k, 2) of the corridor, start and goal positions excluded.

    The problem's ``milestones`` if given; otherwise the shortest path from start to goal over a
    visibility graph whose nodes are the vertices of the obstacles inflated by the platform's
    circumscribed radius plus ``margin`` (m) (edges must stay in that free region and the floor
    shrunk by the same radius), with an 8-connected grid graph as fallback; both are retried
    with the inscribed radius before giving up. A start or goal inside the inflated region is
    connected by ignoring the segment's first radius. ``goal_xy`` (2,): the platform's final
    position (default :func:`goal_position`).

    Raises
    ------
    ValueError : no corridor was found; the message asks for milestones in the problem file.
    """
    if problem.milestones is not None:
        return np.asarray(problem.milestones, dtype=float).reshape(-1, 2)
    start = np.asarray(problem.start[:2], dtype=float)
    goal = goal_position(problem) if goal_xy is None else np.asarray(goal_xy, dtype=float)
    r_out = platform_radius(problem)
    r_in = float(np.min(np.abs(problem.robot.footprint).max(axis=1)))
    for radius in (r_out + margin, r_in + margin):
        free = _Free(problem, radius)
        path = _visibility_path(problem, free, start, goal)
        if path is None:
            path = _grid_path(problem, free, start, goal)
        if path is not None:
            return np.array(path[1:-1], dtype=float).reshape(-1, 2)
    raise ValueError(
        f"problem {problem.id!r}: no corridor from {start.tolist()} to {goal.tolist()} clears "
        "the obstacles by the platform's radius; give 'milestones' in the problem file"
    )


_milestones = milestones  # for functions whose argument of that name shadows it


def node_centres(
    problem: Problem, milestones: np.ndarray, np_: int, goal_xy: np.ndarray | None = None
) -> np.ndarray:
    """(np_, 2) points spread by arc length on the broken line start -> milestones -> goal.

    Node j (1..np_) sits at the fraction of the length given by the Greville abscissae of the
    uniform platform spline (j / (np_ + 1) for order 4), so nodes on a straight line give a
    uniformly parametrised path.
    """
    if np_ < 0:
        raise ValueError(f"np_ is {np_}; expected >= 0 platform nodes")
    goal = goal_position(problem) if goal_xy is None else np.asarray(goal_xy, dtype=float)
    pts = np.vstack([problem.start[:2], np.asarray(milestones, float).reshape(-1, 2), goal])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    g = platform_greville(np_, problem.discretisation.platform_order)
    target = s[-1] * g[2:-2]
    return np.stack([np.interp(target, s, pts[:, 0]), np.interp(target, s, pts[:, 1])], axis=1)


def with_nodes(problem: Problem, np_: int, na: int) -> Problem:
    """The problem with ``discretisation.np_`` and ``na`` replaced."""
    disc = dataclasses.replace(problem.discretisation, np_=np_, na=na)
    return dataclasses.replace(problem, discretisation=disc)


# -- MPP nominal goal -------------------------------------------------------------------------
def nominal_goal(problem: Problem, config_free: ConfigFree, *, levels: int = 5) -> NominalGoal:
    """Deterministic nominal end of an MPP task (section 5.3).

    Candidates: a grid of ``levels`` values per joint over the joint ranges, and for a free yaw
    the target's yaw followed by 8 headings; the free x, y keep the target's values. They are
    ordered by the residual of eq. (13) (rounded to 1e-6), then by the distance of the arm
    configuration from the start's; the first whose eq. (13) configuration ``config_free``
    accepts is taken (if none, the first of the order).
    """
    if not problem.is_mpp:
        raise ValueError(f"problem {problem.id!r} is not an MPP task (goal kind 'ee')")
    lo, hi = arm_bounds(problem)
    axes = [np.linspace(a, b, levels) for a, b in zip(lo, hi, strict=True)]
    qa = np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(lo))
    ee0 = np.asarray(problem.goal.ee, dtype=float)
    yaws = [ee0[3]]
    if 3 in mpp_free_variables(problem):
        yaws += list(np.linspace(-np.pi, np.pi, 8, endpoint=False))
    qa_all = np.repeat(qa, len(yaws), axis=0)
    ee = np.repeat(ee0[None], len(qa_all), axis=0)
    ee[:, 3] = np.tile(yaws, len(qa))
    pose, residual = platform_pose_for_ee(problem.robot, ee, qa_all)
    free = np.asarray(problem.goal.free, dtype=bool)[[2, 4, 5]]
    res = np.round(np.linalg.norm(np.where(free, 0.0, residual), axis=1), 6)
    dist = np.linalg.norm(qa_all - problem.start[3:], axis=1)
    order = np.lexsort((np.arange(len(dist)), dist, res))
    q = np.concatenate([pose, qa_all], axis=1)[order]
    ok = np.asarray(config_free(q), dtype=bool)
    k = int(np.argmax(ok)) if ok.any() else 0
    return NominalGoal(qa=qa_all[order][k], ee=ee[order][k], q=q[k])


# -- decimation and initial guess -------------------------------------------------------------
def _control_points(par: Parametrisation, platform_nodes, arm_nodes, goal_q, ee) -> ControlPoints:
    """Control points (B = len(arm_nodes)) with the default motion, to encode."""
    B = len(arm_nodes)
    plat = np.zeros((B, par.np_ + 4, 2))
    plat[:, 2:-2] = platform_nodes
    arm = np.zeros((B, par.na_nodes + 2, par.robot.na))
    arm[:, 1:-1] = arm_nodes
    return ControlPoints(
        motion=np.ones((B, par.nm + 2)),
        platform=plat,
        arm=arm,
        goal_q=np.repeat(goal_q[None], B, 0),
        ee_goal=np.repeat(ee[None], B, 0),
        residual=np.zeros((B, 3)),
    )


def _along(path: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Points (n, D) of ``path`` (K, D), sampled at lambda = linspace(0, 1, K), at ``lam`` (n,)."""
    grid = np.linspace(0.0, 1.0, len(path))
    return np.stack([np.interp(lam, grid, path[:, j]) for j in range(path.shape[1])], axis=1)


def arm_path_of(par: Parametrisation, x: np.ndarray, samples: int = 101) -> np.ndarray:
    """(samples, na) the arm path of candidate ``x`` (d,) at lambda = linspace(0, 1, samples)."""
    cp = par.decode(x)
    lam = np.linspace(0.0, 1.0, samples)[None]
    return par.arm.evaluate(cp.arm, lam)[0, :, 0].T


def _reference_x(
    par: Parametrisation, arm_path: np.ndarray | None, goal_q: np.ndarray, ee: np.ndarray
) -> np.ndarray:
    """x (d,) of the reference profile: platform nodes at the corridor centres, arm nodes on
    ``arm_path`` (K, na) (lambda-uniform samples; default the straight line to ``goal_q``) at the
    arm spline's Greville abscissae, the default motion profile."""
    if arm_path is None:
        arm_path = np.stack([par.start[3:], goal_q[3:]])
    nodes = _along(np.asarray(arm_path, dtype=float), par.arm.greville[1:-1])
    return par.encode(_control_points(par, par.centres[None], nodes[None], goal_q, ee))[0]


def decimate(
    problem: Problem,
    is_free: PathFree,
    milestones: np.ndarray | None = None,
    nominal: NominalGoal | None = None,
    arm_path: np.ndarray | None = None,
) -> tuple[int, int]:
    """The paper's adaptive decimation of Np and Na (section 5.6).

    From ``discretisation.np_`` and ``na``: Np platform nodes evenly spread on the broken line
    through ``milestones`` (default :func:`milestones`); Na arm nodes on the selected arm path
    ``arm_path`` (K, na), samples at lambda = linspace(0, 1, K) (default the straight line from
    the start to the goal arm configuration), at the platform positions of the same lambda; the
    default motion profile. The generalized path is checked with ``is_free``. Each step tries,
    in this order, (Np - 1, Na - 1), (Np - 1, Na), (Np, Na - 1) within ``np_min``, ``na_min``
    and keeps the first collision-free one; it stops when none is free or the minimums are
    reached.

    Returns
    -------
    (np_, na) : the last collision-free counts (the starting ones when even those collide).
    """
    disc = problem.discretisation
    goal_xy = goal_position(problem, nominal)
    ms = _milestones(problem, goal_xy=goal_xy) if milestones is None else milestones
    kw = {} if nominal is None else {"goal_arm": nominal.qa, "goal_ee": nominal.ee}

    def free(counts: list[tuple[int, int]]) -> np.ndarray:
        out = []
        for np_, na in counts:
            p = with_nodes(problem, np_, na)
            par = Parametrisation(p, node_centres(p, ms, np_, goal_xy), **kw)
            x = _reference_x(par, arm_path, par.nominal_goal_q, par.nominal_ee)
            out.append(par.profiles(x).q[0])
        return np.asarray(is_free(np.stack(out)), dtype=bool)

    cur = (disc.np_, disc.na)
    if not free([cur])[0]:
        return cur
    while True:
        n, a = cur
        trials = [(n - 1, a - 1), (n - 1, a), (n, a - 1)]
        trials = [t for t in trials if t[0] >= disc.np_min and t[1] >= disc.na_min]
        if not trials:
            return cur
        ok = free(trials)
        if not ok.any():
            return cur
        cur = trials[int(np.argmax(ok))]


def _fold_alternatives(par: Parametrisation, linear: np.ndarray) -> list[np.ndarray]:
    """Deterministic arm alternatives (Na, na) in the middle of the path (weights rising from
    the ends): one joint (joint 2 first) moved to 90 % of a bound, then halfway there; then all
    joints to mid-range."""
    lo, hi = par.qa_lo, par.qa_hi
    mid = 0.5 * (lo + hi)
    na = par.robot.na
    w = np.clip(2.5 * np.sin(np.pi * par.arm.greville[1:-1]), 0.0, 1.0)[:, None]
    joints = [1, 0] + list(range(2, na)) if na > 1 else [0]
    out = []
    for strength in (0.9, 0.45):
        for j in joints:
            for bound in (hi[j], lo[j]):
                target = linear.copy()
                target[:, j] = mid[j] + strength * (bound - mid[j])
                out.append(linear + w * (target - linear))
    out.append(linear + w * (mid - linear))
    return out


def _fitted_nodes(par: Parametrisation, ms: np.ndarray, goal_q: np.ndarray) -> np.ndarray:
    """(Np, 2) platform nodes whose spline fits the broken line start -> ``ms`` -> goal by least
    squares (arc-length parameter, the four fixed control points kept): unlike nodes on the
    line, the spline then cuts the milestones' corners only a little."""
    pts = np.vstack([par.start[:2], np.asarray(ms, float).reshape(-1, 2), goal_q[:2]])
    u = np.linspace(0.0, 1.0, 20 * (par.np_ + 4))
    target = _along_arclength(pts, u)
    n = par.np_ + 4
    N = par.platform.evaluate(np.eye(n)[None], u[None])[0, :, 0].T  # (samples, n) basis values
    s, g = par.start, goal_q
    fixed = np.array([
        s[:2], s[:2] + par.d0 * np.array([np.cos(s[2]), np.sin(s[2])]),
        g[:2] - par.d1 * np.array([np.cos(g[2]), np.sin(g[2])]), g[:2],
    ])  # fmt: skip
    rhs = target - N[:, [0, 1, n - 2, n - 1]] @ fixed
    nodes = np.linalg.lstsq(N[:, 2:-2], rhs, rcond=None)[0]
    return np.clip(nodes, par.box_lo, par.box_hi)


def _along_arclength(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the arc-length ``fractions`` (n,) of the broken line ``points`` (k, 2)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    t = fractions * s[-1]
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def initial_guess(
    problem: Problem,
    parametrisation: Parametrisation,
    is_free: PathFree,
    rng: np.random.Generator | None = None,
    config_free: ConfigFree | None = None,
    *,
    milestones: np.ndarray | None = None,
    random_batches: int = 8,
    batch: int = 64,
) -> np.ndarray:
    """x (d,) of a collision-free profile following the corridor; deterministic.

    The motion profile is the default (x = 0). Deterministic candidates, in order, checked in
    one batch: platform nodes at the corridor centres, then nodes fitted so that the spline
    follows the broken line through ``milestones`` (default :func:`milestones`); each with the
    arm path interpolating start to goal, then the arm alternatives (one joint, joint 2 first,
    folded towards a bound in the middle of the path; all joints to mid-range). Then up to
    ``random_batches`` batches of ``batch`` random candidates from ``rng`` (default a fixed
    seed): arm nodes uniform in their ranges, platform nodes perturbed about the centres with a
    spread growing from 0.1 to 1 (in x units). The first free candidate is returned. For an MPP
    task the goal variables are the nominal goal: :func:`nominal_goal` with ``config_free`` when
    given, else the parametrisation's.

    Raises
    ------
    RuntimeError : no candidate was collision-free.
    """
    par = parametrisation
    rng = np.random.default_rng(0) if rng is None else rng
    if problem.is_mpp and config_free is not None:
        nom = nominal_goal(problem, config_free)
        goal_q, ee = nom.q, nom.ee
    else:
        goal_q, ee = par.nominal_goal_q, par.nominal_ee
    if milestones is None:
        milestones = _milestones(problem, goal_xy=goal_q[:2])
    linear = _along(np.stack([par.start[3:], goal_q[3:]]), par.arm.greville[1:-1])
    arms = np.stack([linear] + _fold_alternatives(par, linear))
    platforms = np.stack([par.centres, _fitted_nodes(par, milestones, goal_q)])
    plat = np.repeat(platforms, len(arms), axis=0)
    X = par.encode(_control_points(par, plat, np.tile(arms, (2, 1, 1)), goal_q, ee))
    X = np.clip(X, -1.0, 1.0)
    ok = np.asarray(is_free(par.profiles(X).q), dtype=bool)
    if ok.any():
        return X[int(np.argmax(ok))]
    L = par.layout
    for k in range(random_batches):
        Xr = np.repeat(X[:1], batch, axis=0)
        spread = 0.1 + 0.9 * k / max(random_batches - 1, 1)
        n_pl = L.platform.stop - L.platform.start
        Xr[:, L.platform] += spread * rng.standard_normal((batch, n_pl))
        Xr[:, L.arm] = rng.uniform(-1.0, 1.0, (batch, L.arm.stop - L.arm.start))
        Xr = np.clip(Xr, -1.0, 1.0)
        ok = np.asarray(is_free(par.profiles(Xr).q), dtype=bool)
        if ok.any():
            return Xr[int(np.argmax(ok))]
    raise RuntimeError(
        f"problem {problem.id!r}: no collision-free initial guess in "
        f"{len(X) + random_batches * batch} candidates; give 'milestones' in the problem file "
        "or widen discretisation.corridor_half_width"
    )


def plan(
    problem: Problem,
    is_free: PathFree,
    config_free: ConfigFree | None = None,
    rng: np.random.Generator | None = None,
) -> Corridor:
    """The whole pre-processing of section 5.6.

    Nominal goal (MPP tasks, with ``config_free``; else mid-range), milestones, node centres,
    parametrisation and initial guess at ``discretisation.np_``, ``na``; then, when
    ``discretisation.decimate``, the decimation along the initial guess's arm path, and the
    decimated reference profile (collision-free by construction) as the initial guess.
    """
    nominal = None
    if problem.is_mpp and config_free is not None:
        nominal = nominal_goal(problem, config_free)
    kw = {} if nominal is None else {"goal_arm": nominal.qa, "goal_ee": nominal.ee}
    goal_xy = goal_position(problem, nominal)
    ms = milestones(problem, goal_xy=goal_xy)
    centres = node_centres(problem, ms, problem.discretisation.np_, goal_xy)
    par = Parametrisation(problem, centres, **kw)
    x0 = initial_guess(problem, par, is_free, rng, milestones=ms)
    if problem.discretisation.decimate:
        arm_path = arm_path_of(par, x0)
        counts = decimate(problem, is_free, ms, nominal, arm_path)
        if counts != (problem.discretisation.np_, problem.discretisation.na):
            problem = with_nodes(problem, *counts)
            centres = node_centres(problem, ms, counts[0], goal_xy)
            par = Parametrisation(problem, centres, **kw)
            x0 = _reference_x(par, arm_path, par.nominal_goal_q, par.nominal_ee)
    return Corridor(ms, centres, nominal, problem, par, x0)
