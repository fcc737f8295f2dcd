"""Batched collision test: the robot's bodies against prism obstacles, the floor and itself.

Shapes (MODEL.md, "Obstacles and workspace" and each robot's collision shapes)
-----------------------------------------------------------------------------
Every body and obstacle is a *vertical prism*: a convex floor footprint times a height interval.

- the platform: ``robot.footprint`` (convex polygon in P) x ``robot.platform_height``;
- arm link j: the capsule of radius ``capsule_radius`` around the segment ``capsule_start`` ..
  ``capsule_end`` of link frame j, taken as its 2-D projection (a stadium) times the segment's
  z range +- the radius (exact for the planar arms, conservative for tilted links);
- an obstacle: a convex polygon or a circle times ``z_min .. z_max``. A floor-standing obstacle
  (``z_min <= 0``) reaches down for ever: a body can only leave it sideways or over the top.

Signed clearance of two prisms ``FA x IA`` and ``FB x IB``, with ``d`` the 2-D signed distance
of the footprints (positive: their distance; negative: minus the penetration depth, the shortest
translation that separates them) and ``h`` the signed gap of the height intervals::

    clearance = hypot(max(d, 0), max(h, 0))   if d > 0 or h > 0   (Euclidean distance)
              = max(d, h)                       otherwise          (minus the penetration depth)

It is exact in both regimes, continuous and monotone, so an optimiser can climb out of a
collision. 2-D distances are closed form: separating axes (edge normals of both shapes) for the
penetration depth of convex polygons and segments, vertex-edge distances when separated,
point-segment distances for circles and capsules.

The floor [0, W] x [0, H]: ``floor_margin`` is the smallest distance of any body to the walls
(negative: that far outside), and for arm links also to the ground plane z = 0 (the platform
stands on it). Self-collision: each link not attached to the platform (links 2..na) against the
platform prism, and non-adjacent links against each other as true 3-D capsules; pairs that can
never meet (the planar arms at z = 0.65 above a platform 0.45 m tall) are left out once.

Between samples: inflation, not sub-sampling
--------------------------------------------
Between two consecutive samples ``q_k``, ``q_k+1`` the configuration is taken to move linearly.
Then every point of body b moves at most ``L_b = |dxy| + |dtheta| rho_theta,b + sum_i |dqa_i|
rho_i,b``, with ``rho`` static bounds on the point's distance to each rotation axis (the
platform's vertical axis, joint i's axis). Each point is within ``L_b / 2`` of where it is at
the nearer sample, so the motion is collision-free if both samples are, with the body grown by
``delta_b,k = max(L_b,k-1, L_b,k) / 2`` at sample k (its footprint by a disc, its height range
at both ends). This is rigorous under the linear model whatever the sampling, so
``problem.collision_tolerance`` is not needed here; ``CollisionReport.max_step`` reports the
largest ``L`` for a caller that wants to check or refine its sampling.

Speed
-----
Everything is numpy over the B * S rows (samples), with loops over bodies, obstacles and edges
only. Obstacle and self clearances above ``cap`` (default :data:`CLEARANCE_CAP`) are reported
as ``cap``. For each (body, obstacle) pair, bounding boxes first drop the rows where the pair
cannot lower the running minimum of that row; the separating-axis gap then settles the
overlapping rows exactly, and the exact separated distance is computed only on the rows where
it can still matter. Axis-aligned rectangles (footprints, most obstacles) take closed forms.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # at run time only duck-typed: wmm_gym.problems imports this module
    from wmm_gym.problems.problem import Obstacle, Problem
    from wmm_gym.robots.model import RobotModel

CLEARANCE_CAP = 0.5
"""Obstacle and self clearances (m) above which :func:`collision_margins` reports the cap."""

_EPS = 1e-12


# -------------------------------------------------------------------------------------------
# Results
# -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CollisionReport:
    """Clearances of a batch of sampled paths (m; positive = free, negative = penetration).

    Attributes
    ----------
    obstacle_margin : (B,) smallest clearance over samples, bodies and obstacles, at most ``cap``.
    floor_margin : (B,) smallest distance of any body to the floor's walls (and of the links to
        the ground plane); negative: outside by that much.
    self_margin : (B,) smallest clearance between bodies of the robot, at most ``cap``.
    margin : (B,) the smallest of the three.
    collides : (B,) bool, ``margin < 0`` (NaN inputs count as colliding).
    sample_margin : (B, S) the smallest of the three kinds at each sample.
    max_step : (B,) largest bound ``L`` on any body point's motion between two samples (m).
    """

    obstacle_margin: np.ndarray
    floor_margin: np.ndarray
    self_margin: np.ndarray
    margin: np.ndarray
    collides: np.ndarray
    sample_margin: np.ndarray
    max_step: np.ndarray


@dataclass(frozen=True)
class ConfigurationMargin:
    """Clearances of single configurations (shape ``...`` of the input without its last axis).

    ``obstacle``, ``floor``, ``self`` (m) as in :class:`CollisionReport` (exact, no cap);
    ``collides`` bool; ``obstacle_index`` index into ``problem.obstacles`` of the closest
    obstacle (-1 without obstacles); ``body`` index into ``body_names`` of the body closest to
    it; ``floor_body`` the body closest to the floor's boundary.
    """

    obstacle: np.ndarray
    floor: np.ndarray
    self: np.ndarray
    collides: np.ndarray
    obstacle_index: np.ndarray
    body: np.ndarray
    floor_body: np.ndarray
    body_names: tuple[str, ...]


# -------------------------------------------------------------------------------------------
# Prepared geometry (per problem, cached)
# -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Poly:
    """A fixed convex polygon, counter-clockwise, with its edges prepared for distance queries."""

    vx: tuple[float, ...]
    vy: tuple[float, ...]
    # per edge: start (ax, ay), unit direction (dx, dy), outward unit normal (nx, ny), length,
    # line offset c = n . a and along-edge offset s0 = d . a
    edges: tuple[tuple[float, ...], ...]
    aabb: tuple[float, float, float, float]
    box: bool  # an axis-aligned rectangle: the fast kernel applies

    @staticmethod
    def make(vertices: np.ndarray) -> _Poly:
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
        return _Poly(vx, vy, tuple(edges), aabb, k == 4 and set(pts) == corners)


@dataclass(frozen=True)
class _Obs:
    """An obstacle prepared: ``poly`` or circle (``cx, cy, r``), bounding box, heights."""

    poly: _Poly | None
    cx: float
    cy: float
    r: float
    aabb: tuple[float, float, float, float]
    zlo: float  # -inf when floor-standing
    zhi: float
    tall: bool  # floor-standing and unbounded above: heights never matter


@dataclass(frozen=True)
class _Geometry:
    floor: tuple[float, float]
    obstacles: tuple[_Obs, ...]
    footprint: _Poly  # in P
    fp_height: tuple[float, float]
    links: tuple  # robot.links
    rho: np.ndarray  # (1 + na, 1 + na) motion-bound coefficients, see _reach
    self_platform: tuple[int, ...]  # links (0-based) checked against the platform
    self_pairs: tuple[tuple[int, int], ...]  # non-adjacent link pairs
    body_names: tuple[str, ...]


_CACHE: dict[int, tuple[weakref.ref, _Geometry]] = {}


def _geometry(problem: Problem) -> _Geometry:
    """The prepared geometry of a problem, built once per Problem object."""
    key = id(problem)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is problem:
        return hit[1]
    geom = _build_geometry(problem)

    def forget(_ref, key=key):
        _CACHE.pop(key, None)

    _CACHE[key] = (weakref.ref(problem, forget), geom)
    return geom


def _obstacle(ob: Obstacle) -> _Obs:
    zlo = -np.inf if ob.z_min <= 0.0 else float(ob.z_min)
    zhi = float(ob.z_max)
    tall = zlo == -np.inf and zhi == np.inf
    if ob.kind == "circle":
        cx, cy = map(float, ob.center)
        r = float(ob.radius)
        return _Obs(None, cx, cy, r, (cx - r, cx + r, cy - r, cy + r), zlo, zhi, tall)
    poly = _Poly.make(ob.vertices)
    return _Obs(poly, 0.0, 0.0, 0.0, poly.aabb, zlo, zhi, tall)


def _reach(robot: RobotModel) -> np.ndarray:
    """Static bounds on body points' distances to the rotation axes (see the module docstring).

    Returns ``rho`` (1 + na, 1 + na): ``rho[i, b]`` bounds the distance of body b's points
    (b = 0 the platform, b = j link j) to axis i (i = 0 the platform's vertical axis through
    P's origin, i = j joint j's axis); zero where axis i does not move body b. The first offset
    of the chain (frame i+1's origin from axis i, ``hypot(d, r sin(alpha))``) is exact, the
    following ones are bounded by ``hypot(d, r)`` and the capsule by its farthest endpoint.
    """
    na = robot.na
    links = (None,) + robot.links  # 1-based
    rho = np.zeros((1 + na, 1 + na))
    rho[0, 0] = np.max(np.hypot(robot.footprint[:, 0], robot.footprint[:, 1]))
    for j in range(1, na + 1):
        s, e = links[j].capsule_start, links[j].capsule_end
        cap_r = max(np.linalg.norm(s), np.linalg.norm(e))  # from frame j's origin
        rho[j, j] = max(np.hypot(s[0], s[1]), np.hypot(e[0], e[1]))  # from frame j's z axis
        for i in range(0, j):  # axis i moves frame i+1's origin at this distance
            lk = links[i + 1]
            first = np.hypot(lk.d, lk.r * np.sin(lk.alpha))
            rest = sum(np.hypot(links[m].d, links[m].r) for m in range(i + 2, j + 1))
            rho[i, j] = first + rest + cap_r
    return rho


def _link_z_ranges_planar(robot: RobotModel) -> list[tuple[float, float]]:
    """Constant height ranges of the capsules of a planar robot (every joint axis vertical)."""
    chain = _arm_chain(robot, np.zeros((robot.na, 1)))
    out = []
    for (_, _, az), (_, _, bz), lk in zip(chain.a, chain.b, robot.links, strict=True):
        za, zb = float(np.ravel(az)[0]), float(np.ravel(bz)[0])
        out.append((min(za, zb) - lk.capsule_radius, max(za, zb) + lk.capsule_radius))
    return out


def _build_geometry(problem: Problem) -> _Geometry:
    robot = problem.robot
    na = robot.na
    fp_h = (float(robot.platform_height[0]), float(robot.platform_height[1]))
    self_platform = []
    z_planar = _link_z_ranges_planar(robot) if robot.is_planar else None
    for j in range(1, na):  # link 1 (index 0) is attached to the platform
        if z_planar is not None and (z_planar[j][0] > fp_h[1] or z_planar[j][1] < fp_h[0]):
            continue  # never at the platform's heights
        self_platform.append(j)
    self_pairs = []
    for i in range(na):
        for j in range(i + 2, na):
            if z_planar is not None and (
                z_planar[i][0] > z_planar[j][1] or z_planar[j][0] > z_planar[i][1]
            ):
                continue
            self_pairs.append((i, j))
    return _Geometry(
        floor=(float(problem.floor[0]), float(problem.floor[1])),
        obstacles=tuple(_obstacle(ob) for ob in problem.obstacles),
        footprint=_Poly.make(robot.footprint),
        fp_height=fp_h,
        links=robot.links,
        rho=_reach(robot),
        self_platform=tuple(self_platform),
        self_pairs=tuple(self_pairs),
        body_names=("platform",) + tuple(f"link {j + 1}" for j in range(na)),
    )


# -------------------------------------------------------------------------------------------
# Kinematics of the capsules (a lean form of kinematics.world_frames, tested against it)
# -------------------------------------------------------------------------------------------
# A component is a float (a constant, usually 0.0 or 1.0 for the planar arms) or an array (n,).
def _scale(c: float, x):
    if c == 0.0 or (isinstance(x, float) and x == 0.0):
        return 0.0
    return x if c == 1.0 else c * x


def _times(a: np.ndarray, x):
    if isinstance(x, float):
        return 0.0 if x == 0.0 else (a if x == 1.0 else a * x)
    return a * x


def _sum(*xs):
    out = 0.0
    for x in xs:
        if isinstance(x, float) and x == 0.0:
            continue
        out = x if (isinstance(out, float) and out == 0.0) else out + x
    return out


@dataclass(frozen=True)
class _Chain:
    """Capsule endpoints in P: ``a[j] = (x, y, z)``, ``b[j]``; components floats or (n,)."""

    a: list
    b: list


def _arm_chain(robot: RobotModel, qa_cols) -> _Chain:
    """Modified DH chain (robots/model.py) in P; ``qa_cols`` (na, n) joint angles."""
    cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # columns of P_R_j
    p = [0.0, 0.0, 0.0]
    a_out, b_out = [], []
    for j, lk in enumerate(robot.links):
        if lk.alpha != 0.0:
            ca, sa = float(np.cos(lk.alpha)), float(np.sin(lk.alpha))
            c1, c2 = cols[1], cols[2]
            cols[1] = [_sum(_scale(ca, c1[i]), _scale(sa, c2[i])) for i in range(3)]
            cols[2] = [_sum(_scale(-sa, c1[i]), _scale(ca, c2[i])) for i in range(3)]
        p = [_sum(p[i], _scale(lk.d, cols[0][i])) for i in range(3)]
        ang = qa_cols[j] + lk.theta_offset if lk.theta_offset else qa_cols[j]
        cq, sq = np.cos(ang), np.sin(ang)
        c0, c1 = cols[0], cols[1]
        cols[0] = [_sum(_times(cq, c0[i]), _times(sq, c1[i])) for i in range(3)]
        cols[1] = [_sum(_times(-sq, c0[i]), _times(cq, c1[i])) for i in range(3)]
        p = [_sum(p[i], _scale(lk.r, cols[2][i])) for i in range(3)]
        for pt, out in ((lk.capsule_start, a_out), (lk.capsule_end, b_out)):
            out.append(
                tuple(
                    _sum(p[i], *(_scale(float(pt[k]), cols[k][i]) for k in range(3)))
                    for i in range(3)
                )
            )
    return _Chain(a_out, b_out)


def capsule_endpoints(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints of every link's capsule segment.

    Parameters
    ----------
    q : (..., 3 + na) configurations (m, m, rad, rad...).

    Returns
    -------
    start, end : (..., na, 3) in W (m).
    """
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, q.shape[-1]).T
    chain = _arm_chain(robot, flat[3:])
    c, s = np.cos(flat[2]), np.sin(flat[2])
    out = []
    for pts in (chain.a, chain.b):
        arr = np.empty((flat.shape[1], robot.na, 3))
        for j, (px, py, pz) in enumerate(pts):
            arr[:, j, 0] = flat[0] + c * px - s * py
            arr[:, j, 1] = flat[1] + s * px + c * py
            arr[:, j, 2] = pz
        out.append(arr.reshape(q.shape[:-1] + (robot.na, 3)))
    return out[0], out[1]


