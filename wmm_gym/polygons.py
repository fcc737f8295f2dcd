"""Validation of the polygons read from robot and problem files (footprints, obstacles).

The collision test (:mod:`wmm_gym.geometry.collision`) takes every footprint and obstacle as a
simple polygon, convex where it uses separating axes, given counter-clockwise. A file can spell
many things that are not that: a star whose edges cross (its turns all go the same way, so a
turn-sign test alone accepts it), a bow-tie, the first vertex repeated at the end, a vertex on
the straight line through its neighbours or one where the boundary doubles back, three points in
a row. :func:`check_polygon` refuses each of these with a message naming the vertex or the edges
at fault and returns the accepted polygon counter-clockwise.

Tolerances are relative to the polygon's size ``s`` (the diagonal of its bounding box): two
vertices are the same if they are within ``1e-12 s``; a vertex is collinear with its neighbours
if the sine of its turn is at most ``1e-9``; two edges touch if a vertex of one is within
``1e-12 s`` of the other. Edges ``i`` run from vertex ``i`` to vertex ``i + 1`` (the last one back
to vertex 0); indices in messages count from 0 in the order given.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PolygonError", "check_polygon", "signed_area"]

_REL_DIST = 1e-12
_SIN_COLLINEAR = 1e-9


class PolygonError(ValueError):
    """A polygon is not simple, or not convex where convexity is required.

    ``str(error)`` is one clause saying why (for a loader to put after the field and value).
    ``vertex`` is the index of the offending vertex or None, ``edges`` the pair of crossing
    edges or None.
    """

    def __init__(self, reason: str, *, vertex: int | None = None, edges=None):
        super().__init__(reason)
        self.reason = reason
        self.vertex = vertex
        self.edges = None if edges is None else (int(edges[0]), int(edges[1]))


def signed_area(vertices) -> float:
    """Shoelace area (m^2) of a closed polygon ``(n, 2)``: positive counter-clockwise."""
    p = np.asarray(vertices, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _fmt(p) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g})"


def _edge(i: int, n: int) -> str:
    return f"edge {i} (vertex {i} -> {(i + 1) % n})"


def _as_vertices(vertices) -> np.ndarray:
    try:
        p = np.array(vertices, dtype=float)
    except (TypeError, ValueError):
        raise PolygonError("a list of [x, y] vertices") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise PolygonError(f"a list of [x, y] vertices, not an array of shape {p.shape}")
    if len(p) < 3:
        raise PolygonError(f"at least 3 vertices, not {len(p)}")
    bad = np.flatnonzero(~np.all(np.isfinite(p), axis=1))
    if bad.size:
        raise PolygonError(f"finite coordinates; vertex {bad[0]} is {p[bad[0]].tolist()}",
                           vertex=int(bad[0]))
    return p


def _check_repeats(p: np.ndarray, tol: float) -> None:
    n = len(p)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    i, j = np.nonzero(np.triu(d <= tol, k=1))
    if i.size:
        i, j = int(i[0]), int(j[0])
        hint = " (do not close the polygon by repeating the first vertex)" if (i, j) == (0, n - 1)\
            else ""
        raise PolygonError(f"distinct vertices; vertex {j} {_fmt(p[j])} repeats vertex {i}{hint}",
                           vertex=j)


def _turns(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cross and dot products of the edges into and out of every vertex, shape ``(n,)`` each."""
    e_in = p - np.roll(p, 1, axis=0)
    e_out = np.roll(p, -1, axis=0) - p
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    dot = np.sum(e_in * e_out, axis=1)
    return cross, dot


def _check_collinear(p: np.ndarray, cross: np.ndarray, dot: np.ndarray) -> None:
    n = len(p)
    e_in = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1)
    e_out = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    flat = np.flatnonzero(np.abs(cross) <= _SIN_COLLINEAR * e_in * e_out)
    if flat.size:
        k = int(flat[0])
        a, b = (k - 1) % n, (k + 1) % n
        how = ("the boundary doubles back there" if dot[k] < 0
               else "it lies on the straight edge between them")
        raise PolygonError(f"no collinear-degenerate vertex; vertex {k} {_fmt(p[k])} is "
                           f"collinear with vertices {a} and {b} ({how})", vertex=k)


def _orient(a, b, c, tol: float) -> np.ndarray:
    """Sign (-1, 0, +1) of the turn a -> b -> c, zero when c is within ``tol`` of line ab."""
    cr = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) \
        - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
    length = np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1])
    return np.where(np.abs(cr) <= tol * length, 0, np.sign(cr)).astype(int)


