"""numba kernels of the compiled collision test's plane geometry on scalars, as
:mod:`wmm_gym.geometry.distances` computes it: points and segments against convex polygons
given by their tables of vertices (k, 2) and edges (k, 9, as :class:`~wmm_gym.geometry.
shapes.ConvexPolygon`), by index (slices of arrays in the inner loops cost more than the
sums), and the prisms' clearance from a plane distance and a height gap.

numba keys the cache of a compiled function on its own file only: the path kernels of
:mod:`.collision_kernels` and :mod:`.collision_refine` compile this module's code into
theirs, so after a change here remove ``wmm_gym/compiled/__pycache__`` (or touch those two
files), or they keep the old code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

EPS = 1e-12  # as wmm_gym.geometry.distances.EPS
INF = np.inf

Inline = njit(cache=True, inline="always")


@Inline
def _pc(d, h):
    """prism_clearance of scalars (h = -inf: d); hypot(d, 0) is d, so only a gap in both
    directions needs the hypot."""
    if d > 0.0:
        return math.hypot(d, h) if h > 0.0 else d
    if h > 0.0:
        return h
    return max(d, h)


# -- polygons: points (px, py)[:n] against the edges e0 .. e1 of a table ------------------------
@Inline
def _sat(px, py, n, E, e0, e1):
    """Separating-axis gap of the points along the polygon's outward normals."""
    gap = -INF
    for e in range(e0, e1):
        nx, ny = E[e, 4], E[e, 5]
        lo = INF
        for i in range(n):
            v = px[i] * nx + py[i] * ny
            if v < lo:
                lo = v
        v = lo - E[e, 7]
        if v > gap:
            gap = v
    return gap


@Inline
def _outside_d2(px, py, n, E, e0, e1):
    """Smallest squared distance of points outside a polygon to its edges."""
    best = INF
    for e in range(e0, e1):
        dx, dy, nx, ny = E[e, 2], E[e, 3], E[e, 4], E[e, 5]
        ln, c, s0 = E[e, 6], E[e, 7], E[e, 8]
        for i in range(n):
            line = px[i] * nx + py[i] * ny - c
            s = px[i] * dx + py[i] * dy - s0
            ex = min(s, 0.0) + max(s - ln, 0.0)
            d2 = line * line + ex * ex
            if d2 < best:
                best = d2
    return best


@Inline
def _seg_gap(V, v0, v1, ax, ay, bx, by):
    """Separating-axis gap of a polygon's vertices and a segment along the segment's normal."""
    ux, uy = bx - ax, by - ay
    cmin, cmax = INF, -INF
    for i in range(v0, v1):
        cr = (V[i, 0] - ax) * uy - (V[i, 1] - ay) * ux
        cmin = min(cmin, cr)
        cmax = max(cmax, cr)
    length = math.hypot(ux, uy)
    if length < 1e-9:
        return -INF  # a point: the polygon's axes decide alone
    return max(cmin, -cmax) / max(length, EPS)


@Inline
def _verts_seg_d2(V, v0, v1, ax, ay, bx, by):
    """Smallest squared distance of a polygon's vertices to a segment."""
    ux, uy = bx - ax, by - ay
    inv_uu = 1.0 / max(ux * ux + uy * uy, EPS)
    best = INF
    for i in range(v0, v1):
        wx, wy = V[i, 0] - ax, V[i, 1] - ay
        t = min(max((wx * ux + wy * uy) * inv_uu, 0.0), 1.0)
        ex, ey = wx - t * ux, wy - t * uy
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
    return best


@Inline
def _point_seg(px, py, ax, ay, bx, by):
    ux, uy = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    t = min(max((wx * ux + wy * uy) / max(ux * ux + uy * uy, EPS), 0.0), 1.0)
    return math.hypot(wx - t * ux, wy - t * uy)


@Inline
def _capsule_gap(px, py, V, E, v0, v1):
    """A segment (its ends in px, py[:2]) against a polygon: the separating-axis gap."""
    g = _sat(px, py, 2, E, v0, v1)
    return max(g, _seg_gap(V, v0, v1, px[0], py[0], px[1], py[1]))


@Inline
def _capsule_dist(px, py, V, E, v0, v1):
    d2 = _outside_d2(px, py, 2, E, v0, v1)
    return math.sqrt(min(d2, _verts_seg_d2(V, v0, v1, px[0], py[0], px[1], py[1])))


# -- the motion bounds -----------------------------------------------------------------------
