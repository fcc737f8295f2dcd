"""check_polygon against shapely: validity and simplicity of the ring, convexity by the hull.

Random polygons on a small integer grid make repeated vertices, collinear vertices, touching
and crossing edges frequent and decidable exactly (integer arithmetic), so the expected answer
never depends on a tolerance; random float polygons away from degeneracy check the same in
general position. Stars, bow-ties and a pentagram are checked by name.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LinearRing, LineString, Polygon

from wmm_gym.polygons import PolygonError, check_polygon, signed_area

PENTAGRAM = [[6.25, 3.25], [5.368, 0.536], [7.677, 2.214], [4.823, 2.214], [7.132, 0.536]]


def _has_repeat(p: np.ndarray) -> bool:
    return len({tuple(v) for v in p.tolist()}) < len(p)


def _has_collinear_int(p: np.ndarray) -> bool:
    """Exact integer test: some vertex on the line through its two neighbours."""
    a, b, c = np.roll(p, 1, axis=0), p, np.roll(p, -1, axis=0)
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - b[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - b[:, 0])
    return bool(np.any(cross == 0))


def _shapely_simple(p: np.ndarray) -> bool:
    return bool(Polygon(p).is_valid and LinearRing(p).is_simple)


def _shapely_convex(p: np.ndarray) -> bool:
    poly = Polygon(p)
    return bool(np.isclose(poly.convex_hull.area, poly.area, rtol=1e-12, atol=0.0))


def _assert_ccw_of(out: np.ndarray, p: np.ndarray) -> None:
    assert LinearRing(out).is_ccw
    assert np.array_equal(out, p) or np.array_equal(out, p[::-1])
    assert signed_area(out) == pytest.approx(Polygon(p).area, rel=1e-12)


grid_polygons = st.integers(3, 9).flatmap(
    lambda n: st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5)), min_size=n, max_size=n)
)


def _grid_polygon_against_shapely(verts, convex):
    p = np.array(verts, dtype=float)
    if _has_repeat(p):
        expected = "repeats"
    elif _has_collinear_int(p):
        expected = "collinear"
    elif not _shapely_simple(p):
        expected = "a simple polygon"
    elif convex and not _shapely_convex(p):
        expected = "a convex polygon"
    else:
        expected = None
    if expected is None:
        _assert_ccw_of(check_polygon(p, convex=convex), p)
    else:
        with pytest.raises(PolygonError, match=expected):
            check_polygon(p, convex=convex)


_GRID = given(grid_polygons, st.booleans())
test_grid_polygons_against_shapely = settings(max_examples=150)(
    _GRID(_grid_polygon_against_shapely)
)
#: the same oracle on 600 polygons of the grid (slow: about 4 times the default run's)
test_grid_polygons_against_shapely_exhaustive = pytest.mark.slow(
    settings(max_examples=600)(_GRID(_grid_polygon_against_shapely))
)


def _well_conditioned(p: np.ndarray, gap: float = 1e-4) -> bool:
    """No near-repeat, near-collinear vertex or near-touch, so shapely's exact answer is ours."""
    n = len(p)
    e = np.roll(p, -1, axis=0) - p
    if np.min(np.linalg.norm(e, axis=1)) < gap:
        return False
    ein = np.roll(e, 1, axis=0)
    sine = np.abs(ein[:, 0] * e[:, 1] - ein[:, 1] * e[:, 0]) / (
        np.linalg.norm(ein, axis=1) * np.linalg.norm(e, axis=1))
    if np.min(sine) < gap:
        return False
    segs = [LineString([p[i], p[(i + 1) % n]]) for i in range(n)]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if not segs[i].crosses(segs[j]) and segs[i].distance(segs[j]) < gap:
                return False
    return True


coords = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


def _float_polygon_against_shapely(verts, convex):
    p = np.array(verts)
    assume(_well_conditioned(p))
    ok = _shapely_simple(p) and (not convex or _shapely_convex(p))
    if ok:
        _assert_ccw_of(check_polygon(p, convex=convex), p)
    else:
        with pytest.raises(PolygonError):
            check_polygon(p, convex=convex)


_FLOAT = given(st.integers(3, 8).flatmap(
    lambda n: st.lists(st.tuples(coords, coords), min_size=n, max_size=n)), st.booleans())
test_float_polygons_against_shapely = settings(max_examples=100)(
    _FLOAT(_float_polygon_against_shapely)
)
#: the same oracle on 400 polygons (slow)
test_float_polygons_against_shapely_exhaustive = pytest.mark.slow(
    settings(max_examples=400)(_FLOAT(_float_polygon_against_shapely))
)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_convex_polygons_accepted_in_both_orientations(seed):
    rng = np.random.default_rng(seed)
    n = rng.integers(3, 12)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    assume(np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) > 1e-3)
    r = rng.uniform(0.1, 5.0)
    p = np.c_[r * np.cos(ang), r * np.sin(ang)] + rng.uniform(-5, 5, 2)
    p = np.roll(p, rng.integers(n), axis=0)
    assert _shapely_convex(p)
    for q in (p, p[::-1]):
        out = check_polygon(q, convex=True)
        _assert_ccw_of(out, q)
        assert np.array_equal(out, p)


