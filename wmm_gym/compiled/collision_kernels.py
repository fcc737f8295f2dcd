"""numba kernels of the compiled collision test, one path (B row) at a time, fused.

Each function mirrors a piece of the numpy reference (:mod:`wmm_gym.geometry`), on scalars
and by index into the tables (slices of arrays in the inner loops cost more than the sums):
the arm chain (:func:`wmm_gym.geometry.chain.arm_chain`, in :mod:`.collision_chains`), the
motion bounds (:func:`wmm_gym.geometry.motion.steps` and
:func:`~wmm_gym.geometry.motion.growth`; both of short paths and of the refinement's pieces
computed many at once, in blocks: :func:`chain_block`), the bodies' clearances to the floor,
the obstacles and each other (:mod:`wmm_gym.geometry.collision`'s ``_floor_rows``,
``_obstacle_rows``, ``_self_rows`` and :func:`wmm_gym.geometry.bodies.pair_clearance`). A row
meets the (body, obstacle) pairs in the reference's order with the same culling, so the
margins are the same to rounding and the
``raw`` bounds have the same signs.

The tables the kernels read are built by :mod:`wmm_gym.compiled.collision`:

- ``rob``: ``(kind, origin_p, origin_R, axis, owner, start, end, radius, fp_v, fp_e, fp_h,
  self_platform, self_pairs, floor, perm, sign, axis_index, axis_sign, pair_reach)``: per
  link its joint kind (1 prismatic), fixed origin and axis, and where simple the origin's rotation
  as a signed permutation of columns (``origin_R[:, k] = sign[k] e_perm[k]``; perm -1
  otherwise) and the axis as ``axis_sign e_axis_index`` (index -1 otherwise); per capsule
  its owner link (0 the platform), segment ends in its link frame, radius;
  the footprint's vertices (k, 2) and edges (k, 9, as :class:`~wmm_gym.geometry.shapes.
  ConvexPolygon`), its height range; the self-collision checks; the floor (W, H); per self
  pair the reach of its bounding spheres in contact (:func:`wmm_gym.compiled.collision.
  _pair_reach`);
- ``reach``: ``(groups, groups_rel, bodies, bodies_rel, coef, dynamic, owner)`` of
  :class:`~wmm_gym.geometry.motion.Reach`: the group matrix, its part without the heading, the
  coefficients' transposes and the relative ones, each as its non-zero entries (row, column,
  weight) in row then column order (what :func:`wmm_gym.geometry.motion.combine` sums), then
  ``coef``, ``dynamic`` and ``owner`` as they are;
- ``obs``: ``(head, first, count, verts, edges)``: per obstacle ``head`` (circle, cx, cy, r,
  xlo, xhi, ylo, yhi, zlo, zhi, tall) and the range of its vertices and edges in the tables.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from wmm_gym.compiled.collision_chains import chains

EPS = 1e-12  # as wmm_gym.geometry.distances.EPS
INF = np.inf
#: slack of the bounding-sphere test of self pairs, so rounding never drops a pair in contact
SPHERE_SLACK = 1e-9
#: samples of a block (:func:`chain_block`): this many at once, their rows still in cache
BLOCK = 256
#: samples whose self pairs bounding spheres cull at once (:func:`_self_window`)
SELF_WINDOW = 8


Inline = njit(cache=True, inline="always")
#: the per-path and per-sample stages: compiled without reference counting (they allocate
#: nothing), whose increments and decrements of every array they touch, at each call and in
#: loops, cost more than their arithmetic
Uncounted = njit(cache=True, _nrt=False)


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
@Inline
def _axis_distances(A, Bq, O, Z, S, i, k, r, d):
    """r[d, :S] = the largest distance of capsule k's ends to axis i (0: the platform's
    vertical axis) at each sample: the root of the larger square (the root is monotone and
    correctly rounded, so this is the larger of the two roots, in one). Loops over the
    samples on contiguous rows, the same operations on each."""
    if i == 0:
        for s in range(S):
            a2 = A[k, 0, s] * A[k, 0, s] + A[k, 1, s] * A[k, 1, s]
            b2 = Bq[k, 0, s] * Bq[k, 0, s] + Bq[k, 1, s] * Bq[k, 1, s]
            r[d, s] = math.sqrt(max(a2, b2))
        return
    for s in range(S):
        o0, o1, o2 = O[i - 1, 0, s], O[i - 1, 1, s], O[i - 1, 2, s]
        z0, z1, z2 = Z[i - 1, 0, s], Z[i - 1, 1, s], Z[i - 1, 2, s]
        w0, w1, w2 = A[k, 0, s] - o0, A[k, 1, s] - o1, A[k, 2, s] - o2
        along = w0 * z0 + w1 * z1 + w2 * z2
        v0, v1, v2 = w0 - along * z0, w1 - along * z1, w2 - along * z2
        a2 = max(v0 * v0 + v1 * v1 + v2 * v2, 0.0)
        w0, w1, w2 = Bq[k, 0, s] - o0, Bq[k, 1, s] - o1, Bq[k, 2, s] - o2
        along = w0 * z0 + w1 * z1 + w2 * z2
        v0, v1, v2 = w0 - along * z0, w1 - along * z1, w2 - along * z2
        r[d, s] = math.sqrt(max(a2, max(v0 * v0 + v1 * v1 + v2 * v2, 0.0)))


@Inline
def _combine(rc, w, v, off, out, K):
    """out[row, :K] += the sums over the entries (row, c, weight) of weight * v[off + c, :K],
    zeros skipped and weights 1 not multiplied, in the entries' order (as motion.combine, on
    rows the caller zeroed): every step at once, each step's sum in the reference's order."""
    for t in range(rc.shape[0]):
        row, src, wt = rc[t, 0], off + rc[t, 1], w[t]
        if wt == 1.0:
            for k in range(K):
                out[row, k] += v[src, k]
        else:
            for k in range(K):
                out[row, k] += wt * v[src, k]


@Inline
def _zero(a, K):
    """a[:, :K] = 0 (by index: a slice in a loop costs more than the loop)."""
    for i in range(a.shape[0]):
        for k in range(K):
            a[i, k] = 0.0


@Inline
def _abs_rows(a, K):
    """a[:, :K] = |a[:, :K]|."""
    for i in range(a.shape[0]):
        for k in range(K):
            a[i, k] = abs(a[i, k])


@Inline
def _dynamic_reach(reach, r, turn, turn_rel, step, step_rel, after, c_dyn, K):
    """The per-step refinement of the dynamic (axis, body) pairs' reach (motion.steps): each
    pair's coefficient capped by the mean of its distances at the step's ends plus the motion
    of the axes after it, the bounds lowered by what the cap saves."""
    coef, dyn, owner = reach[8], reach[9], reach[10]
    for d in range(dyn.shape[0]):
        i, b = dyn[d, 0], dyn[d, 1]
        for k in range(K):
            after[k] = 0.0
        for m in range(i + 1, owner[b] + 1):
            w = coef[m, b]
            if w == 1.0:
                for k in range(K):
                    after[k] += turn[m, k]
            elif w != 0.0:
                for k in range(K):
                    after[k] += w * turn[m, k]
        cib = coef[i, b]
        for k in range(K):
            c_dyn[k] = min(0.5 * (r[d, k + 1] + r[d, k] + after[k]), cib)
            step[b, k] -= turn[i, k] * (cib - c_dyn[k])
        if i > 0:
            for k in range(K):
                step_rel[b - 1, k] -= turn_rel[i - 1, k] * (cib - c_dyn[k])


@Uncounted
def steps(qp, reach, A, Bq, O, Z, step, step_rel, r, dq, turn, turn_rel, after, c_dyn):
    """Motion bounds (nb, S - 1) and relative to the platform (nb - 1, S - 1) of one path;
    scratch r (n_dynamic, S), dq (3 + na, S - 1), turn (1 + na, S - 1), turn_rel (na, S - 1),
    after and c_dyn (S - 1). Each step's numbers are the reference's, in its order; the loops
    run over the steps innermost (the same operations on every step, on contiguous rows)."""
    g_rc, g_w, gr_rc, gr_w, b_rc, b_w, br_rc, br_w, _, dyn, _ = reach
    S, nq = qp.shape
    K = S - 1
    for d in range(dyn.shape[0]):
        _axis_distances(A, Bq, O, Z, S, dyn[d, 0], dyn[d, 1] - 1, r, d)
    for c in range(nq):
        for k in range(K):
            dq[c, k] = qp[k + 1, c] - qp[k, c]
    _zero(turn, K)
    _zero(turn_rel, K)
    _combine(g_rc, g_w, dq, 2, turn, K)
    _combine(gr_rc, gr_w, dq, 3, turn_rel, K)
    _abs_rows(turn, K)
    _abs_rows(turn_rel, K)
    _zero(step, K)
    _zero(step_rel, K)
    _combine(b_rc, b_w, turn, 0, step, K)
    _combine(br_rc, br_w, turn_rel, 0, step_rel, K)
    _dynamic_reach(reach, r, turn, turn_rel, step, step_rel, after, c_dyn, K)
    for k in range(K):
        dxy = math.hypot(dq[0, k], dq[1, k])
        for b in range(step.shape[0]):
            step[b, k] += dxy


@Inline
def _growth(step, S1, out):
    """Half the larger step next to each sample: out[:, :S1 + 1] from step[:, :S1]."""
    for b in range(step.shape[0]):
        out[b, 0] = 0.5 * step[b, 0]
        for s in range(1, S1):
            out[b, s] = 0.5 * max(step[b, s], step[b, s - 1])
        out[b, S1] = 0.5 * max(0.0, step[b, S1 - 1])


# -- clearances of one sample ------------------------------------------------------------------
@Inline
def _seg3d(A, Bq, s, i, j):
    """Distance of capsules i and j's segments at sample s, as
    :func:`wmm_gym.geometry.distances.segment_segment_3d`."""
    d10, d11, d12 = Bq[i, 0, s] - A[i, 0, s], Bq[i, 1, s] - A[i, 1, s], Bq[i, 2, s] - A[i, 2, s]
    d20, d21, d22 = Bq[j, 0, s] - A[j, 0, s], Bq[j, 1, s] - A[j, 1, s], Bq[j, 2, s] - A[j, 2, s]
    r0, r1, r2 = A[i, 0, s] - A[j, 0, s], A[i, 1, s] - A[j, 1, s], A[i, 2, s] - A[j, 2, s]
    a = d10 * d10 + d11 * d11 + d12 * d12
    e = d20 * d20 + d21 * d21 + d22 * d22
    f = d20 * r0 + d21 * r1 + d22 * r2
    c = d10 * r0 + d11 * r1 + d12 * r2
    b = d10 * d20 + d11 * d21 + d12 * d22
    a_ok, e_ok = a > EPS, e > EPS
    a_s = a if a_ok else 1.0
    e_s = e if e_ok else 1.0
    denom = a * e - b * b
    t = 0.0 if denom <= 1e-12 * a_s * e_s else min(max((b * f - c * e) / denom, 0.0), 1.0)
    u = (b * t + f) / e_s
    u_c = min(max(u, 0.0), 1.0)
    if u != u_c:
        t = min(max((b * u_c - c) / a_s, 0.0), 1.0)
    u = u_c
    if not e_ok:
        t = min(max(-c / a_s, 0.0), 1.0)
        u = 0.0
    if not a_ok:
        u = min(max(f / e_s, 0.0), 1.0) if e_ok else 0.0
        t = 0.0
    v0, v1, v2 = r0 + d10 * t - d20 * u, r1 + d11 * t - d21 * u, r2 + d12 * t - d22 * u
    return math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)


@Inline
def _place(qp, cq, sq, s, A, Bq, rob, wx, wy, box, seg):
    """The bodies at sample s: the footprint in W (wx, wy), every body's bounding box and
    height range ``box`` (nb, 6), the capsules' segments in W ``seg`` (nc, 4)."""
    radius, fp_v, fp_h = rob[7], rob[8], rob[10]
    x, y, c, sn = qp[s, 0], qp[s, 1], cq[s, 0], sq[s, 0]
    xlo, xhi, ylo, yhi = INF, -INF, INF, -INF
    for i in range(fp_v.shape[0]):
        wx[i] = c * fp_v[i, 0] - sn * fp_v[i, 1] + x
        wy[i] = sn * fp_v[i, 0] + c * fp_v[i, 1] + y
        xlo, xhi, ylo, yhi = min(xlo, wx[i]), max(xhi, wx[i]), min(ylo, wy[i]), max(yhi, wy[i])
    box[0, 0], box[0, 1], box[0, 2], box[0, 3] = xlo, xhi, ylo, yhi
    box[0, 4], box[0, 5] = fp_h[0], fp_h[1]
    for j in range(radius.shape[0]):
        r = radius[j]
        ax, ay = x + c * A[j, 0, s] - sn * A[j, 1, s], y + sn * A[j, 0, s] + c * A[j, 1, s]
        bx, by = x + c * Bq[j, 0, s] - sn * Bq[j, 1, s], y + sn * Bq[j, 0, s] + c * Bq[j, 1, s]
        seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3] = ax, ay, bx, by
        box[j + 1, 0], box[j + 1, 1] = min(ax, bx) - r, max(ax, bx) + r
        box[j + 1, 2], box[j + 1, 3] = min(ay, by) - r, max(ay, by) + r
        box[j + 1, 4] = min(A[j, 2, s], Bq[j, 2, s]) - r
        box[j + 1, 5] = max(A[j, 2, s], Bq[j, 2, s]) + r


