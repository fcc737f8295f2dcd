"""Bounds on how far body points move between two samples (q moving linearly between them).

Between two consecutive samples ``q_k``, ``q_k+1`` every point of body b moves at most
``L_b = |dxy| + sum_i |dW_i| c_i,b + sum_j |dqa_j|``: ``dW_i`` the increments of the angles of
groups of parallel revolute axes accumulated along the chain (for the planar arms the world
headings theta, theta + qa_1, ...), ``c_i,b`` static lengths, ``dqa_j`` the slides of the
prismatic joints moving b (:func:`reach_coefficients`), refined per step for a spatial arm
(:func:`steps`). Each point is within ``L_b / 2`` of where it is at the nearer sample, so the
motion is collision-free if both samples are with the body grown by
``max(L_b,k-1, L_b,k) / 2`` at sample k (:func:`growth`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wmm_gym.geometry.chain import ArmChain, axis_distance, capsule_layout

if TYPE_CHECKING:
    from wmm_gym.model.robot import RobotModel


@dataclass(frozen=True)
class Reach:
    """Static coefficients of the motion bound (module docstring), see :func:`reach_coefficients`.

    ``groups`` (1 + na, 1 + na): row i of a revolute axis sums the signed angle increments
    (dtheta, dqa_1, ...) of the revolute axes before i in i's group of parallel axes, i
    included; row j of a prismatic joint is its own increment. ``coef`` (1 + na, nb):
    ``coef[i, b]`` multiplies that sum's magnitude in the bound of body b (0 the footprint,
    1 + k capsule k of :func:`~wmm_gym.geometry.chain.capsule_layout`). ``owner`` (nb,): the
    link moving each body (0 the platform).
    """

    groups: np.ndarray
    coef: np.ndarray
    dynamic: tuple[tuple[int, int], ...]  # (axis i, body b): coef[i, b] refined per step
    owner: tuple[int, ...]


#: a prismatic joint's reach (m) where its bounds are not finite (the static bound is then
#: loose, and the pairs it affects are refined per step)
_FAR = 1e3


def _perp(d: np.ndarray, v: np.ndarray) -> float:
    """Length of v's part across the unit direction d."""
    v = np.asarray(v, dtype=float)
    return float(np.linalg.norm(v - (v @ d) * d))


def _parallel(d: np.ndarray, a: np.ndarray) -> float:
    """+-1 when the unit vectors d and a are (anti-)parallel, else 0."""
    c = float(d @ a)
    return float(np.sign(c)) if abs(abs(c) - 1.0) < 1e-12 else 0.0


def _walk(robot: RobotModel, i: int, m: int, pts) -> tuple[float, bool]:
    """A bound on the distance to axis i (0: the platform's) of the points ``pts`` (in link m's
    frame, P for m = 0) over every configuration, and whether it is exact (the frames from i to
    m only turn about axes parallel to i and slide along them: the distance is then constant):
    the chain of offsets from axis i, each offset's part across the axis while the frames keep
    axis i's direction, its length after that; a prismatic joint adds its farthest reach."""
    links = robot.links
    d = np.array([0.0, 0.0, 1.0]) if i == 0 else np.asarray(links[i - 1].axis, dtype=float)
    par, exact, total = True, True, 0.0
    for k in range(i + 1, m + 1):
        lk = links[k - 1]
        total += _perp(d, lk.origin_p) if par else float(np.linalg.norm(lk.origin_p))
        if par:
            d = np.asarray(lk.origin_R).T @ d
        if lk.kind == "prismatic":
            reach = max(abs(lk.q_min), abs(lk.q_max))
            reach = reach if np.isfinite(reach) else _FAR
            across = _perp(d, lk.axis) if par else 1.0
            total += reach * across
            exact = exact and across < 1e-12
        elif par and _parallel(d, np.asarray(lk.axis, dtype=float)) == 0.0:
            par = exact = False
    far = max((_perp(d, p) if par else float(np.linalg.norm(p))) for p in pts)
    return total + far, exact


