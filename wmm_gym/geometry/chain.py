"""The collision bodies' kinematics: a lean chain of the arm's general joints in the platform
frame P.

Joint j's frame is the previous link's frame (P for the first) moved by the joint's fixed
origin (``origin_R``, ``origin_p``); link j's frame is the joint frame turned by qa_j about
``axis`` (revolute) or moved by qa_j along it (prismatic). The same chain as
:func:`wmm_gym.model.kinematics.arm_frames` (and tested against
:func:`wmm_gym.model.kinematics.world_frames`), written per component so that the constants of
the planar arms (zeros and ones of their rotations) cost nothing: a component is a float (a
constant) or an array (n,) over the rows. The collision test evaluates it on every sample of
every candidate, so this is on the hot path.

The capsules (:class:`wmm_gym.model.robot.Body`) are laid out flat, in the order of
:func:`capsule_layout`: every link's bodies in link order, then the platform's own bodies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wmm_gym.model.robot import Body, RobotModel


# A component is a float (a constant, usually 0.0 or 1.0 for the planar arms) or an array (n,).
def _scale(c: float, x):
    if c == 0.0 or (isinstance(x, float) and x == 0.0):
        return 0.0
    return x if c == 1.0 else c * x


def _times(a: np.ndarray, x):
    if isinstance(x, float):
        return 0.0 if x == 0.0 else (a if x == 1.0 else a * x)
    return a * x


def _mul(x, y):
    """The product of two components."""
    if isinstance(x, float):
        return _scale(x, y)
    if isinstance(y, float):
        return _scale(y, x)
    return x * y


def _sum(*xs):
    out = 0.0
    for x in xs:
        if isinstance(x, float) and x == 0.0:
            continue
        out = x if (isinstance(out, float) and out == 0.0) else out + x
    return out


def _float(v) -> float:
    """A constant, with signed zeros and round-off below 1e-15 folded to exact 0 and 1."""
    v = float(v)
    if abs(v) < 1e-15:
        return 0.0
    if abs(v - 1.0) < 1e-15:
        return 1.0
    if abs(v + 1.0) < 1e-15:
        return -1.0
    return v


def _rotation(axis: np.ndarray, cq, sq) -> list[list]:
    """Rot(axis, q) as components: a a^T + (I - a a^T) cos q + [a]x sin q."""
    a = [_float(v) for v in axis]
    cross = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
    return [
        [
            _sum(_float(a[i] * a[k]), _scale(_float((i == k) - a[i] * a[k]), cq),
                 _scale(cross[i][k], sq))
            for k in range(3)
        ]
        for i in range(3)
    ]  # fmt: skip


def _rotate_const(R: list, M: np.ndarray) -> list[list]:
    """R M for components R and a constant matrix M."""
    return [[_sum(*(_scale(_float(M[l, k]), R[i][l]) for l in range(3))) for k in range(3)]
            for i in range(3)]  # fmt: skip


def _rotate(R: list, M: list) -> list[list]:
    """R M for two component matrices."""
    return [[_sum(*(_mul(R[i][l], M[l][k]) for l in range(3))) for k in range(3)]
            for i in range(3)]  # fmt: skip


def _apply(R: list, p: list, v) -> tuple:
    """p + R v for a constant vector v."""
    return tuple(_sum(p[i], *(_scale(_float(v[k]), R[i][k]) for k in range(3))) for i in range(3))


def capsule_layout(robot: RobotModel) -> tuple[tuple[int, Body], ...]:
    """Every collision capsule of the robot as ``(owner, body)``, in the flat order of the
    collision test: the links' bodies in link order (owner j = link j, 1-based), then the
    platform's (owner 0)."""
    out = [(j + 1, b) for j, lk in enumerate(robot.links) for b in lk.bodies]
    return tuple(out + [(0, b) for b in robot.platform_bodies])


@dataclass(frozen=True)
class ArmChain:
    """In P: per capsule k (:func:`capsule_layout`) its segment ends ``a[k] = (x, y, z)``,
    ``b[k]``; per link j its frame's origin ``o[j]`` and joint axis ``z[j]``; components floats
    (constants) or (n,)."""

    a: list
    b: list
    o: list
    z: list


