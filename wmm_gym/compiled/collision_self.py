"""numba kernels of the compiled collision test's self checks at the samples of one path: the
capsules against the platform prism and against each other (:mod:`wmm_gym.geometry.
collision`'s ``_self_rows``), with the culling that leaves the margins and raw's signs as
the reference's (:func:`_platform_checks`, :func:`_self_window`).

numba keys the cache of a compiled function on its own file only: the path kernels of
:mod:`.collision_kernels` and :mod:`.collision_refine` compile this module's code into
theirs, so after a change here remove ``wmm_gym/compiled/__pycache__`` (or touch those two
files), or they keep the old code.
"""

from __future__ import annotations

import math

from numba import njit

from wmm_gym.compiled.collision_shapes import EPS, INF, _capsule_dist, _capsule_gap, _pc

Inline = njit(cache=True, inline="always")
#: slack of the bounding-sphere test of self pairs, so rounding never drops a pair in contact
SPHERE_SLACK = 1e-9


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
