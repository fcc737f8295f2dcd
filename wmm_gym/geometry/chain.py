"""The capsules' kinematics: a lean chain of the arm (general joints) in the platform frame P.

The same chain as :func:`wmm_gym.model.kinematics.arm_frames` (and tested against
:func:`wmm_gym.model.kinematics.world_frames`), written per component so that the constants of
the planar arms (zeros and ones of their rotations) cost nothing: a component is a float (a
constant) or an array (n,) over the rows. The collision test evaluates it on every sample of
every candidate, so this is on the hot path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wmm_gym.model.robot import RobotModel


# A component is a float (a constant, usually 0.0 or 1.0 for the planar arms) or an array (n,).
def _scale(c: float, x):
    if c == 0.0 or (isinstance(x, float) and x == 0.0):
        return 0.0
    return x if c == 1.0 else c * x


def _times(a: np.ndarray, x):
    if isinstance(x, float):
        return 0.0 if x == 0.0 else (a if x == 1.0 else a * x)
    return a * x


def _sum(*xs):
    out = 0.0
    for x in xs:
        if isinstance(x, float) and x == 0.0:
            continue
        out = x if (isinstance(out, float) and out == 0.0) else out + x
    return out


@dataclass(frozen=True)
class ArmChain:
    """In P, per link j: capsule endpoints ``a[j] = (x, y, z)``, ``b[j]``, frame origin
    ``o[j]`` and joint axis ``z[j]``; components floats (constants) or (n,)."""

    a: list
    b: list
    o: list
    z: list


def arm_chain(robot: RobotModel, qa_cols) -> ArmChain:
    """The chain in P, in the z-aligned frames of the robot's ``joint_steps``;
    ``qa_cols`` (na, n) joint coordinates (rad or m)."""
    cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # columns of F_j
    p = [0.0, 0.0, 0.0]
    a_out, b_out, o_out, z_out = [], [], [], []
    for j, (lk, st) in enumerate(zip(robot.links, robot.joint_steps, strict=True)):
        p = [_sum(p[i], *(_scale(float(st.p[k]), cols[k][i]) for k in range(3))) for i in range(3)]
        cols = [
            [_sum(*(_scale(col[m], cols[m][i]) for m in range(3))) for i in range(3)]
            for col in st.R_cols
        ]
        if st.revolute:
            cq, sq = np.cos(qa_cols[j]), np.sin(qa_cols[j])
            c0, c1 = cols[0], cols[1]
            cols[0] = [_sum(_times(cq, c0[i]), _times(sq, c1[i])) for i in range(3)]
            cols[1] = [_sum(_times(-sq, c0[i]), _times(cq, c1[i])) for i in range(3)]
        else:
            qj = np.asarray(qa_cols[j], dtype=float)
            p = [_sum(p[i], _times(qj, cols[2][i])) for i in range(3)]
        o_out.append(tuple(p))
        z_out.append(tuple(cols[2]))
        for pt, out in ((lk.capsule_start, a_out), (lk.capsule_end, b_out)):
            pt = st.to_aligned(pt)
            out.append(
                tuple(
                    _sum(p[i], *(_scale(float(pt[k]), cols[k][i]) for k in range(3)))
                    for i in range(3)
                )
            )
    return ArmChain(a_out, b_out, o_out, z_out)


def capsule_endpoints(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints of every link's capsule segment.

    Parameters
    ----------
    q : (..., 3 + na) configurations (m, m, rad, rad...).

    Returns
    -------
    start, end : (..., na, 3) in W (m).
    """
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, q.shape[-1]).T
    chain = arm_chain(robot, flat[3:])
    c, s = np.cos(flat[2]), np.sin(flat[2])
    out = []
    for pts in (chain.a, chain.b):
        arr = np.empty((flat.shape[1], robot.na, 3))
        for j, (px, py, pz) in enumerate(pts):
            arr[:, j, 0] = flat[0] + c * px - s * py
            arr[:, j, 1] = flat[1] + s * px + c * py
            arr[:, j, 2] = pz
        out.append(arr.reshape(q.shape[:-1] + (robot.na, 3)))
    return out[0], out[1]



def axis_distance(chain: ArmChain, i: int, b: int, shape) -> np.ndarray:
    """(B, S) largest distance of link b's capsule segment to axis i (0: the platform's vertical
    axis through P's origin, j: joint j's axis), from a chain computed on B * S rows."""
    out = None
    for pt in (chain.a[b - 1], chain.b[b - 1]):
        if i == 0:
            d = np.hypot(pt[0], pt[1])
        else:
            w = [pt[k] - chain.o[i - 1][k] for k in range(3)]
            z = chain.z[i - 1]
            along = _sum(*(_times(np.asarray(w[k]), z[k]) for k in range(3)))
            d = np.sqrt(np.maximum(sum(np.square(w[k] - along * z[k]) for k in range(3)), 0.0))
        d = np.broadcast_to(d, (shape[0] * shape[1],)).reshape(shape)
        out = d if out is None else np.maximum(out, d)
    return out



def planar_link_z_ranges(robot: RobotModel) -> list[tuple[float, float]]:
    """Constant height ranges (m) of the capsules of a planar robot (every joint axis vertical)."""
    chain = arm_chain(robot, np.zeros((robot.na, 1)))
    out = []
    for (_, _, az), (_, _, bz), lk in zip(chain.a, chain.b, robot.links, strict=True):
        za, zb = float(np.ravel(az)[0]), float(np.ravel(bz)[0])
        out.append((min(za, zb) - lk.capsule_radius, max(za, zb) + lk.capsule_radius))
    return out