@Inline
def _floor(rob, box, dl, s, raw):
    """Floor margin of the bodies grown by dl[:, s]; lowers raw[0]."""
    owner, W, H = rob[4], rob[13][0], rob[13][1]
    floor = INF
    for b in range(box.shape[0]):
        m = min(min(box[b, 0], W - box[b, 1]), min(box[b, 2], H - box[b, 3]))
        if b > 0 and owner[b - 1] > 0:  # a link's capsule: also above the ground
            m = min(m, box[b, 4])
        raw[0] = min(raw[0], m)
        floor = min(floor, m - dl[b, s])
    return floor


@Inline
def _platform_sd(H, o, V, E, v0, v1, fp_e, x, y, c, sn, wx, wy, nk, ox, oy):
    """The footprint against obstacle o: its signed distance where exact (a circle, or an
    overlap), else the separating-axis gap, and whether apart; ox, oy[:v1 - v0] the polygon's
    vertices in P (for :func:`_platform_dist`)."""
    k = fp_e.shape[0]
    if H[o, 0] != 0.0:
        dx, dy = H[o, 1] - x, H[o, 2] - y
        ox[0], oy[0] = c * dx + sn * dy, c * dy - sn * dx
        gap = _sat(ox, oy, 1, fp_e, 0, k)
        if gap > 0.0:
            gap = math.sqrt(_outside_d2(ox, oy, 1, fp_e, 0, k))
        return gap - H[o, 3], False
    for i in range(v0, v1):
        dx, dy = V[i, 0] - x, V[i, 1] - y
        ox[i - v0], oy[i - v0] = c * dx + sn * dy, c * dy - sn * dx
    g = max(_sat(wx, wy, nk, E, v0, v1), _sat(ox, oy, v1 - v0, fp_e, 0, k))
    return g, g > 0.0


