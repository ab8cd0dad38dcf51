"""Case tables and properties for :mod:`nlosloc.sim.geometry`."""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nlosloc.sim.geometry import (
    GeometryError,
    as_points,
    cross2,
    mirror_point,
    offset_polyline,
    point_in_polygon,
    point_segment_distance,
    polygon_signed_area,
    ray_cast,
    segment_blocked,
    segment_hits,
    wrap_angle,
)

PI = math.pi
SQ2 = math.sqrt(2.0)

# --------------------------------------------------------------------------- as_points


@pytest.mark.parametrize(
    ("x", "expected"),
    [
        ([1.0, 2.0], [[1.0, 2.0]]),
        ((3, -4), [[3.0, -4.0]]),
        ([[0, 0], [1, 2], [3, 4]], [[0.0, 0.0], [1.0, 2.0], [3.0, 4.0]]),
        (np.zeros((0, 2)), np.zeros((0, 2))),
    ],
)
def test_as_points_valid(x, expected):
    out = as_points(x)
    assert out.dtype == np.float64
    assert out.ndim == 2
    assert out.shape[1] == 2
    np.testing.assert_array_equal(out, np.asarray(expected, dtype=float).reshape(-1, 2))


@pytest.mark.parametrize(
    ("x", "name", "match"),
    [
        ([1.0, 2.0, 3.0], "points", r"^points: expected \(N, 2\) points, got shape \(3,\)$"),
        (np.zeros((4, 3)), "walls", r"^walls: expected \(N, 2\) points, got shape \(4, 3\)$"),
        (
            np.zeros((2, 2, 2)),
            "grid",
            r"^grid: expected \(N, 2\) points, got shape \(2, 2, 2\)$",
        ),
        ([], "points", r"^points: expected \(N, 2\) points, got shape \(0,\)$"),
        ([[0.0, np.nan]], "source", r"^source: expected finite coordinates, got NaN or inf$"),
        ([[0.0, 1.0], [np.inf, 1.0]], "mic", r"^mic: expected finite coordinates, got NaN or inf$"),
        ([-np.inf, 0.0], "points", r"^points: expected finite coordinates"),
    ],
)
def test_as_points_errors(x, name, match):
    with pytest.raises(GeometryError, match=match):
        as_points(x, name=name)


def test_geometry_error_is_value_error():
    with pytest.raises(ValueError, match="expected finite"):
        as_points([np.nan, 0.0])


# --------------------------------------------------------------------------- wrap_angle


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),
        (3.0 * PI, PI),
        (-3.0 * PI, PI),
        (5.0 * PI, PI),
        (2.0 * PI, 0.0),
        (-2.0 * PI, 0.0),
        (PI / 2, PI / 2),
        (-PI / 2, -PI / 2),
        (PI + 0.1, -PI + 0.1),
        (-PI - 0.1, PI - 0.1),
        (PI - 0.1, PI - 0.1),
        (-PI + 0.1, -PI + 0.1),
        (7.0, 7.0 - 2.0 * PI),
        (-7.0, -7.0 + 2.0 * PI),
        (100.0, 100.0 - 32.0 * PI),
    ],
)
def test_wrap_angle_table(a, expected):
    w = float(wrap_angle(a))
    assert -PI < w <= PI
    assert w == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("a", [PI, -PI, 3.0 * PI, -3.0 * PI])
def test_wrap_angle_pi_boundary_is_exactly_plus_pi(a):
    assert float(wrap_angle(a)) == PI


def test_wrap_angle_vectorised_keeps_shape():
    a = np.array([[0.0, PI], [-PI, 1.5 * PI]])
    w = wrap_angle(a)
    assert w.shape == (2, 2)
    np.testing.assert_allclose(w, [[0.0, PI], [PI, -0.5 * PI]], atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False))
def test_wrap_angle_property(a):
    w = float(wrap_angle(a))
    assert -PI < w <= PI
    # same direction: differs by a whole number of turns
    turns = (a - w) / (2.0 * PI)
    assert turns == pytest.approx(round(turns), abs=1e-9)