def reach_coefficients(robot: RobotModel) -> Reach:
    """Motion-bound coefficients for a robot.

    Axis 0 is the platform's vertical axis through P's origin, axis j joint j's axis. Runs of
    consecutive revolute axes that stay parallel (prismatic joints along the same direction
    may sit between them) form groups. Moving q linearly at unit rate, a point p of body b has
    velocity ``v_P + sum_i w_i z_i x (p - o_i) + sum_j v_j z_j`` over the revolute axes i and
    the prismatic joints j up to b's link; within a group of parallel axes i_1 < ... < i_k
    (Abel summation, W_m = w_i1 + ... + w_im with signs for anti-parallel axes) the turning part
    is ``z x (sum_{m<k} W_m (o_{i_m+1} - o_{i_m}) + W_k (p - o_{i_k}))``. So ``|p'| <= |v_P| +
    sum_m |W_m| c_m + sum_j |v_j|``, with c_m the distance between consecutive parallel axes
    (constant) or, for the group's last axis moving b, a bound on the distance of b's points to
    that axis (:func:`_walk`).

    Where joints that are not parallel to that last axis follow it (a spatial arm) the
    distance changes with the configuration and the static bound can be loose: those pairs are
    listed in ``dynamic`` and refined per step by :func:`steps`.
    """
    na, links = robot.na, robot.links
    layout = capsule_layout(robot)
    owner = (0,) + tuple(o for o, _ in layout)
    nb = len(owner)
    rev = [True] + [lk.kind != "prismatic" for lk in links]
    # groups of parallel revolute axes: d the group's direction in the current frame
    group, sign = [0] * (1 + na), [1.0] * (1 + na)
    d, g = np.array([0.0, 0.0, 1.0]), 0  # the current group's direction in the current frame
    for j in range(1, na + 1):
        lk = links[j - 1]
        d = None if d is None else np.asarray(lk.origin_R).T @ d
        s = 0.0 if d is None else _parallel(d, np.asarray(lk.axis, dtype=float))
        if rev[j]:
            if s == 0.0:  # a new group, in this axis' direction
                g += 1
                d, s = np.asarray(lk.axis, dtype=float), 1.0
            group[j], sign[j] = g, s  # z_j = s times the group's first axis
        else:
            group[j] = -1
            if s == 0.0:
                d = None  # a slide across the direction: the next revolute axis starts a group
    groups = np.zeros((1 + na, 1 + na))
    for i in range(1 + na):
        if not rev[i]:
            groups[i, i] = 1.0
            continue
        for m in range(i + 1):
            if rev[m] and group[m] == group[i]:
                groups[i, m] = sign[m] * sign[i]

    def next_member(i: int, last: int) -> int | None:
        for k in range(i + 1, last + 1):
            if rev[k] and group[k] == group[i]:
                return k
            if rev[k]:
                return None
        return None

    coef = np.zeros((1 + na, nb))
    coef[0, 0] = np.max(np.hypot(robot.footprint[:, 0], robot.footprint[:, 1]))
    dynamic = []
    for b in range(1, nb):
        m, body = owner[b], layout[b - 1][1]
        for i in range(m + 1):
            if not rev[i]:
                coef[i, b] = 1.0
                continue
            nxt = next_member(i, m)
            if nxt is not None:  # the distance to the group's next axis
                start = np.array([0.0, 0.0, 1.0]) if i == 0 else np.asarray(links[i - 1].axis)
                vec, Rc = np.zeros(3), np.eye(3)
                for k in range(i + 1, nxt + 1):
                    vec += Rc @ np.asarray(links[k - 1].origin_p)
                    Rc = Rc @ np.asarray(links[k - 1].origin_R)
                coef[i, b] = _perp(start, vec)
                continue
            coef[i, b], exact = _walk(robot, i, m, (body.start, body.end))
            if not exact:
                dynamic.append((i, b))
    return Reach(groups, coef, tuple(dynamic), owner)


def combine(matrix: np.ndarray, arrays: np.ndarray) -> np.ndarray:
    """``matrix @ arrays`` over the first axis, (m, k) x (k, ...) -> (m, ...), skipping zeros
    (small constant matrices: cheaper than a general product)."""
    out = np.zeros((matrix.shape[0],) + arrays.shape[1:])
    for r, row in enumerate(matrix):
        for c in np.flatnonzero(row):
            out[r] += row[c] * arrays[c] if row[c] != 1.0 else arrays[c]
    return out


def steps(reach: Reach, q3: np.ndarray, chain: ArmChain | None = None):
    """Motion bounds from configurations laid out (3 + na, B, S): (nb, B, S - 1) for the
    bodies in W (the footprint, then the capsules) and (nb - 1, B, S - 1) for the capsules
    relative to the platform (m).

    With ``chain`` (computed on the B * S rows), the distances of ``reach.dynamic`` pairs are
    refined per step: a point at distance r_k, r_k+1 from the axis at the two samples, moving
    by at most L' across it (the joints after the axis), stays within (r_k + r_k+1 + L') / 2.
    """
    dq = np.diff(q3, axis=2)
    turn = np.abs(combine(reach.groups, dq[2:]))  # group-cumulative angle increments, slides
    turn_rel = np.abs(combine(reach.groups[1:, 1:], dq[3:]))  # the same, theta held still
    coef = reach.coef
    step = combine(coef.T, turn)
    step_rel = combine(coef[1:, 1:].T, turn_rel)
    if chain is not None:
        for i, b in reach.dynamic:
            r = axis_distance(chain, i, b - 1, q3.shape[1:])
            m = reach.owner[b]
            after = combine(coef[None, i + 1 : m + 1, b], turn[i + 1 : m + 1])[0]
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