def _star(n: int, k: int) -> np.ndarray:
    t = 2 * np.pi * k * np.arange(n) / n
    return np.c_[np.cos(t), np.sin(t)]


@pytest.mark.parametrize("n,k", [(5, 2), (7, 2), (7, 3), (8, 3), (9, 4)])
@pytest.mark.parametrize("convex", [True, False])
def test_star_polygons_refused_naming_crossing_edges(n, k, convex):
    p = _star(n, k)
    assert not _shapely_simple(p)
    with pytest.raises(PolygonError, match="a simple polygon") as exc:
        check_polygon(p, convex=convex)
    i, j = exc.value.edges
    seg = [LineString([p[m], p[(m + 1) % n]]) for m in (i, j)]
    assert seg[0].crosses(seg[1])


def test_pentagram_of_issue_11_refused():
    assert not _shapely_simple(np.array(PENTAGRAM))
    with pytest.raises(PolygonError, match=r"edge 0 .* and edge 2 .* cross at \(5\.91"):
        check_polygon(PENTAGRAM, convex=True)
    with pytest.raises(PolygonError, match="cross"):
        check_polygon(PENTAGRAM, convex=False)


@pytest.mark.parametrize("bowtie", [
    [[0, 0], [1, 1], [1, 0], [0, 1]],
    [[0, 0], [2, 0], [0, 1], [2, 1]],
    [[0, 0], [4, 0], [4, 2], [2, -1], [0, 2]],
])
def test_bow_ties_refused(bowtie):
    assert not _shapely_simple(np.array(bowtie, float))
    with pytest.raises(PolygonError, match="cross"):
        check_polygon(bowtie, convex=False)


def test_touching_vertex_refused():
    p = [[0, 0], [2, 0], [2, 2], [1, 0], [0, 2]]  # vertex 3 on edge 0
    assert not _shapely_simple(np.array(p, float))
    with pytest.raises(PolygonError, match=r"edge 0 .* edge 2 .* touch at \(1, 0\)"):
        check_polygon(p, convex=False)


def test_repeated_and_closing_vertices_refused():
    with pytest.raises(PolygonError, match="vertex 3 .* repeats vertex 0 .*first vertex"):
        check_polygon([[0, 0], [1, 0], [1, 1], [0, 0]], convex=True)
    with pytest.raises(PolygonError, match="vertex 2 .* repeats vertex 1") as exc:
        check_polygon([[0, 0], [1, 0], [1, 0], [1, 1]], convex=False)
    assert exc.value.vertex == 2


def test_collinear_vertices_refused():
    with pytest.raises(PolygonError, match="vertex 1 .* straight edge") as exc:
        check_polygon([[0, 0], [1, 0], [2, 0], [1, 1]], convex=True)
    assert exc.value.vertex == 1
    with pytest.raises(PolygonError, match="vertex 1 .* doubles back"):
        check_polygon([[0, 0], [2, 0], [1, 0], [1, 1]], convex=False)
    with pytest.raises(PolygonError, match="collinear"):
        check_polygon([[0, 0], [1, 1], [3, 3]], convex=False)


def test_reflex_vertex_named():
    p = [[0, 0], [2, 0], [2, 2], [1, 0.5], [0, 2]]
    assert _shapely_simple(np.array(p)) and not _shapely_convex(np.array(p))
    with pytest.raises(PolygonError, match="convex polygon; .* vertex 3 \\(1, 0.5\\)") as exc:
        check_polygon(p, convex=True)
    assert exc.value.vertex == 3
    _assert_ccw_of(check_polygon(p, convex=False), np.array(p, float))


@pytest.mark.parametrize("bad,match", [
    ([[0, 0], [1, 0]], "at least 3 vertices"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "shape"),
    ([[0, 0], [1, np.nan], [0, 1]], "finite.*vertex 1"),
    ("abc", "vertices"),
])
def test_malformed_input(bad, match):
    with pytest.raises(PolygonError, match=match):
        check_polygon(bad, convex=False)


def test_tiny_polygon_is_scale_free():
    p = np.array([[0, 0], [1, 0], [0.5, 1.0]]) * 1e-6
    _assert_ccw_of(check_polygon(p, convex=True), p)


@pytest.mark.parametrize("flat,match", [
    ([[0, 0], [0, 0], [0, 0]], "repeats"),
    ([[0, 0], [1, 0], [3, 0]], "collinear"),
    ([[0, 0], [2, 0], [1, 0], [3, 0]], "collinear"),
])
def test_zero_area_inputs_refused(flat, match):
    assert Polygon(flat).area == 0.0
    with pytest.raises(PolygonError, match=match):
        check_polygon(flat, convex=False)


def test_far_from_the_origin_still_decided():
    p = np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float) + 1e5
    _assert_ccw_of(check_polygon(p, convex=True), p)
    with pytest.raises(PolygonError, match="cross"):
        check_polygon(p[[0, 2, 1, 3]], convex=False)
