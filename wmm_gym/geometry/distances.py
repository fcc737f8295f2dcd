"""Closed-form 2-D and 3-D distance kernels of the collision test, vectorised over rows.

Point sets are arrays (k, n): k points for each of n rows (configurations). A body-obstacle pair
is done in two stages: the separating-axis gap (exact signed distance when the shapes overlap, a
lower bound when they do not), then the exact distance on the rows that are separated and might
still lower the running minimum. The signed clearance of two prisms from the 2-D signed
distance ``d`` of their footprints and the signed gap ``h`` of their height intervals
(:func:`prism_clearance`)::

    clearance = hypot(max(d, 0), max(h, 0))   if d > 0 or h > 0   (Euclidean distance)
              = max(d, h)                       otherwise          (minus the penetration depth)
"""

from __future__ import annotations

import numpy as np

from wmm_gym.geometry.shapes import ConvexPolygon

EPS = 1e-12
"""Squared lengths below it count as zero (degenerate segments)."""


def box_gap(lo_x, hi_x, lo_y, hi_y, box: ConvexPolygon) -> np.ndarray:
    """(n,) separating-axis gap between a shape with that bounding box and an axis-aligned box
    along the box's normals."""
    x0, x1, y0, y1 = box.aabb
    gx = np.maximum(x0 - hi_x, lo_x - x1)
    return np.maximum(gx, np.maximum(y0 - hi_y, lo_y - y1), out=gx)


_CHUNK = 1 << 15
"""Elements of the temporary arrays (edges x points x rows) the kernels work on at once: the
edges of a many-sided polygon are taken together on few rows, one by one on many."""


