"""Bodies placed at n configurations (the platform's footprint, the links' capsules) and their
clearance to a prepared obstacle (:func:`pair_clearance`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmm_gym.geometry.distances import (
    axis_gap,
    box_gap,
    outside_d2,
    point_sd,
    point_vs_segment,
    prism_clearance,
    segment_axis_gap,
    vertices_to_segment_d2,
)
from wmm_gym.geometry.shapes import ConvexPolygon, Prism, rows_of


def take(v, idx):
    """Rows ``idx`` of a per-row array (None: all rows); scalars pass through."""
    return v if (idx is None or np.ndim(v) == 0) else v[idx]


@dataclass(frozen=True)
class Platform:
    """The footprint placed at (x, y, theta) for n rows (cos ``c``, sin ``s``)."""

    x: np.ndarray
    y: np.ndarray
    c: np.ndarray
    s: np.ndarray
    fp: ConvexPolygon
    aabb: tuple  # exact bounding box of the placed footprint (xlo, xhi, ylo, yhi)
    z: tuple[float, float]
    r = 0.0  # the footprint itself: no rounding

    @staticmethod
    def make(x, y, c, s, fp: ConvexPolygon, z) -> Platform:
        if fp.box:  # centre plus half-extents of the rotated rectangle
            x0, x1, y0, y1 = fp.aabb
            mx, my, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
            ac, as_ = np.abs(c), np.abs(s)
            cx, cy = x + c * mx - s * my, y + s * mx + c * my
            ex, ey = ac * hx + as_ * hy, as_ * hx + ac * hy
            aabb = (cx - ex, cx + ex, cy - ey, cy + ey)
        else:
            vx, vy = Platform._world(x, y, c, s, fp)
            aabb = (vx.min(0), vx.max(0), vy.min(0), vy.max(0))
        return Platform(x, y, c, s, fp, aabb, z)

    @staticmethod
    def _world(x, y, c, s, fp: ConvexPolygon) -> tuple[np.ndarray, np.ndarray]:
        fx, fy = np.asarray(fp.vx)[:, None], np.asarray(fp.vy)[:, None]
        vx = c * fx
        vx -= s * fy
        vx += x
        vy = s * fx
        vy += c * fy
        vy += y
        return vx, vy  # (k, n)

    def _in_p(self, idx, ob: ConvexPolygon) -> tuple[np.ndarray, np.ndarray]:
        """The obstacle's vertices in P for rows idx: (m, n)."""
        x, y, c, s = (take(v, idx) for v in (self.x, self.y, self.c, self.s))
        ox, oy = np.asarray(ob.vx), np.asarray(ob.vy)  # (m,), or (m, n) of a stack
        if ox.ndim == 1:
            ox, oy = ox[:, None], oy[:, None]
        ox = ox - x
        oy = oy - y
        oxp = c * ox
        oxp += s * oy
        oy *= c
        ox *= s
        oy -= ox
        return oxp, oy

    def gap(self, idx, ob: ConvexPolygon) -> np.ndarray:
        x, y, c, s = (take(v, idx) for v in (self.x, self.y, self.c, self.s))
        if ob.box:  # along the obstacle's normals: the footprint's bounding box
            g = box_gap(*(take(v, idx) for v in self.aabb), ob)
        else:
            g = axis_gap(*self._world(x, y, c, s, self.fp), ob)
        if ob.box and self.fp.box:  # along the footprint's: the obstacle's bounding box in P
            x0, x1, y0, y1 = ob.aabb
            mx, my, hx, hy = (x0 + x1) / 2 - x, (y0 + y1) / 2 - y, (x1 - x0) / 2, (y1 - y0) / 2
            cx, cy = c * mx + s * my, c * my - s * mx
            ac, as_ = np.abs(c), np.abs(s)
            ex, ey = ac * hx + as_ * hy, as_ * hx + ac * hy
            g_p = box_gap(cx - ex, cx + ex, cy - ey, cy + ey, self.fp)
        else:
            g_p = axis_gap(*self._in_p(idx, ob), self.fp)
        return np.maximum(g, g_p, out=g)

    def dist(self, idx, ob: ConvexPolygon) -> np.ndarray:
        vx, vy = self._world(*(take(v, idx) for v in (self.x, self.y, self.c, self.s)), self.fp)
        d2 = outside_d2(vx, vy, ob)
        return np.sqrt(np.minimum(d2, outside_d2(*self._in_p(idx, ob), self.fp), out=d2))

    def circle(self, idx, ob: Prism) -> np.ndarray:
        x, y, c, s = (take(v, idx) for v in (self.x, self.y, self.c, self.s))
        ox, oy = ob.cx - x, ob.cy - y
        return point_sd(c * ox + s * oy, c * oy - s * ox, self.fp) - ob.r


