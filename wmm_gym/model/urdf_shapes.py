"""URDF collision shapes as the planner's capsules, floor footprints and floor contacts.

Every shape becomes capsules that contain it (conservative): a sphere or a capsule exactly; a
cylinder or a box by fitting capsules to points whose convex hull contains the shape (a box's
corners; a cylinder's end circles replaced by circumscribed polygons); a mesh by fitting one
capsule to its vertices (read with trimesh). A capsule contains the convex hull of points it
contains (it is convex), so containing the points suffices. A flat box is cut into slabs along
its middle side, a capsule each, when that encloses less volume than one capsule.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from wmm_gym.fields import FileFormatError, read_regular, shown_path
from wmm_gym.model.urdf_xml import Shape

CIRCLE_POINTS = 32
MAX_SLABS = 4
MAX_MESH_BYTES = 64 << 20
"""Largest mesh file read for a bounding capsule (64 MiB)."""
Capsule = tuple[np.ndarray, np.ndarray, float]


def _circle(centre, axis, radius, n=CIRCLE_POINTS) -> np.ndarray:
    """n points of the polygon circumscribed about a circle (so it contains the disc)."""
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    a = 2 * np.pi * np.arange(n) / n
    r = radius / math.cos(math.pi / n)
    return centre + r * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)


def fit_capsule(points: np.ndarray, axis: np.ndarray) -> Capsule:
    """A capsule along ``axis`` containing every point: its line through the centre of the
    points' bounding box across the axis, its radius their largest distance from that line,
    its segment as short as the radius allows."""
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    pu, pv, t = points @ u, points @ v, points @ axis
    cu, cv = (pu.max() + pu.min()) / 2, (pv.max() + pv.min()) / 2
    d2 = (pu - cu) ** 2 + (pv - cv) ** 2
    r = math.sqrt(float(d2.max()))
    reach = np.sqrt(np.maximum(r * r - d2, 0.0))
    lo, hi = float(np.min(t + reach)), float(np.max(t - reach))
    base = cu * u + cv * v
    if lo > hi:  # short and wide: a sphere about the middle
        mid = base + axis * (float(t.max()) + float(t.min())) / 2
        r = float(np.linalg.norm(points - mid, axis=1).max())
        return mid, mid.copy(), r
    return base + lo * axis, base + hi * axis, r


def capsule_volume(c: Capsule) -> float:
    length = float(np.linalg.norm(c[1] - c[0]))
    return math.pi * c[2] ** 2 * length + 4 / 3 * math.pi * c[2] ** 3


def _best(points: np.ndarray, axes) -> Capsule:
    return min((fit_capsule(points, a) for a in axes), key=capsule_volume)


def _box_corners(T: np.ndarray, size) -> np.ndarray:
    s = np.array(size) / 2
    local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s
    return local @ T[:3, :3].T + T[:3, 3]


def hull_points(shape: Shape, T: np.ndarray, mesh_points=None) -> np.ndarray:
    """Points (n, 3) in the frame of ``T`` (the shape's link pose) whose convex hull contains
    the shape (spheres and capsules: their segment ends, to be grown by the radius)."""
    P = T @ shape.T
    R, c = P[:3, :3], P[:3, 3]
    if shape.kind == "box":
        return _box_corners(P, shape.size)
    if shape.kind == "cylinder":
        r, h = shape.size
        z = R[:, 2]
        return np.vstack([_circle(c - z * h / 2, z, r), _circle(c + z * h / 2, z, r)])
    if shape.kind == "mesh":
        return mesh_points @ R.T + c
    half = shape.size[1] / 2 if shape.kind == "capsule" else 0.0
    return np.array([c - R[:, 2] * half, c + R[:, 2] * half])


def prism_points(shape: Shape, T: np.ndarray, mesh_points=None) -> np.ndarray:
    """Points (n, 3) whose floor projections' hull contains the shape's and whose heights span
    the shape's (for footprints): :func:`hull_points`, a sphere's or capsule's ends grown by a
    circumscribed horizontal polygon and by the radius up and down."""
    pts = hull_points(shape, T, mesh_points)
    if shape.kind not in ("sphere", "capsule"):
        return pts
    r = shape.size[0]
    ring = _circle(np.zeros(3), np.array([0.0, 0.0, 1.0]), r)
    return np.vstack([e + off for e in pts for off in (*ring, [0, 0, r], [0, 0, -r])])


def capsules(shape: Shape, T: np.ndarray, mesh_points=None) -> list[Capsule]:
    """Capsules (start, end, radius) in the frame of ``T`` that together contain the shape."""
    P = T @ shape.T
    R = P[:3, :3]
    if shape.kind in ("sphere", "capsule"):
        a, b = hull_points(shape, T)
        return [(a, b, float(shape.size[0]))]
    pts = hull_points(shape, T, mesh_points)
    if shape.kind == "cylinder":
        return [_best(pts, [R[:, 0], R[:, 1], R[:, 2]])]
    if shape.kind == "mesh":
        centred = pts - pts.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        return [_best(pts, [*vt, R[:, 0], R[:, 1], R[:, 2]])]
    # a box: one capsule along its longest side, or slabs across its middle side
    order = np.argsort(shape.size)[::-1]
    long_ax, mid_ax = order[0], order[1]
    best = [_best(pts, [R[:, k] for k in range(3)])]
    for n in range(2, MAX_SLABS + 1):
        parts = []
        for k in range(n):
            size = np.array(shape.size, dtype=float)
            size[mid_ax] /= n
            off = np.zeros(3)
            off[mid_ax] = (k + 0.5) * size[mid_ax] - shape.size[mid_ax] / 2
            Ts = P.copy()
            Ts[:3, 3] = P[:3, 3] + R @ off
            parts.append(fit_capsule(_box_corners(Ts, size), R[:, long_ax]))
        if sum(map(capsule_volume, parts)) < sum(map(capsule_volume, best)):
            best = parts
    return best


def lowest_points(shape: Shape, T: np.ndarray, mesh_points=None) -> np.ndarray:
    """The shape's points (n, 3) nearest the floor, in the frame of ``T`` (z up): where it
    would touch a floor below it (a sphere's or capsule's bottom points, a cylinder's lowest
    rim points, a box's or mesh's lowest corners or vertices)."""
    P = T @ shape.T
    R, c = P[:3, :3], P[:3, 3]
    down = np.array([0.0, 0.0, -1.0])
    if shape.kind in ("sphere", "capsule"):
        ends = hull_points(shape, T)
        pts = ends + shape.size[0] * down
    elif shape.kind == "cylinder":
        r, h = shape.size
        z = R[:, 2]
        ends = np.array([c - z * h / 2, c + z * h / 2])
        across = down - (down @ z) * z
        n = np.linalg.norm(across)
        if n < 1e-9:  # a vertical cylinder stands on its whole bottom disc
            return _circle(ends[np.argmin(ends[:, 2])], z, r * math.cos(math.pi / CIRCLE_POINTS))
        pts = ends + r * across / n
    else:
        pts = hull_points(shape, T, mesh_points)
    low = pts[:, 2].min()
    return pts[pts[:, 2] <= low + 1e-6]


def resolve_mesh(filename: str, urdf_path: Path) -> Path:
    """A mesh's file: ``package://PKG/REST`` is REST inside the nearest folder named PKG above
    the URDF (or REST beside it), ``file://`` and relative names are taken from the URDF's
    folder. Only files inside the URDF's folder or that package folder are read."""
    base = urdf_path.resolve().parent
    roots = [base]
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://") :].partition("/")
        for parent in [base, *base.parents]:
            if parent.name == pkg:
                roots.insert(0, parent)
                break
    else:
        rest = filename[len("file://") :] if filename.startswith("file://") else filename
    for root in roots:
        path = (root / rest).resolve()
        if path.is_relative_to(root) and path.is_file():
            return path
    raise FileFormatError(
        f"{shown_path(urdf_path)}: mesh {filename!r} is not a file inside "
        f"{', '.join(map(str, roots))}; expected a mesh beside the URDF, or state the link's "
        "collision bodies ([robot] bodies)"
    )


def mesh_vertices(filename: str, scale, urdf_path: Path, where: str) -> np.ndarray:
    """Vertices (n, 3) of a mesh file, scaled, in the mesh's own frame (read by trimesh)."""
    import trimesh

    path = resolve_mesh(filename, urdf_path)
    raw = read_regular(path, MAX_MESH_BYTES, "mesh file (or stated collision bodies)")
    try:  # from the bytes: no resolver, so nothing but this file is read
        mesh = trimesh.load(io.BytesIO(raw), file_type=path.suffix.lstrip(".").lower(),
                            force="mesh")
        verts = np.asarray(mesh.vertices, dtype=float)
    except Exception as exc:  # noqa: BLE001  (any reader failure is the file's fault)
        raise FileFormatError(
            f"{shown_path(urdf_path)}: {where}: mesh {filename!r} cannot be read by trimesh "
            f"({type(exc).__name__}: {exc}); expected a mesh trimesh reads (STL, OBJ, PLY, ...)"
        ) from None
    if len(verts) == 0 or not np.all(np.isfinite(verts)):
        raise FileFormatError(
            f"{shown_path(urdf_path)}: {where}: mesh {filename!r} has no finite vertices"
        )
    return verts * np.asarray(scale, dtype=float)
