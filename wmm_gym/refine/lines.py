"""Warm start of the collocation's separating lines and planes
(:mod:`wmm_gym.refine.transcription`): at every point, the best of a grid of directions for
each pair, and the clearance of every row group there (which rows a mesh may leave out)."""

from __future__ import annotations

import numpy as np

from wmm_gym.geometry.collision import capsule_endpoints

#: the grid of plane normals (cos phi cos psi, sin phi cos psi, sin psi) tried, and the
#: vertical ones: a capsule's prism above the platform's (or a table's) top is held off it by a
#: horizontal plane, which the tilted ones approach only by a part of the top's width
_PHI, _PSI = (np.r_[g.ravel(), 0.0, 0.0] for g in np.meshgrid(
    np.linspace(-np.pi, np.pi, 36, endpoint=False), np.linspace(-1.4, 1.4, 15)))
_PSI[-2:] = -0.5 * np.pi, 0.5 * np.pi
_N3 = np.stack([np.cos(_PHI) * np.cos(_PSI), np.sin(_PHI) * np.cos(_PSI), np.sin(_PSI)], -1)


def _body_points_np(model, q: np.ndarray) -> dict:
    """Per body (-1 platform, k capsule k): (K, k, 2) world points at the K configurations
    ``q`` (K, nq) and the body's radius."""
    a, b = capsule_endpoints(model.robot, q)
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    fp = np.asarray(model.robot.footprint, float)
    corners = np.stack(
        [
            q[:, :1] + c[:, None] * fp[:, 0] - s[:, None] * fp[:, 1],
            q[:, 1:2] + s[:, None] * fp[:, 0] + c[:, None] * fp[:, 1],
        ],
        -1,
    )
    out = {-1: (corners, 0.0)}
    for k, rad in enumerate(model.radii):
        out[k] = (np.stack([a[:, k, :2], b[:, k, :2]], 1), rad)
    return out


def _line_guess(model, Zc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Separating lines (phi, beta) (nl, K) at the K points: the best of 72 directions; and
    the clearance (m) of every row group (:meth:`_Model._geometry_rows`) there (groups, K): a
    body's least distance to the walls, a pair's separation along its best direction (a
    lower bound of their distance)."""
    q = Zc[: model.nq].T  # (K, nq)
    K = q.shape[0]
    bodies = _body_points_np(model, q)
    W, H = model.problem.floor
    gaps = np.full((1 + len(model.radii) + len(model.pairs), K), np.inf)
    for body, (pts, rad) in bodies.items():
        walls = np.minimum(np.minimum(pts[..., 0], W - pts[..., 0]),
                           np.minimum(pts[..., 1], H - pts[..., 1]))
        gaps[body + 1] = walls.min(axis=1) - rad
    out = np.zeros((model.nl, K))
    if not model.nl:
        return out, gaps
    ang = np.linspace(-np.pi, np.pi, 72, endpoint=False)
    n = np.stack([np.cos(ang), np.sin(ang)], -1)  # (D, 2)
    k = np.arange(K)
    a3, b3 = capsule_endpoints(model.robot, q)
    for i, pair in enumerate(model.pairs):
        o = int(model.pair_at[i])
        if pair.heights is not None:  # a plane in 3-D: the best of a grid of directions
            seg = np.stack([a3[:, pair.body], b3[:, pair.body]], 1)  # (K, 2, 3)
            cp, sp = np.cos(_PSI), np.sin(_PSI)
            rad = model.radii[pair.body]  # the capsule's prism, as the rows hold it
            lo_body = np.min(prism_points(seg, rad) @ _N3.T, axis=1) - rad * cp  # (K, D)
            flat = np.max(pair.points @ _N3[:, :2].T / np.maximum(cp, 1e-12), axis=0)
            hi_obs = cp * (flat + pair.radius) + np.maximum(sp * pair.heights[0],
                                                             sp * pair.heights[1])
            best = np.argmax(lo_body - hi_obs, axis=1)
            out[o], out[o + 1] = _PHI[best], _PSI[best]
            out[o + 2] = 0.5 * (lo_body[k, best] + hi_obs[best])
        else:
            pts, rad = bodies[pair.body]
            lo_body = np.min(pts @ n.T, axis=1) - rad  # (K, D)
            hi_obs = np.max(pair.points @ n.T, axis=0) + pair.radius  # (D,)
            best = np.argmax(lo_body - hi_obs, axis=1)
            out[o] = ang[best]
            out[o + 1] = 0.5 * (lo_body[k, best] + hi_obs[best])
        gaps[1 + len(model.radii) + i] = lo_body[k, best] - hi_obs[best]
    a, b = capsule_endpoints(model.robot, q)
    _plane_guess(model, q, a, b, bodies[-1][0], out[int(model.pair_at[-1]) :])
    return out, gaps


def _plane_guess(model, q, a, b, corners, out) -> None:
    """Separating planes (phi, psi, beta) of the self-collision pairs: the best of a grid of
    directions, written into ``out`` (3 n_self, K)."""
    if not model.self_pairs:
        return
    phi, psi, n = _PHI, _PSI, _N3
    z0, z1 = (float(z) for z in model.robot.platform_height)
    k = corners.shape[1]
    prism = np.concatenate(
        [np.concatenate([corners, np.full((len(q), k, 1), z)], -1) for z in (z0, z1)], 1
    )

    def pts(body):
        if body < 0:
            return prism, 0.0
        return np.stack([a[:, body], b[:, body]], 1), model.radii[body]

    rows = np.arange(len(q))
    for i, (ba, bb) in enumerate(model.self_pairs):
        (pa, ra), (pb, rb) = pts(ba), pts(bb)
        lo_a = np.min(pa @ n.T, axis=1) - ra
        if ba < 0:  # a capsule against the platform: its prism (stadium times heights)
            hi_b = np.max(prism_points(pb, rb) @ n.T, axis=1) + rb * np.cos(psi)
        else:
            hi_b = np.max(pb @ n.T, axis=1) + rb
        best = np.argmax(lo_a - hi_b, axis=1)
        out[3 * i], out[3 * i + 1] = phi[best], psi[best]
        out[3 * i + 2] = 0.5 * (lo_a[rows, best] + hi_b[rows, best])


def prism_points(seg: np.ndarray, r: float) -> np.ndarray:
    """(K, 8, 3) the corners of capsules' prisms but for their horizontal discs (radius ``r``)
    from their segments (K, 2, 3): both ends' floor points at both ends' heights +- ``r``
    (as :meth:`~wmm_gym.refine.transcription._Model.prism_points`)."""
    z = seg[:, :, 2]
    zs = np.stack([z[:, 0] - r, z[:, 0] + r, z[:, 1] - r, z[:, 1] + r], 1)  # (K, 4)
    xy = np.repeat(seg[:, :, :2], 4, axis=1)  # (K, 8, 2): a's four, then b's
    return np.concatenate([xy, np.tile(zs, 2)[..., None]], -1)
