"""Fixed shapes prepared once per problem: convex polygons with their edges, obstacles as prisms.

Every obstacle and the platform's footprint is a vertical prism (a convex floor footprint times a
height interval, docs/model.md "Obstacles and workspace"); the collision test only reads the numbers
prepared here, so each polygon's edges, normals and bounding box are computed once.
"""

from __future__ import annotations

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

    kind: str
    vertices: np.ndarray | None
    center: np.ndarray | None
    radius: float
    z_min: float
    z_max: float


class Scene(Protocol):
    """What the collision test reads of a problem (:class:`wmm_gym.tasks.problem.Problem` is
    one): the ``robot``, the ``floor`` (W, H), the ``obstacles`` and the
    ``collision_tolerance`` (m). Geometry sits below the tasks, so it names no task type."""

    robot: RobotModel
    floor: tuple[float, float]
    obstacles: Sequence[Obstacle]
    collision_tolerance: float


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