@Inline
def _obstacles(qp, cq, sq, s, rob, obs, olo, ohi, cap, wx, wy, box, seg, dl, raw, ox, oy, px,
               py):
    """Obstacle margin (at most cap) of the bodies grown by dl[:, s] against obstacles
    olo .. ohi; lowers raw[0]. The reference's order and culling: bodies, then obstacles."""
    H, first, count, V, E = obs
    radius, nk, fp_e = rob[7], rob[8].shape[0], rob[9]
    x, y, c, sn = qp[s, 0], qp[s, 1], cq[s, 0], sq[s, 0]
    obst = cap
    for b in range(box.shape[0]):
        d = dl[b, s]
        xlo, xhi, ylo, yhi = box[b, 0] - d, box[b, 1] + d, box[b, 2] - d, box[b, 3] + d
        zlo, zhi = box[b, 4] - d, box[b, 5] + d
        if b > 0:
            px[0], py[0], px[1], py[1] = seg[b - 1, 0], seg[b - 1, 1], seg[b - 1, 2], seg[b - 1, 3]
        for o in range(olo, ohi):
            tall = H[o, 10] != 0.0
            dz = -INF if tall else max(H[o, 8] - zhi, zlo - H[o, 9])
            gap = max(max(H[o, 4] - xhi, xlo - H[o, 5]), max(H[o, 6] - yhi, ylo - H[o, 7]))
            if not (gap < obst) or not (tall or dz < obst):
                continue
            cur = obst
            v0 = first[o]
            v1 = v0 + count[o]
            if b == 0:
                sd, apart = _platform_sd(H, o, V, E, v0, v1, fp_e, x, y, c, sn, wx, wy, nk, ox,
                                         oy)
            elif H[o, 0] != 0.0:
                sd = _point_seg(H[o, 1], H[o, 2], px[0], py[0], px[1], py[1]) - H[o, 3]
                sd, apart = sd - radius[b - 1], False
            else:
                g = _capsule_gap(px, py, V, E, v0, v1)
                sd, apart = g - radius[b - 1], g > 0.0
            m = _pc(sd - d, dz)
            if apart:
                if not (m < cur):
                    sd = INF
                elif b == 0:
                    sd = math.sqrt(min(_outside_d2(wx, wy, nk, E, v0, v1),
                                       _outside_d2(ox, oy, v1 - v0, fp_e, 0, fp_e.shape[0])))
                    m = _pc(sd - d, dz)
                else:
                    sd = _capsule_dist(px, py, V, E, v0, v1) - radius[b - 1]
                    m = _pc(sd - d, dz)
            raw[0] = min(raw[0], _pc(sd, -INF if tall else dz + d))
            obst = min(obst, m)
    return obst