# -------------------------------------------------------------------------------------------
# 2-D kernels (closed form). Point sets are arrays (k, n): k points for each of n rows.
# A body-obstacle pair is done in two stages: the separating-axis gap (exact signed distance
# when the shapes overlap, a lower bound when they do not), then the exact distance on the
# rows that are separated and might still lower the running minimum.
# -------------------------------------------------------------------------------------------
def _box_gap(lo_x, hi_x, lo_y, hi_y, box: _Poly) -> np.ndarray:
    """(n,) separating-axis gap between a shape with that bounding box and an axis-aligned box
    along the box's normals."""
    x0, x1, y0, y1 = box.aabb
    gx = np.maximum(x0 - hi_x, lo_x - x1)
    return np.maximum(gx, np.maximum(y0 - hi_y, lo_y - y1), out=gx)


def _axis_gap(px: np.ndarray, py: np.ndarray, poly: _Poly) -> np.ndarray:
    """(n,) separating-axis gap of a point set (k, n) along a fixed polygon's outward normals:
    max over edges of (min over the points of their signed distance to the edge's line)."""
    if poly.box:
        return _box_gap(px.min(0), px.max(0), py.min(0), py.max(0), poly)
    gap = None
    for _ax, _ay, _dx, _dy, nx, ny, _ln, c, _s0 in poly.edges:
        line = px * nx
        line += py * ny
        line = line.min(0)
        line -= c
        gap = line if gap is None else np.maximum(gap, line, out=gap)
    return gap


