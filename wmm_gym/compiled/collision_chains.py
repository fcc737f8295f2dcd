"""numba kernels of the arm chain of the compiled collision test: the capsules' ends and the
links' frames at every sample of a path (:func:`wmm_gym.geometry.chain.arm_chain`), the
samples last.

Each operation of the chain's recursion (over the links) is a loop over the samples on
contiguous rows, the same operations on every sample in the reference's order, so the same
bits as one sample at a time, side by side (LLVM vectorises them). Short paths and the
refinement's pieces are chained many at once, as one path of all their samples
(:func:`wmm_gym.compiled.collision_kernels.chain_block`).

numba keys the cache of a compiled function on its own file only: the path kernels of
:mod:`.collision_kernels` and :mod:`.collision_refine` compile this module's code into
theirs, so after a change here remove ``wmm_gym/compiled/__pycache__`` (or touch those two
files), or they keep the old code.
"""

from __future__ import annotations

from numba import njit

Inline = njit(cache=True, inline="always")
#: compiled without reference counting (it allocates nothing): see collision_kernels
Uncounted = njit(cache=True, _nrt=False)
@Inline
def _origin_turn(Rs, j, rob, s0, s1):
    """Rs[j + 1] = Rs[j] origin_R[j] at samples s0 .. s1."""
    oR, perm, sign = rob[2], rob[14], rob[15]
    if perm[j, 0] >= 0:  # a signed permutation (the MDH twists, URDF quarter turns)
        for i in range(3):
            for k in range(3):
                sg, pk = sign[j, k], perm[j, k]
                for s in range(s0, s1):
                    Rs[j + 1, i, k, s] = sg * Rs[j, i, pk, s]
        return
    for i in range(3):
        for k in range(3):
            o0, o1, o2 = oR[j, 0, k], oR[j, 1, k], oR[j, 2, k]
            for s in range(s0, s1):
                Rs[j + 1, i, k, s] = Rs[j, i, 0, s] * o0 + Rs[j, i, 1, s] * o1 + Rs[j, i, 2, s] * o2


@Inline
def _joint_turn(Rs, j, rob, c, sn, s0, s1):
    """Rs[j + 1] = Rs[j + 1] Rot(axis_j, q) of cosines c[s] and sines sn[s], s in s0 .. s1."""
    axis, ai = rob[3], rob[16][j]
    if ai >= 0:  # about a coordinate axis: two columns turn
        sg = rob[17][j]
        ka, kb = (ai + 1) % 3, (ai + 2) % 3
        for i in range(3):
            for s in range(s0, s1):
                ra, rb, cs, ss = Rs[j + 1, i, ka, s], Rs[j + 1, i, kb, s], c[s], sg * sn[s]
                Rs[j + 1, i, ka, s] = ra * cs + rb * ss
                Rs[j + 1, i, kb, s] = (-ss) * ra + cs * rb
        return
    a0, a1, a2 = axis[j, 0], axis[j, 1], axis[j, 2]  # a a^T + (I - a a^T) cos + [a]x sin
    for s in range(s0, s1):
        cs, ss = c[s], sn[s]
        k00, k11, k22 = a0 * a0 + (1.0 - a0 * a0) * cs, a1 * a1 + (1.0 - a1 * a1) * cs, \
            a2 * a2 + (1.0 - a2 * a2) * cs
        k01, k02, k12 = a0 * a1 - a0 * a1 * cs, a0 * a2 - a0 * a2 * cs, a1 * a2 - a1 * a2 * cs
        k10, k20, k21 = k01 + a2 * ss, k02 - a1 * ss, k12 + a0 * ss
        k01, k02, k12 = k01 - a2 * ss, k02 + a1 * ss, k12 - a0 * ss
        for i in range(3):
            r0, r1, r2 = Rs[j + 1, i, 0, s], Rs[j + 1, i, 1, s], Rs[j + 1, i, 2, s]
            Rs[j + 1, i, 0, s] = r0 * k00 + r1 * k10 + r2 * k20
            Rs[j + 1, i, 1, s] = r0 * k01 + r1 * k11 + r2 * k21
            Rs[j + 1, i, 2, s] = r0 * k02 + r1 * k12 + r2 * k22