# --------------------------------------------------------------------------- cross2


@pytest.mark.parametrize(
    ("u", "v", "expected"),
    [
        ([1.0, 0.0], [0.0, 1.0], 1.0),
        ([0.0, 1.0], [1.0, 0.0], -1.0),
        ([2.0, 3.0], [4.0, 6.0], 0.0),
        ([1.0, 2.0], [3.0, -1.0], -7.0),
    ],
)
def test_cross2(u, v, expected):
    assert float(cross2(u, v)) == expected


# --------------------------------------------------------------------------- segment_hits

# (p, q, a, b, hit, s) with s None where the pair is parallel (s is NaN)
SEGMENT_CASES = {
    "proper crossing": ((0, 0), (2, 0), (1, -1), (1, 1), True, 0.5),
    "proper crossing at a quarter": ((0, 0), (4, 0), (1, -1), (1, 3), True, 0.25),
    "oblique crossing": ((0, 0), (4, 4), (0, 2), (2, 0), True, 0.25),
    "reversed face direction": ((0, 0), (2, 0), (1, 1), (1, -1), True, 0.5),
    "miss beyond face end": ((0, 0), (2, 0), (1, 0.5), (1, 2), False, 0.5),
    "miss beyond probe end": ((0, 0), (2, 0), (3, -1), (3, 1), False, 1.5),
    "miss before probe start": ((0, 0), (2, 0), (-1, -1), (-1, 1), False, -0.5),
    "T-junction on face start": ((0, 0), (2, 0), (1, 0), (1, 1), True, 0.5),
    "T-junction on face end": ((0, 0), (2, 0), (1, -1), (1, 0), True, 0.5),
    "probe starts on face": ((1, 0), (3, 0), (1, -1), (1, 1), False, 0.0),
    "probe ends on face": ((-1, 0), (1, 0), (1, -1), (1, 1), False, 1.0),
    "probe starts on face end point": ((1, 0), (3, 2), (1, 0), (1, 1), False, 0.0),
    "probe ends on face end point": ((0, 0), (1, 1), (1, 1), (2, 1), False, 1.0),
    "collinear overlapping": ((0, 0), (2, 0), (1, 0), (3, 0), False, None),
    "collinear contained": ((0, 0), (4, 0), (1, 0), (2, 0), False, None),
    "collinear disjoint": ((0, 0), (1, 0), (2, 0), (3, 0), False, None),
    "parallel disjoint": ((0, 0), (2, 0), (0, 1), (2, 1), False, None),
    "parallel opposite direction": ((0, 0), (2, 2), (1, 0), (0, -1), False, None),
    "grazing along the whole face": ((0, 0), (2, 0), (0, 0), (2, 0), False, None),
    "grazing along a longer face": ((0, 0), (2, 0), (-1, 0), (3, 0), False, None),
    "crossing at face corner (start)": ((0, -1), (2, 1), (1, 0), (1, 1), True, 0.5),
    "crossing at face corner (end)": ((0, -1), (2, 1), (2, 0), (1, 0), True, 0.5),
    "crossing at a sloped face corner": ((0, 3), (3, 0), (1, 2), (5, 4), True, 1.0 / 3.0),
}


@pytest.mark.parametrize(
    ("p", "q", "a", "b", "hit", "s"), list(SEGMENT_CASES.values()), ids=list(SEGMENT_CASES)
)
def test_segment_hits_table(p, q, a, b, hit, s):
    h, frac = segment_hits(p, q, [a], [b])
    assert h.shape == (1,)
    assert frac.shape == (1,)
    assert bool(h[0]) is hit
    if s is None:
        assert np.isnan(frac[0])
    else:
        assert frac[0] == pytest.approx(s, abs=1e-12)
    assert segment_blocked(p, q, [a], [b]) is hit
    # swapping the probe's direction mirrors s and does not change the verdict
    h2, frac2 = segment_hits(q, p, [a], [b])
    assert bool(h2[0]) is hit
    if s is not None:
        assert frac2[0] == pytest.approx(1.0 - s, abs=1e-12)