@Inline
def _self_first(rob, A, Bq, s, dr, cap, raw, px, py, first):
    """The self margin (at most cap) at sample s grown by dr[:, s] of the capsules against the
    platform, then of the capsule pair ``first`` (any: the closest of late); lowers raw[0].
    The platform first, from the cap: whether a check in contact outside the footprint comes
    out in raw depends on the margin it meets, the reference's."""
    slf = _platform_checks(rob, A, Bq, s, dr, cap, raw, px, py)
    if rob[12].shape[0] == 0:
        return slf
    i, j = rob[12][first, 0], rob[12][first, 1]
    dd = _seg3d(A, Bq, s, i, j) - (rob[7][i] + rob[7][j])
    raw[0] = min(raw[0], dd)
    return min(slf, dd - dr[i, s] - dr[j, s])


@Inline
def _window_spheres(A, Bq, s0, s1, dr, mid, nc):
    """Per capsule j: its midpoint at s0 mid[j, :3], the farthest its midpoint gets from
    there at s0 .. s1 mid[j, 3], its largest growth there mid[j, 4]."""
    for j in range(nc):
        for c in range(3):
            mid[j, c] = 0.5 * (A[j, c, s0] + Bq[j, c, s0])
        e2, grow = 0.0, dr[j, s0]
        for s in range(s0 + 1, s1):
            d2 = 0.0
            for c in range(3):
                d2 += (0.5 * (A[j, c, s] + Bq[j, c, s]) - mid[j, c]) ** 2
            e2, grow = max(e2, d2), max(grow, dr[j, s])
        mid[j, 3], mid[j, 4] = math.sqrt(e2), grow


