"""numba kernels of the compiled collision test, one path (B row) at a time, fused.

Each function mirrors a piece of the numpy reference (:mod:`wmm_gym.geometry`), on scalars:
the arm chain (:func:`wmm_gym.geometry.chain.arm_chain`), the motion bounds
(:func:`wmm_gym.geometry.motion.steps` and :func:`~wmm_gym.geometry.motion.growth`), the
bodies' clearances to the floor, the obstacles and each other
(:mod:`wmm_gym.geometry.collision`'s ``_floor_rows``, ``_obstacle_rows``, ``_self_rows`` and
:func:`wmm_gym.geometry.bodies.pair_clearance`). A row meets the (body, obstacle) pairs in the
reference's order with the same culling, so the margins are the same to rounding and the
``raw`` bounds have the same signs.

The tables the kernels read are built by :mod:`wmm_gym.compiled.collision`:

- ``rob``: ``(kind, origin_p, origin_R, axis, owner, start, end, radius, fp_v, fp_e, fp_h,
  self_platform, self_pairs, floor)``: per link its joint kind (1 prismatic), fixed origin and
  axis; per capsule its owner link (0 the platform), segment ends in its link frame, radius;
  the footprint's vertices (k, 2) and edges (k, 9, as :class:`~wmm_gym.geometry.shapes.
  ConvexPolygon`), its height range; the self-collision checks; the floor (W, H);
- ``reach``: ``(groups, coef, dynamic, owner)`` of :class:`~wmm_gym.geometry.motion.Reach`;
- ``obs``: ``(head, first, count, verts, edges)``: per obstacle ``head`` (circle, cx, cy, r,
  xlo, xhi, ylo, yhi, zlo, zhi, tall) and the range of its vertices and edges in the tables.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

EPS = 1e-12  # as wmm_gym.geometry.distances.EPS
INF = np.inf
#: slack of the bounding-sphere test of self pairs, so rounding never drops a pair in contact
SPHERE_SLACK = 1e-9


@njit(cache=True, inline="always")
def _pc(d, h):
    """prism_clearance of scalars (h = -inf: d)."""
    if d > 0.0 or h > 0.0:
        return math.hypot(max(d, 0.0), max(h, 0.0))
    return max(d, h)


# -- polygons ----------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _sat(px, py, npts, edges):
    """Separating-axis gap of points (npts) along a polygon's outward normals."""
    gap = -INF
    for e in range(edges.shape[0]):
        nx, ny, c = edges[e, 4], edges[e, 5], edges[e, 7]
        lo = INF
        for i in range(npts):
            v = px[i] * nx + py[i] * ny
            if v < lo:
                lo = v
        v = lo - c
        if v > gap:
            gap = v
    return gap


@njit(cache=True, inline="always")
def _outside_d2(px, py, npts, edges):
    """Smallest squared distance of points outside a polygon to its edges."""
    best = INF
    for e in range(edges.shape[0]):
        dx, dy, nx, ny, ln, c, s0 = (edges[e, 2], edges[e, 3], edges[e, 4], edges[e, 5],
                                     edges[e, 6], edges[e, 7], edges[e, 8])
        for i in range(npts):
            line = px[i] * nx + py[i] * ny - c
            s = px[i] * dx + py[i] * dy - s0
            ex = min(s, 0.0) + max(s - ln, 0.0)
            d2 = line * line + ex * ex
            if d2 < best:
                best = d2
    return best


@njit(cache=True, inline="always")
def _seg_gap(verts, ax, ay, bx, by):
    """Separating-axis gap of fixed points and a segment along the segment's normal."""
    ux, uy = bx - ax, by - ay
    cmin, cmax = INF, -INF
    for i in range(verts.shape[0]):
        cr = (verts[i, 0] - ax) * uy - (verts[i, 1] - ay) * ux
        cmin = min(cmin, cr)
        cmax = max(cmax, cr)
    length = math.hypot(ux, uy)
    if length < 1e-9:
        return -INF
    return max(cmin, -cmax) / max(length, EPS)


@njit(cache=True, inline="always")
def _verts_seg_d2(verts, ax, ay, bx, by):
    """Smallest squared distance of fixed points to a segment."""
    ux, uy = bx - ax, by - ay
    inv_uu = 1.0 / max(ux * ux + uy * uy, EPS)
    best = INF
    for i in range(verts.shape[0]):
        wx, wy = verts[i, 0] - ax, verts[i, 1] - ay
        t = min(max((wx * ux + wy * uy) * inv_uu, 0.0), 1.0)
        ex, ey = wx - t * ux, wy - t * uy
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
    return best