def test_segment_hits_corner_counts_both_faces():
    # two faces meeting at (1, 0); the probe passes exactly through the corner
    a = [(1, 0), (1, 0), (3, 3)]
    b = [(1, 1), (2, 0), (4, 4)]
    h, s = segment_hits((0, -1), (2, 1), a, b)
    np.testing.assert_array_equal(h, [True, True, False])
    np.testing.assert_allclose(s[:2], [0.5, 0.5], atol=1e-12)
    assert np.isnan(s[2])  # parallel to the probe


def test_segment_hits_vectorised_table():
    a = np.array([(1, -1), (3, -1), (1, 0), (0.5, 0.0), (1.5, 1.0)], dtype=float)
    b = np.array([(1, 1), (3, 1), (2, 0), (0.5, 2.0), (1.5, 0.0)], dtype=float)
    h, s = segment_hits((0, 0), (2, 0), a, b)
    np.testing.assert_array_equal(h, [True, False, False, True, True])
    np.testing.assert_allclose(s[[0, 1, 3, 4]], [0.5, 1.5, 0.25, 0.75], atol=1e-12)
    assert np.isnan(s[2])


@pytest.mark.parametrize(
    ("p", "end_tol", "hit"),
    [
        # p is 1 um before the face at x = 1: crossing at 1e-6 m from p
        ((1.0 - 1e-6, 0.0), 1e-9, True),
        ((1.0 - 1e-6, 0.0), 1e-5, False),
        ((1.0 - 1e-6, 0.0), 0.0, True),
        # p is 0.5 nm before the face: inside the default tolerance
        ((1.0 - 5e-10, 0.0), 1e-9, False),
        # p exactly on the face never counts, even with zero tolerance
        ((1.0, 0.0), 0.0, False),
    ],
)
def test_segment_hits_end_tol(p, end_tol, hit):
    h, _ = segment_hits(p, (3.0, 0.0), [(1.0, -1.0)], [(1.0, 1.0)], end_tol=end_tol)
    assert bool(h[0]) is hit
    assert segment_blocked(p, (3.0, 0.0), [(1.0, -1.0)], [(1.0, 1.0)], end_tol=end_tol) is hit


@pytest.mark.parametrize(
    ("q", "end_tol", "hit"),
    [
        ((1.0 + 1e-6, 0.0), 1e-9, True),
        ((1.0 + 1e-6, 0.0), 1e-5, False),
        ((1.0 + 5e-10, 0.0), 1e-9, False),
        ((1.0, 0.0), 0.0, False),
    ],
)
def test_segment_hits_end_tol_at_q(q, end_tol, hit):
    h, _ = segment_hits((-2.0, 0.0), q, [(1.0, -1.0)], [(1.0, 1.0)], end_tol=end_tol)
    assert bool(h[0]) is hit


@pytest.mark.parametrize(
    ("a", "b"),
    [(np.zeros((0, 2)), np.zeros((0, 2))), ([], [])],
)
def test_segment_blocked_no_faces(a, b):
    assert segment_blocked((0, 0), (1, 1), a, b) is False


def test_segment_blocked_any_face():
    a = [(5, 5), (1, -1)]
    b = [(6, 6), (1, 1)]
    assert segment_blocked((0, 0), (2, 0), a, b) is True
    assert segment_blocked((0, 0), (0.5, 0), a, b) is False


def _orient(a, b, c):
    """Exact orientation sign of the triangle a, b, c (rational arithmetic)."""
    ax, ay = (Fraction(v) for v in a)
    bx, by = (Fraction(v) for v in b)
    cx, cy = (Fraction(v) for v in c)
    d = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return (d > 0) - (d < 0)


def _line_distance(p, a, b):
    """Distance from p to the infinite line through a and b (float)."""
    e = np.subtract(b, a)
    return abs(float(cross2(e, np.subtract(p, a)))) / float(np.hypot(*e))


