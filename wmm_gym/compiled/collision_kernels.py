"""numba kernels of the compiled collision test, one path (B row) at a time, fused.

Each function mirrors a piece of the numpy reference (:mod:`wmm_gym.geometry`), on scalars
and by index into the tables (slices of arrays in the inner loops cost more than the sums):
the arm chain (:func:`wmm_gym.geometry.chain.arm_chain`, in :mod:`.collision_chains`), the
motion bounds (:func:`wmm_gym.geometry.motion.steps` and
:func:`~wmm_gym.geometry.motion.growth`; both of short paths and of the refinement's pieces
computed many at once, in blocks: :func:`chain_block`), the bodies' clearances to the floor,
the obstacles and each other (:mod:`wmm_gym.geometry.collision`'s ``_floor_rows``,
``_obstacle_rows``, ``_self_rows`` and :func:`wmm_gym.geometry.bodies.pair_clearance`; the
plane geometry in :mod:`.collision_shapes`, the self checks in :mod:`.collision_self`). A row
meets the (body, obstacle) pairs in the reference's order with the same culling, so the
margins are the same to rounding and the ``raw`` bounds have the same signs: the boxes of a
window of samples (:func:`_far_pairs`) only spare the pairs the reference's box test culls at
each of its samples.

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
from wmm_gym.compiled.collision_self import SPHERE_SLACK, _self_first, _self_window
from wmm_gym.compiled.collision_shapes import (
    INF,
    _capsule_dist,
    _capsule_gap,
    _outside_d2,
    _pc,
    _point_seg,
    _sat,
)

__all__ = ["SPHERE_SLACK", "chain_block", "path_margins", "stepped_path"]

#: samples of a block (:func:`chain_block`): this many at once, their rows still in cache
BLOCK = 256
#: samples whose pairs bounding boxes and spheres cull at once (:func:`_far_pairs`,
#: :func:`.collision_self._self_window`)
WINDOW = 8


Inline = njit(cache=True, inline="always")
#: the per-path and per-sample stages: compiled without reference counting (they allocate
#: nothing), whose increments and decrements of every array they touch, at each call and in
#: loops, cost more than their arithmetic
Uncounted = njit(cache=True, _nrt=False)


# -- the motion bounds -------------------------------------------------------------------------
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
               py, far, near):
    """Obstacle margin (at most cap) of the bodies grown by dl[:, s] against obstacles
    olo .. ohi; lowers raw[0]. The reference's order and culling: bodies, then obstacles; the
    pairs its box test culls at every sample of the window (``far``, bodies with none
    ``near``: :func:`_far_pairs`) skipped."""
    H, first, count, V, E = obs
    radius, nk, fp_e = rob[7], rob[8].shape[0], rob[9]
    x, y, c, sn = qp[s, 0], qp[s, 1], cq[s, 0], sq[s, 0]
    obst = cap
    for b in range(box.shape[0]):
        if not near[b]:
            continue
        d = dl[b, s]
        xlo, xhi, ylo, yhi = box[b, 0] - d, box[b, 1] + d, box[b, 2] - d, box[b, 3] + d
        zlo, zhi = box[b, 4] - d, box[b, 5] + d
        if b > 0:
            px[0], py[0], px[1], py[1] = seg[b - 1, 0], seg[b - 1, 1], seg[b - 1, 2], seg[b - 1, 3]
        for o in range(olo, ohi):
            if far[b, o - olo]:
                continue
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


# -- paths -------------------------------------------------------------------------------------
@Inline
def _far_pairs(obs, olo, ohi, cap, box, dl, s0, s1, ub, far, near):
    """far[b, o - olo]: the reference's box test culls body b and obstacle o (olo .. ohi) at
    every sample s0 .. s1, whose boxes are ``box[s - s0]``: the box gap (or the heights' gap)
    of the union ``ub`` of the grown boxes is at least cap, so each sample's is, and the
    running minimum never exceeds cap; ``near[b]``: some obstacle is not far."""
    H = obs[0]
    for b in range(ub.shape[0]):
        for k in range(3):  # the grown bounds as _obstacles grows them, then their union
            lo, hi = INF, -INF
            for s in range(s0, s1):
                d = dl[b, s]
                lo = min(lo, box[s - s0, b, 2 * k] - d)
                hi = max(hi, box[s - s0, b, 2 * k + 1] + d)
            ub[b, 2 * k], ub[b, 2 * k + 1] = lo, hi
        near[b] = False
        for o in range(olo, ohi):
            gap = max(max(H[o, 4] - ub[b, 1], ub[b, 0] - H[o, 5]),
                      max(H[o, 6] - ub[b, 3], ub[b, 2] - H[o, 7]))
            dz = max(H[o, 8] - ub[b, 5], ub[b, 4] - H[o, 9])
            far[b, o - olo] = gap >= cap or (H[o, 10] == 0.0 and dz >= cap)
            near[b] = near[b] or not far[b, o - olo]


@Inline
def _finite(qp):
    for s in range(qp.shape[0]):
        for c in range(qp.shape[1]):
            if not math.isfinite(qp[s, c]):
                return False
    return True


@njit(cache=True)
def scratch(S, nq, rob, reach, obs):
    """The working arrays of :func:`stepped_path` for paths of up to S samples of 3 + na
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
    ox, oy, wx, wy, px, py = (np.empty(nv), np.empty(nv), np.empty((WINDOW, nv)),
                              np.empty((WINDOW, nv)), np.empty(2), np.empty(2))
    box, seg = np.empty((WINDOW, nb, 6)), np.empty((WINDOW, max(nc, 1), 4))
    ub, far = np.empty((nb, 6)), np.empty((nb, max(obs[0].shape[0], 1)), dtype=np.bool_)
    near = np.empty(nb, dtype=np.bool_)
    mid = np.empty((max(nc, 1), 8))
    cand = np.empty(max(rob[12].shape[0], 1), dtype=np.int64)
    mo, mf, ms, rw = np.empty(S), np.empty(S), np.empty(S), np.empty(1)
    lead = np.zeros(1, dtype=np.int64)
    return (A, Bq, O, Z, Rs, ps, st, st_rel, dl, dr, r, dq, turn, turn_rel, ox, oy, wx, wy, px,
            py, box, seg, mid, mo, mf, ms, rw, lead, after, c_dyn, col_c, col_s, cand, ub, far,
            near)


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
    """Margins of one finite path qp (S, 3 + na) (cq, sq (S, 1 + na) the cosines and sines of
    qp[:, 2:]) whose capsules' ends and motion bounds are in its :func:`scratch` ``w`` (of at
    least S samples) already (:func:`chain_block`, :func:`take`), against obstacles
    olo .. ohi, in place: ``kinds`` (3, >= S - 1 or S) the obstacle, floor and self margins
    per step (``inflate`` and S > 1) or per sample, ``raw`` (>= S), ``step`` (>= S - 1) the
    largest motion bound of each step (when per step). Returns the largest motion bound."""
    (A, Bq, O, Z, Rs, ps, st, st_rel, dl, dr, r, dq, turn, turn_rel, ox, oy, wx, wy, px, py,
     box, seg, mid, mo, mf, ms, rw, lead, after, c_dyn, col_c, col_s, cand, ub, far, near) = w
    S = qp.shape[0]
    nb = box.shape[1]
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
    for s0 in range(0, S, WINDOW):
        s1 = min(s0 + WINDOW, S)
        for s in range(s0, s1):
            i = s - s0
            _place(qp, cq, sq, s, A, Bq, rob, wx[i], wy[i], box[i], seg[i])
        _far_pairs(obs, olo, ohi, cap, box, dl, s0, s1, ub, far, near)
        for s in range(s0, s1):
            i = s - s0
            rw[0] = INF
            mf[s] = _floor(rob, box[i], dl, s, rw)
            mo[s] = _obstacles(qp, cq, sq, s, rob, obs, olo, ohi, cap, wx[i], wy[i], box[i],
                               seg[i], dl, rw, ox, oy, px, py, far, near)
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
def path_margins(q, inflate, cap, gid, glo, ghi, rob, reach, obs, kinds, raw, step, max_step):
    """Margins of paths q (B, S, 3 + na), each path p against obstacles glo[gid[p]] ..
    ghi[gid[p]]: ``kinds`` (3, B, S - 1 or S) the obstacle, floor and self margins per step
    (``inflate`` and S > 1) or per sample, ``raw`` (B, S), ``step`` (B, S - 1) the largest
    motion bound of each step, ``max_step`` (B,), all written in place; a path with a
    non-finite number gets NaN. The cosines and sines of q[..., 2:] from the C library, a
    block of paths at a time (numpy's, of the same inputs, on common builds)."""
    B, S, nq = q.shape
    w = scratch(S, nq, rob, reach, obs)
    ko = np.empty((3, kinds.shape[2]))
    stp = np.empty(max(S - 1, 0))
    per = max(BLOCK // max(S, 1), 1) if S < BLOCK // 16 else 0  # short paths: in blocks
    if per:
        blk = block(per * S, nq, rob, reach)
    else:  # a long path is its own block, in its scratch
        blk = (w[0], w[1], w[2], w[3], w[4], w[5], w[30], w[31], w[6], w[7], w[10], w[11],
               w[12], w[13], w[28], w[29])
    qf = q.reshape(B * S, nq)
    cf, sf = np.empty((max(per, 1) * S, nq - 2)), np.empty((max(per, 1) * S, nq - 2))
    p0 = 0  # the block's first path
    for p in range(B):
        qp = q[p]
        if not per or p % per == 0:
            p0, p1 = p, min(p + max(per, 1), B)
            n = (p1 - p0) * S
            for i in range(n):
                for c in range(nq - 2):
                    a = qf[p0 * S + i, 2 + c]
                    cf[i, c], sf[i, c] = math.cos(a), math.sin(a)
            chain_block(qf[p0 * S : p1 * S], cf[:n], sf[:n], rob, reach, blk)
        if not _finite(qp):
            kinds[:, p] = np.nan
            raw[p] = np.nan
            step[p] = np.nan
            max_step[p] = np.nan
            continue
        g = gid[p]
        a0 = (p - p0) * S
        if per:
            take(blk, a0, S, w)
        max_step[p] = stepped_path(qp, cf[a0 : a0 + S], sf[a0 : a0 + S], inflate, cap, glo[g],
                                   ghi[g], rob, reach, obs, w, ko, raw[p], stp)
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
