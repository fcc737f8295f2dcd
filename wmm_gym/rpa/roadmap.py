"""The corridor's roadmap (section 5.6, step 1): where the platform may go.

:func:`milestones`: a broken line start -> milestones -> goal through the free floor, given by
the problem or computed on a visibility graph over the obstacles inflated by the platform's
circumscribed radius plus a margin (shortest path; a grid graph as fallback).
:func:`node_centres`: Np points spread by arc length along that line, the centres of the boxes
the platform nodes search (:class:`wmm_gym.rpa.profiles.Parametrisation`). Pure geometry of the
problem: no profile, no collision code.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union

from wmm_gym.model.kinematics import platform_pose_for_ee
from wmm_gym.rpa.splines import platform_greville
from wmm_gym.tasks.problem import Problem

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


def default_goal_arm(problem: Problem) -> np.ndarray:
    """Nominal final arm configuration of an MPP task without a collision oracle: mid-range."""
    lo, hi = arm_bounds(problem)
    return 0.5 * (lo + hi)


def arm_bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """(na,), (na,): joint ranges searched, the problem's limits where finite, else the robot's."""
    lim = problem.limits
    lo = np.where(np.isfinite(lim.qa_min), lim.qa_min, problem.robot.qa_min).astype(float)
    hi = np.where(np.isfinite(lim.qa_max), lim.qa_max, problem.robot.qa_max).astype(float)
    return lo, hi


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