@njit(cache=True, inline="always")
def _point_seg(px, py, ax, ay, bx, by):
    ux, uy = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    t = min(max((wx * ux + wy * uy) / max(ux * ux + uy * uy, EPS), 0.0), 1.0)
    return math.hypot(wx - t * ux, wy - t * uy)


@njit(cache=True, inline="always")
def _capsule_gap(seg, verts, edges):
    """Segment (ax, ay, bx, by) against a polygon: the separating-axis gap."""
    g = _sat(seg[0:3:2], seg[1:4:2], 2, edges)
    return max(g, _seg_gap(verts, seg[0], seg[1], seg[2], seg[3]))


@njit(cache=True, inline="always")
def _capsule_dist(seg, verts, edges):
    d2 = _outside_d2(seg[0:3:2], seg[1:4:2], 2, edges)
    return math.sqrt(min(d2, _verts_seg_d2(verts, seg[0], seg[1], seg[2], seg[3])))


@njit(cache=True, inline="always")
def _to_p(verts, pose, ox, oy):
    """A polygon's vertices in P of a platform at pose (x, y, cos, sin)."""
    x, y, c, s = pose[0], pose[1], pose[2], pose[3]
    for i in range(verts.shape[0]):
        dx, dy = verts[i, 0] - x, verts[i, 1] - y
        ox[i] = c * dx + s * dy
        oy[i] = c * dy - s * dx


# -- the arm chain and the motion bounds -------------------------------------------------------
@njit(cache=True, inline="always")
def _mat(R, M, out):
    """out = R M (3 x 3), out distinct from R and M."""
    for i in range(3):
        for k in range(3):
            out[i, k] = R[i, 0] * M[0, k] + R[i, 1] * M[1, k] + R[i, 2] * M[2, k]


@njit(cache=True, inline="always")
def _apply(R, p, v, out):
    """out = p + R v."""
    for i in range(3):
        out[i] = p[i] + (R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2])


@njit(cache=True)
def chain(qa, cos_q, sin_q, rob, A, Bq, O, Z, Rs, ps, tmp):
    """Capsule ends A, Bq (nc, 3) and per link its frame's origin O and axis Z (na, 3), in P,
    at joint coordinates qa with their cosines and sines (na,); scratch Rs (na + 1, 3, 3) and
    ps (na + 1, 3) the link frames (0: P), tmp (2, 3, 3)."""
    kind, op, oR, axis, owner, start, end = rob[0], rob[1], rob[2], rob[3], rob[4], rob[5], rob[6]
    na = kind.shape[0]
    Rs[0] = 0.0
    ps[0] = 0.0
    for i in range(3):
        Rs[0, i, i] = 1.0
    for j in range(na):
        R, p = Rs[j], ps[j]
        _apply(R, p, op[j], ps[j + 1])
        _mat(R, oR[j], tmp[0])
        R1, p1 = tmp[0], ps[j + 1]
        a = axis[j]
        for i in range(3):
            Z[j, i] = R1[i, 0] * a[0] + R1[i, 1] * a[1] + R1[i, 2] * a[2]
        if kind[j] == 1:
            for i in range(3):
                p1[i] = p1[i] + Z[j, i] * qa[j]
            Rs[j + 1] = R1
        else:
            cq, sq = cos_q[j], sin_q[j]
            rot = tmp[1]
            for i in range(3):
                for k in range(3):
                    rot[i, k] = a[i] * a[k] + ((1.0 if i == k else 0.0) - a[i] * a[k]) * cq
            rot[0, 1] -= a[2] * sq
            rot[0, 2] += a[1] * sq
            rot[1, 0] += a[2] * sq
            rot[1, 2] -= a[0] * sq
            rot[2, 0] -= a[1] * sq
            rot[2, 1] += a[0] * sq
            _mat(R1, rot, Rs[j + 1])
        O[j] = p1
    for k in range(owner.shape[0]):
        o = owner[k]
        _apply(Rs[o], ps[o], start[k], A[k])
        _apply(Rs[o], ps[o], end[k], Bq[k])


