"""The refinement of doubtful steps as one numba kernel: the reference's rounds, in its order.

:meth:`wmm_gym.geometry.collision.CollisionModel._refine` splits the steps in doubt (margin
below zero, no sample of the path surely colliding) into sub-steps, level by level, each level
checking its pieces by sub-step count (2, then 4, then 8) as paths of their own, within a
budget of extra configurations per group of paths spent in the pieces' order. Its numpy rounds
cost a few dozen array calls and one margins call per level and sub-step count; here
:func:`refine` runs the same rounds in one call: the same pieces in the same order, the same
sub-step counts and budget, each piece's margins by the kernel of every path
(:func:`.collision_kernels.stepped_path`, the pieces' chains and motion bounds computed many
at once: :func:`.collision_kernels.chain_block`), ``sure`` updated after each sub-step
count's pieces as there. So the refined margins are the reference's to the bits of the path
kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from wmm_gym.compiled.collision_kernels import (
    BLOCK,
    block,
    chain_block,
    scratch,
    stepped_path,
    take,
)

__all__ = ["refine", "report"]

INF = np.inf


@njit(cache=True, inline="always")
def _min(a, b):
    """np.minimum of two floats (NaN if either is)."""
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@njit(cache=True, inline="always")
def _max(a, b):
    """np.maximum of two floats (NaN if either is)."""
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@njit(cache=True, inline="always")
def _total(K, b, k):
    return _min(_min(K[0, b, k], K[1, b, k]), K[2, b, k])


@njit(cache=True, inline="always")
def _count(bound, m0, m1, m2, tol, split):
    """Sub-steps of a piece: as many as its deficit suggests, a power of two in 2 .. split
    rounded up (the reference's n_split)."""
    slack = _min(_min(m0, m1), m2) + bound / 2
    want = 0.625 * bound / max(slack, 1e-12) if slack > 0 else INF
    x = min(max(_min(math.ceil(want), math.ceil(bound / tol)), 2.0), float(split))
    return int(2.0 ** math.ceil(math.log2(x)))


@njit(cache=True)
def _doubtful(K, raw):
    """(sure (B,), the steps in doubt as (path, step) indices): sure, some sample of the path
    surely collides; in doubt, a step margin below zero on a path not sure, in row order."""
    B, S = raw.shape
    sure = np.zeros(B, dtype=np.bool_)
    for b in range(B):
        for s in range(S):
            if raw[b, s] < 0.0:
                sure[b] = True
    n = 0
    for b in range(B):
        for k in range(S - 1):
            n += not sure[b] and _total(K, b, k) < 0.0
    bi, ki = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    n = 0
    for b in range(B):
        for k in range(S - 1):
            if not sure[b] and _total(K, b, k) < 0.0:
                bi[n], ki[n] = b, k
                n += 1
    return sure, bi, ki


@njit(cache=True)
def _spend(owner, bound, M, gid_piece, left, tol, split, best):
    """Each piece's sub-step count and whether the budget ``left`` (per group, spent in the
    pieces' order, in place) covers it; a piece it does not cover is final (into ``best``)."""
    m = owner.size
    ns = np.empty(m, dtype=np.int64)
    go = np.empty(m, dtype=np.bool_)
    run = np.zeros(left.size, dtype=np.int64)
    spent = np.zeros(left.size, dtype=np.int64)
    for i in range(m):
        ns[i] = _count(bound[i], M[i, 0], M[i, 1], M[i, 2], tol, split)
        g = gid_piece[i]
        run[g] += ns[i] + 1
        go[i] = run[g] <= left[g]
        if go[i]:
            spent[g] = run[g]
        else:
            for c in range(3):
                best[owner[i], c] = _min(best[owner[i], c], M[i, c])
    for g in range(left.size):
        left[g] -= spent[g]
    return ns, go


@njit(cache=True, inline="always")  # in refine's own compilation, with the scratch it makes
def _check(sel, owner, t0, t1, bi, ki, q, lin, cap, gid, glo, ghi, rob, reach, obs, w, sub_t,
           sub_K, sub_step, sure):  # fmt: skip
    """The sub-steps (len(lin) - 1 each) of the pieces ``sel`` (indices into the level's
    pieces) as paths: their spans ``sub_t``, margins ``sub_K`` and bounds ``sub_step`` in
    place, then ``sure`` of the paths where one of their samples surely collides. The
    pieces' chains and motion bounds are computed in blocks of many pieces."""
    nq = q.shape[2]
    count = lin.size - 1
    m = count + 1
    per = max(BLOCK // m, 1)  # pieces per block
    qs, cs, ss = np.empty((per * m, nq)), np.empty((per * m, nq - 2)), np.empty((per * m,
                                                                                nq - 2))
    blk = block(per * m, nq, rob, reach)
    ko, rwo, stpo = np.empty((3, count)), np.empty(count + 1), np.empty(count)
    neg = np.zeros(sel.size, dtype=np.bool_)
    for r0 in range(0, sel.size, per):
        r1 = min(r0 + per, sel.size)
        for r in range(r0, r1):
            i = sel[r]
            b, k = bi[owner[i]], ki[owner[i]]
            for j in range(m):
                t = t0[i] + (t1[i] - t0[i]) * lin[j]
                sub_t[r, j] = t
                row = (r - r0) * m + j
                for c in range(nq):
                    qs[row, c] = q[b, k, c] + (q[b, k + 1, c] - q[b, k, c]) * t
                for c in range(nq - 2):
                    cs[row, c], ss[row, c] = math.cos(qs[row, 2 + c]), math.sin(qs[row, 2 + c])
        n = (r1 - r0) * m
        chain_block(qs[:n], cs[:n], ss[:n], rob, reach, blk)
        for r in range(r0, r1):
            b = bi[owner[sel[r]]]
            a = (r - r0) * m
            _piece(qs[a : a + m], cs[a : a + m], ss[a : a + m], cap, glo[gid[b]], ghi[gid[b]],
                   rob, reach, obs, w, blk, a, ko, rwo, stpo)
            for j in range(m):
                neg[r] = neg[r] or rwo[j] < 0.0
            for j in range(count):
                sub_step[r, j] = stpo[j]
                for c in range(3):
                    sub_K[r, c, j] = ko[c, j]
    for r in range(sel.size):
        if neg[r]:
            sure[bi[owner[sel[r]]]] = True


@njit(cache=True)
def _split(sel, count, owner, bi, sub_t, sub_K, sub_step, sure, tol, last, best, nxt, nn):
    """The checked sub-steps of the pieces ``sel``: those still in doubt appended to the next
    level's pieces ``nxt`` (owner, t0, t1, bound, 3 margins; ``nn`` of them so far, returned
    updated), the others final (into ``best``)."""
    for r in range(sel.size):
        o = owner[sel[r]]
        b = bi[o]
        for j in range(count):
            tot = _min(_min(sub_K[r, 0, j], sub_K[r, 1, j]), sub_K[r, 2, j])
            if tot < 0.0 and sub_step[r, j] > tol and not sure[b] and not last:
                nxt[nn, 0], nxt[nn, 1], nxt[nn, 2] = o, sub_t[r, j], sub_t[r, j + 1]
                nxt[nn, 3] = sub_step[r, j]
                for c in range(3):
                    nxt[nn, 4 + c] = sub_K[r, c, j]
                nn += 1
            else:
                for c in range(3):
                    best[o, c] = _min(best[o, c], sub_K[r, c, j])
    return nn


@njit(cache=True, nogil=True)
def refine(q, K, raw, step, cap, tol, gid, glo, ghi, budget, lins, levels, split, rob, reach,
           obs):  # fmt: skip
    """Raise the step margins K (3, B, S - 1) (obstacle, floor, self) of paths q (B, S, 3 + na)
    in place, as ``CollisionModel._refine`` does: ``raw`` (B, S) and ``step`` (B, S - 1) the
    paths' raw clearances and motion bounds, path p's pieces checked against obstacles
    glo[gid[p]] .. ghi[gid[p]] within ``budget[gid[p]]`` extra configurations (its group's,
    spent in order); ``lins[e]`` ``np.linspace(0, 1, 2**e + 1)`` (padded); at most ``levels``
    levels of at most ``split`` sub-steps per piece."""
    sure, bi, ki = _doubtful(K, raw)
    n = bi.size
    if n == 0:
        return
    # the pieces of the level: their step (owner), span [t0, t1] of it, bound and margins
    owner = np.arange(n)
    t0, t1 = np.zeros(n), np.ones(n)
    bound, M = np.empty(n), np.empty((n, 3))
    for i in range(n):
        bound[i] = step[bi[i], ki[i]]
        for c in range(3):
            M[i, c] = K[c, bi[i], ki[i]]
    best = np.full((n, 3), INF)  # per step, over its pieces that are final
    left = budget.copy()
    top = lins.shape[0] - 1  # the largest exponent of a sub-step count
    w = scratch(split + 1, q.shape[2], rob, reach, obs)
    for level in range(levels):
        m = owner.size
        ns, go = _spend(owner, bound, M, gid[bi[owner]], left, tol, split, best)
        nxt, nn = np.empty((m << top, 7)), 0
        for e in range(1, top + 1):
            sel = np.flatnonzero(go & (ns == 1 << e))
            sub_t = np.empty((sel.size, (1 << e) + 1))
            sub_K, sub_step = np.empty((sel.size, 3, 1 << e)), np.empty((sel.size, 1 << e))
            _check(sel, owner, t0, t1, bi, ki, q, lins[e, : (1 << e) + 1], cap, gid, glo, ghi,
                   rob, reach, obs, w, sub_t, sub_K, sub_step, sure)  # fmt: skip
            nn = _split(sel, 1 << e, owner, bi, sub_t, sub_K, sub_step, sure, tol,
                        level + 1 == levels, best, nxt, nn)  # fmt: skip
        if nn == 0:
            break
        owner = nxt[:nn, 0].astype(np.int64)
        t0, t1, bound = nxt[:nn, 1].copy(), nxt[:nn, 2].copy(), nxt[:nn, 3].copy()
        M = nxt[:nn, 4:].copy()
    for i in range(n):
        for c in range(3):
            K[c, bi[i], ki[i]] = _max(K[c, bi[i], ki[i]], best[i, c])


@njit(cache=True, inline="always")
def _piece(qp, cq, sq, cap, olo, ohi, rob, reach, obs, w, blk, a, ko, rwo, stpo):
    """The grown margins of one piece's sub-steps (a path of its own, its chain and motion
    bounds the block's from sample a); NaN if not finite."""
    for s in range(qp.shape[0]):
        for c in range(qp.shape[1]):
            if not math.isfinite(qp[s, c]):
                ko[:] = np.nan
                rwo[:] = np.nan
                stpo[:] = np.nan
                return
    take(blk, a, qp.shape[0], w)
    grown = qp.shape[0] > 1  # True, as a run-time bool: a literal would compile the kernel again
    stepped_path(qp, cq, sq, grown, cap, olo, ohi, rob, reach, obs, w, ko, rwo, stpo)


@njit(cache=True, nogil=True)
def report(K, per_step, obstacle, floor, slf, margin, collides, sample):
    """``geometry.collision._report`` of the margins K (3, B, S') (per step when
    ``per_step``, else per sample) into the (B,) arrays and ``sample`` (B, S), in place: the
    same minima (NaN if any is)."""
    B, n = K.shape[1], K.shape[2]
    for b in range(B):
        o, f, s = K[0, b, 0], K[1, b, 0], K[2, b, 0]
        for k in range(1, n):
            o, f, s = _min(o, K[0, b, k]), _min(f, K[1, b, k]), _min(s, K[2, b, k])
        obstacle[b], floor[b], slf[b] = o, f, s
        m = _min(_min(o, f), s)
        margin[b] = m
        collides[b] = not (m >= 0.0)
        if per_step:
            sample[b, 0] = _total(K, b, 0)
            sample[b, n] = _total(K, b, n - 1)
            for k in range(1, n):
                sample[b, k] = _min(_total(K, b, k), _total(K, b, k - 1))
        else:
            for k in range(n):
                sample[b, k] = _total(K, b, k)