coord = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord)


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(p=point, q=point, a=point, b=point)
def test_segment_hits_matches_ccw_predicate(p, q, a, b):
    assume(math.dist(p, q) > 1e-3 and math.dist(a, b) > 1e-3)
    # generic configuration: no end point on (or very near) the other segment's line
    margin = 1e-6
    assume(_line_distance(a, p, q) > margin and _line_distance(b, p, q) > margin)
    assume(_line_distance(p, a, b) > margin and _line_distance(q, a, b) > margin)
    expected = _orient(p, q, a) * _orient(p, q, b) < 0 and _orient(a, b, p) * _orient(a, b, q) < 0
    hit, s = segment_hits(p, q, [a], [b])
    assert bool(hit[0]) is expected
    assert segment_blocked(p, q, [a], [b]) is expected
    if expected:
        x = np.asarray(p) + s[0] * (np.subtract(q, p))
        assert _line_distance(x, a, b) < 1e-9
        assert 0.0 < s[0] < 1.0


# --------------------------------------------------------------------------- ray_cast


def _box(x0, y0, x1, y1):
    corners = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=float)
    return corners, np.roll(corners, -1, axis=0)


RAY_CASES = {
    "nearest of several": (
        (0, 0),
        0.0,
        [(3, -1), (1, -1), (2, -1), (-1, -1)],
        [(3, 1), (1, 1), (2, 1), (-1, 1)],
        np.inf,
        1.0,
    ),
    "through segment end point (u=0)": ((0, 0), 0.0, [(2, 0)], [(2, 1)], np.inf, 2.0),
    "through segment end point (u=1)": ((0, 0), 0.0, [(2, -1)], [(2, 0)], np.inf, 2.0),
    "diagonal through end point": ((0, 0), PI / 4, [(1, 1)], [(1, 2)], np.inf, SQ2),
    "diagonal through far end point": ((0, 0), PI / 4, [(2, 1)], [(1, 1)], np.inf, SQ2),
    "collinear with segment": ((0, 0), 0.0, [(1, 0)], [(3, 0)], np.inf, np.inf),
    "collinear, nearer face crossed": (
        (0, 0),
        0.0,
        [(1, 0), (4, -1)],
        [(3, 0), (4, 1)],
        np.inf,
        4.0,
    ),
    "pointing away": ((0, 0), PI, [(1, -1)], [(1, 1)], np.inf, np.inf),
    "pointing away, hit behind ignored": (
        (0, 0),
        PI,
        [(1, -1), (-3, -1)],
        [(1, 1), (-3, 1)],
        np.inf,
        3.0,
    ),
    "passes beside the segment": ((0, 0), PI / 2, [(1, -1)], [(1, 1)], np.inf, np.inf),
    "beyond max_range": ((0, 0), 0.0, [(5, -1)], [(5, 1)], 4.0, np.inf),
    "exactly at max_range": ((0, 0), 0.0, [(5, -1)], [(5, 1)], 5.0, 5.0),
    "within max_range": ((0, 0), 0.0, [(5, -1)], [(5, 1)], 6.0, 5.0),
    "origin on segment is not a hit": (
        (1, 0),
        0.0,
        [(1, -1), (4, -1)],
        [(1, 1), (4, 1)],
        np.inf,
        3.0,
    ),
    "offset origin, oblique": ((1, 1), math.atan2(3, 4), [(5, 0)], [(5, 10)], np.inf, 5.0),
}


