"""The corridor's roadmap (section 5.6, step 1): where the platform may go.

:func:`milestones`: a broken line start -> milestones -> goal through the free floor, given by
the problem or computed on a visibility graph over the obstacles inflated by the platform's
circumscribed radius plus a margin (shortest path; a grid graph as fallback).
:func:`node_centres`: Np points spread by arc length along that line, the centres of the boxes
the platform nodes search (:class:`wmm_gym.rpa.profiles.Parametrisation`). Pure geometry of the
problem: no profile, no collision code.
"""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Point, Polygon, box
from shapely.ops import unary_union

from wmm_gym.rpa.splines import platform_greville
from wmm_gym.tasks.problem import Problem

#: clearance (m) added to the platform's circumscribed radius when inflating obstacles
MARGIN = 0.05
#: segments per quarter circle of the inflated obstacles' vertices (the roadmap's nodes)
_QUAD_SEGS = 3
#: most edges the visibility search tests before it gives way to the grid path: its work
#: grows with the vertices near the shortest path, which a floor crowded with many-sided
#: obstacles makes tens of thousands, while the shipped problems and families need at most
#: a few hundred; the grid path's work is bounded by the floor's size (MAX_FLOOR)
MAX_EDGE_TESTS = 5_000


# -- geometry ---------------------------------------------------------------------------------
def platform_radius(problem: Problem) -> float:
    """Circumscribed radius (m) of the platform footprint about P's origin."""
    return float(np.max(np.linalg.norm(problem.robot.footprint, axis=1)))


def _platform_obstacles(problem: Problem, radius: float, quad_segs: int = 16) -> list[Any]:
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


def inflated_obstacles(problem: Problem, radius: float) -> Any:
    """Union (shapely geometry) of the platform obstacles inflated by ``radius`` (m)."""
    return unary_union(_platform_obstacles(problem, radius))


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
        return bool(self.points_ok(np.asarray(p, dtype=float)[None])[0])

    def points_ok(self, P: np.ndarray) -> np.ndarray:
        """(m,) bool: the points P (m, 2) are free (one vectorised shapely call per test)."""
        pts = shapely.points(P)
        return np.asarray(shapely.covers(self.inner, pts) & ~shapely.intersects(self.blocked, pts))

    def segment_ok(self, a: np.ndarray, b: np.ndarray, trim_a: bool, trim_b: bool) -> bool:
        """The segment a-b is free; ``trim_*``: ignore its first ``radius`` from that end (for a
        start or goal inside the inflated region: the robot is known to be free there)."""
        a, b = np.asarray(a, float)[None], np.asarray(b, float)[None]
        return bool(self.segments_ok(a, b, np.array([trim_a]), np.array([trim_b]))[0])

    def segments_ok(self, A: np.ndarray, B: np.ndarray, trim_a: np.ndarray,
                    trim_b: np.ndarray) -> np.ndarray:  # fmt: skip
        """(m,) bool: :meth:`segment_ok` of the rows of A, B (m, 2) and the flags (m,)."""
        length = np.sqrt(np.sum((B - A) ** 2, axis=1))
        cut = self.radius * (trim_a.astype(float) + trim_b.astype(float))
        short = length <= cut
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(length[:, None] > 0, (B - A) / length[:, None], 0.0)
        A2 = np.where(trim_a[:, None], A + u * self.radius, A)
        B2 = np.where(trim_b[:, None], B - u * self.radius, B)
        geoms = shapely.linestrings(np.stack([A2, B2], axis=1))
        point = length <= 0
        if point.any():
            geoms[point] = shapely.points(A[point])
        ok = shapely.covers(self.inner, geoms) & ~shapely.intersects(self.blocked, geoms)
        return np.asarray(short | ok)


