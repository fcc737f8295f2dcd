"""Bounds on how far body points move between two samples (q moving linearly between them).

Between two consecutive samples ``q_k``, ``q_k+1`` every point of body b moves at most
``L_b = |dxy| + sum_i |dW_i| c_i,b``: ``dW_i`` the increments of the angles of groups of parallel
axes accumulated along the chain (for the planar arms the world headings theta, theta + qa_1,
...), ``c_i,b`` static lengths (:func:`reach_coefficients`), refined per step for a spatial arm
(:func:`steps`). Each point is within ``L_b / 2`` of where it is at the nearer sample, so the
motion is collision-free if both samples are with the body grown by
``max(L_b,k-1, L_b,k) / 2`` at sample k (:func:`growth`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wmm_gym.geometry.chain import ArmChain, axis_distance

if TYPE_CHECKING:
    from wmm_gym.model.robot import RobotModel


@dataclass(frozen=True)
class Reach:
    """Static coefficients of the motion bound (module docstring), see :func:`reach_coefficients`.

    ``groups`` (1 + na, 1 + na): row i sums the signed angle increments (dtheta, dqa_1, ...)
    of the axes before i in i's group of parallel axes, i included; ``coef`` (1 + na, 1 + na):
    ``coef[i, b]`` multiplies that sum's magnitude in the bound of body b (0 platform, j link j).
    """

    groups: np.ndarray
    coef: np.ndarray
    dynamic: tuple[tuple[int, int], ...]  # (axis i, link b): coef[i, b] refined per step


def reach_coefficients(robot: RobotModel) -> Reach:
    """Motion-bound coefficients for a robot.

    Axis 0 is the platform's vertical axis through P's origin, axis j joint j's axis. Runs of
    consecutive parallel axes form groups. Moving q linearly at unit rate, a point p of body b
    has velocity ``v_P + sum_i w_i z_i x (p - o_i)`` over the axes i <= b; within a group of
    parallel axes i_1 < ... < i_k (Abel summation, W_m = w_i1 + ... + w_im with signs for
    anti-parallel axes) that part is ``z x (sum_{m<k} W_m (o_{i_m+1} - o_{i_m}) + W_k (p -
    o_{i_k}))``. So ``|p'| <= |v_P| + sum_m |W_m| c_m``, with c_m the distance between the
    consecutive parallel axes (the part of the joint origin's offset across them) or, for the
    group's last axis moving b, a bound on the distance of b's points to that axis: the chain
    of joint-origin offsets from its origin, each offset's part across the axis (exact while
    the previous axis is parallel to it, the offset's length otherwise, plus the travel of a
    prismatic joint), plus the capsule's farthest endpoint (its part across the axis when link
    b's axis is parallel to it). A prismatic joint is a group of its own that turns nothing:
    it moves every point after it by its own increment (c = 1).

    Where joints that are not parallel to that last axis follow it (a spatial arm) the
    distance changes with the configuration and the static bound can be loose: those pairs are
    listed in ``dynamic`` and refined per step by :func:`steps`.
    """
    na = robot.na
    links = (None,) + robot.links  # 1-based; axis j is joint j's, axis 0 the platform's
    e_z = np.array([0.0, 0.0, 1.0])
    axis = [e_z] + [np.asarray(lk.axis, dtype=float) for lk in robot.links]  # in link j's frame
    slides = [False] + [not lk.is_revolute for lk in robot.links]
    # joint j's axis and origin in link j - 1's frame, where axis j - 1 is axis[j - 1]
    z_in_prev = [e_z] + [lk.origin_R @ lk.axis for lk in robot.links]
    par = [True] + [
        not slides[j] and not slides[j - 1] and _across(z_in_prev[j], axis[j - 1]) < 1e-12
        for j in range(1, na + 1)
    ]
    sign = [1.0]
    for j in range(1, na + 1):  # direction of z_j along z_{j-1} when parallel
        sign.append(sign[-1] * (np.sign(z_in_prev[j] @ axis[j - 1]) if par[j] else 1.0))
    group = [0]
    for j in range(1, na + 1):
        group.append(group[-1] if par[j] else group[-1] + 1)

    def parallel(i: int, j: int) -> bool:  # z_j parallel to z_i (i <= j)
        return all(par[m] for m in range(i + 1, j + 1))

    def offset(m: int, i: int) -> float:
        """Bound on the part across axis i of the step from joint m - 1's origin to joint m's
        (exact while axis m - 1 is parallel to axis i; a slide adds its travel)."""
        p = np.asarray(links[m].origin_p, dtype=float)
        if slides[m]:
            return float(np.linalg.norm(p)) + max(abs(links[m].q_min), abs(links[m].q_max))
        return _across(p, axis[m - 1]) if parallel(i, m - 1) else float(np.linalg.norm(p))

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
            if slides[i]:  # a slide moves every point of b by its own travel
                coef[i, b] = 1.0
                continue
            if i < b and group[i + 1] == group[i]:
                coef[i, b] = _across(links[i + 1].origin_p, axis[i])  # to the next parallel axis
                continue
            chain = sum(offset(m, i) for m in range(i + 1, b + 1))
            if parallel(i, b):
                cap = max(_across(s, axis[b]), _across(e, axis[b]))
            else:
                cap = max(np.linalg.norm(s), np.linalg.norm(e))
            coef[i, b] = chain + cap
    dynamic = tuple(
        (i, b)
        for b in range(1, na + 1)
        for i in range(b)
        if group[i + 1] != group[i] and group[b] != group[i] and not slides[i]
    )
    return Reach(groups, coef, dynamic)


def _across(v, a) -> float:
    """Length of the part of v across the unit direction a."""
    v = np.asarray(v, dtype=float)
    return float(np.linalg.norm(v - (v @ a) * a))



def combine(matrix: np.ndarray, arrays: np.ndarray) -> np.ndarray:
    """``matrix @ arrays`` over the first axis, (m, k) x (k, ...) -> (m, ...), skipping zeros
    (small constant matrices: cheaper than a general product)."""
    out = np.zeros((matrix.shape[0],) + arrays.shape[1:])
    for r, row in enumerate(matrix):
        for c in np.flatnonzero(row):
            out[r] += row[c] * arrays[c] if row[c] != 1.0 else arrays[c]
    return out


def steps(reach: Reach, q3: np.ndarray, chain: ArmChain | None = None):
    """Motion bounds from configurations laid out (3 + na, B, S): (1 + na, B, S - 1) for the
    bodies in W and (na, B, S - 1) for the links relative to the platform (m).

    With ``chain`` (computed on the B * S rows), the distances of ``reach.dynamic`` pairs are
    refined per step: a point at distance r_k, r_k+1 from the axis at the two samples, moving
    by at most L' across it (the joints after the axis), stays within (r_k + r_k+1 + L') / 2.
    """
    dq = np.diff(q3, axis=2)
    turn = np.abs(combine(reach.groups, dq[2:]))  # group-cumulative angle increments
    turn_rel = np.abs(combine(reach.groups[1:, 1:], dq[3:]))  # the same, theta held still
    coef = reach.coef
    step = combine(coef.T, turn)
    step_rel = combine(coef[1:, 1:].T, turn_rel)
    if chain is not None:
        for i, b in reach.dynamic:
            r = axis_distance(chain, i, b, q3.shape[1:])
            after = combine(coef[None, i + 1 : b + 1, b], turn[i + 1 : b + 1])[0]
            c_dyn = np.minimum(0.5 * (r[:, 1:] + r[:, :-1] + after), coef[i, b])
            step[b] -= turn[i] * (coef[i, b] - c_dyn)
            if i > 0:
                step_rel[b - 1] -= turn_rel[i - 1] * (coef[i, b] - c_dyn)
    step += np.hypot(dq[0], dq[1])
    return step, step_rel


def growth(step: np.ndarray) -> np.ndarray:
    """(nb, B, S) half of the larger step next to each sample, from (nb, B, S - 1) steps."""
    nb, B, S1 = step.shape
    g = np.zeros((nb, B, S1 + 1))
    g[..., :-1] = step
    np.maximum(g[..., 1:], step, out=g[..., 1:])
    g *= 0.5
    return g