@njit(cache=True, inline="always")
def _axis_distance(A, Bq, O, Z, i, k):
    """Largest distance of capsule k's ends to axis i (0: the platform's vertical axis)."""
    out = 0.0
    for e in range(2):
        pt = A[k] if e == 0 else Bq[k]
        if i == 0:
            d = math.hypot(pt[0], pt[1])
        else:
            o, z = O[i - 1], Z[i - 1]
            w0, w1, w2 = pt[0] - o[0], pt[1] - o[1], pt[2] - o[2]
            along = w0 * z[0] + w1 * z[1] + w2 * z[2]
            v0, v1, v2 = w0 - along * z[0], w1 - along * z[1], w2 - along * z[2]
            d = math.sqrt(max(v0 * v0 + v1 * v1 + v2 * v2, 0.0))
        out = max(out, d)
    return out


@njit(cache=True, inline="always")
def _combine_row(row, v, lo, hi):
    acc = 0.0
    for c in range(lo, hi):
        w = row[c]
        if w != 0.0:
            acc += v[c] if w == 1.0 else w * v[c]
    return acc


@njit(cache=True)
def steps(qp, reach, A, Bq, O, Z, step, step_rel):
    """Motion bounds (nb, S - 1) and relative to the platform (nb - 1, S - 1) of one path."""
    groups, coef, dyn, owner = reach
    S, nq = qp.shape
    n1, nb = coef.shape  # 1 + na axes, bodies
    nd = dyn.shape[0]
    r = np.empty((nd, S))
    for d in range(nd):
        for s in range(S):
            r[d, s] = _axis_distance(A[s], Bq[s], O[s], Z[s], dyn[d, 0], dyn[d, 1] - 1)
    dq = np.empty(nq)
    turn = np.empty(n1)
    turn_rel = np.empty(n1 - 1)
    for k in range(S - 1):
        for c in range(nq):
            dq[c] = qp[k + 1, c] - qp[k, c]
        for i in range(n1):
            turn[i] = abs(_combine_row(groups[i], dq[2:], 0, n1))
        for i in range(n1 - 1):
            turn_rel[i] = abs(_combine_row(groups[i + 1, 1:], dq[3:], 0, n1 - 1))
        for b in range(nb):
            step[b, k] = _combine_row(coef[:, b], turn, 0, n1)
        for b in range(1, nb):
            step_rel[b - 1, k] = _combine_row(coef[1:, b], turn_rel, 0, n1 - 1)
        for d in range(nd):
            i, b = dyn[d, 0], dyn[d, 1]
            after = _combine_row(coef[:, b], turn, i + 1, owner[b] + 1)
            c_dyn = min(0.5 * (r[d, k + 1] + r[d, k] + after), coef[i, b])
            step[b, k] -= turn[i] * (coef[i, b] - c_dyn)
            if i > 0:
                step_rel[b - 1, k] -= turn_rel[i - 1] * (coef[i, b] - c_dyn)
        dxy = math.hypot(dq[0], dq[1])
        for b in range(nb):
            step[b, k] += dxy


@njit(cache=True)
def growth(step, out):
    """Half the larger step next to each sample: (n, S) from (n, S - 1)."""
    n, S1 = step.shape
    for b in range(n):
        out[b, 0] = 0.5 * step[b, 0]
        for s in range(1, S1):
            out[b, s] = 0.5 * max(step[b, s], step[b, s - 1])
        out[b, S1] = 0.5 * max(0.0, step[b, S1 - 1])


# -- clearances of one sample ------------------------------------------------------------------
@njit(cache=True, inline="always")
def _seg3d(a0, a1, b0, b1):
    """Distance of 3-D segments, as :func:`wmm_gym.geometry.distances.segment_segment_3d`."""
    d10, d11, d12 = a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]
    d20, d21, d22 = b1[0] - b0[0], b1[1] - b0[1], b1[2] - b0[2]
    r0, r1, r2 = a0[0] - b0[0], a0[1] - b0[1], a0[2] - b0[2]
    a = d10 * d10 + d11 * d11 + d12 * d12
    e = d20 * d20 + d21 * d21 + d22 * d22
    f = d20 * r0 + d21 * r1 + d22 * r2
    c = d10 * r0 + d11 * r1 + d12 * r2
    b = d10 * d20 + d11 * d21 + d12 * d22
    a_ok, e_ok = a > EPS, e > EPS
    a_s = a if a_ok else 1.0
    e_s = e if e_ok else 1.0
    denom = a * e - b * b
    s = 0.0 if denom <= 1e-12 * a_s * e_s else min(max((b * f - c * e) / denom, 0.0), 1.0)
    t = (b * s + f) / e_s
    t_c = min(max(t, 0.0), 1.0)
    if t != t_c:
        s = min(max((b * t_c - c) / a_s, 0.0), 1.0)
    t = t_c
    if not e_ok:
        s = min(max(-c / a_s, 0.0), 1.0)
        t = 0.0
    if not a_ok:
        t = min(max(f / e_s, 0.0), 1.0) if e_ok else 0.0
        s = 0.0
    v0, v1, v2 = r0 + d10 * s - d20 * t, r1 + d11 * s - d21 * t, r2 + d12 * s - d22 * t
    return math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)