def _outside_d2(px: np.ndarray, py: np.ndarray, poly: _Poly) -> np.ndarray:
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
    d2 = None
    for _ax, _ay, dx, dy, nx, ny, ln, c, s0 in poly.edges:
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
        e2 = line.min(0)
        d2 = e2 if d2 is None else np.minimum(d2, e2, out=d2)
    return d2


def _point_sd(px: np.ndarray, py: np.ndarray, poly: _Poly) -> np.ndarray:
    """(n,) signed distance of points (n,) to a fixed convex polygon."""
    gap = _axis_gap(px[None], py[None], poly)  # a point's largest line distance: exact inside
    out = gap > 0.0
    if out.any():
        gap[out] = np.sqrt(_outside_d2(px[None, out], py[None, out], poly))
    return gap


def _segment_axis_gap(ox, oy, ax, ay, bx, by) -> np.ndarray:
    """(n,) separating-axis gap between fixed points (a polygon's vertices) and segments a-b
    (n,) along the segments' normals; -inf for a degenerate (point) segment."""
    ux, uy = bx - ax, by - ay
    cmin = cmax = None
    for px, py in zip(ox, oy, strict=True):
        cr = (px - ax) * uy  # the vertex's side of the segment's line, times its length
        cr -= (py - ay) * ux
        cmin = cr if cmin is None else np.minimum(cmin, cr, out=cmin)
        cmax = cr.copy() if cmax is None else np.maximum(cmax, cr, out=cmax)
    length = np.hypot(ux, uy)
    np.negative(cmax, out=cmax)
    gap = np.maximum(cmin, cmax, out=cmin)
    gap /= np.maximum(length, _EPS)
    gap[length < 1e-9] = -np.inf  # a point: the polygon's axes decide alone
    return gap