@pytest.mark.parametrize(
    ("origin", "angle", "a", "b", "max_range", "expected"),
    list(RAY_CASES.values()),
    ids=list(RAY_CASES),
)
def test_ray_cast_table(origin, angle, a, b, max_range, expected):
    r = ray_cast(origin, angle, a, b, max_range=max_range)
    assert r.shape == (1,)
    if np.isinf(expected):
        assert np.isinf(r[0])
    else:
        assert r[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_ray_cast_many_angles_inside_box():
    a, b = _box(-1.0, -2.0, 3.0, 2.0)
    angles = np.array(
        [
            0.0,
            PI / 2,
            PI,
            -PI / 2,
            PI / 4,
            3 * PI / 4,
            -PI / 4,
            math.atan2(2, 3),
            math.atan2(-1, -1),
        ]
    )
    expected = [3.0, 2.0, 1.0, 2.0, 2.0 * SQ2, SQ2, 2.0 * SQ2, math.sqrt(13.0), SQ2]
    r = ray_cast((0.0, 0.0), angles, a, b)
    assert r.shape == angles.shape
    np.testing.assert_allclose(r, expected, rtol=1e-12, atol=1e-12)


def test_ray_cast_many_angles_with_max_range():
    a, b = _box(-1.0, -2.0, 3.0, 2.0)
    angles = np.array([0.0, PI / 2, PI, PI / 4])
    r = ray_cast((0.0, 0.0), angles, a, b, max_range=2.0)
    np.testing.assert_array_equal(r[[0, 3]], [np.inf, np.inf])
    np.testing.assert_allclose(r[[1, 2]], [2.0, 1.0], rtol=1e-12)


@pytest.mark.parametrize("angles", [0.0, [0.0, 1.0, 2.0], np.linspace(-PI, PI, 7)])
def test_ray_cast_no_segments(angles):
    r = ray_cast((0.0, 0.0), angles, np.zeros((0, 2)), np.zeros((0, 2)))
    assert r.shape == np.atleast_1d(angles).shape
    assert np.all(np.isinf(r))


def _ray_segment_distance(o, ang, a, b):
    """Independent ray/segment intersection by a 2x2 linear solve; None if degenerate."""
    d = np.array([math.cos(ang), math.sin(ang)])
    e = np.subtract(b, a)
    m = np.column_stack([d, -e])
    det = float(np.linalg.det(m))
    if abs(det) < 1e-6 * float(np.hypot(*e)):
        return None
    t, u = np.linalg.solve(m, np.subtract(a, o))
    return float(t), float(u)


@settings(max_examples=300, deadline=None)
@given(o=point, a=point, b=point, u0=st.floats(min_value=0.01, max_value=0.99))
def test_ray_cast_range_to_aimed_point(o, a, b, u0):
    assume(math.dist(a, b) > 1e-2)
    assume(_line_distance(o, a, b) > 1e-3)
    x = np.asarray(a) + u0 * np.subtract(b, a)
    ang = math.atan2(x[1] - o[1], x[0] - o[0])
    r = ray_cast(o, [ang], [a], [b])
    assert r[0] == pytest.approx(math.dist(o, x), rel=1e-9, abs=1e-9)
    # the hit point found by the ray is on the segment
    hit = np.asarray(o) + r[0] * np.array([math.cos(ang), math.sin(ang)])
    assert float(point_segment_distance(hit, a, b)[0]) < 1e-8


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(
    o=point,
    segs=st.lists(st.tuples(point, point), min_size=1, max_size=5),
    ang=st.floats(min_value=-PI, max_value=PI),
)
def test_ray_cast_matches_independent_solve(o, segs, ang):
    best = np.inf
    for a, b in segs:
        assume(math.dist(a, b) > 1e-2)
        sol = _ray_segment_distance(o, ang, a, b)
        if sol is None:
            assume(_line_distance(o, a, b) > 1e-3)  # near-parallel: only if clearly off-line
            continue
        t, u = sol
        # generic: the ray is not close to a segment end point nor the origin to the segment
        assume(min(abs(u), abs(u - 1.0)) > 1e-6 and abs(t) > 1e-6)
        if t > 0.0 and 0.0 <= u <= 1.0:
            best = min(best, t)
    a = [s[0] for s in segs]
    b = [s[1] for s in segs]
    r = ray_cast(o, ang, a, b)
    if np.isinf(best):
        assert np.isinf(r[0])
    else:
        assert r[0] == pytest.approx(best, rel=1e-7, abs=1e-9)


# --------------------------------------------------------------------------- mirror_point

MIRROR_CASES = {
    "x axis": ((1, 2), (0, 0), (1, 0), (1, -2)),
    "y axis": ((1, 2), (0, -3), (0, 5), (-1, 2)),
    "diagonal y=x": ((1, 2), (0, 0), (1, 1), (2, 1)),
    "vertical line x=3": ((1, 2), (3, -1), (3, 5), (5, 2)),
    "horizontal line y=-1": ((4, 3), (7, -1), (-2, -1), (4, -5)),
    "line y=x+1 (origin)": ((0, 0), (0, 1), (1, 2), (-1, 1)),
    "line y=x+1 (2, 0)": ((2, 0), (0, 1), (1, 2), (-1, 3)),
    "line x+y=2": ((0, 0), (2, 0), (0, 2), (2, 2)),
    "point on the line": ((2, 2), (0, 0), (1, 1), (2, 2)),
    "line given by far-apart points": ((1, 2), (-100, 0), (100, 0), (1, -2)),
}


@pytest.mark.parametrize(
    ("p", "a", "b", "expected"), list(MIRROR_CASES.values()), ids=list(MIRROR_CASES)
)
def test_mirror_point_table(p, a, b, expected):
    m = mirror_point(p, a, b)
    assert m.shape == (2,)
    np.testing.assert_allclose(m, expected, atol=1e-12)
    # order of the line's points does not matter
    np.testing.assert_allclose(mirror_point(p, b, a), expected, atol=1e-12)


def test_mirror_point_batch_keeps_shape():
    p = np.array([(1, 2), (0, 0), (-3, 5)], dtype=float)
    m = mirror_point(p, (0, 0), (1, 1))
    assert m.shape == (3, 2)
    np.testing.assert_allclose(m, [(2, 1), (0, 0), (5, -3)], atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(p=point, r=point, a=point, b=point)
def test_mirror_point_properties(p, r, a, b):
    assume(math.dist(a, b) > 1e-2)
    m = mirror_point(p, a, b)
    # involution
    np.testing.assert_allclose(mirror_point(m, a, b), p, atol=1e-9)
    # an isometry fixing the line: distances to the line's points are kept
    assert math.dist(m, a) == pytest.approx(math.dist(p, a), abs=1e-9)
    assert math.dist(m, b) == pytest.approx(math.dist(p, b), abs=1e-9)
    # and distances between mirrored points are kept
    mm = mirror_point(np.array([p, r]), a, b)
    assert math.dist(mm[0], mm[1]) == pytest.approx(math.dist(p, r), abs=1e-9)
    # same distance to the line, on the other side
    dp = float(cross2(np.subtract(b, a), np.subtract(p, a)))
    dm = float(cross2(np.subtract(b, a), np.subtract(m, a)))
    assert dm == pytest.approx(-dp, abs=1e-8)


# --------------------------------------------------------------------------- point_segment_distance


@pytest.mark.parametrize(
    ("p", "a", "b", "expected"),
    [
        ((0, 1), (-1, 0), (1, 0), 1.0),
        ((0, -2), (-1, 0), (1, 0), 2.0),
        ((3, 0), (-1, 0), (1, 0), 2.0),
        ((2, 1), (-1, 0), (1, 0), SQ2),
        ((-4, -4), (-1, 0), (1, 0), 5.0),
        ((0.5, 0), (-1, 0), (1, 0), 0.0),
        ((0, 0), (1, 1), (3, 3), SQ2),
        ((3, 4), (0, 0), (0, 0), 5.0),
        ((0, 0), (0, 2), (2, 0), SQ2),
    ],
)
def test_point_segment_distance_table(p, a, b, expected):
    d = point_segment_distance(p, [a], [b])
    assert d.shape == (1,)
    assert d[0] == pytest.approx(expected, abs=1e-12)


def test_point_segment_distance_vectorised():
    a = [(-1, 0), (5, 5), (0, 3)]
    b = [(1, 0), (6, 5), (0, 4)]
    np.testing.assert_allclose(
        point_segment_distance((0, 1), a, b), [1.0, math.hypot(5, 4), 2.0], atol=1e-12
    )


# --------------------------------------------------------------------------- point_in_polygon

SQUARE = [(0, 0), (2, 0), (2, 2), (0, 2)]
L_POLY = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]  # concave corner at (1, 1)
DIAMOND = [(0, -1), (1, 0), (0, 1), (-1, 0)]
EPS = 1e-9

PIP_CASES = {
    "square centre": (SQUARE, (1, 1), True),
    "square outside right": (SQUARE, (3, 1), False),
    "square outside left": (SQUARE, (-1, 1), False),
    "square outside above": (SQUARE, (1, 3), False),
    "square outside diagonal": (SQUARE, (3, 3), False),
    "square near corner inside": (SQUARE, (EPS, EPS), True),
    "square near corner outside x": (SQUARE, (-EPS, EPS), False),
    "square near corner outside y": (SQUARE, (EPS, -EPS), False),
    "square near far corner inside": (SQUARE, (2 - EPS, 2 - EPS), True),
    "square near far corner outside": (SQUARE, (2 + EPS, 2 - EPS), False),
    "L lower arm": (L_POLY, (1.5, 0.5), True),
    "L upper arm": (L_POLY, (0.5, 1.5), True),
    "L joint": (L_POLY, (0.5, 0.5), True),
    "L notch": (L_POLY, (1.5, 1.5), False),
    "L far outside": (L_POLY, (3, 3), False),
    "L left of upper arm": (L_POLY, (-0.1, 1.5), False),
    "L near concave corner, in upper arm": (L_POLY, (1 - EPS, 1 + EPS), True),
    "L near concave corner, in lower arm": (L_POLY, (1 + EPS, 1 - EPS), True),
    "L near concave corner, in notch": (L_POLY, (1 + EPS, 1 + EPS), False),
    "L near concave corner, inside": (L_POLY, (1 - EPS, 1 - EPS), True),
    "L at vertex height, right of notch": (L_POLY, (2.5, 1.0), False),
    "diamond centre (ray through vertex)": (DIAMOND, (0, 0), True),
    "diamond left (ray through two vertices)": (DIAMOND, (-0.5, 0), True),
    "diamond outside right of vertex": (DIAMOND, (1.5, 0), False),
    "diamond outside left of vertex": (DIAMOND, (-1.5, 0), False),
    "diamond near top vertex inside": (DIAMOND, (0, 1 - EPS), True),
    "diamond near top vertex outside": (DIAMOND, (0, 1 + EPS), False),
}


@pytest.mark.parametrize(("poly", "p", "inside"), list(PIP_CASES.values()), ids=list(PIP_CASES))
def test_point_in_polygon_table(poly, p, inside):
    assert point_in_polygon(p, poly) is inside
    # either orientation
    assert point_in_polygon(p, poly[::-1]) is inside
    # any starting vertex
    assert point_in_polygon(p, poly[2:] + poly[:2]) is inside


# --------------------------------------------------------------------------- polygon_signed_area


@pytest.mark.parametrize(
    ("poly", "area"),
    [
        (SQUARE, 4.0),
        (SQUARE[::-1], -4.0),
        (L_POLY, 3.0),
        (L_POLY[::-1], -3.0),
        (DIAMOND, 2.0),
        ([(0, 0), (4, 0), (0, 3)], 6.0),
        ([(1, 1), (1, 1 + 3), (1 - 4, 1)], 6.0),
    ],
)
def test_polygon_signed_area(poly, area):
    assert polygon_signed_area(poly) == pytest.approx(area, abs=1e-12)


# --------------------------------------------------------------------------- offset_polyline


def _assert_same_vertex_set(poly, expected):
    poly = np.asarray(poly)
    expected = np.asarray(expected, dtype=float)
    assert poly.shape == expected.shape
    for v in expected:
        assert np.min(np.hypot(*(poly - v).T)) < 1e-12, v


@pytest.mark.parametrize(
    ("points", "thickness", "expected_vertices"),
    [
        ([(0, 0), (4, 0)], 0.2, [(0, 0.1), (4, 0.1), (4, -0.1), (0, -0.1)]),
        ([(4, 0), (0, 0)], 0.2, [(0, 0.1), (4, 0.1), (4, -0.1), (0, -0.1)]),
        ([(1, 1), (1, 3)], 0.5, [(0.75, 1), (1.25, 1), (1.25, 3), (0.75, 3)]),
        (
            [(0, 0), (3, 0), (3, 2)],  # left turn: inner corner on the left
            0.2,
            [(0, 0.1), (2.9, 0.1), (2.9, 2), (3.1, 2), (3.1, -0.1), (0, -0.1)],
        ),
        (
            [(0, 0), (3, 0), (3, -2)],  # right turn
            0.2,
            [(0, 0.1), (3.1, 0.1), (3.1, -2), (2.9, -2), (2.9, -0.1), (0, -0.1)],
        ),
    ],
)
def test_offset_polyline_vertices(points, thickness, expected_vertices):
    poly = offset_polyline(points, thickness)
    assert poly.shape == (2 * len(points), 2)
    assert polygon_signed_area(poly) > 0.0  # counter-clockwise
    _assert_same_vertex_set(poly, expected_vertices)


@pytest.mark.parametrize(
    ("points", "thickness", "area"),
    [
        # straight walls: a rectangle length x thickness
        ([(0, 0), (4, 0)], 0.2, 0.8),
        ([(1, 1), (4, 5)], 0.3, 1.5),
        ([(0, 0), (1, 0), (3, 0)], 0.25, 0.75),
        # L-shaped: mitred outline, area = centre-line length x thickness
        ([(0, 0), (3, 0), (3, 2)], 0.2, 1.0),
        ([(0, 0), (3, 0), (3, -2)], 0.2, 1.0),
        ([(5, 5), (5, 1), (9, 1)], 0.4, 3.2),
        # 60 degree turn and a U shape: still length x thickness with mitres
        ([(0, 0), (2, 0), (3, math.sqrt(3.0))], 0.1, 0.4),
        ([(0, 0), (2, 0), (2, 2), (0, 2)], 0.2, 1.2),
    ],
)
def test_offset_polyline_area(points, thickness, area):
    poly = offset_polyline(points, thickness)
    assert polygon_signed_area(poly) == pytest.approx(area, rel=1e-12)


def test_offset_polyline_l_outline_matches_hand_polygon():
    # the mitred L outline of [(0,0), (3,0), (3,2)], 0.2 thick, is the union of
    # [0, 3.1] x [-0.1, 0.1] and [2.9, 3.1] x [0.1, 2]
    poly = offset_polyline([(0, 0), (3, 0), (3, 2)], 0.2)
    for p, inside in [
        ((1.0, 0.0), True),
        ((3.0, 1.0), True),
        ((3.05, -0.05), True),
        ((2.0, 1.0), False),
        ((1.0, 0.15), False),
        ((3.0, 2.1), False),
        ((-0.05, 0.0), False),
    ]:
        assert point_in_polygon(p, poly) is inside, p
    # outer mitre vertex lies h*sqrt(2) from the centre-line corner
    d = np.hypot(*(poly - np.array([3.0, 0.0])).T)
    np.testing.assert_allclose(np.sort(d)[:2], [0.1 * SQ2, 0.1 * SQ2], rtol=1e-12)


# --------------------------------------------------------------------------- numerical hygiene


def _no_hit_segment(y_end):
    hit, s = segment_hits((0.0, 0.0), (1.0, y_end), [(0.0, 1.0)], [(1.0, 1.0)])
    return bool(hit[0]) is False and bool(np.isnan(s[0]))


def _no_hit_ray(angle):
    return bool(np.isinf(ray_cast((0.0, 0.0), [angle], [(0.0, 1.0)], [(1.0, 1.0)])[0]))


@pytest.mark.parametrize(
    ("check", "arg"),
    [
        # near-parallel pairs whose cross product is subnormal
        (_no_hit_segment, 5e-324),
        (_no_hit_ray, 5e-324),
        # exactly parallel pairs (zero denominators)
        (_no_hit_segment, 0.0),
        (_no_hit_ray, 0.0),
    ],
)
def test_parallel_inputs_raise_no_floating_point_warnings(check, arg):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check(arg)