@njit(cache=True)
def _place(qrow, c, s, A, Bq, rob, pose, wx, wy, box, seg):
    """The bodies at one configuration: the platform's pose and footprint in W, every body's
    bounding box and height range ``box`` (nb, 6), the capsules' segments in W ``seg``; c, s
    the heading's cosine and sine."""
    radius, fp_v, fp_h = rob[7], rob[8], rob[10]
    x, y = qrow[0], qrow[1]
    pose[0], pose[1], pose[2], pose[3] = x, y, c, s
    k = fp_v.shape[0]
    for i in range(k):
        wx[i] = c * fp_v[i, 0] - s * fp_v[i, 1] + x
        wy[i] = s * fp_v[i, 0] + c * fp_v[i, 1] + y
    box[0, 0], box[0, 1] = wx[:k].min(), wx[:k].max()
    box[0, 2], box[0, 3] = wy[:k].min(), wy[:k].max()
    box[0, 4], box[0, 5] = fp_h[0], fp_h[1]
    for j in range(radius.shape[0]):
        r = radius[j]
        ax, ay = x + c * A[j, 0] - s * A[j, 1], y + s * A[j, 0] + c * A[j, 1]
        bx, by = x + c * Bq[j, 0] - s * Bq[j, 1], y + s * Bq[j, 0] + c * Bq[j, 1]
        seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3] = ax, ay, bx, by
        box[j + 1, 0], box[j + 1, 1] = min(ax, bx) - r, max(ax, bx) + r
        box[j + 1, 2], box[j + 1, 3] = min(ay, by) - r, max(ay, by) + r
        box[j + 1, 4] = min(A[j, 2], Bq[j, 2]) - r
        box[j + 1, 5] = max(A[j, 2], Bq[j, 2]) + r


@njit(cache=True)
def _floor(rob, box, dl, raw):
    """Floor margin of the grown bodies; lowers raw[0]."""
    owner, W, H = rob[4], rob[13][0], rob[13][1]
    floor = INF
    for b in range(box.shape[0]):
        m = min(min(box[b, 0], W - box[b, 1]), min(box[b, 2], H - box[b, 3]))
        if b > 0 and owner[b - 1] > 0:
            m = min(m, box[b, 4])
        raw[0] = min(raw[0], m)
        floor = min(floor, m - dl[b])
    return floor


@njit(cache=True)
def _body_sd(b, rob, obs, o, pose, wx, wy, seg, ox, oy):
    """Signed 2-D clearance lower bound of body b and obstacle o, and whether their cores
    are apart (then the bound is the separating-axis gap, not yet exact)."""
    head, first, count, V, E = obs[0][o], obs[1][o], obs[2][o], obs[3], obs[4]
    verts, edges = V[first:first + count], E[first:first + count]
    circle = head[0] != 0.0
    if b == 0:
        fp_e = rob[9]
        if circle:
            dx, dy = head[1] - pose[0], head[2] - pose[1]
            ox[0] = pose[2] * dx + pose[3] * dy
            oy[0] = pose[2] * dy - pose[3] * dx
            gap = _sat(ox, oy, 1, fp_e)
            if gap > 0.0:
                gap = math.sqrt(_outside_d2(ox, oy, 1, fp_e))
            return gap - head[3], False
        _to_p(verts, pose, ox, oy)
        g = max(_sat(wx, wy, rob[8].shape[0], edges), _sat(ox, oy, count, fp_e))
        return g, g > 0.0
    sg, r = seg[b - 1], rob[7][b - 1]
    if circle:
        return _point_seg(head[1], head[2], sg[0], sg[1], sg[2], sg[3]) - head[3] - r, False
    g = _capsule_gap(sg, verts, edges)
    return g - r, g > 0.0