def _vertices_to_segment_d2(ox, oy, ax, ay, bx, by) -> np.ndarray:
    """(n,) smallest squared distance from fixed points to segments a-b (n,)."""
    ux, uy = bx - ax, by - ay
    inv_uu = 1.0 / np.maximum(ux * ux + uy * uy, _EPS)
    d2 = None
    for px, py in zip(ox, oy, strict=True):
        wx, wy = px - ax, py - ay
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
        d2 = ex if d2 is None else np.minimum(d2, ex, out=d2)
    return d2


def _point_vs_segment(px, py, ax, ay, bx, by) -> np.ndarray:
    """(n,) distance from points to segments (all (n,) or scalars)."""
    ux, uy = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    t = (wx * ux + wy * uy) / np.maximum(ux * ux + uy * uy, _EPS)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(wx - t * ux, wy - t * uy)


def _segment_segment_3d(a0, a1, b0, b1) -> np.ndarray:
    """(n,) distance between 3-D segments a0-a1 and b0-b1, each given as (3, n) arrays.

    Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9), vectorised;
    degenerate (point) segments included.
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = np.einsum("in,in->n", d1, d1)
    e = np.einsum("in,in->n", d2, d2)
    f = np.einsum("in,in->n", d2, r)
    c = np.einsum("in,in->n", d1, r)
    b = np.einsum("in,in->n", d1, d2)
    a_ok, e_ok = a > _EPS, e > _EPS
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
    diff = a0 + d1 * s - (b0 + d2 * t)
    return np.sqrt(np.einsum("in,in->n", diff, diff))


def _prism(d: np.ndarray, h) -> np.ndarray:
    """Clearance of two prisms from the footprints' signed distance ``d`` and heights' gap ``h``."""
    if np.isscalar(h) and h == -np.inf:
        return d
    dp, hp = np.maximum(d, 0.0), np.maximum(h, 0.0)
    return np.where((d > 0.0) | (h > 0.0), np.hypot(dp, hp), np.maximum(d, h))


# -------------------------------------------------------------------------------------------
# Bodies placed at n configurations
# -------------------------------------------------------------------------------------------
def _take(v, idx):
    """Rows ``idx`` of a per-row array (None: all rows); scalars pass through."""
    return v if (idx is None or np.ndim(v) == 0) else v[idx]


@dataclass(frozen=True)
class _Platform:
    """The footprint placed at (x, y, theta) for n rows (cos ``c``, sin ``s``)."""

    x: np.ndarray
    y: np.ndarray
    c: np.ndarray
    s: np.ndarray
    fp: _Poly
    aabb: tuple  # exact bounding box of the placed footprint (xlo, xhi, ylo, yhi)
    z: tuple[float, float]
    r = 0.0  # the footprint itself: no rounding

    @staticmethod
    def make(x, y, c, s, fp: _Poly, z) -> _Platform:
        if fp.box:  # centre plus half-extents of the rotated rectangle
            x0, x1, y0, y1 = fp.aabb
            mx, my, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
            ac, as_ = np.abs(c), np.abs(s)
            cx, cy = x + c * mx - s * my, y + s * mx + c * my
            ex, ey = ac * hx + as_ * hy, as_ * hx + ac * hy
            aabb = (cx - ex, cx + ex, cy - ey, cy + ey)
        else:
            vx, vy = _Platform._world(x, y, c, s, fp)
            aabb = (vx.min(0), vx.max(0), vy.min(0), vy.max(0))
        return _Platform(x, y, c, s, fp, aabb, z)

    @staticmethod
    def _world(x, y, c, s, fp: _Poly) -> tuple[np.ndarray, np.ndarray]:
        fx, fy = np.asarray(fp.vx)[:, None], np.asarray(fp.vy)[:, None]
        vx = c * fx
        vx -= s * fy
        vx += x
        vy = s * fx
        vy += c * fy
        vy += y
        return vx, vy  # (k, n)

    def _in_p(self, idx, ob: _Poly) -> tuple[np.ndarray, np.ndarray]:
        """The obstacle's vertices in P for rows idx: (m, n)."""
        x, y, c, s = (_take(v, idx) for v in (self.x, self.y, self.c, self.s))
        ox = np.asarray(ob.vx)[:, None] - x
        oy = np.asarray(ob.vy)[:, None] - y
        oxp = c * ox
        oxp += s * oy
        oy *= c
        ox *= s
        oy -= ox
        return oxp, oy

    def gap(self, idx, ob: _Poly) -> np.ndarray:
        x, y, c, s = (_take(v, idx) for v in (self.x, self.y, self.c, self.s))
        if ob.box:  # along the obstacle's normals: the footprint's bounding box
            g = _box_gap(*(_take(v, idx) for v in self.aabb), ob)
        else:
            g = _axis_gap(*self._world(x, y, c, s, self.fp), ob)
        if ob.box and self.fp.box:  # along the footprint's: the obstacle's bounding box in P
            x0, x1, y0, y1 = ob.aabb
            mx, my, hx, hy = (x0 + x1) / 2 - x, (y0 + y1) / 2 - y, (x1 - x0) / 2, (y1 - y0) / 2
            cx, cy = c * mx + s * my, c * my - s * mx
            ac, as_ = np.abs(c), np.abs(s)
            ex, ey = ac * hx + as_ * hy, as_ * hx + ac * hy
            g_p = _box_gap(cx - ex, cx + ex, cy - ey, cy + ey, self.fp)
        else:
            g_p = _axis_gap(*self._in_p(idx, ob), self.fp)
        return np.maximum(g, g_p, out=g)

    def dist(self, idx, ob: _Poly) -> np.ndarray:
        vx, vy = self._world(*(_take(v, idx) for v in (self.x, self.y, self.c, self.s)), self.fp)
        d2 = _outside_d2(vx, vy, ob)
        return np.sqrt(np.minimum(d2, _outside_d2(*self._in_p(idx, ob), self.fp), out=d2))

    def circle(self, idx, ob: _Obs) -> np.ndarray:
        x, y, c, s = (_take(v, idx) for v in (self.x, self.y, self.c, self.s))
        ox, oy = ob.cx - x, ob.cy - y
        return _point_sd(c * ox + s * oy, c * oy - s * ox, self.fp) - ob.r