@Inline
def _self_window(rob, A, Bq, s0, s1, dr, ms, raw, mid, cand, lead):
    """The other capsule pairs at the samples s0 .. s1 after :func:`_self_first` of pair
    ``lead[0]`` (their margins ms, raw in place); ``lead[0]`` becomes the closest at s1 - 1.

    Bounding spheres about the capsules' midpoints cull most pairs, first once for the window:
    a pair whose midpoints at s0, each widened by the farthest it gets from there in the
    window, are farther apart than their spheres reach with the largest margin so far and
    the largest growth of the window, is farther than its spheres reach at every sample; then
    at each sample. A culled pair could lower neither a margin nor raw below zero (raw's
    other values only bound the clearance). mid (nc, 8) and cand (pairs) are scratch."""
    radius, spairs, hh = rob[7], rob[12], rob[18]
    n, nc = spairs.shape[0], radius.shape[0]
    first = lead[0]
    top = ms[s0]
    for s in range(s0 + 1, s1):
        top = max(top, ms[s])
    _window_spheres(A, Bq, s0, s1, dr, mid, nc)
    nn = 0
    for t in range(n):
        i, j = spairs[t, 0], spairs[t, 1]
        reach = hh[t] + mid[i, 3] + mid[j, 3] + max(top + mid[i, 4] + mid[j, 4], 0.0)
        c2 = 0.0
        for c in range(3):
            c2 += (mid[i, c] - mid[j, c]) ** 2
        if t != first and c2 < reach * reach:
            cand[nn] = t
            nn += 1
    for s in range(s0, s1):
        if nn == 0:
            break
        for j in range(nc):
            for c in range(3):
                mid[j, 5 + c] = 0.5 * (A[j, c, s] + Bq[j, c, s])
        slf = ms[s]
        for u in range(nn):
            t = cand[u]
            i, j = spairs[t, 0], spairs[t, 1]
            # compared squared, as the window's
            reach = hh[t] + max(slf + dr[i, s] + dr[j, s], 0.0)
            c2 = 0.0
            for c in range(3):
                c2 += (mid[i, 5 + c] - mid[j, 5 + c]) ** 2
            if c2 >= reach * reach:
                continue
            dd = _seg3d(A, Bq, s, i, j) - (radius[i] + radius[j])
            raw[s] = min(raw[s], dd)
            dd = dd - dr[i, s] - dr[j, s]
            if dd < slf:
                slf = dd
                if s == s1 - 1:
                    lead[0] = t
        ms[s] = slf