@njit(cache=True)
def _body_dist(b, rob, obs, o, wx, wy, seg, ox, oy):
    """Exact 2-D distance of body b's core and obstacle o, apart (ox, oy from _body_sd)."""
    first, count, V, E = obs[1][o], obs[2][o], obs[3], obs[4]
    verts, edges = V[first:first + count], E[first:first + count]
    if b == 0:
        d2 = min(_outside_d2(wx, wy, rob[8].shape[0], edges),
                 _outside_d2(ox, oy, count, rob[9]))
        return math.sqrt(d2)
    return _capsule_dist(seg[b - 1], verts, edges) - rob[7][b - 1]


@njit(cache=True)
def _obstacles(rob, obs, olo, ohi, cap, pose, wx, wy, box, seg, dl, raw, ox, oy):
    """Obstacle margin (at most cap) of the grown bodies against obstacles olo..ohi; lowers
    raw[0]. The reference's order and culling: bodies, then obstacles."""
    obst = cap
    head = obs[0]
    for b in range(box.shape[0]):
        d = dl[b]
        xlo, xhi, ylo, yhi = box[b, 0] - d, box[b, 1] + d, box[b, 2] - d, box[b, 3] + d
        zlo, zhi = box[b, 4] - d, box[b, 5] + d
        for o in range(olo, ohi):
            h = head[o]
            tall = h[10] != 0.0
            dz = -INF if tall else max(h[8] - zhi, zlo - h[9])
            gap = max(max(h[4] - xhi, xlo - h[5]), max(h[6] - yhi, ylo - h[7]))
            if not (gap < obst) or not (tall or dz < obst):
                continue
            cur = obst
            sd, apart = _body_sd(b, rob, obs, o, pose, wx, wy, seg, ox, oy)
            m = _pc(sd - d, dz)
            if apart:
                if m < cur:
                    sd = _body_dist(b, rob, obs, o, wx, wy, seg, ox, oy)
                    m = _pc(sd - d, dz)
                else:
                    sd = INF
            raw[0] = min(raw[0], _pc(sd, -INF if tall else dz + d))
            obst = min(obst, m)
    return obst


@njit(cache=True)
def _self(rob, A, Bq, dr, cap, raw, seg4, mid, half, lead):
    """Self margin (at most cap) of the capsules grown by dr (nc,); lowers raw[0]. The pair
    ``lead[0]`` (the closest at the previous sample) comes first, so that the bounding spheres
    skip most others; ``lead[0]`` becomes the closest pair here."""
    radius, fp_v, fp_e, fp_h, splat, spairs = rob[7], rob[8], rob[9], rob[10], rob[11], rob[12]
    slf = cap
    for idx in range(splat.shape[0]):
        j = splat[idx]
        r, d = radius[j], dr[j]
        seg4[0], seg4[1], seg4[2], seg4[3] = A[j, 0], A[j, 1], Bq[j, 0], Bq[j, 1]
        zlo, zhi = min(A[j, 2], Bq[j, 2]) - r, max(A[j, 2], Bq[j, 2]) + r
        dz = max(fp_h[0] - (zhi + d), (zlo - d) - fp_h[1])
        cur = slf
        g = _capsule_gap(seg4, fp_v, fp_e)
        sd = g - r
        m = _pc(sd - d, dz)
        if g > 0.0:
            if m < cur:
                sd = _capsule_dist(seg4, fp_v, fp_e) - r
                m = _pc(sd - d, dz)
            else:
                sd = INF
        slf = min(slf, m)
        raw[0] = min(raw[0], _pc(sd, dz + d))
    for k in range(radius.shape[0]):
        half[k] = 0.0
        for c in range(3):
            mid[k, c] = 0.5 * (A[k, c] + Bq[k, c])
            half[k] += (Bq[k, c] - A[k, c]) ** 2
        half[k] = 0.5 * math.sqrt(half[k])
    n = spairs.shape[0]
    first = lead[0] if lead[0] < n else 0
    for k in range(n):
        idx = first if k == 0 else (k - 1 if k <= first else k)
        i, j = spairs[idx, 0], spairs[idx, 1]
        rr = radius[i] + radius[j]
        # bounding spheres: a pair surely apart by more than the running minimum and not in
        # contact leaves both the margin and raw's sign as they are
        c2 = 0.0
        for c in range(3):
            c2 += (mid[i, c] - mid[j, c]) ** 2
        low = math.sqrt(c2) - half[i] - half[j] - rr - SPHERE_SLACK
        if low >= 0.0 and low - dr[i] - dr[j] >= slf:
            continue
        dd = _seg3d(A[i], Bq[i], A[j], Bq[j]) - rr
        raw[0] = min(raw[0], dd)
        dd = dd - dr[i] - dr[j]
        if dd < slf:
            slf = dd
            lead[0] = idx
    return slf