@dataclass(frozen=True)
class _Capsule:
    """A link's capsule for n rows: segment a-b (its 2-D projection), radius, heights."""

    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    r: float
    aabb: tuple  # of the stadium (segment grown by r)
    z: tuple  # (zlo, zhi) of the capsule: floats (planar arms) or (n,)

    @staticmethod
    def make(ax, ay, bx, by, az, bz, r: float) -> _Capsule:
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
        return _Capsule(ax, ay, bx, by, r, aabb, z)

    def _seg(self, idx):
        return tuple(_take(v, idx) for v in (self.ax, self.ay, self.bx, self.by))

    def gap(self, idx, ob: _Poly) -> np.ndarray:
        ax, ay, bx, by = self._seg(idx)
        if ob.box:
            g = _box_gap(
                np.minimum(ax, bx), np.maximum(ax, bx), np.minimum(ay, by), np.maximum(ay, by), ob
            )
        else:
            g = _axis_gap(np.stack([ax, bx]), np.stack([ay, by]), ob)
        return np.maximum(g, _segment_axis_gap(ob.vx, ob.vy, ax, ay, bx, by), out=g)

    def dist(self, idx, ob: _Poly) -> np.ndarray:
        ax, ay, bx, by = self._seg(idx)
        d2 = _outside_d2(np.stack([ax, bx]), np.stack([ay, by]), ob)
        d2v = _vertices_to_segment_d2(ob.vx, ob.vy, ax, ay, bx, by)
        return np.sqrt(np.minimum(d2, d2v, out=d2))

    def circle(self, idx, ob: _Obs) -> np.ndarray:
        return _point_vs_segment(ob.cx, ob.cy, *self._seg(idx)) - ob.r - self.r