def _visibility_nodes(
    problem: Problem, free: _Free, start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The visibility graph's nodes (n, 2) (start, goal, then the free vertices of polygons
    circumscribing the inflated region, slightly grown: chords between neighbours clear it,
    and vertices are not on the blocked region's boundary) and their trim flags (n,)."""
    grown = _platform_obstacles(problem, free.radius + 0.01, _QUAD_SEGS)
    verts = np.array([c for s in grown for c in s.exterior.coords[:-1]], dtype=float)
    verts = verts.reshape(-1, 2)
    ends = np.array([start, goal], dtype=float)
    pts = np.concatenate([ends, verts[free.points_ok(verts)]]) if len(verts) else ends
    trim = np.zeros(len(pts), dtype=bool)
    trim[:2] = ~free.points_ok(ends)
    return pts, trim


class _Edges:
    """The candidate edges of one settled node ``u``, in increasing A* key ``g(u) + |u v| +
    h(v)``, their visibility tested in growing vectorised chunks as the search reaches them."""

    def __init__(self, u: int, key: np.ndarray, dist: np.ndarray):
        self.u, self.dist = u, dist
        self.order = np.argsort(key, kind="stable")
        self.key = key[self.order]
        self.seen = np.zeros(0, dtype=bool)
        self.next = 0

    def visible(self, free: _Free, pts: np.ndarray, trim: np.ndarray, k: int,
                tested: list[int]) -> bool:  # fmt: skip
        """Whether the ``k``-th candidate's edge is free (tested with the ones after it; the
        tests counted in ``tested[0]``)."""
        if k >= len(self.seen):
            stop = min(len(self.order), max(2 * len(self.seen), k + 32))
            tested[0] += stop - len(self.seen)
            v = self.order[len(self.seen) : stop]
            u = np.full(len(v), self.u)
            self.seen = np.concatenate(
                [self.seen, free.segments_ok(pts[u], pts[v], trim[u], trim[v])]
            )
        return bool(self.seen[k])


def _visibility_path(
    problem: Problem, free: _Free, start: np.ndarray, goal: np.ndarray,
    max_tests: int | None = None, tested: list[int] | None = None,
) -> list[np.ndarray] | None:
    """Shortest path over the visibility graph of the inflated obstacles' vertices: every pair
    of nodes whose segment is free is an edge (:func:`_visibility_nodes`); None when there is
    none, or when finding it would test more than ``max_tests`` edges (default
    :data:`MAX_EDGE_TESTS`); ``tested``: a one-item list the count of edges tested is added
    to.

    The graph is searched by lazy A* (Euclidean distance to the goal: a consistent heuristic)
    rather than built: an edge is tested only when it is the cheapest way on, so the work is
    the edges near the shortest path, not all pairs, and the path found is the graph's
    shortest one.
    """
    max_tests = MAX_EDGE_TESTS if max_tests is None else max_tests
    tested = [0] if tested is None else tested
    budget = tested[0] + max_tests
    pts, trim = _visibility_nodes(problem, free, start, goal)
    n = len(pts)
    h = np.sqrt(np.sum((pts - pts[1]) ** 2, axis=1))
    g = np.full(n, np.inf)
    parent = np.full(n, -1)
    closed = np.zeros(n, dtype=bool)
    edges: dict[int, _Edges] = {}
    heap: list[tuple[float, int]] = []

    def settle(v: int, cost: float, via: int) -> None:
        g[v], parent[v], closed[v] = cost, via, True
        dist = np.sqrt(np.sum((pts - pts[v]) ** 2, axis=1))
        e = edges[v] = _Edges(v, cost + dist + h, dist)
        _advance(e)
        if e.next < n:
            heapq.heappush(heap, (float(e.key[e.next]), v))

    def _advance(e: _Edges) -> None:
        while e.next < n and closed[e.order[e.next]]:
            e.next += 1

    settle(0, 0.0, -1)
    while heap and not closed[1] and tested[0] <= budget:
        key, u = heapq.heappop(heap)
        e = edges[u]
        _advance(e)  # candidates settled since the entry was pushed are skipped
        if e.next >= n:
            continue
        if e.key[e.next] > key:  # so its key grew: back in its place in the queue
            heapq.heappush(heap, (float(e.key[e.next]), u))
            continue
        k = e.next
        v = int(e.order[k])
        e.next += 1
        _advance(e)
        if e.next < n:
            heapq.heappush(heap, (float(e.key[e.next]), u))
        if e.visible(free, pts, trim, k, tested):
            settle(v, float(g[u] + e.dist[v]), u)
    if not closed[1]:
        return None
    path = [1]
    while path[-1] != 0:
        path.append(int(parent[path[-1]]))
    return [pts[i] for i in reversed(path)]


def _grid_path(
    problem: Problem, free: _Free, start: np.ndarray, goal: np.ndarray, step: float = 0.1
) -> list[np.ndarray] | None:
    """Shortest 8-connected path over a grid of free points (scipy's Dijkstra on a sparse
    graph: a floor at the problem files' limits has about 90,000 points), then shortcut by
    visibility."""
    W, H = problem.floor
    xs, ys = np.arange(step / 2, W, step), np.arange(step / 2, H, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    ok = shapely.contains_xy(free.inner, gx, gy) & ~shapely.intersects_xy(free.blocked, gx, gy)
    ii, jj = np.nonzero(ok)
    ends = np.array([start, goal], dtype=float)
    pts = np.concatenate([ends, np.stack([gx[ii, jj], gy[ii, jj]], axis=1)])
    number = np.full(ok.shape, -1)
    number[ii, jj] = np.arange(len(ii)) + 2
    cells: list[np.ndarray] = []
    ks: list[np.ndarray] = []
    heads: list[np.ndarray] = []
    for k, (di, dj) in enumerate(((1, 0), (0, 1), (1, 1), (1, -1))):
        i2, j2 = ii + di, jj + dj
        inside = (i2 < ok.shape[0]) & (j2 >= 0) & (j2 < ok.shape[1])
        m = np.full(len(ii), -1)
        m[inside] = number[i2[inside], j2[inside]]
        cells.append(np.flatnonzero(m >= 0))
        ks.append(np.full(len(cells[-1]), k))
        heads.append(m[m >= 0])
    c, dirs, to = np.concatenate(cells), np.concatenate(ks), np.concatenate(heads)
    lengths = step * np.hypot(*np.array([(1, 0), (0, 1), (1, 1), (1, -1)]).T)
    rows, cols, weights = [c + 2], [to], [lengths[dirs]]
    trim = [not free.point_ok(start), not free.point_ok(goal)]
    grid = pts[2:]
    for end in (0, 1):
        near = np.argsort(np.linalg.norm(grid - pts[end], axis=1))[:64] + 2
        seen = free.segments_ok(np.repeat(pts[end : end + 1], len(near), 0), pts[near],
                                np.full(len(near), trim[end]),
                                np.zeros(len(near), bool))  # fmt: skip
        rows.append(np.full(int(seen.sum()), end))
        cols.append(near[seen])
        weights.append(np.maximum(np.linalg.norm(pts[near[seen]] - pts[end], axis=1), 1e-12))
    graph = csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(pts), len(pts)),
    )
    _, parent = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if parent[1] < 0:
        return None
    path = [1]
    while path[-1] != 0:
        path.append(int(parent[path[-1]]))
    path.reverse()
    # string pulling: from each kept point jump to the farthest visible point of the path
    flags = np.array([trim[0]] + [False] * (len(path) - 2) + [trim[1]])
    P = np.array([pts[k] for k in path])
    out, i = [0], 0
    while i < len(path) - 1:
        later = np.arange(i + 2, len(path))  # i + 1 is the grid neighbour: always kept
        ok = free.segments_ok(np.repeat(P[i : i + 1], len(later), 0), P[later],
                              np.repeat(flags[i : i + 1], len(later)), flags[later])  # fmt: skip
        j = int(later[ok][-1]) if ok.any() else i + 1
        out.append(j)
        i = j
    return [P[k] for k in out]