def _slices(k: int, per: int):
    """Consecutive slices of range(k), each of at most ``_CHUNK // per`` (at least 1) items."""
    step = max(1, _CHUNK // max(per, 1))
    return (slice(a, a + step) for a in range(0, k, step))


def axis_gap(px: np.ndarray, py: np.ndarray, poly: ConvexPolygon) -> np.ndarray:
    """(n,) separating-axis gap of a point set (k, n) along a fixed polygon's outward normals:
    max over edges of (min over the points of their signed distance to the edge's line)."""
    if poly.box:
        return box_gap(px.min(0), px.max(0), py.min(0), py.max(0), poly)
    table = poly.edge_columns
    gap = None
    for sl in _slices(table.shape[1], px.size):  # (edges, points, rows) at once
        _ax, _ay, _dx, _dy, nx, ny, _ln, c, _s0 = table[:, sl]
        line = px * nx
        line += py * ny
        line = line.min(1, keepdims=True)
        line -= c
        g = line.max(0)[0]
        gap = g if gap is None else np.maximum(gap, g, out=gap)
    return gap


def outside_d2(px: np.ndarray, py: np.ndarray, poly: ConvexPolygon) -> np.ndarray:
    """(n,) smallest squared distance of a point set (k, n) outside a fixed polygon to it."""
    if poly.box:
        x0, x1, y0, y1 = poly.aabb
        ex = np.maximum(x0 - px, px - x1)
        np.maximum(ex, 0.0, out=ex)
        ey = np.maximum(y0 - py, py - y1)
        np.maximum(ey, 0.0, out=ey)
        ex *= ex
        ey *= ey
        ex += ey
        return ex.min(0)
    table = poly.edge_columns
    d2 = None
    for sl in _slices(table.shape[1], px.size):  # (edges, points, rows) at once
        _ax, _ay, dx, dy, nx, ny, ln, c, s0 = table[:, sl]
        line = px * nx
        line += py * ny
        line -= c
        line *= line
        s = px * dx
        s += py * dy
        s -= s0
        ex = np.minimum(s, 0.0)
        s -= ln
        np.maximum(s, 0.0, out=s)
        ex += s  # how far the foot of the point is beyond the edge's ends
        ex *= ex
        line += ex
        e2 = line.min(1).min(0)
        d2 = e2 if d2 is None else np.minimum(d2, e2, out=d2)
    return d2


def point_sd(px: np.ndarray, py: np.ndarray, poly: ConvexPolygon) -> np.ndarray:
    """(n,) signed distance of points (n,) to a fixed convex polygon."""
    gap = axis_gap(px[None], py[None], poly)  # a point's largest line distance: exact inside
    out = gap > 0.0
    if out.any():
        gap[out] = np.sqrt(outside_d2(px[None, out], py[None, out], poly))
    return gap


def segment_axis_gap(ox, oy, ax, ay, bx, by) -> np.ndarray:
    """(n,) separating-axis gap between fixed points (a polygon's vertices: (k, 1), or (k, n)
    one polygon per row, :attr:`ConvexPolygon.vertex_columns`) and segments a-b (n,) along the
    segments' normals; -inf for a degenerate (point) segment."""
    ux, uy = bx - ax, by - ay
    cmin = cmax = None
    for sl in _slices(len(ox), np.size(ax)):  # (vertices, rows) at once
        cr = (ox[sl] - ax) * uy  # the vertex's side of the segment's line, times its length
        cr -= (oy[sl] - ay) * ux
        lo, hi = cr.min(0), cr.max(0)
        cmin = lo if cmin is None else np.minimum(cmin, lo, out=cmin)
        cmax = hi if cmax is None else np.maximum(cmax, hi, out=cmax)
    length = np.hypot(ux, uy)
    np.negative(cmax, out=cmax)
    gap = np.maximum(cmin, cmax, out=cmin)
    gap /= np.maximum(length, EPS)
    gap[length < 1e-9] = -np.inf  # a point: the polygon's axes decide alone
    return gap


def vertices_to_segment_d2(ox, oy, ax, ay, bx, by) -> np.ndarray:
    """(n,) smallest squared distance from fixed points (as :func:`segment_axis_gap` takes
    them) to segments a-b (n,)."""
    ux, uy = bx - ax, by - ay
    inv_uu = 1.0 / np.maximum(ux * ux + uy * uy, EPS)
    d2 = None
    for sl in _slices(len(ox), np.size(ax)):  # (vertices, rows) at once
        wx, wy = ox[sl] - ax, oy[sl] - ay
        t = wx * ux
        t += wy * uy
        t *= inv_uu
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        ex = t * ux
        np.subtract(wx, ex, out=ex)
        ex *= ex
        t *= uy
        np.subtract(wy, t, out=t)
        t *= t
        ex += t
        e2 = ex.min(0)
        d2 = e2 if d2 is None else np.minimum(d2, e2, out=d2)
    return d2


def point_vs_segment(px, py, ax, ay, bx, by) -> np.ndarray:
    """(n,) distance from points to segments (all (n,) or scalars)."""
    ux, uy = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    t = (wx * ux + wy * uy) / np.maximum(ux * ux + uy * uy, EPS)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(wx - t * ux, wy - t * uy)


def segment_segment_3d(a0, a1, b0, b1) -> np.ndarray:
    """(n,) distance between 3-D segments a0-a1 and b0-b1, each a sequence of 3 components
    (floats or (n,) arrays).

    Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9), vectorised;
    degenerate (point) segments included.
    """
    d1 = [p - q for p, q in zip(a1, a0, strict=True)]
    d2 = [p - q for p, q in zip(b1, b0, strict=True)]
    r = [p - q for p, q in zip(a0, b0, strict=True)]

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    a, e, f, c, b = dot(d1, d1), dot(d2, d2), dot(d2, r), dot(d1, r), dot(d1, d2)
    a, e, f, c, b = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, e, f, c, b)))
    a_ok, e_ok = a > EPS, e > EPS
    a_s, e_s = np.where(a_ok, a, 1.0), np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    par = denom <= 1e-12 * a_s * e_s  # parallel: any s, take 0
    s = np.where(par, 0.0, np.clip((b * f - c * e) / np.where(par, 1.0, denom), 0.0, 1.0))
    t = (b * s + f) / e_s
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_c, np.clip((b * t_c - c) / a_s, 0.0, 1.0), s)
    t = t_c
    # degenerate segments
    s = np.where(~e_ok, np.clip(-c / a_s, 0.0, 1.0), s)
    t = np.where(~e_ok, 0.0, t)
    t = np.where(~a_ok, np.clip(f / e_s, 0.0, 1.0), t)
    s = np.where(~a_ok, 0.0, s)
    t = np.where(~a_ok & ~e_ok, 0.0, t)
    diff = [r[k] + d1[k] * s - d2[k] * t for k in range(3)]
    return np.sqrt(dot(diff, diff))


def prism_clearance(d: np.ndarray, h) -> np.ndarray:
    """Clearance of two prisms from the footprints' signed distance ``d`` and heights' gap ``h``."""
    if np.isscalar(h) and h == -np.inf:
        return d
    dp, hp = np.maximum(d, 0.0), np.maximum(h, 0.0)
    return np.where((d > 0.0) | (h > 0.0), np.hypot(dp, hp), np.maximum(d, h))

