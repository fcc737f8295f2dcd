"""A convex polygon stability region: its edges about the most stable point (docs/model.md,
"Zero-moment point and stability index"), for the dynamics' per-edge stability terms."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wmm_gym.model.robot import RobotModel


@dataclass(frozen=True)
class PolygonEdges:
    """The edges of a convex polygon stability region: outward unit normals ``nx``, ``ny``
    (k,) and offsets ``h`` (k,) from the MSP (the ZMP p relative to the MSP is inside when
    n_i . p <= h_i for every edge), and ``scale`` (m), the region's size 2 area / perimeter
    (its inradius when it has one) that normalises the index."""

    nx: np.ndarray
    ny: np.ndarray
    h: np.ndarray
    scale: float


def polygon_edges(robot: RobotModel) -> PolygonEdges | None:
    """The edges of ``robot.stability_polygon`` about the MSP, or None for the ellipse.

    With p the ZMP relative to the MSP and F_z > 0, n_i . p <= h_i is
    ``G_i = h_i F_z + n_x,i N_y - n_y,i N_x >= 0`` (p = (-N_y, N_x) / F_z, eq. (4)): linear in
    u. Every G_i >= 0 also implies F_z >= 0 (sum_i l_i G_i = 2 area F_z, l_i the edge lengths).
    """
    poly = getattr(robot, "stability_polygon", None)
    if poly is None:
        return None
    v = np.asarray(poly, dtype=float) - np.asarray(robot.msp, dtype=float)
    if np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]) < 0:
        v = v[::-1]  # counter-clockwise, so that the normals point out
    e = np.roll(v, -1, axis=0) - v
    length = np.hypot(e[:, 0], e[:, 1])
    keep = length > 1e-12
    v, e, length = v[keep], e[keep], length[keep]
    nx, ny = e[:, 1] / length, -e[:, 0] / length
    h = nx * v[:, 0] + ny * v[:, 1]
    area2 = float(np.sum(h * length))  # twice the area, from any reference point
    return PolygonEdges(nx, ny, h, area2 / float(np.sum(length)))


def polygon_terms(robot: RobotModel, F_D, N_D, F_Q, N_Q, const) -> dict[str, list]:
    """{} for the ellipse; for a polygon region {"G0": .., "G2": ..}, each edge's ``h_i F_z +
    n_x,i N_y - n_y,i N_x`` on the gravity (Q) and inertial (D) parts of the total force F and
    moment N about the MSP (components: floats, arrays or traced symbols; ``const`` folds the
    constants), so that G = G0 + G2 u."""
    edges = polygon_edges(robot)
    if edges is None:
        return {}

    def terms(f, n):
        return [const(h) * f[2] + const(nx) * n[1] - const(ny) * n[0]
                for nx, ny, h in zip(edges.nx, edges.ny, edges.h, strict=True)]  # fmt: skip

    return {"G0": terms(F_Q, N_Q), "G2": terms(F_D, N_D)}


def polygon_index(edges: PolygonEdges, fz: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The stability index of a polygon region, min_i G_i / (F_z scale): the ZMP's distance
    inside the nearest edge over the region's size; -inf where F_z <= 0. ``fz`` (...,), ``G``
    (..., k) the edge terms."""
    with np.errstate(divide="ignore", invalid="ignore"):
        index = np.min(G, axis=-1) / (np.where(fz > 0.0, fz, 1.0) * edges.scale)
    return np.where(fz > 0.0, index, -np.inf)