def _pair(body, idx, ob: _Obs, delta, dz, cur) -> np.ndarray:
    """Clearances (len(idx),) of a body and an obstacle on rows idx (None: all rows), grown by
    ``delta``, with heights' gap ``dz``: exact where they can be below ``cur`` (the running
    minimum on those rows), lower bounds elsewhere.

    The body's core shape (footprint or segment) and the polygon are first compared along the
    separating axes: where they overlap that gap is exact; where it is positive it is a lower
    bound, replaced by the exact distance where it matters. The capsule's radius comes last.
    """
    d_i, dz_i = _take(delta, idx), _take(dz, idx)
    if ob.poly is None:
        return _prism(body.circle(idx, ob) - d_i, dz_i)
    g = body.gap(idx, ob.poly)
    separated = g > 0.0
    g -= body.r
    g -= d_i
    m = _prism(g, dz_i)
    need = np.flatnonzero(separated & (m < cur))
    if need.size:
        rows = need if idx is None else idx[need]
        g_n = body.dist(rows, ob.poly) - body.r - _take(delta, rows)
        m[need] = _prism(g_n, _take(dz, rows))
    return m


# -------------------------------------------------------------------------------------------
# Margins of n rows (configurations)
# -------------------------------------------------------------------------------------------
def _full(v, n: int) -> np.ndarray:
    return np.full(n, v) if isinstance(v, float) else v


@dataclass(frozen=True)
class _Rows:
    obstacle: np.ndarray
    floor: np.ndarray
    self: np.ndarray
    obstacle_index: np.ndarray | None = None
    body: np.ndarray | None = None
    floor_body: np.ndarray | None = None