@Inline
def _ends(Rs, ps, o, V, out, k, s0, s1):
    """out[k, :, s] = ps[o, :, s] + Rs[o, :, :, s] V[k], s in s0 .. s1."""
    v0, v1, v2 = V[k, 0], V[k, 1], V[k, 2]
    for i in range(3):
        for s in range(s0, s1):
            out[k, i, s] = ps[o, i, s] + (Rs[o, i, 0, s] * v0 + Rs[o, i, 1, s] * v1
                                          + Rs[o, i, 2, s] * v2)


@Uncounted
def chains(qp, cq, sq, rob, A, Bq, O, Z, Rs, ps, col_c, col_s):
    """For every sample s of a path qp (S, 3 + na) (cq, sq the cosines and sines of qp[:, 2:]):
    the capsules' ends A[:, :, s], Bq[:, :, s] (nc, 3) and per link its frame's origin
    O[:, :, s] and axis Z[:, :, s] (na, 3), in P; scratch Rs (na + 1, 3, 3, >= S), ps (na + 1,
    3, >= S) the link frames (0: P), col_c, col_s (>= S) a joint's cosines and sines (or
    slides). The samples last, each operation a loop over them (the same operations on every
    sample, in the reference's order per sample): the chain's recursion runs over the links,
    the samples side by side."""
    S = qp.shape[0]
    owner, start, end = rob[4], rob[5], rob[6]
    for i in range(3):
        for s in range(S):
            ps[0, i, s] = 0.0
        for k in range(3):
            for s in range(S):
                Rs[0, i, k, s] = 1.0 if i == k else 0.0
    for j in range(rob[0].shape[0]):
        _link(qp, cq, sq, rob, j, O, Z, Rs, ps, col_c, col_s, S)
    for k in range(owner.shape[0]):
        _ends(Rs, ps, owner[k], start, A, k, 0, S)
        _ends(Rs, ps, owner[k], end, Bq, k, 0, S)


@Inline
def _link(qp, cq, sq, rob, j, O, Z, Rs, ps, col_c, col_s, S):
    """Link j's frame Rs[j + 1], ps[j + 1] from its parent's, and its origin O[j] and axis
    Z[j], at the samples :S."""
    kind, op, axis, ax_i, ax_s = rob[0], rob[1], rob[3], rob[16], rob[17]
    o0, o1, o2 = op[j, 0], op[j, 1], op[j, 2]
    for i in range(3):
        for s in range(S):
            ps[j + 1, i, s] = ps[j, i, s] + (Rs[j, i, 0, s] * o0 + Rs[j, i, 1, s] * o1
                                             + Rs[j, i, 2, s] * o2)
    _origin_turn(Rs, j, rob, 0, S)
    ai = ax_i[j]
    for i in range(3):
        if ai >= 0:
            sg = ax_s[j]
            for s in range(S):
                Z[j, i, s] = sg * Rs[j + 1, i, ai, s]
        else:
            x0, x1, x2 = axis[j, 0], axis[j, 1], axis[j, 2]
            for s in range(S):
                Z[j, i, s] = (Rs[j + 1, i, 0, s] * x0 + Rs[j + 1, i, 1, s] * x1
                              + Rs[j + 1, i, 2, s] * x2)
    if kind[j] == 1:
        for s in range(S):
            col_c[s] = qp[s, 3 + j]
        for i in range(3):
            for s in range(S):
                ps[j + 1, i, s] = ps[j + 1, i, s] + Z[j, i, s] * col_c[s]
    else:
        for s in range(S):
            col_c[s], col_s[s] = cq[s, 1 + j], sq[s, 1 + j]
        _joint_turn(Rs, j, rob, col_c, col_s, 0, S)
    for i in range(3):
        for s in range(S):
            O[j, i, s] = ps[j + 1, i, s]
