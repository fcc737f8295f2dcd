"""Which of the robot's bodies are checked against each other for self-collision, and the
pairs of rigid parts to leave out (:func:`find_disabled_pairs`, as MoveIt's setup assistant
finds them).

The rigid parts are the platform (its footprint prism and its own capsules) and each link; two
parts are checked when they are neither adjacent (one joint between them) nor disabled
(``robot.disabled_pairs``: frozensets of two :func:`link_names`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wmm_gym.geometry.bodies import Capsule, pair_clearance
from wmm_gym.geometry.chain import arm_chain, capsule_layout, constant_z_ranges
from wmm_gym.geometry.distances import segment_segment_3d
from wmm_gym.geometry.shapes import ConvexPolygon, Prism

if TYPE_CHECKING:
    from wmm_gym.model.robot import RobotModel


def link_names(robot) -> tuple[str, ...]:
    """The names of the robot's rigid parts, those :attr:`RobotModel.disabled_pairs` pairs:
    ``"platform"`` (the footprint prism and the platform's bodies), then each link's
    ``link_name`` (``"link j"`` when it has none)."""
    return ("platform",) + tuple(
        lk.link_name or f"link {j + 1}" for j, lk in enumerate(robot.links)
    )


def body_names(robot) -> tuple[str, ...]:
    """``"platform"`` (the footprint prism), then each capsule: its link's name, with
    ``" body k"`` when the link has several; the platform's own as ``"platform body k"``."""
    names = link_names(robot)
    layout = capsule_layout(robot)
    count: dict[int, int] = {}
    for owner, _ in layout:
        count[owner] = count.get(owner, 0) + 1
    out, seen = ["platform"], dict.fromkeys(count, 0)
    for owner, _ in layout:
        seen[owner] += 1
        several = count[owner] > 1 or owner == 0
        out.append(f"{names[owner]} body {seen[owner]}" if several else names[owner])
    return tuple(out)


def checked_link_pairs(robot) -> list[tuple[int, int]]:
    """The pairs (i, j), i < j, of rigid parts (0 the platform, j link j) checked for
    self-collision: neither adjacent (j = i + 1: a joint between them) nor disabled."""
    names = link_names(robot)
    disabled = robot.disabled_pairs
    return [
        (i, j)
        for i in range(robot.na + 1)
        for j in range(i + 2, robot.na + 1)
        if frozenset((names[i], names[j])) not in disabled
    ]


def self_checks(robot) -> tuple[tuple[int, ...], tuple[tuple[int, int], ...]]:
    """Capsules (indices into :func:`~.chain.capsule_layout`) checked against the platform
    prism, and capsule pairs checked against each other: every body of every pair of
    :func:`checked_link_pairs`; those whose heights can never change and never meet are left
    out."""
    fp_h = (float(robot.platform_height[0]), float(robot.platform_height[1]))
    layout = capsule_layout(robot)
    z = constant_z_ranges(robot)
    checked = set(checked_link_pairs(robot))

    def apart(r1, r2) -> bool:
        return r1 is not None and r2 is not None and (r1[0] > r2[1] or r2[0] > r1[1])

    self_platform = tuple(
        k for k, (o, _) in enumerate(layout) if (0, o) in checked and not apart(z[k], fp_h)
    )
    self_pairs = tuple(
        (k1, k2)
        for k1, (o1, _) in enumerate(layout)
        for k2, (o2, _) in enumerate(layout)
        if k1 < k2 and (min(o1, o2), max(o1, o2)) in checked and not apart(z[k1], z[k2])
    )
    return self_platform, self_pairs


def part_clearances(robot: RobotModel, qa: np.ndarray) -> dict[tuple[int, int], np.ndarray]:
    """Exact self-clearances (m) of every pair (i, j), i < j, of rigid parts (0 the platform,
    j link j) that have bodies, at the arm configurations ``qa`` (n, na): the least over their
    bodies (capsule against the platform prism, capsule against capsule in 3-D), negative
    inside (minus the penetration depth against the prism, minus the overlap of capsules)."""
    qa = np.atleast_2d(np.asarray(qa, dtype=float))
    n = qa.shape[0]
    chain = arm_chain(robot, np.ascontiguousarray(qa.T))
    layout = capsule_layout(robot)
    h0, h1 = (float(h) for h in robot.platform_height)
    fp = ConvexPolygon.make(robot.footprint)
    prism = Prism(fp, 0.0, 0.0, 0.0, fp.aabb, h0, h1, False)
    out: dict[tuple[int, int], np.ndarray] = {}

    def lower(key, d):
        d = np.broadcast_to(d, (n,))
        out[key] = np.minimum(out[key], d) if key in out else np.array(d)

    for k, (owner, body) in enumerate(layout):
        if owner == 0:
            continue
        (ax, ay, az), (bx, by, bz) = chain.a[k], chain.b[k]
        full = [np.broadcast_to(np.asarray(v, float), (n,)) for v in (ax, ay, bx, by)]
        cap = Capsule.make(*full, az, bz, body.radius)
        dz = np.maximum(h0 - cap.z[1], cap.z[0] - h1)
        m, _ = pair_clearance(cap, None, prism, 0.0, dz, np.full(n, np.inf))
        lower((0, owner), m)
    for k1, (o1, b1) in enumerate(layout):
        for k2, (o2, b2) in enumerate(layout):
            if k2 <= k1 or o1 == o2:
                continue
            d = segment_segment_3d(chain.a[k1], chain.b[k1], chain.a[k2], chain.b[k2])
            lower((min(o1, o2), max(o1, o2)), d - b1.radius - b2.radius)
    return out


def sample_joints(robot: RobotModel, samples: int, seed: int) -> np.ndarray:
    """(samples, na) arm configurations drawn uniformly within the joint bounds (a revolute
    joint without finite bounds over [-pi, pi], a prismatic one at 0), by ``seed``."""
    rng = np.random.default_rng(seed)
    lo, hi = [], []
    for lk in robot.links:
        a, b = float(lk.q_min), float(lk.q_max)
        if not (np.isfinite(a) and np.isfinite(b)):
            a, b = (-np.pi, np.pi) if lk.kind != "prismatic" else (0.0, 0.0)
        lo.append(a)
        hi.append(b)
    return rng.uniform(np.array(lo), np.array(hi), (int(samples), robot.na))


#: configurations sampled by :func:`find_disabled_pairs` (MoveIt's setup assistant's default)
DISABLE_SAMPLES = 1000
DISABLE_SEED = 0


def find_disabled_pairs(
    robot: RobotModel, samples: int = DISABLE_SAMPLES, seed: int = DISABLE_SEED
) -> frozenset:
    """The pairs of rigid parts to leave out of the self-collision test, as MoveIt's setup
    assistant finds them: the adjacent ones, and those in collision at every one of
    ``samples`` configurations drawn uniformly within the joint bounds (a fixed ``seed``, so
    the answer is deterministic): parts always in contact, such as a lift's column inside the
    platform's outline. Returns frozensets of two :func:`link_names`, as
    :attr:`RobotModel.disabled_pairs` takes them (``robot.disabled_pairs`` is not read)."""
    names = link_names(robot)
    pairs = {frozenset((names[j], names[j + 1])) for j in range(robot.na)}
    if robot.na:
        clear = part_clearances(robot, sample_joints(robot, samples, seed))
        pairs |= {frozenset((names[i], names[j])) for (i, j), d in clear.items()
                  if np.all(d < 0.0)}  # fmt: skip
    return frozenset(pairs)