def milestones(problem: Problem, goal_xy: np.ndarray, *, margin: float = MARGIN) -> np.ndarray:
    """Interior milestone points (k, 2) of the corridor, start and goal positions excluded.

    The problem's ``milestones`` if given; otherwise the shortest path from start to goal over a
    visibility graph whose nodes are the vertices of the obstacles inflated by the platform's
    circumscribed radius plus ``margin`` (m) (edges must stay in that free region and the floor
    shrunk by the same radius), with an 8-connected grid graph as fallback (also taken when
    the visibility search would test more than :data:`MAX_EDGE_TESTS` edges); both are retried
    with the inscribed radius before giving up. A start or goal inside the inflated region is
    connected by ignoring the segment's first radius. ``goal_xy`` (2,): the platform's final
    position (:attr:`wmm_gym.rpa.goal.NominalGoal.xy`).

    Raises
    ------
    ValueError : no corridor was found; the message asks for milestones in the problem file.
    """
    if problem.milestones is not None:
        return np.asarray(problem.milestones, dtype=float).reshape(-1, 2)
    start = np.asarray(problem.start[:2], dtype=float)
    goal = np.asarray(goal_xy, dtype=float)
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
    problem: Problem, milestones: np.ndarray, np_: int, goal_xy: np.ndarray
) -> np.ndarray:
    """(np_, 2) points spread by arc length on the broken line start -> milestones -> goal
    position ``goal_xy`` (2,).

    Node j (1..np_) sits at the fraction of the length given by the Greville abscissae of the
    uniform platform spline (j / (np_ + 1) for order 4), so nodes on a straight line give a
    uniformly parametrised path.
    """
    if np_ < 0:
        raise ValueError(f"np_ is {np_}; expected >= 0 platform nodes")
    goal = np.asarray(goal_xy, dtype=float)
    pts = np.vstack([problem.start[:2], np.asarray(milestones, float).reshape(-1, 2), goal])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    g = platform_greville(np_, problem.discretisation.platform_order)
    target = s[-1] * g[2:-2]
    return np.stack([np.interp(target, s, pts[:, 0]), np.interp(target, s, pts[:, 1])], axis=1)