@Inline
def _platform_checks(rob, A, Bq, s, dr, slf, raw, px, py):
    """The capsules checked against the platform prism at sample s: lowers raw[0], returns
    the margin lowered by them. A capsule whose grown height gap is at least the margin and
    whose own is not negative is skipped: its clearance is at least that gap, and raw's."""
    radius, fp_v, fp_e, fp_h, splat = rob[7], rob[8], rob[9], rob[10], rob[11]
    k = fp_v.shape[0]
    for idx in range(splat.shape[0]):
        j = splat[idx]
        r, d = radius[j], dr[j, s]
        zlo, zhi = min(A[j, 2, s], Bq[j, 2, s]) - r, max(A[j, 2, s], Bq[j, 2, s]) + r
        dz = max(fp_h[0] - (zhi + d), (zlo - d) - fp_h[1])
        if dz >= slf and dz + d >= 0.0:
            continue
        px[0], py[0], px[1], py[1] = A[j, 0, s], A[j, 1, s], Bq[j, 0, s], Bq[j, 1, s]
        cur = slf
        g = _capsule_gap(px, py, fp_v, fp_e, 0, k)
        sd = g - r
        m = _pc(sd - d, dz)
        if g > 0.0:
            if m < cur:
                sd = _capsule_dist(px, py, fp_v, fp_e, 0, k) - r
                m = _pc(sd - d, dz)
            else:
                sd = INF
        slf = min(slf, m)
        raw[0] = min(raw[0], _pc(sd, dz + d))
    return slf


# -- paths -------------------------------------------------------------------------------------
@Inline
def _finite(qp):
    for s in range(qp.shape[0]):
        for c in range(qp.shape[1]):
            if not math.isfinite(qp[s, c]):
                return False
    return True


@njit(cache=True)
def scratch(S, nq, rob, reach, obs):
    """The working arrays of :func:`one_path` for paths of up to S samples of 3 + na
    coordinates (its ``w``)."""
    na, nc = nq - 3, rob[7].shape[0]
    nb = nc + 1
    S1 = max(S - 1, 1)
    A, Bq = np.empty((nc, 3, S)), np.empty((nc, 3, S))
    O, Z = np.empty((na, 3, S)), np.empty((na, 3, S))
    Rs, ps = np.empty((na + 1, 3, 3, S)), np.empty((na + 1, 3, S))
    col_c, col_s = np.empty(S), np.empty(S)
    st, st_rel = np.zeros((nb, S1)), np.zeros((max(nc, 1), S1))
    dl, dr = np.zeros((nb, S)), np.zeros((max(nc, 1), S))
    r, dq = np.empty((reach[9].shape[0], S)), np.empty((nq, S1))
    turn, turn_rel = np.empty((na + 1, S1)), np.empty((max(na, 1), S1))
    after, c_dyn = np.empty(S1), np.empty(S1)
    nv = max(rob[8].shape[0], obs[2].max() if obs[2].size else 1, 2)
    ox, oy, wx, wy, px, py = (np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv),
                              np.empty(2), np.empty(2))
    box, seg = np.empty((nb, 6)), np.empty((max(nc, 1), 4))
    mid = np.empty((max(nc, 1), 8))
    cand = np.empty(max(rob[12].shape[0], 1), dtype=np.int64)
    mo, mf, ms, rw = np.empty(S), np.empty(S), np.empty(S), np.empty(1)
    lead = np.zeros(1, dtype=np.int64)
    return (A, Bq, O, Z, Rs, ps, st, st_rel, dl, dr, r, dq, turn, turn_rel, ox, oy, wx, wy, px,
            py, box, seg, mid, mo, mf, ms, rw, lead, after, c_dyn, col_c, col_s, cand)