@dataclass(frozen=True)
class Capsule:
    """A link's capsule for n rows: segment a-b (its 2-D projection), radius, heights."""

    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    r: float
    aabb: tuple  # of the stadium (segment grown by r)
    z: tuple  # (zlo, zhi) of the capsule: floats (planar arms) or (n,)

    @staticmethod
    def make(ax, ay, bx, by, az, bz, r: float) -> Capsule:
        aabb = (
            np.minimum(ax, bx) - r,
            np.maximum(ax, bx) + r,
            np.minimum(ay, by) - r,
            np.maximum(ay, by) + r,
        )
        z = tuple(
            float(v) if np.ndim(v) == 0 else v
            for v in (np.minimum(az, bz) - r, np.maximum(az, bz) + r)
        )
        return Capsule(ax, ay, bx, by, r, aabb, z)

    def _seg(self, idx):
        return tuple(take(v, idx) for v in (self.ax, self.ay, self.bx, self.by))

    def gap(self, idx, ob: ConvexPolygon) -> np.ndarray:
        ax, ay, bx, by = self._seg(idx)
        if ob.box:
            g = box_gap(
                np.minimum(ax, bx), np.maximum(ax, bx), np.minimum(ay, by), np.maximum(ay, by), ob
            )
        else:
            g = axis_gap(np.stack([ax, bx]), np.stack([ay, by]), ob)
        return np.maximum(g, segment_axis_gap(*ob.vertex_columns, ax, ay, bx, by), out=g)

    def dist(self, idx, ob: ConvexPolygon) -> np.ndarray:
        ax, ay, bx, by = self._seg(idx)
        d2 = outside_d2(np.stack([ax, bx]), np.stack([ay, by]), ob)
        d2v = vertices_to_segment_d2(*ob.vertex_columns, ax, ay, bx, by)
        return np.sqrt(np.minimum(d2, d2v, out=d2))

    def circle(self, idx, ob: Prism) -> np.ndarray:
        return point_vs_segment(ob.cx, ob.cy, *self._seg(idx)) - ob.r - self.r


def pair_clearance(body, idx, ob: Prism, delta, dz, cur) -> tuple[np.ndarray, np.ndarray]:
    """Clearances (len(idx),) of a body and an obstacle on rows idx (None: all rows); ``ob``
    a prism, or a stack (:func:`~wmm_gym.geometry.shapes.stack`) of one per row of ``idx``.

    ``delta`` is per row of the body (or a scalar), ``dz`` per row of ``idx`` (or a scalar).
    Returns ``m``: grown by ``delta`` (heights' gap ``dz`` already grown), exact where it can be
    below ``cur`` (the running minimum on those rows), a lower bound elsewhere; and ``raw``:
    the clearance without the growth where it was computed exactly, ``inf`` elsewhere.

    The body's core shape (footprint or segment) and the polygon are first compared along the
    separating axes: where they overlap that gap is exact; where it is positive it is a lower
    bound, replaced by the exact distance where it matters. The capsule's radius comes last.
    """
    d_i, dz_i = take(delta, idx), dz
    dz_raw = dz_i if (np.ndim(dz_i) == 0 and dz_i == -np.inf) else dz_i + d_i
    if ob.poly is None:
        sd = body.circle(idx, ob)
        return prism_clearance(sd - d_i, dz_i), prism_clearance(sd, dz_raw)
    g = body.gap(idx, ob.poly)
    separated = g > 0.0
    sd = g - body.r
    m = prism_clearance(sd - d_i, dz_i)
    need = np.flatnonzero(separated & (m < cur))
    sd[separated] = np.inf
    if need.size:
        rows = need if idx is None else idx[need]
        sd[need] = body.dist(rows, rows_of(ob, need).poly) - body.r
        m[need] = prism_clearance(sd[need] - take(delta, rows), take(dz, need))
    return m, prism_clearance(sd, dz_raw)