def _on_segment(a, b, c, tol: float) -> np.ndarray:
    """Whether c (collinear with segment ab) lies within the segment's box grown by tol."""
    lo = np.minimum(a, b) - tol
    hi = np.maximum(a, b) + tol
    return np.all((c >= lo) & (c <= hi), axis=-1)


def _crossings(p: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``i < j``, of non-adjacent edges that cross or touch, in order.

    Returns the two edge indices and whether each pair crosses properly (else it touches).
    """
    n = len(p)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # edges 0 and n-1 share vertex 0
    i, j = i[keep], j[keep]
    a, b = p[i], p[(i + 1) % n]
    c, d = p[j], p[(j + 1) % n]
    o1, o2 = _orient(a, b, c, tol), _orient(a, b, d, tol)
    o3, o4 = _orient(c, d, a, tol), _orient(c, d, b, tol)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    hit = proper.copy()
    hit |= (o1 == 0) & _on_segment(a, b, c, tol)
    hit |= (o2 == 0) & _on_segment(a, b, d, tol)
    hit |= (o3 == 0) & _on_segment(c, d, a, tol)
    hit |= (o4 == 0) & _on_segment(c, d, b, tol)
    return i[hit], j[hit], proper[hit]


def _meeting_point(a, b, c, d) -> np.ndarray:
    """A point common to segments ab and cd (their crossing, or a touching endpoint)."""
    r, s = b - a, d - c
    den = r[0] * s[1] - r[1] * s[0]
    if den != 0.0:
        t = ((c[0] - a[0]) * s[1] - (c[1] - a[1]) * s[0]) / den
        if 0.0 <= t <= 1.0:
            return a + t * r
    ends = np.array([a, b, c, d])
    other = [(c, d), (c, d), (a, b), (a, b)]
    dist = [_point_segment_distance(e, *seg) for e, seg in zip(ends, other, strict=True)]
    return ends[int(np.argmin(dist))]


def _point_segment_distance(x, a, b) -> float:
    ab = b - a
    t = np.clip(np.dot(x - a, ab) / max(np.dot(ab, ab), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(x - (a + t * ab)))


def _check_simple(p: np.ndarray, tol: float) -> None:
    n = len(p)
    ii, jj, proper = _crossings(p, tol)
    if ii.size:
        i, j = int(ii[0]), int(jj[0])
        at = _meeting_point(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n])
        how = "cross" if proper[0] else "touch"
        raise PolygonError(f"a simple polygon; {_edge(i, n)} and {_edge(j, n)} "
                           f"{how} at {_fmt(at)}", edges=(i, j))


def check_polygon(vertices, *, convex: bool) -> np.ndarray:
    """Check that ``vertices`` spell a simple (and, if asked, convex) polygon.

    Parameters
    ----------
    vertices : array_like, shape (n, 2)
        The polygon's vertices in order (either orientation), the first not repeated at the end.
    convex : bool
        Also require every turn to go the same way (a convex polygon).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        A new float array of the vertices counter-clockwise: the input order if it already is,
        else reversed (``vertices[::-1]``).

    Raises
    ------
    PolygonError
        A ``ValueError`` saying which vertex or edges are at fault, checked in this order: fewer
        than 3 vertices or non-finite coordinates; a repeated vertex; a vertex collinear with its
        neighbours (on a straight edge, or where the boundary doubles back); two non-adjacent
        edges that cross or touch; with ``convex``, a reflex vertex. A polygon that passes has
        positive area (it is simple), so degenerate and zero-area inputs fail one of these.
    """
    p = _as_vertices(vertices)
    n = len(p)
    size = float(np.hypot(*(p.max(axis=0) - p.min(axis=0))))
    tol = _REL_DIST * size
    _check_repeats(p, tol)
    cross, dot = _turns(p)
    _check_collinear(p, cross, dot)
    _check_simple(p, tol)
    area = signed_area(p)  # non-zero: a simple polygon encloses a region
    if convex:
        reflex = np.flatnonzero(cross * np.sign(area) < 0)
        if reflex.size:
            k = int(reflex[0])
            raise PolygonError(f"a convex polygon; the boundary turns the other way at vertex {k} "
                               f"{_fmt(p[k])} (between vertices {(k - 1) % n} and {(k + 1) % n})",
                               vertex=k)
    return p if area > 0 else p[::-1].copy()
