"""Fixed shapes prepared once per problem: convex polygons with their edges, obstacles as prisms.

Every obstacle and the platform's footprint is a vertical prism (a convex floor footprint times a
height interval, docs/model.md "Obstacles and workspace"); the collision test only reads the numbers
prepared here, so each polygon's edges, normals and bounding box are computed once.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from wmm_gym.model.robot import RobotModel


class Obstacle(Protocol):
    """What the collision test reads of an obstacle (:class:`wmm_gym.tasks.problem.Obstacle`
    is one): ``kind`` ("polygon" or "circle"), ``vertices`` (k, 2) or ``center`` (2,) and
    ``radius`` (m), the height range ``z_min``, ``z_max`` (m)."""

    # Read-only properties: a frozen dataclass satisfies them, settable members it would not.
    @property
    def kind(self) -> str: ...
    @property
    def vertices(self) -> np.ndarray | None: ...
    @property
    def center(self) -> np.ndarray | None: ...
    @property
    def radius(self) -> float: ...
    @property
    def z_min(self) -> float: ...
    @property
    def z_max(self) -> float: ...


class Scene(Protocol):
    """What the collision test reads of a problem (:class:`wmm_gym.tasks.problem.Problem` is
    one): the ``robot``, the ``floor`` (W, H), the ``obstacles`` and the
    ``collision_tolerance`` (m). Geometry sits below the tasks, so it names no task type."""

    # Read-only properties, as for Obstacle.
    @property
    def robot(self) -> RobotModel: ...
    @property
    def floor(self) -> tuple[float, float]: ...
    @property
    def obstacles(self) -> Sequence[Obstacle]: ...
    @property
    def collision_tolerance(self) -> float: ...


@dataclass(frozen=True)
class ConvexPolygon:
    """A fixed convex polygon, counter-clockwise, with its edges prepared for distance queries.

    ``vx, vy`` the vertices (m); ``edges`` per edge ``(ax, ay, dx, dy, nx, ny, length, c, s0)``:
    start, unit direction, outward unit normal, length, line offset ``c = n . a`` and along-edge
    offset ``s0 = d . a``; ``aabb`` = (xlo, xhi, ylo, yhi); ``box`` True for an axis-aligned
    rectangle (closed-form kernels apply).
    """

    vx: tuple[float, ...]
    vy: tuple[float, ...]
    edges: tuple[tuple[float, ...], ...]
    aabb: tuple[float, float, float, float]
    box: bool

    @functools.cached_property
    def edge_columns(self) -> np.ndarray:
        """(9, k, 1, 1) the edges' numbers in ``edges`` order, one edge per slice along the
        second axis, shaped to broadcast against point sets (p, n); (9, k, 1, n) for a stack
        (one polygon per row)."""
        table = np.asarray(self.edges, dtype=float)  # (k, 9) or (k, 9, n)
        table = np.moveaxis(table, 1, 0)
        return table.reshape(table.shape[:2] + (1,) + (table.shape[2:] or (1,)))

    @functools.cached_property
    def vertex_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """(k, 1) the vertices' x and y, to broadcast against rows (n,); (k, n) for a stack."""
        vx, vy = np.asarray(self.vx, dtype=float), np.asarray(self.vy, dtype=float)
        return (vx[:, None], vy[:, None]) if vx.ndim == 1 else (vx, vy)

    @staticmethod
    def make(vertices: np.ndarray) -> ConvexPolygon:
        """Prepare ``vertices`` (k, 2) of a convex polygon (repeats dropped, made CCW)."""
        pts = [(float(x), float(y)) for x, y in np.asarray(vertices, dtype=float).tolist()]
        pts = [p for i, p in enumerate(pts) if p != pts[i - 1]]  # drop repeated vertices
        k = len(pts)
        area2 = sum(
            pts[i][0] * pts[(i + 1) % k][1] - pts[(i + 1) % k][0] * pts[i][1] for i in range(k)
        )
        if area2 < 0:
            pts.reverse()  # counter-clockwise, so that the normals point out
        edges = []
        for i in range(k):
            (ax, ay), (bx, by) = pts[i], pts[(i + 1) % k]
            ln = math.hypot(bx - ax, by - ay)
            dx, dy = (bx - ax) / ln, (by - ay) / ln
            nx, ny = dy, -dx  # outward for a counter-clockwise polygon
            edges.append((ax, ay, dx, dy, nx, ny, ln, nx * ax + ny * ay, dx * ax + dy * ay))
        vx, vy = tuple(p[0] for p in pts), tuple(p[1] for p in pts)
        aabb = (min(vx), max(vx), min(vy), max(vy))
        corners = {(x, y) for x in aabb[:2] for y in aabb[2:]}
        return ConvexPolygon(vx, vy, tuple(edges), aabb, k == 4 and set(pts) == corners)