# -- paths -------------------------------------------------------------------------------------
@njit(cache=True)
def _finite(a):
    for v in a.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def path_margins(q, cos_q, sin_q, inflate, cap, gid, glo, ghi, rob, reach, obs, kinds, raw,
                 step, max_step):
    """Margins of paths q (B, S, 3 + na) (cos_q, sin_q (B, S, 1 + na) of q[..., 2:]), each
    path p against obstacles glo[gid[p]] ..
    ghi[gid[p]]: ``kinds`` (3, B, S - 1 or S) obstacle, floor and self margins per step
    (``inflate`` and S > 1) or per sample, ``raw`` (B, S), ``step`` (B, S - 1) the largest
    motion bound of each step, ``max_step`` (B,), all written in place."""
    B, S, nq = q.shape
    na, nc = nq - 3, rob[7].shape[0]
    nb = nc + 1
    covered = inflate and S > 1
    A, Bq = np.empty((S, nc, 3)), np.empty((S, nc, 3))
    O, Z = np.empty((S, na, 3)), np.empty((S, na, 3))
    Rs, ps, tmp = np.empty((na + 1, 3, 3)), np.empty((na + 1, 3)), np.empty((2, 3, 3))
    st, st_rel = np.zeros((nb, max(S - 1, 1))), np.zeros((max(nc, 1), max(S - 1, 1)))
    dl, dr = np.zeros((nb, S)), np.zeros((max(nc, 1), S))
    nv = max(rob[8].shape[0], obs[2].max() if obs[2].size else 1, 1)
    ox, oy, wx, wy = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
    pose, box, seg = np.empty(4), np.empty((nb, 6)), np.empty((max(nc, 1), 4))
    seg4, mid, half = np.empty(4), np.empty((max(nc, 1), 3)), np.empty(max(nc, 1))
    mo, mf, ms, rw = np.empty(S), np.empty(S), np.empty(S), np.empty(1)
    lead = np.zeros(1, dtype=np.int64)
    for p in range(B):
        qp = q[p]
        if not _finite(qp):
            kinds[:, p] = np.nan
            raw[p] = np.nan
            step[p] = np.nan
            max_step[p] = np.nan
            continue
        for s in range(S):
            chain(qp[s, 3:], cos_q[p, s, 1:], sin_q[p, s, 1:], rob, A[s], Bq[s], O[s], Z[s], Rs,
                  ps, tmp)
        max_step[p] = 0.0
        if S > 1:
            steps(qp, reach, A, Bq, O, Z, st, st_rel)
            max_step[p] = st[:, : S - 1].max()
            if inflate:
                growth(st[:, : S - 1], dl)
                if nc:
                    growth(st_rel[:, : S - 1], dr)
        for s in range(S):
            rw[0] = INF
            _place(qp[s], cos_q[p, s, 0], sin_q[p, s, 0], A[s], Bq[s], rob, pose, wx, wy, box, seg)
            mf[s] = _floor(rob, box, dl[:, s], rw)
            g = gid[p]
            mo[s] = _obstacles(rob, obs, glo[g], ghi[g], cap, pose, wx, wy, box, seg, dl[:, s],
                               rw, ox, oy)
            ms[s] = _self(rob, A[s], Bq[s], dr[:, s], cap, rw, seg4, mid, half, lead)
            raw[p, s] = rw[0]
        if covered:
            for k in range(S - 1):
                kinds[0, p, k] = min(mo[k + 1], mo[k])
                kinds[1, p, k] = min(mf[k + 1], mf[k])
                kinds[2, p, k] = min(ms[k + 1], ms[k])
                step[p, k] = st[:, k].max()
        else:
            kinds[0, p], kinds[1, p], kinds[2, p] = mo, mf, ms