def arm_chain(robot: RobotModel, qa_cols) -> ArmChain:
    """The chain (module docstring) in P; ``qa_cols`` (na, n) joint coordinates (rad, m)."""
    R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # P_R of the current frame
    p = (0.0, 0.0, 0.0)
    frames, o_out, z_out = [], [], []
    for j, lk in enumerate(robot.links):
        p = _apply(R, p, lk.origin_p)
        origin_R = np.asarray(lk.origin_R)
        if not np.array_equal(origin_R, np.eye(3)):
            R = _rotate_const(R, origin_R)
        z = tuple(_sum(*(_scale(_float(lk.axis[k]), R[i][k]) for k in range(3)))
                  for i in range(3))  # fmt: skip
        if lk.kind == "prismatic":
            p = tuple(_sum(p[i], _mul(z[i], qa_cols[j])) for i in range(3))
        else:
            R = _rotate(R, _rotation(lk.axis, np.cos(qa_cols[j]), np.sin(qa_cols[j])))
        o_out.append(p)
        z_out.append(z)
        frames.append((R, p))
    a_out, b_out = [], []
    ident = ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], (0.0, 0.0, 0.0))
    for owner, body in capsule_layout(robot):
        Rj, pj = frames[owner - 1] if owner > 0 else ident
        a_out.append(_apply(Rj, pj, body.start))
        b_out.append(_apply(Rj, pj, body.end))
    return ArmChain(a_out, b_out, o_out, z_out)


def capsule_endpoints(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints of every capsule's segment, in :func:`capsule_layout`'s order (one per
    link, in link order, for a robot of one capsule per link and none on the platform).

    Parameters
    ----------
    q : (..., 3 + na) configurations (m, m, rad, rad or m...).

    Returns
    -------
    start, end : (..., nc, 3) in W (m), nc the number of capsules.
    """
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, q.shape[-1]).T
    chain = arm_chain(robot, flat[3:])
    nc = len(chain.a)
    c, s = np.cos(flat[2]), np.sin(flat[2])
    out = []
    for pts in (chain.a, chain.b):
        arr = np.empty((flat.shape[1], nc, 3))
        for j, (px, py, pz) in enumerate(pts):
            arr[:, j, 0] = flat[0] + c * px - s * py
            arr[:, j, 1] = flat[1] + s * px + c * py
            arr[:, j, 2] = pz
        out.append(arr.reshape(q.shape[:-1] + (nc, 3)))
    return out[0], out[1]


def axis_distance(chain: ArmChain, i: int, b: int, shape) -> np.ndarray:
    """(B, S) largest distance of capsule b's segment (index into :func:`capsule_layout`) to
    axis i (0: the platform's vertical axis through P's origin, j: joint j's axis), from a
    chain computed on B * S rows."""
    out = None
    for pt in (chain.a[b], chain.b[b]):
        if i == 0:
            d = np.hypot(pt[0], pt[1])
        else:
            w = [pt[k] - chain.o[i - 1][k] for k in range(3)]
            z = chain.z[i - 1]
            along = _sum(*(_mul(w[k], z[k]) for k in range(3)))
            d = np.sqrt(np.maximum(sum(np.square(_sum(w[k], _mul(-1.0, _mul(along, z[k]))))
                                       for k in range(3)), 0.0))  # fmt: skip
        d = np.broadcast_to(d, (shape[0] * shape[1],)).reshape(shape)
        out = d if out is None else np.maximum(out, d)
    return out


def constant_z_ranges(robot: RobotModel) -> list[tuple[float, float] | None]:
    """Per capsule (:func:`capsule_layout`), its height range (m) when no joint can change it
    (a platform body, or a link behind revolute joints about vertical axes and horizontal
    prismatic ones only: :func:`height_fixed`), else None."""
    fixed = height_fixed(robot)
    chain = arm_chain(robot, np.zeros((robot.na, 1)))
    out = []
    for k, (owner, body) in enumerate(capsule_layout(robot)):
        if owner > 0 and not fixed[owner - 1]:
            out.append(None)
            continue
        za, zb = float(np.ravel(chain.a[k][2])[0]), float(np.ravel(chain.b[k][2])[0])
        out.append((min(za, zb) - body.radius, max(za, zb) + body.radius))
    return out


def height_fixed(robot: RobotModel) -> list[bool]:
    """Per link: whether no joint up to it changes any height (every revolute axis up to it
    vertical in P, every prismatic axis horizontal). At q = 0 suffices: turning about vertical
    axes and moving keep vertical and horizontal directions so."""
    R = np.eye(3)
    ok, out = True, []
    for lk in robot.links:
        R = R @ np.asarray(lk.origin_R)
        a = R @ np.asarray(lk.axis)
        if lk.kind == "prismatic":
            ok = ok and abs(a[2]) < 1e-12
        else:
            ok = ok and abs(abs(a[2]) - 1.0) < 1e-12
        out.append(ok)
    return out