@Uncounted
def one_path(qp, cq, sq, inflate, cap, olo, ohi, rob, reach, obs, w, kinds, raw, step):
    """Margins of one finite path qp (S, 3 + na) (cq, sq (S, 1 + na) the cosines and sines of
    qp[:, 2:]) against obstacles olo .. ohi, in place: ``kinds`` (3, >= S - 1 or S) the
    obstacle, floor and self margins per step (``inflate`` and S > 1) or per sample, ``raw``
    (>= S), ``step`` (>= S - 1) the largest motion bound of each step (when per step); ``w``
    its :func:`scratch` (of at least S samples). Returns the largest motion bound."""
    (A, Bq, O, Z, Rs, ps, st, st_rel, dl, dr, r, dq, turn, turn_rel, ox, oy, wx, wy, px, py,
     box, seg, mid, mo, mf, ms, rw, lead, after, c_dyn, col_c, col_s, cand) = w
    chains(qp, cq, sq, rob, A, Bq, O, Z, Rs, ps, col_c, col_s)
    if qp.shape[0] > 1:
        steps(qp, reach, A, Bq, O, Z, st, st_rel, r, dq, turn, turn_rel, after, c_dyn)
    return stepped_path(qp, cq, sq, inflate, cap, olo, ohi, rob, reach, obs, w, kinds, raw,
                        step)


@njit(cache=True)
def block(n, nq, rob, reach):
    """The chains and motion bounds of n samples of 3 + na coordinates as :func:`chain_block`
    takes them: (A, Bq, O, Z, Rs, ps, col_c, col_s) of :func:`.collision_chains.chains`, then
    (step, step_rel, r, dq, turn, turn_rel, after, c_dyn) of :func:`steps`."""
    na, nc = nq - 3, rob[7].shape[0]
    n1 = max(n - 1, 1)
    return (np.empty((nc, 3, n)), np.empty((nc, 3, n)), np.empty((na, 3, n)),
            np.empty((na, 3, n)), np.empty((na + 1, 3, 3, n)), np.empty((na + 1, 3, n)),
            np.empty(n), np.empty(n), np.zeros((nc + 1, n1)), np.zeros((max(nc, 1), n1)),
            np.empty((reach[9].shape[0], n)), np.empty((nq, n1)), np.empty((na + 1, n1)),
            np.empty((max(na, 1), n1)), np.empty(n1), np.empty(n1))


@Uncounted
def chain_block(qf, cf, sf, rob, reach, blk):
    """The chain and the motion bounds of the samples qf (n, 3 + na) (cf, sf the cosines and
    sines of qf[:, 2:]), paths one after the other, as one path: each sample's chain and each
    step's bounds are its own (the same bits as path by path), so a path's are the block's
    columns (:func:`take`); the steps between two paths are not used."""
    chains(qf, cf, sf, rob, blk[0], blk[1], blk[2], blk[3], blk[4], blk[5], blk[6], blk[7])
    if qf.shape[0] > 1:
        steps(qf, reach, blk[0], blk[1], blk[2], blk[3], blk[8], blk[9], blk[10], blk[11],
              blk[12], blk[13], blk[14], blk[15])


@Inline
def take(blk, s0, m, w):
    """The capsules' ends and the motion bounds of the path of a block's samples s0 .. s0 + m
    into its scratch ``w`` (what :func:`stepped_path` reads)."""
    A, Bq, st, st_rel = w[0], w[1], w[6], w[7]
    for k in range(A.shape[0]):
        for c in range(3):
            for s in range(m):
                A[k, c, s] = blk[0][k, c, s0 + s]
                Bq[k, c, s] = blk[1][k, c, s0 + s]
    for b in range(st.shape[0]):
        for s in range(m - 1):
            st[b, s] = blk[8][b, s0 + s]
    for b in range(st_rel.shape[0]):
        for s in range(m - 1):
            st_rel[b, s] = blk[9][b, s0 + s]


