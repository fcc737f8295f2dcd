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

Between samples: growth, then sub-steps where in doubt
------------------------------------------------------
Between two consecutive samples ``q_k``, ``q_k+1`` the configuration is taken to move linearly.
Then every point of body b moves at most ``L_b = |dxy| + sum_i |dW_i| c_i,b``: ``dW_i`` the
increments of the angles of groups of parallel axes accumulated along the chain (for the planar
arms the world headings theta, theta + qa_1, ...), ``c_i,b`` static lengths (the distances
between parallel axes, bounds on body points' distances to an axis; :func:`_reach`), refined
per step for a spatial arm. Each point is within ``L_b / 2`` of where it is at the nearer
sample, so the motion is collision-free if both samples are with the body grown by
``delta_b,k = max(L_b,k-1, L_b,k) / 2`` at sample k (its footprint by a disc, its height range
at both ends). This is rigorous under the linear model whatever the sampling (a smooth profile
departs from it by second-order terms), and a thin obstacle between two samples is caught.
Growth alone is conservative when steps are long, so a path left in doubt (some step not
certified, but no sample surely in collision) has its doubtful steps split into sub-steps,
checked the same way, recursively, until certified, surely colliding, or the motion of a
sub-step is at most ``problem.collision_tolerance``: then the margin errs by at most half that
tolerance (within a budget of extra configurations), always on the safe side.
``CollisionReport.max_step`` reports the largest ``L``.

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

if TYPE_CHECKING:  # at run time only duck-typed: wmm_gym.tasks imports this module
    from wmm_gym.model.robot import RobotModel
    from wmm_gym.tasks.problem import Obstacle, Problem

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
    sample_margin : (B, S) the smallest of the three kinds over the motion through each sample
        (its two steps; at the sample alone without ``inflate``).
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
    reach: _Reach  # motion-bound coefficients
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


@dataclass(frozen=True)
class _Reach:
    """Static coefficients of the motion bound (module docstring), see :func:`_reach`.

    ``groups`` (1 + na, 1 + na): row i sums the signed angle increments (dtheta, dqa_1, ...)
    of the axes before i in i's group of parallel axes, i included; ``coef`` (1 + na, 1 + na):
    ``coef[i, b]`` multiplies that sum's magnitude in the bound of body b (0 platform, j link j).
    """

    groups: np.ndarray
    coef: np.ndarray
    dynamic: tuple[tuple[int, int], ...]  # (axis i, link b): coef[i, b] refined per step


def _reach(robot: RobotModel) -> _Reach:
    """Motion-bound coefficients for a robot.

    Axis 0 is the platform's vertical axis through P's origin, axis j joint j's axis. Runs of
    consecutive parallel axes form groups. Moving q linearly at unit rate, a point p of body b
    has velocity ``v_P + sum_i w_i z_i x (p - o_i)`` over the axes i <= b; within a group of
    parallel axes i_1 < ... < i_k (Abel summation, W_m = w_i1 + ... + w_im with signs for
    anti-parallel axes) that part is ``z x (sum_{m<k} W_m (o_{i_m+1} - o_{i_m}) + W_k (p -
    o_{i_k}))``. So ``|p'| <= |v_P| + sum_m |W_m| c_m``, with c_m the distance between the
    consecutive parallel axes (exactly |d| of the joint between them) or, for the group's last
    axis moving b, a bound on the distance of b's points to that axis: the chain of frame
    offsets from its origin, each offset's part across the axis (exact ``hypot(d, r sin(alpha))``
    while the previous axis is parallel to it, ``hypot(d, r)`` otherwise), plus the capsule's
    farthest endpoint (its part across the axis when link b's axis is parallel to it).

    Where joints that are not parallel to that last axis follow it (a spatial arm) the
    distance changes with the configuration and the static bound can be loose: those pairs are
    listed in ``dynamic`` and refined per step by :func:`_steps`.
    """
    na = robot.na
    links = (None,) + robot.links  # 1-based; axis j is joint j's, axis 0 the platform's
    par = [True] + [abs(np.sin(links[j].alpha)) < 1e-12 for j in range(1, na + 1)]
    sign = [1.0]
    for j in range(1, na + 1):  # direction of z_j along z_{j-1} when parallel
        sign.append(sign[-1] * (np.sign(np.cos(links[j].alpha)) if par[j] else 1.0))
    group = [0]
    for j in range(1, na + 1):
        group.append(group[-1] if par[j] else group[-1] + 1)

    def parallel(i: int, j: int) -> bool:  # z_j parallel to z_i (i <= j)
        return all(par[m] for m in range(i + 1, j + 1))

    groups = np.zeros((1 + na, 1 + na))
    for i in range(1 + na):
        for m in range(i + 1):
            if group[m] == group[i]:
                groups[i, m] = sign[m] * sign[i]  # z_m = +-z_i
    coef = np.zeros((1 + na, 1 + na))
    coef[0, 0] = np.max(np.hypot(robot.footprint[:, 0], robot.footprint[:, 1]))
    for b in range(1, na + 1):
        s, e = links[b].capsule_start, links[b].capsule_end
        for i in range(b + 1):  # the axes that move link b
            if i < b and group[i + 1] == group[i]:
                coef[i, b] = abs(links[i + 1].d)  # to the next parallel axis
                continue
            chain = sum(
                np.hypot(links[m].d, links[m].r * np.sin(links[m].alpha))
                if parallel(i, m - 1)
                else np.hypot(links[m].d, links[m].r)
                for m in range(i + 1, b + 1)
            )
            if parallel(i, b):
                cap = max(np.hypot(s[0], s[1]), np.hypot(e[0], e[1]))
            else:
                cap = max(np.linalg.norm(s), np.linalg.norm(e))
            coef[i, b] = chain + cap
    dynamic = tuple(
        (i, b)
        for b in range(1, na + 1)
        for i in range(b)
        if group[i + 1] != group[i] and group[b] != group[i]
    )
    return _Reach(groups, coef, dynamic)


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
        reach=_reach(robot),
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
    """In P, per link j: capsule endpoints ``a[j] = (x, y, z)``, ``b[j]``, frame origin
    ``o[j]`` and joint axis ``z[j]``; components floats (constants) or (n,)."""

    a: list
    b: list
    o: list
    z: list


def _arm_chain(robot: RobotModel, qa_cols) -> _Chain:
    """Modified DH chain (robots/model.py) in P; ``qa_cols`` (na, n) joint angles."""
    cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # columns of P_R_j
    p = [0.0, 0.0, 0.0]
    a_out, b_out, o_out, z_out = [], [], [], []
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
        o_out.append(tuple(p))
        z_out.append(tuple(cols[2]))
        for pt, out in ((lk.capsule_start, a_out), (lk.capsule_end, b_out)):
            out.append(
                tuple(
                    _sum(p[i], *(_scale(float(pt[k]), cols[k][i]) for k in range(3)))
                    for i in range(3)
                )
            )
    return _Chain(a_out, b_out, o_out, z_out)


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
    diff = [r[k] + d1[k] * s - d2[k] * t for k in range(3)]
    return np.sqrt(dot(diff, diff))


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


def _pair(body, idx, ob: _Obs, delta, dz, cur) -> tuple[np.ndarray, np.ndarray]:
    """Clearances (len(idx),) of a body and an obstacle on rows idx (None: all rows).

    Returns ``m``: grown by ``delta`` (heights' gap ``dz`` already grown), exact where it can be
    below ``cur`` (the running minimum on those rows), a lower bound elsewhere; and ``raw``:
    the clearance without the growth where it was computed exactly, ``inf`` elsewhere.

    The body's core shape (footprint or segment) and the polygon are first compared along the
    separating axes: where they overlap that gap is exact; where it is positive it is a lower
    bound, replaced by the exact distance where it matters. The capsule's radius comes last.
    """
    d_i, dz_i = _take(delta, idx), _take(dz, idx)
    dz_raw = dz_i if (np.ndim(dz_i) == 0 and dz_i == -np.inf) else dz_i + d_i
    if ob.poly is None:
        sd = body.circle(idx, ob)
        return _prism(sd - d_i, dz_i), _prism(sd, dz_raw)
    g = body.gap(idx, ob.poly)
    separated = g > 0.0
    sd = g - body.r
    m = _prism(sd - d_i, dz_i)
    need = np.flatnonzero(separated & (m < cur))
    sd[separated] = np.inf
    if need.size:
        rows = need if idx is None else idx[need]
        sd[need] = body.dist(rows, ob.poly) - body.r
        m[need] = _prism(sd[need] - _take(delta, rows), _take(dz, rows))
    return m, _prism(sd, dz_raw)


# -------------------------------------------------------------------------------------------
# Margins of n rows (configurations)
# -------------------------------------------------------------------------------------------
def _full(v, n: int) -> np.ndarray:
    return np.full(n, v) if isinstance(v, float) else v


@dataclass(frozen=True)
class _Rows:
    """Per row: grown clearances of each kind, and ``raw`` an upper bound on the clearance
    without growth (exact where computed; negative: surely in collision)."""

    obstacle: np.ndarray
    floor: np.ndarray
    self: np.ndarray
    raw: np.ndarray
    obstacle_index: np.ndarray | None = None
    body: np.ndarray | None = None
    floor_body: np.ndarray | None = None


def _rows(
    problem: Problem,
    geom: _Geometry,
    qT: np.ndarray,
    delta,
    delta_rel,
    cap: float,
    track: bool,
    chain: _Chain | None = None,
) -> _Rows:
    """Clearances of n configurations ``qT`` (3 + na, n).

    ``delta`` (1 + na, n) growth of each body (platform, links) or None; ``delta_rel`` (na, n)
    growth of each link relative to the platform (self-collision) or None; ``track``: also
    return which obstacle and bodies are closest; ``chain``: the arm chain of these rows if
    already computed.
    """
    n = qT.shape[1]
    x, y = qT[0], qT[1]
    c, s = np.cos(qT[2]), np.sin(qT[2])
    if chain is None:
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
    raw = np.full(n, np.inf)
    for b, body in enumerate(bodies):
        xlo, xhi, ylo, yhi = body.aabb
        m = np.minimum(np.minimum(xlo, W - xhi), np.minimum(ylo, H - yhi))
        if b > 0:
            m = np.minimum(m, body.z[0])
        np.minimum(raw, m, out=raw)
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
            m, u = _pair(body, idx, ob, dl, dz, cur)
            if idx is None:
                np.minimum(raw, u, out=raw)
            else:
                raw[idx] = np.minimum(raw[idx], u)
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
        m, u = _pair(link, None, plat, dr, dz, slf)
        np.minimum(slf, m, out=slf)
        np.minimum(raw, u, out=raw)
    for i, j in geom.self_pairs:
        d = _segment_segment_3d(chain.a[i], chain.b[i], chain.a[j], chain.b[j])
        d = np.broadcast_to(d, (n,)) - geom.links[i].capsule_radius - geom.links[j].capsule_radius
        np.minimum(raw, d, out=raw)
        if delta_rel is not None:
            d = d - delta_rel[i] - delta_rel[j]
        np.minimum(slf, d, out=slf)
    return _Rows(obst, floor, slf, raw, ob_idx, ob_body, floor_body)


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


def _axis_distance(chain: _Chain, i: int, b: int, shape) -> np.ndarray:
    """(B, S) largest distance of link b's capsule segment to axis i (0: the platform's vertical
    axis through P's origin, j: joint j's axis), from a chain computed on B * S rows."""
    out = None
    for pt in (chain.a[b - 1], chain.b[b - 1]):
        if i == 0:
            d = np.hypot(pt[0], pt[1])
        else:
            w = [pt[k] - chain.o[i - 1][k] for k in range(3)]
            z = chain.z[i - 1]
            along = _sum(*(_times(np.asarray(w[k]), z[k]) for k in range(3)))
            d = np.sqrt(np.maximum(sum(np.square(w[k] - along * z[k]) for k in range(3)), 0.0))
        d = np.broadcast_to(d, (shape[0] * shape[1],)).reshape(shape)
        out = d if out is None else np.maximum(out, d)
    return out


def _combine(matrix: np.ndarray, arrays: np.ndarray) -> np.ndarray:
    """``matrix @ arrays`` over the first axis, (m, k) x (k, ...) -> (m, ...), skipping zeros
    (small constant matrices: cheaper than a general product)."""
    out = np.zeros((matrix.shape[0],) + arrays.shape[1:])
    for r, row in enumerate(matrix):
        for c in np.flatnonzero(row):
            out[r] += row[c] * arrays[c] if row[c] != 1.0 else arrays[c]
    return out


def _steps(reach: _Reach, q3: np.ndarray, chain: _Chain | None = None):
    """Motion bounds from configurations laid out (3 + na, B, S): (1 + na, B, S - 1) for the
    bodies in W and (na, B, S - 1) for the links relative to the platform (m).

    With ``chain`` (computed on the B * S rows), the distances of ``reach.dynamic`` pairs are
    refined per step: a point at distance r_k, r_k+1 from the axis at the two samples, moving
    by at most L' across it (the joints after the axis), stays within (r_k + r_k+1 + L') / 2.
    """
    dq = np.diff(q3, axis=2)
    turn = np.abs(_combine(reach.groups, dq[2:]))  # group-cumulative angle increments
    turn_rel = np.abs(_combine(reach.groups[1:, 1:], dq[3:]))  # the same, theta held still
    coef = reach.coef
    step = _combine(coef.T, turn)
    step_rel = _combine(coef[1:, 1:].T, turn_rel)
    if chain is not None:
        for i, b in reach.dynamic:
            r = _axis_distance(chain, i, b, q3.shape[1:])
            after = _combine(coef[None, i + 1 : b + 1, b], turn[i + 1 : b + 1])[0]
            c_dyn = np.minimum(0.5 * (r[:, 1:] + r[:, :-1] + after), coef[i, b])
            step[b] -= turn[i] * (coef[i, b] - c_dyn)
            if i > 0:
                step_rel[b - 1] -= turn_rel[i - 1] * (coef[i, b] - c_dyn)
    step += np.hypot(dq[0], dq[1])
    return step, step_rel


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
    q3 = np.ascontiguousarray(np.moveaxis(q, 2, 0))
    chain = _arm_chain(problem.robot, q3.reshape(q3.shape[0], -1)[3:])
    step, step_rel = _steps(_geometry(problem).reach, q3, chain)
    return np.moveaxis(step, 0, 2), np.moveaxis(step_rel, 0, 2)


def _growth(step: np.ndarray) -> np.ndarray:
    """(nb, B, S) half of the larger step next to each sample, from (nb, B, S - 1) steps."""
    nb, B, S1 = step.shape
    g = np.zeros((nb, B, S1 + 1))
    g[..., :-1] = step
    np.maximum(g[..., 1:], step, out=g[..., 1:])
    g *= 0.5
    return g


_REFINE_SPLIT = 8  # at most this many sub-steps per step and level of refinement
_REFINE_LEVELS = 4


def collision_margins(
    problem: Problem,
    q: np.ndarray,
    *,
    inflate: bool = True,
    refine: bool = True,
    cap: float = CLEARANCE_CAP,
) -> CollisionReport:
    """Clearances of a batch of sampled paths against the obstacles, the floor and the robot itself.

    Parameters
    ----------
    problem : the problem (robot, floor, obstacles, ``collision_tolerance``).
    q : (B, S, 3 + na) configurations (x m, y m, theta rad, qa rad...) along each path.
    inflate : cover the motion between samples, not only the samples: grow each body at each
        sample by half the larger motion bound of the two steps next to it (module docstring).
        False: the samples alone.
    refine : where that growth leaves a path in doubt (a step not certified, but no sample
        surely in collision), split the doubtful steps into sub-steps (linear in q), check
        those likewise, and repeat on the sub-steps still in doubt until their motion bound is
        at most ``problem.collision_tolerance`` (at most 4 rounds of at most 8 sub-steps, and
        at most max(B * S, 4096) extra configurations in all). The margins stay guaranteed
        lower bounds.
    cap : obstacle and self clearances above it are reported as ``cap`` (m); ``inf`` for exact
        values everywhere (slower).

    Returns
    -------
    CollisionReport
    """
    q = _check_q(problem, q, 3)
    B, S, nq = q.shape
    geom = _geometry(problem)
    kinds, raw, step, max_step = _path_margins(problem, geom, q, inflate, float(cap))
    if step is not None and refine:
        _refine(problem, geom, q, kinds, raw, step, float(cap))
    obstacle, floor, slf = (m.min(axis=1) for m in kinds)
    sample = np.minimum(np.minimum(kinds[0], kinds[1]), kinds[2])
    if step is not None:  # a sample takes the worse of its two steps
        sample = np.minimum(
            np.pad(sample, ((0, 0), (1, 0)), mode="edge"),
            np.pad(sample, ((0, 0), (0, 1)), mode="edge"),
        )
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


def _path_margins(problem: Problem, geom: _Geometry, q: np.ndarray, inflate: bool, cap: float):
    """Margins of paths q (B, S, 3 + na).

    Returns ``kinds``: the obstacle, floor and self margins, per step (B, S - 1) when the
    motion between samples is covered (``inflate`` and S > 1), else per sample (B, S);
    ``raw`` (B, S) upper bounds on the clearances at the samples without growth (negative:
    surely in collision); ``step`` (B, S - 1) the largest motion bound of each step, or None
    when not covered; ``max_step`` (B,).
    """
    B, S, nq = q.shape
    q3 = np.ascontiguousarray(np.moveaxis(q, 2, 0))  # (3 + na, B, S): one row per sample
    qT = q3.reshape(nq, B * S)
    chain = _arm_chain(problem.robot, qT[3:])
    delta = delta_rel = step = None
    max_step = np.zeros(B)
    if S > 1:
        step_b, step_rel = _steps(geom.reach, q3, chain)
        max_step = step_b.max(axis=(0, 2))
        if inflate:
            step = step_b.max(axis=0)
            delta = _growth(step_b).reshape(len(step_b), B * S)
            delta_rel = _growth(step_rel).reshape(len(step_rel), B * S)
    rows = _rows(problem, geom, qT, delta, delta_rel, cap, track=False, chain=chain)
    kinds = [m.reshape(B, S) for m in (rows.obstacle, rows.floor, rows.self)]
    if step is not None:  # each step's margin: both ends grown by at least half its bound
        kinds = [np.minimum(m[:, 1:], m[:, :-1]) for m in kinds]
    return kinds, rows.raw.reshape(B, S), step, max_step


def _refine(problem: Problem, geom: _Geometry, q, kinds, raw, step, cap: float) -> None:
    """Raise the step margins ``kinds`` (obstacle, floor, self; (B, S - 1) each, in place) of
    the paths in doubt by checking their doubtful steps in sub-steps, recursively.

    A step's refined margin is the minimum over the pieces it ends up split into, each piece's
    margin covering its motion (grown by half its own motion bound): a lower bound still.
    """
    B, S, _ = q.shape
    tol = problem.collision_tolerance
    sure = np.any(raw < 0.0, axis=1)  # (B,) some sample surely collides: no doubt left
    total = np.minimum(np.minimum(kinds[0], kinds[1]), kinds[2])
    b_idx, k_idx = np.nonzero(~sure[:, None] & (total < 0.0))
    if b_idx.size == 0:
        return
    # pieces still to split: the step they belong to, their span [t0, t1] of it, motion
    # bound, and current margins
    owner = np.arange(b_idx.size)
    t0, t1, bound = np.zeros(b_idx.size), np.ones(b_idx.size), step[b_idx, k_idx]
    margins = [m[b_idx, k_idx] for m in kinds]
    best = [np.full(b_idx.size, np.inf) for _ in kinds]  # over the pieces that are final
    budget = max(B * S, 4096)  # extra configurations at most
    for level in range(_REFINE_LEVELS):
        last = level + 1 == _REFINE_LEVELS
        # as many pieces as the deficit suggests: a piece's margin is about its clearance
        # (margin + bound / 2 here) less half its own bound; never finer than the tolerance
        slack = np.minimum(np.minimum(margins[0], margins[1]), margins[2]) + bound / 2
        want = np.where(slack > 0, 0.625 * bound / np.maximum(slack, 1e-12), np.inf)
        n_split = np.clip(np.minimum(np.ceil(want), np.ceil(bound / tol)), 2, _REFINE_SPLIT)
        n_split = (2 ** np.ceil(np.log2(n_split))).astype(int)  # a few sizes: 2, 4, 8
        cost = np.cumsum(n_split + 1)
        go = cost <= budget
        budget -= int(cost[go][-1]) if go.any() else 0
        for bst, m in zip(best, margins, strict=True):  # left as they are: final
            np.minimum.at(bst, owner[~go], m[~go])
        nxt = [[] for _ in range(7)]
        for ns in np.unique(n_split[go]):
            sel = np.flatnonzero(go & (n_split == ns))
            o = owner[sel]
            t = t0[sel, None] + (t1 - t0)[sel, None] * np.linspace(0.0, 1.0, ns + 1)
            qa, qb = q[b_idx[o], k_idx[o]], q[b_idx[o], k_idx[o] + 1]
            sub = qa[:, None] + (qb - qa)[:, None] * t[..., None]
            sub_kinds, sub_raw, sub_step, _ = _path_margins(problem, geom, sub, True, cap)
            sure[b_idx[o][np.any(sub_raw < 0.0, axis=1)]] = True
            sub_total = np.minimum(np.minimum(sub_kinds[0], sub_kinds[1]), sub_kinds[2])
            again = (sub_total < 0.0) & (sub_step > tol) & ~sure[b_idx[o]][:, None] & (not last)
            for bst, m in zip(best, sub_kinds, strict=True):
                np.minimum.at(bst, o, np.where(again, np.inf, m).min(axis=1))
            ii, jj = np.nonzero(again)
            for lst, v in zip(
                nxt,
                [o[ii], t[ii, jj], t[ii, jj + 1], sub_step[ii, jj]]
                + [m[ii, jj] for m in sub_kinds],
                strict=True,
            ):
                lst.append(v)
        if sum(a.size for a in nxt[0]) == 0:
            break  # (after the last round nothing is left: every piece is final)
        owner, t0, t1, bound, *margins = (np.concatenate(a) for a in nxt)
    for m, bst in zip(kinds, best, strict=True):
        m[b_idx, k_idx] = np.maximum(m[b_idx, k_idx], bst)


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