def _rows(
    problem: Problem, geom: _Geometry, qT: np.ndarray, delta, delta_rel, cap: float, track: bool
) -> _Rows:
    """Clearances of n configurations ``qT`` (3 + na, n).

    ``delta`` (1 + na, n) growth of each body (platform, links) or None; ``delta_rel`` (na, n)
    growth of each link relative to the platform (self-collision) or None; ``track``: also
    return which obstacle and bodies are closest.
    """
    n = qT.shape[1]
    x, y = qT[0], qT[1]
    c, s = np.cos(qT[2]), np.sin(qT[2])
    chain = _arm_chain(problem.robot, qT[3:])
    bodies = [_Platform.make(x, y, c, s, geom.footprint, geom.fp_height)]
    for j, lk in enumerate(geom.links):
        (apx, apy, az), (bpx, bpy, bz) = chain.a[j], chain.b[j]
        ax, ay = x + c * apx - s * apy, y + s * apx + c * apy
        bx, by = x + c * bpx - s * bpy, y + s * bpx + c * bpy
        bodies.append(_Capsule.make(ax, ay, bx, by, az, bz, lk.capsule_radius))
    growth = [0.0 if delta is None else delta[b] for b in range(len(bodies))]

    # floor: the walls (exact from the bounding boxes of convex bodies), the ground for links
    W, H = geom.floor
    floor, floor_body = None, (np.zeros(n, dtype=int) if track else None)
    for b, body in enumerate(bodies):
        xlo, xhi, ylo, yhi = body.aabb
        m = np.minimum(np.minimum(xlo, W - xhi), np.minimum(ylo, H - yhi))
        if b > 0:
            m = np.minimum(m, body.z[0])
        m -= growth[b]
        if floor is None:
            floor = m
        else:
            if track:
                floor_body[m < floor] = b
            np.minimum(floor, m, out=floor)

    # obstacles: bounding boxes cull the rows that cannot lower the running minimum
    obst = np.full(n, cap)
    ob_idx = np.full(n, -1, dtype=int) if track else None
    ob_body = np.zeros(n, dtype=int) if track else None
    for b, body in enumerate(bodies):
        dl = growth[b]
        xlo, xhi, ylo, yhi = body.aabb
        zlo, zhi = body.z
        if not (isinstance(dl, float) and dl == 0.0):
            xlo, xhi, ylo, yhi, zlo, zhi = (
                xlo - dl,
                xhi + dl,
                ylo - dl,
                yhi + dl,
                zlo - dl,
                zhi + dl,
            )
        for o, ob in enumerate(geom.obstacles):
            dz = -np.inf if ob.tall else np.maximum(ob.zlo - zhi, zlo - ob.zhi)
            gap = np.maximum(
                np.maximum(ob.aabb[0] - xhi, xlo - ob.aabb[1]),
                np.maximum(ob.aabb[2] - yhi, ylo - ob.aabb[3]),
            )
            near = gap < obst
            if not ob.tall:
                near &= dz < obst
            idx = np.flatnonzero(near)
            if idx.size == 0:
                continue
            if idx.size == n:
                idx = None
            cur = _take(obst, idx)
            m = _pair(body, idx, ob, dl, dz, cur)
            if track:
                better = m < cur
                rows = np.flatnonzero(better) if idx is None else idx[better]
                ob_idx[rows], ob_body[rows] = o, b
            if idx is None:
                np.minimum(obst, m, out=obst)
            else:
                obst[idx] = np.minimum(cur, m)

    # self-collision, in P
    slf = np.full(n, cap)
    h0, h1 = geom.fp_height
    for j in geom.self_platform:
        (apx, apy, az), (bpx, bpy, bz) = chain.a[j], chain.b[j]
        link = _Capsule.make(
            *(_full(v, n) for v in (apx, apy, bpx, bpy)), az, bz, geom.links[j].capsule_radius
        )
        dr = 0.0 if delta_rel is None else delta_rel[j]
        dz = np.maximum(h0 - (link.z[1] + dr), (link.z[0] - dr) - h1)
        plat = _Obs(geom.footprint, 0.0, 0.0, 0.0, geom.footprint.aabb, h0, h1, False)
        np.minimum(slf, _pair(link, None, plat, dr, dz, slf), out=slf)
    for i, j in geom.self_pairs:
        seg = [
            np.stack([_full(v, n) for v in pt])
            for pt in (chain.a[i], chain.b[i], chain.a[j], chain.b[j])
        ]
        d = _segment_segment_3d(*seg) - geom.links[i].capsule_radius - geom.links[j].capsule_radius
        if delta_rel is not None:
            d = d - delta_rel[i] - delta_rel[j]
        np.minimum(slf, d, out=slf)
    return _Rows(obst, floor, slf, ob_idx, ob_body, floor_body)


def _check_q(problem: Problem, q, ndim: int | None) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    nq = problem.robot.nq
    if q.ndim < 1 or q.shape[-1] != nq or (ndim is not None and q.ndim != ndim):
        want = "(B, S, 3 + na)" if ndim == 3 else "(..., 3 + na)"
        raise ValueError(
            f"q has shape {q.shape}; expected {want} with 3 + na = {nq} for robot "
            f"{problem.robot.name!r}"
        )
    return q