@Uncounted
def stepped_path(qp, cq, sq, inflate, cap, olo, ohi, rob, reach, obs, w, kinds, raw, step):
    """:func:`one_path` of a path whose capsules' ends and motion bounds are in ``w`` already
    (:func:`take`)."""
    (A, Bq, O, Z, Rs, ps, st, st_rel, dl, dr, r, dq, turn, turn_rel, ox, oy, wx, wy, px, py,
     box, seg, mid, mo, mf, ms, rw, lead, after, c_dyn, col_c, col_s, cand) = w
    S = qp.shape[0]
    nb = box.shape[0]
    top = 0.0
    if S > 1:
        top = st[0, 0]
        for b in range(nb):
            for k in range(S - 1):
                top = max(top, st[b, k])
        if inflate:
            _growth(st, S - 1, dl)
            if nb > 1:
                _growth(st_rel, S - 1, dr)
    npairs = rob[12].shape[0]
    if lead[0] >= npairs:
        lead[0] = 0
    for s0 in range(0, S, SELF_WINDOW):
        s1 = min(s0 + SELF_WINDOW, S)
        for s in range(s0, s1):
            rw[0] = INF
            _place(qp, cq, sq, s, A, Bq, rob, wx, wy, box, seg)
            mf[s] = _floor(rob, box, dl, s, rw)
            mo[s] = _obstacles(qp, cq, sq, s, rob, obs, olo, ohi, cap, wx, wy, box, seg, dl, rw,
                               ox, oy, px, py)
            ms[s] = _self_first(rob, A, Bq, s, dr, cap, rw, px, py, lead[0])
            raw[s] = rw[0]
        if npairs > 1:
            _self_window(rob, A, Bq, s0, s1, dr, ms, raw, mid, cand, lead)
    if covered_steps(inflate, S):
        for k in range(S - 1):
            kinds[0, k] = min(mo[k + 1], mo[k])
            kinds[1, k] = min(mf[k + 1], mf[k])
            kinds[2, k] = min(ms[k + 1], ms[k])
            worst = st[0, k]
            for b in range(1, nb):
                worst = max(worst, st[b, k])
            step[k] = worst
    else:
        for s in range(S):
            kinds[0, s], kinds[1, s], kinds[2, s] = mo[s], mf[s], ms[s]
    return top


@njit(cache=True, nogil=True)
def path_margins(q, cos_q, sin_q, inflate, cap, gid, glo, ghi, rob, reach, obs, kinds, raw,
                 step, max_step):
    """Margins of paths q (B, S, 3 + na) (cos_q, sin_q (B, S, 1 + na) of q[..., 2:]), each
    path p against obstacles glo[gid[p]] .. ghi[gid[p]]: ``kinds`` (3, B, S - 1 or S) the
    obstacle, floor and self margins per step (``inflate`` and S > 1) or per sample, ``raw``
    (B, S), ``step`` (B, S - 1) the largest motion bound of each step, ``max_step`` (B,), all
    written in place; a path with a non-finite number gets NaN."""
    B, S, nq = q.shape
    w = scratch(S, nq, rob, reach, obs)
    ko = np.empty((3, kinds.shape[2]))
    stp = np.empty(max(S - 1, 0))
    per = max(BLOCK // max(S, 1), 1) if S < BLOCK // 16 else 0  # short paths: in blocks
    if per:
        blk = block(per * S, nq, rob, reach)
        qf, cf, sf = (q.reshape(B * S, nq), cos_q.reshape(B * S, nq - 2),
                      sin_q.reshape(B * S, nq - 2))
    for p in range(B):
        qp = q[p]
        if per and p % per == 0:
            p1 = min(p + per, B)
            chain_block(qf[p * S : p1 * S], cf[p * S : p1 * S], sf[p * S : p1 * S], rob, reach,
                        blk)
        if not _finite(qp):
            kinds[:, p] = np.nan
            raw[p] = np.nan
            step[p] = np.nan
            max_step[p] = np.nan
            continue
        g = gid[p]
        if per:
            take(blk, (p % per) * S, S, w)
            max_step[p] = stepped_path(qp, cos_q[p], sin_q[p], inflate, cap, glo[g], ghi[g], rob,
                                       reach, obs, w, ko, raw[p], stp)
        else:
            max_step[p] = one_path(qp, cos_q[p], sin_q[p], inflate, cap, glo[g], ghi[g], rob,
                                   reach, obs, w, ko, raw[p], stp)
        for c in range(3):
            for k in range(ko.shape[1]):
                kinds[c, p, k] = ko[c, k]
        if covered_steps(inflate, S):
            for k in range(S - 1):
                step[p, k] = stp[k]


@Inline
def covered_steps(inflate, S):
    """Whether the motion between samples is covered: the margins are per step."""
    return inflate and S > 1