@dataclass(frozen=True)
class Prism:
    """An obstacle prepared: ``poly`` or a circle (``cx, cy, r``), its bounding box, heights.

    ``zlo`` is ``-inf`` for a floor-standing obstacle (``z_min <= 0``: a body can leave it only
    sideways or over the top); ``tall``: floor-standing and unbounded above, so heights never
    matter.
    """

    poly: ConvexPolygon | None
    cx: float
    cy: float
    r: float
    aabb: tuple[float, float, float, float]
    zlo: float
    zhi: float
    tall: bool
    #: of a stack (:func:`stack`): its numbers, one column per row (fields, n); None otherwise
    columns: np.ndarray | None = None

    @property
    def layout(self) -> tuple:
        """What obstacles must share to be stacked: the kind, the vertex count, whether an
        axis-aligned box, whether tall."""
        k = None if self.poly is None else (len(self.poly.vx), self.poly.box)
        return (k, self.tall)

    @functools.cached_property
    def numbers(self) -> np.ndarray:
        """Every number the collision test reads, in :func:`_from_numbers` order."""
        out = [self.cx, self.cy, self.r, *self.aabb, self.zlo, self.zhi]
        if self.poly is not None:
            p = self.poly
            out += [*p.vx, *p.vy, *(v for e in p.edges for v in e), *p.aabb]
        return np.array(out, dtype=float)

    @staticmethod
    def from_obstacle(ob: Obstacle) -> Prism:
        zlo = -np.inf if ob.z_min <= 0.0 else float(ob.z_min)
        zhi = float(ob.z_max)
        tall = zlo == -np.inf and zhi == np.inf
        if ob.kind == "circle":
            cx, cy = map(float, ob.center)
            r = float(ob.radius)
            return Prism(None, cx, cy, r, (cx - r, cx + r, cy - r, cy + r), zlo, zhi, tall)
        poly = ConvexPolygon.make(ob.vertices)
        return Prism(poly, 0.0, 0.0, 0.0, poly.aabb, zlo, zhi, tall)


# -------------------------------------------------------------------------------------------
# Stacks: one obstacle per row
# -------------------------------------------------------------------------------------------
def stack(prisms: Sequence[Prism], counts: Sequence[int]) -> Prism:
    """One obstacle per row: ``prisms[i]`` (all of one :attr:`Prism.layout`) repeated for
    ``counts[i]`` rows. Its numbers are (n,) arrays where a prism's are floats, so the
    collision kernels, which only broadcast them against the rows, compute for each row what
    they compute with that row's own prism, bit for bit (the tasks of a batch of several
    scenes, :func:`wmm_gym.geometry.collision.group_margins`)."""
    if len(prisms) == 1:
        return prisms[0]
    table = np.stack([ob.numbers for ob in prisms], axis=1)  # (fields, k)
    return _from_numbers(prisms[0], np.repeat(table, counts, axis=1))


def rows_of(ob: Prism, idx) -> Prism:
    """The obstacle of rows ``idx`` (None: all) of a stack; a single prism as it is."""
    if ob.columns is None or idx is None:
        return ob
    return _from_numbers(ob, ob.columns[:, idx])


def _from_numbers(like: Prism, cols: np.ndarray) -> Prism:
    """A prism of ``like``'s layout whose numbers are the rows of ``cols`` (fields, n)."""
    r = list(cols)  # one view per number
    poly = None
    if like.poly is not None:
        m = len(like.poly.vx)
        e = 9 + 2 * m  # where the edges start
        edges = tuple(tuple(r[e + 9 * i : e + 9 * i + 9]) for i in range(m))
        poly = ConvexPolygon(
            tuple(r[9 : 9 + m]), tuple(r[9 + m : e]), edges, tuple(r[e + 9 * m :]), like.poly.box
        )
    return Prism(poly, r[0], r[1], r[2], tuple(r[3:7]), r[7], r[8], like.tall, cols)