def _steps(rho: np.ndarray, q3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Motion bounds from configurations laid out (3 + na, B, S): (1 + na, B, S - 1) for the
    bodies in W and (na, B, S - 1) for the links relative to the platform (m)."""
    dq = np.abs(np.diff(q3, axis=2))
    step = np.tensordot(rho.T, dq[2:], axes=1)
    step += np.hypot(dq[0], dq[1])
    return step, np.tensordot(rho[1:, 1:].T, dq[3:], axes=1)


def motion_bounds(problem: Problem, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on how far body points move between consecutive samples (q moving linearly).

    Parameters
    ----------
    q : (B, S, 3 + na) sampled configurations.

    Returns
    -------
    step : (B, S - 1, 1 + na) bound ``L`` for each body (platform, link 1..na), in W (m).
    step_rel : (B, S - 1, na) the same for each link relative to the platform (m).
    """
    q = _check_q(problem, q, 3)
    step, step_rel = _steps(_geometry(problem).rho, np.moveaxis(q, 2, 0))
    return np.moveaxis(step, 0, 2), np.moveaxis(step_rel, 0, 2)


def _growth(step: np.ndarray) -> np.ndarray:
    """(nb, B, S) half of the larger step next to each sample, from (nb, B, S - 1) steps."""
    nb, B, S1 = step.shape
    g = np.zeros((nb, B, S1 + 1))
    g[..., :-1] = step
    np.maximum(g[..., 1:], step, out=g[..., 1:])
    g *= 0.5
    return g


def collision_margins(
    problem: Problem, q: np.ndarray, *, inflate: bool = True, cap: float = CLEARANCE_CAP
) -> CollisionReport:
    """Clearances of a batch of sampled paths against the obstacles, the floor and the robot itself.

    Parameters
    ----------
    problem : the problem (robot, floor, obstacles).
    q : (B, S, 3 + na) configurations (x m, y m, theta rad, qa rad...) along each path.
    inflate : grow each body at each sample by half the larger motion bound of the two steps
        next to it (the module docstring), so that the whole motion is covered, not only the
        samples. False: the samples alone.
    cap : obstacle and self clearances above it are reported as ``cap`` (m); ``inf`` for exact
        values everywhere (slower).

    Returns
    -------
    CollisionReport
    """
    q = _check_q(problem, q, 3)
    B, S, nq = q.shape
    geom = _geometry(problem)
    qT = np.ascontiguousarray(np.moveaxis(q, 2, 0))  # (3 + na, B, S): one row per sample
    delta = delta_rel = None
    max_step = np.zeros(B)
    if S > 1:
        step, step_rel = _steps(geom.rho, qT)
        max_step = step.max(axis=(0, 2))
        if inflate:
            delta = _growth(step).reshape(len(step), B * S)
            delta_rel = _growth(step_rel).reshape(len(step_rel), B * S)
    qT = qT.reshape(nq, B * S)
    rows = _rows(problem, geom, qT, delta, delta_rel, float(cap), track=False)
    sample = np.minimum(np.minimum(rows.obstacle, rows.floor), rows.self).reshape(B, S)
    obstacle = rows.obstacle.reshape(B, S).min(axis=1)
    floor = rows.floor.reshape(B, S).min(axis=1)
    slf = rows.self.reshape(B, S).min(axis=1)
    margin = np.minimum(np.minimum(obstacle, floor), slf)
    return CollisionReport(
        obstacle_margin=obstacle,
        floor_margin=floor,
        self_margin=slf,
        margin=margin,
        collides=~(margin >= 0.0),
        sample_margin=sample,
        max_step=max_step,
    )


def configuration_margin(problem: Problem, q: np.ndarray) -> ConfigurationMargin:
    """Exact clearances of single configurations ``q`` (..., 3 + na) (m, m, rad, rad...).

    No inflation and no cap; used to check start and goal configurations.
    """
    q = _check_q(problem, q, None)
    lead = q.shape[:-1]
    geom = _geometry(problem)
    qT = np.ascontiguousarray(q.reshape(-1, q.shape[-1]).T)
    rows = _rows(problem, geom, qT, None, None, np.inf, track=True)
    margin = np.minimum(np.minimum(rows.obstacle, rows.floor), rows.self)
    return ConfigurationMargin(
        obstacle=rows.obstacle.reshape(lead),
        floor=rows.floor.reshape(lead),
        self=rows.self.reshape(lead),
        collides=~(margin >= 0.0).reshape(lead),
        obstacle_index=rows.obstacle_index.reshape(lead),
        body=rows.body.reshape(lead),
        floor_body=rows.floor_body.reshape(lead),
        body_names=geom.body_names,
    )
