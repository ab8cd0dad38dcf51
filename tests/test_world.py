"""Case tables for :mod:`nlosloc.sim.world`: faces, edges, occlusion and NLOS angles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nlosloc.sim.geometry import offset_polyline, point_in_polygon, polygon_signed_area
from nlosloc.sim.world import Edge, World, build_world, nlos_angle

PI = math.pi
TAU = 2.0 * math.pi
SQ2 = math.sqrt(2.0)

RECT = [(0.0, 0.0), (4.0, 0.0), (4.0, 1.0), (0.0, 1.0)]  # counter-clockwise
L_CENTRE = [(0.0, 0.0), (3.0, 0.0), (3.0, 2.0)]
L_OUTLINE = offset_polyline(L_CENTRE, 0.2)
L_POLY = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]  # concave corner at (1, 1)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.hypot(*v)


def _edge_at(world: World, apex) -> Edge:
    found = [e for e in world.edges if np.allclose(e.apex, apex, atol=1e-12)]
    assert len(found) == 1, f"expected one edge at {apex}, found {len(found)}"
    return found[0]


def _face_dir(world: World, f: int) -> np.ndarray:
    return _unit(world.faces_b[f] - world.faces_a[f])


# --------------------------------------------------------------------------- thin screens


def test_thin_screen_faces_and_edges():
    w = build_world([np.array([(0.0, 0.0), (2.0, 0.0)])], [0.7])
    assert w.n_faces == 2
    np.testing.assert_array_equal(w.faces_a, [(0, 0), (2, 0)])
    np.testing.assert_array_equal(w.faces_b, [(2, 0), (0, 0)])
    np.testing.assert_allclose(w.normals, [(0, 1), (0, -1)], atol=1e-15)
    np.testing.assert_array_equal(w.reflection, [0.7, 0.7])
    np.testing.assert_array_equal(w.face_wall, [0, 0])
    assert w.polygons == [None]
    assert len(w.edges) == 2
    e0, e1 = w.edges
    np.testing.assert_array_equal(e0.apex, (0, 0))
    np.testing.assert_array_equal(e1.apex, (2, 0))
    np.testing.assert_allclose(e0.face0, (1, 0), atol=1e-15)
    np.testing.assert_allclose(e1.face0, (-1, 0), atol=1e-15)
    for e in w.edges:
        assert e.wedge_angle == TAU
        assert e.orientation == 1
        assert e.wall == 0
        assert sorted(e.faces) == [0, 1]


@pytest.mark.parametrize(
    "segment",
    [
        [(0.0, 0.0), (2.0, 0.0)],
        [(1.0, 1.0), (1.0, 4.0)],
        [(-1.0, -1.0), (2.0, 3.0)],
        [(5.0, 2.0), (-3.0, 2.5)],
    ],
)
def test_thin_screen_geometry_any_orientation(segment):
    a, b = np.asarray(segment, dtype=float)
    w = build_world([np.array(segment)], [0.5])
    t = _unit(b - a)
    assert w.n_faces == 2
    n0, n1 = w.normals
    # opposite unit normals, both perpendicular to the screen
    np.testing.assert_allclose(n0, -n1, atol=1e-15)
    assert np.hypot(*n0) == pytest.approx(1.0, abs=1e-15)
    assert float(n0 @ t) == pytest.approx(0.0, abs=1e-15)
    # each face's normal is on the left of its own direction a -> b (opposite traversals)
    for f in range(2):
        d = _face_dir(w, f)
        assert float(d[0] * w.normals[f][1] - d[1] * w.normals[f][0]) == pytest.approx(1.0)
    assert [e.wedge_angle for e in w.edges] == [TAU, TAU]
    ea, eb = w.edges
    np.testing.assert_allclose(ea.apex, a)
    np.testing.assert_allclose(eb.apex, b)
    np.testing.assert_allclose(ea.face0, t, atol=1e-15)
    np.testing.assert_allclose(eb.face0, -t, atol=1e-15)
    # the solid wedge of a screen is the screen itself, seen from each end
    np.testing.assert_allclose(ea.solid_direction, t, atol=1e-12)
    np.testing.assert_allclose(eb.solid_direction, -t, atol=1e-12)
    np.testing.assert_allclose(ea.face1, ea.face0, atol=1e-12)


# (apex index, point, theta) for the screen (0, 0) -> (2, 0)
SCREEN_THETA = {
    "start: up-right": (0, (1, 1), PI / 4),
    "start: up": (0, (0, 1), PI / 2),
    "start: up-left": (0, (-1, 1), 3 * PI / 4),
    "start: behind": (0, (-1, 0), PI),
    "start: down-left": (0, (-1, -1), 5 * PI / 4),
    "start: down": (0, (0, -1), 3 * PI / 2),
    "start: down-right": (0, (1, -1), 7 * PI / 4),
    "start: just above the screen": (0, (1, 1e-6), math.atan2(1e-6, 1)),
    "start: just below the screen": (0, (1, -1e-6), TAU - math.atan2(1e-6, 1)),
    "end: down-left": (1, (1, -1), PI / 4),
    "end: down": (1, (2, -1), PI / 2),
    "end: behind": (1, (3, 0), PI),
    "end: up": (1, (2, 1), 3 * PI / 2),
    "end: up-left": (1, (1, 1), 7 * PI / 4),
    "end: just below the screen": (1, (1, -1e-6), math.atan2(1e-6, 1)),
    "end: just above the screen": (1, (1, 1e-6), TAU - math.atan2(1e-6, 1)),
}


@pytest.mark.parametrize(
    ("k", "point", "theta"), list(SCREEN_THETA.values()), ids=list(SCREEN_THETA)
)
def test_thin_screen_theta(k, point, theta):
    edge = build_world([np.array([(0.0, 0.0), (2.0, 0.0)])], [1.0]).edges[k]
    got = edge.theta([point])
    assert got.shape == (1,)
    assert got[0] == pytest.approx(theta, abs=1e-12)
    assert 0.0 < got[0] < edge.wedge_angle


def test_thin_screen_theta_vectorised_and_radius():
    edge = build_world([np.array([(0.0, 0.0), (2.0, 0.0)])], [1.0]).edges[0]
    pts = np.array([(1, 1), (-1, 0), (0, -3)], dtype=float)
    np.testing.assert_allclose(edge.theta(pts), [PI / 4, PI, 3 * PI / 2], atol=1e-12)
    np.testing.assert_allclose(edge.radius(pts), [SQ2, 1.0, 3.0], atol=1e-12)


# --------------------------------------------------------------------------- polygons


@pytest.mark.parametrize(
    "outline",
    [RECT, RECT[::-1], RECT[1:] + RECT[:1], RECT[::-1][2:] + RECT[::-1][:2]],
    ids=["ccw", "cw", "ccw rotated", "cw rotated"],
)
def test_rectangle_faces_and_edges(outline):
    w = build_world([np.array(outline)], [0.9])
    centroid = np.array([2.0, 0.5])
    assert w.n_faces == 4
    assert w.polygons[0] is not None
    assert polygon_signed_area(w.polygons[0]) == pytest.approx(4.0)
    np.testing.assert_array_equal(w.face_wall, [0, 0, 0, 0])
    np.testing.assert_array_equal(w.reflection, [0.9] * 4)
    for f in range(4):
        n = w.normals[f]
        mid = 0.5 * (w.faces_a[f] + w.faces_b[f])
        assert np.hypot(*n) == pytest.approx(1.0, abs=1e-15)
        assert float(n @ _face_dir(w, f)) == pytest.approx(0.0, abs=1e-15)
        # outward: away from the centroid, into the open
        assert float(n @ (mid - centroid)) > 0.0
        assert not point_in_polygon(mid + 1e-3 * n, outline)
        assert point_in_polygon(mid - 1e-3 * n, outline)
    expected_normals = {(0, -1), (1, 0), (0, 1), (-1, 0)}
    assert {tuple(int(round(c)) for c in n) for n in w.normals} == expected_normals
    assert len(w.edges) == 4
    apexes = {tuple(float(c) for c in e.apex) for e in w.edges}
    assert apexes == set(RECT)
    for e in w.edges:
        assert e.wedge_angle == pytest.approx(3 * PI / 2, abs=1e-12)
        assert e.orientation == -1
        assert e.wall == 0


@pytest.mark.parametrize(
    ("apex", "solid"),
    [
        ((0, 0), (1, 1)),
        ((4, 0), (-1, 1)),
        ((4, 1), (-1, -1)),
        ((0, 1), (1, -1)),
    ],
)
def test_rectangle_edge_frames(apex, solid):
    w = build_world([np.array(RECT)], [1.0])
    e = _edge_at(w, apex)
    np.testing.assert_allclose(e.solid_direction, _unit(solid), atol=1e-12)
    # face0 runs along faces[0] away from the apex, face1 along faces[1] away from it
    f0, f1 = e.faces
    np.testing.assert_allclose(w.faces_a[f0], apex)
    np.testing.assert_allclose(w.faces_b[f1], apex)
    np.testing.assert_allclose(e.face0, _face_dir(w, f0), atol=1e-12)
    np.testing.assert_allclose(e.face1, -_face_dir(w, f1), atol=1e-12)
    # both faces reflect into the open region
    for f in (f0, f1):
        assert float(w.normals[f] @ e.solid_direction) < 0.0


# (apex, point, theta) about the corners of RECT (open angle 3 pi / 2)
RECT_THETA = {
    "(0,0) below": ((0, 0), (1, -1), PI / 4),
    "(0,0) down": ((0, 0), (0, -1), PI / 2),
    "(0,0) down-left": ((0, 0), (-1, -1), 3 * PI / 4),
    "(0,0) left": ((0, 0), (-1, 0), PI),
    "(0,0) up-left": ((0, 0), (-1, 1), 5 * PI / 4),
    "(0,0) along face1": ((0, 0), (0, 2), 3 * PI / 2),
    "(4,0) right-below": ((4, 0), (5, -1), 3 * PI / 4),
    "(4,0) right": ((4, 0), (5, 0), PI / 2),
    "(4,0) down": ((4, 0), (4, -1), PI),
    "(4,0) left-below": ((4, 0), (3, -1), 5 * PI / 4),
    "(4,1) up": ((4, 1), (4, 2), PI / 2),
    "(4,1) up-left": ((4, 1), (3, 2), PI / 4),
    "(4,1) up-right": ((4, 1), (5, 2), 3 * PI / 4),
    "(4,1) right": ((4, 1), (5, 1), PI),
    "(4,1) along face1": ((4, 1), (4, -3), 3 * PI / 2),
}


@pytest.mark.parametrize(
    ("apex", "point", "theta"), list(RECT_THETA.values()), ids=list(RECT_THETA)
)
def test_rectangle_theta(apex, point, theta):
    e = _edge_at(build_world([np.array(RECT)], [1.0]), apex)
    assert e.theta([point])[0] == pytest.approx(theta, abs=1e-12)


@pytest.mark.parametrize(
    ("apex", "point", "theta"),
    [
        ((0, 0), (1, 0.5), TAU - math.atan2(0.5, 1)),
        ((0, 0), (0.1, 0.9), TAU - math.atan2(0.9, 0.1)),
        ((0, 0), (3.9, 0.1), TAU - math.atan2(0.1, 3.9)),
        ((4, 0), (3, 0.5), 3 * PI / 2 + math.atan2(0.5, 1.0)),
        ((4, 1), (3.5, 0.5), 7 * PI / 4),
        ((0, 1), (0.5, 0.5), 7 * PI / 4),
    ],
)
def test_rectangle_theta_inside_solid_exceeds_wedge(apex, point, theta):
    e = _edge_at(build_world([np.array(RECT)], [1.0]), apex)
    got = e.theta([point])[0]
    assert got == pytest.approx(theta, abs=1e-12)
    assert got > e.wedge_angle


def test_rectangle_theta_solid_grid():
    w = build_world([np.array(RECT)], [1.0])
    xs, ys = np.meshgrid(np.linspace(0.05, 3.95, 9), np.linspace(0.05, 0.95, 5))
    inside = np.column_stack([xs.ravel(), ys.ravel()])
    for e in w.edges:
        assert np.all(e.theta(inside) > e.wedge_angle)


@pytest.mark.parametrize("theta", [0.01, 0.5, PI / 2, 2.0, PI, 4.0, 3 * PI / 2 - 0.01])
def test_rectangle_theta_round_trip_in_open_region(theta):
    # a point placed at angle theta from face0 (swept the edge's way) comes back as theta
    w = build_world([np.array(RECT)], [1.0])
    for e in w.edges:
        a = e.orientation * theta
        c, s = math.cos(a), math.sin(a)
        d = np.array([c * e.face0[0] - s * e.face0[1], s * e.face0[0] + c * e.face0[1]])
        p = e.apex + 0.7 * d
        assert e.theta([p])[0] == pytest.approx(theta, abs=1e-12)
        assert w.inside_wall(p) is None


@pytest.mark.parametrize(
    ("outline", "n_edges", "omitted", "angles"),
    [
        # thick L-shaped wall: 6 outline corners, the inner one is concave
        (L_OUTLINE, 5, [(2.9, 0.1)], [3 * PI / 2] * 5),
        # concave L polygon given directly
        (np.array(L_POLY, dtype=float), 5, [(1, 1)], [3 * PI / 2] * 5),
        # U-shaped thick wall: two concave inner corners
        (offset_polyline([(0, 0), (2, 0), (2, 2), (0, 2)], 0.2), 6, [(1.9, 0.1), (1.9, 1.9)], None),
        # triangle: every corner convex, open angle 2 pi - interior angle
        (
            np.array([(0, 0), (4, 0), (0, 3)], dtype=float),
            3,
            [],
            [3 * PI / 2, TAU - math.atan2(3, 4), TAU - math.atan2(4, 3)],
        ),
        # regular hexagon: interior 2 pi / 3, open 4 pi / 3
        (
            np.array([(math.cos(k * PI / 3), math.sin(k * PI / 3)) for k in range(6)]),
            6,
            [],
            [4 * PI / 3] * 6,
        ),
    ],
    ids=["L outline", "L polygon", "U outline", "triangle", "hexagon"],
)
def test_polygon_convex_edges(outline, n_edges, omitted, angles):
    outline = np.asarray(outline, dtype=float)
    w = build_world([outline], [1.0])
    assert w.n_faces == len(outline)
    assert len(w.edges) == n_edges
    apexes = [tuple(e.apex) for e in w.edges]
    for v in omitted:
        assert not any(np.allclose(a, v, atol=1e-12) for a in apexes), v
    expected_apexes = [v for v in outline if not any(np.allclose(v, o) for o in omitted)]
    assert len(expected_apexes) == n_edges
    for v in expected_apexes:
        assert any(np.allclose(a, v, atol=1e-12) for a in apexes), v
    if angles is None:
        angles = [3 * PI / 2] * n_edges
    # edges come in outline order, counter-clockwise from the first kept vertex
    got = sorted(e.wedge_angle for e in w.edges)
    np.testing.assert_allclose(got, sorted(angles), atol=1e-12)
    for e in w.edges:
        assert PI < e.wedge_angle < TAU
        # just off the apex along the solid bisector: in the solid, theta in the middle of
        # the solid; opposite: in the open, theta in the middle of the open wedge
        inner = e.apex + 1e-3 * e.solid_direction
        outer = e.apex - 1e-3 * e.solid_direction
        assert point_in_polygon(inner, w.polygons[0])
        assert not point_in_polygon(outer, w.polygons[0])
        th_in, th_out = e.theta([inner, outer])
        assert th_in == pytest.approx(e.wedge_angle + 0.5 * (TAU - e.wedge_angle), abs=1e-9)
        assert th_out == pytest.approx(0.5 * e.wedge_angle, abs=1e-9)
        assert th_in > e.wedge_angle
        # the two faces meet at the apex and point along face0 / face1
        f0, f1 = e.faces
        np.testing.assert_allclose(w.faces_a[f0], e.apex, atol=1e-12)
        np.testing.assert_allclose(w.faces_b[f1], e.apex, atol=1e-12)
        np.testing.assert_allclose(e.face0, _face_dir(w, f0), atol=1e-12)
        np.testing.assert_allclose(e.face1, -_face_dir(w, f1), atol=1e-12)


def test_l_outline_normals_point_outward():
    w = build_world([L_OUTLINE], [1.0])
    for f in range(w.n_faces):
        mid = 0.5 * (w.faces_a[f] + w.faces_b[f])
        n = w.normals[f]
        assert not point_in_polygon(mid + 1e-3 * n, L_OUTLINE)
        assert point_in_polygon(mid - 1e-3 * n, L_OUTLINE)


def test_several_walls_index_bookkeeping():
    screen = np.array([(0.0, 0.0), (2.0, 0.0)])
    w = build_world([screen, np.array(RECT) + [4.0, 0.0], L_OUTLINE + [0.0, 5.0]], [0.1, 0.2, 0.3])
    assert w.n_faces == 2 + 4 + 6
    np.testing.assert_array_equal(w.face_wall, [0] * 2 + [1] * 4 + [2] * 6)
    np.testing.assert_allclose(w.reflection, [0.1] * 2 + [0.2] * 4 + [0.3] * 6)
    assert len(w.edges) == 2 + 4 + 5
    assert [e.wall for e in w.edges] == [0] * 2 + [1] * 4 + [2] * 5
    for e in w.edges:
        assert all(w.face_wall[f] == e.wall for f in e.faces)
    assert w.polygons[0] is None
    assert w.polygons[1] is not None
    assert w.polygons[2] is not None


def test_empty_world():
    w = build_world([], [])
    assert w.n_faces == 0
    assert w.edges == []
    assert w.blocked((0, 0), (1, 1)) is False
    assert w.inside_wall((0, 0)) is None


# --------------------------------------------------------------------------- blocked / inside_wall


@pytest.fixture(scope="module")
def scene():
    screen = np.array([(0.0, 0.0), (2.0, 0.0)])
    box = np.array([(4.0, 0.0), (6.0, 0.0), (6.0, 1.0), (4.0, 1.0)])
    return build_world([screen, box], [0.8, 0.6])


BLOCKED_CASES = {
    "through the screen": ((1, 1), (1, -1), True),
    "beside the screen": ((-1, 1), (-1, -1), False),
    "between screen and box": ((2.5, 1), (2.5, -1), False),
    "starts on the screen": ((1, 0), (1, 1), False),
    "ends on the screen": ((1, 1), (1, 0), False),
    "through the screen's end point": ((0, 1), (0, -1), True),
    "along the screen": ((-1, 0), (3, 0), False),
    "through the box": ((3, 0.5), (7, 0.5), True),
    "above the box": ((3, 2), (7, 2), False),
    "below the box": ((3, -1), (7, -1), False),
    "ends at a box corner": ((3, 2), (4, 1), False),
    "starts at a box corner": ((4, 1), (3, 2), False),
    "through a box corner into the box": ((3, 2), (5, 0), True),
    "from inside the box out": ((5, 0.5), (5, 3), True),
    "past screen and box": ((1, 1), (5, -0.5), False),
    "above both": ((-1, 3), (7, 3), False),
}


@pytest.mark.parametrize(
    ("p", "q", "blocked"), list(BLOCKED_CASES.values()), ids=list(BLOCKED_CASES)
)
def test_world_blocked(scene, p, q, blocked):
    assert scene.blocked(p, q) is blocked
    assert scene.blocked(q, p) is blocked


INSIDE_CASES = {
    "box interior": ((5, 0.5), {}, 1),
    "box interior near top": ((4.5, 0.999), {}, 1),
    "on the box face": ((6, 0.5), {}, 1),
    "just outside the box face, within tol": ((4 - 5e-7, 0.5), {}, 1),
    "outside the box": ((4 - 1e-3, 0.5), {}, None),
    "on the screen": ((1, 0), {}, 0),
    "at the screen end": ((0, 0), {}, 0),
    "near the screen, within tol": ((1, 5e-7), {}, 0),
    "near the screen, outside tol": ((1, 1e-3), {}, None),
    "near the screen, wider tol": ((1, 1e-3), {"tol": 1e-2}, 0),
    "beyond the screen end": ((-1e-3, 0), {}, None),
    "open space": ((3, 3), {}, None),
}


@pytest.mark.parametrize(("p", "kw", "wall"), list(INSIDE_CASES.values()), ids=list(INSIDE_CASES))
def test_world_inside_wall(scene, p, kw, wall):
    assert scene.inside_wall(p, **kw) == wall


# --------------------------------------------------------------------------- nlos_angle

SCREEN_LEFT = np.array([(-5.0, 0.0), (0.0, 0.0)])  # ends at the origin


@pytest.fixture(scope="module")
def screen_world():
    return build_world([SCREEN_LEFT], [1.0])


@pytest.fixture(scope="module")
def screen_edge(screen_world):
    return _edge_at(screen_world, (0.0, 0.0))


SCREEN_NLOS = {
    # viewer above the screen, looking past its end at the origin: boundary at -pi/4
    "above: straight down": ((-1, 1), (0, -1), PI / 4),
    "above: down-left": ((-1, 1), (-1, -1), PI / 2),
    "above: far behind": ((-1, 1), (-2, -1), 3 * PI / 4 - math.atan(0.5)),
    "above: near boundary": ((-1, 1), (1, -2), math.atan(2.0) - PI / 4),
    "above: on the boundary": ((-1, 1), (1, -1), 0.0),
    "above: lit, near boundary": ((-1, 1), (2, -1), -(PI / 4 - math.atan(0.5))),
    "above: lit, ahead": ((-1, 1), (1, 0), -PI / 4),
    "above: lit, up-right": ((-1, 1), (1, 1), -PI / 2),
    "above: lit, up": ((-1, 1), (0, 1), -3 * PI / 4),
    # viewer below: mirror image, boundary at +pi/4
    "below: straight up": ((-1, -1), (0, 1), PI / 4),
    "below: up-left": ((-1, -1), (-1, 1), PI / 2),
    "below: near boundary": ((-1, -1), (1, 2), math.atan(2.0) - PI / 4),
    "below: lit, ahead": ((-1, -1), (1, 0), -PI / 4),
    "below: lit, near boundary": ((-1, -1), (2, 1), -(PI / 4 - math.atan(0.5))),
    "below: lit, down": ((-1, -1), (0, -1), -3 * PI / 4),
}


@pytest.mark.parametrize(
    ("viewer", "target", "angle"), list(SCREEN_NLOS.values()), ids=list(SCREEN_NLOS)
)
def test_nlos_angle_thin_screen(screen_edge, viewer, target, angle):
    assert nlos_angle(screen_edge, viewer, target) == pytest.approx(angle, abs=1e-9)


def _polar(apex, r, phi):
    return (apex[0] + r * math.cos(phi), apex[1] + r * math.sin(phi))


@pytest.mark.parametrize("delta", [-3.0, -2.0, -1.0, -0.1, 0.1, 1.0, 2.0, 2.3])
@pytest.mark.parametrize("viewer", [(-1.0, 1.0), (-4.0, 2.0), (-3.0, 0.5)])
def test_nlos_angle_thin_screen_sweep(screen_world, screen_edge, viewer, delta):
    # the shadow of a screen whose end is in view lies clockwise of the boundary
    beta = math.atan2(-viewer[1], -viewer[0])
    target = _polar((0.0, 0.0), 1.0, beta - delta)
    assert nlos_angle(screen_edge, viewer, target) == pytest.approx(delta, abs=1e-9)
    # positive angle <=> the straight line of sight crosses the screen (every target here
    # is below the screen when delta > 0 and in direct view when delta < 0)
    assert screen_world.blocked(viewer, target) is (delta > 0)


BLOCK = np.array([(0.0, -4.0), (4.0, -4.0), (4.0, 0.0), (0.0, 0.0)])  # corners at (0,0), (4,0)


@pytest.fixture(scope="module")
def block_world():
    return build_world([BLOCK], [1.0])


BLOCK_NLOS = {
    # viewer left of the block sees the left face; boundary through (0, 0) at atan(2)
    "left: behind the top face": ((-1, -2), (0, 0), (1, 1), math.atan(2.0) - PI / 4),
    "left: far behind": ((-1, -2), (0, 0), (2, 1), math.atan(2.0) - math.atan(0.5)),
    "left: on the boundary": ((-1, -2), (0, 0), (1, 2), 0.0),
    "left: lit, up": ((-1, -2), (0, 0), (0, 1), -math.atan(0.5)),
    "left: lit, up-left": ((-1, -2), (0, 0), (-1, 1), -(3 * PI / 4 - math.atan(2.0))),
    "left: lit, left": ((-1, -2), (0, 0), (-1, 0), -(PI - math.atan(2.0))),
    # viewer right of the block sees the right face; boundary through (4, 0)
    "right: behind the top face": ((5, -2), (4, 0), (3, 1), math.atan(2.0) - PI / 4),
    "right: far behind": ((5, -2), (4, 0), (2, 1), math.atan(2.0) - math.atan(0.5)),
    "right: lit, up": ((5, -2), (4, 0), (4, 1), -math.atan(0.5)),
    "right: lit, right": ((5, -2), (4, 0), (5, 0), -(PI - math.atan(2.0))),
}


@pytest.mark.parametrize(
    ("viewer", "apex", "target", "angle"), list(BLOCK_NLOS.values()), ids=list(BLOCK_NLOS)
)
def test_nlos_angle_thick_corner(block_world, viewer, apex, target, angle):
    edge = _edge_at(block_world, apex)
    assert nlos_angle(edge, viewer, target) == pytest.approx(angle, abs=1e-9)


@pytest.mark.parametrize("delta", [-2.5, -1.5, -0.5, -0.1, 0.1, 0.5, 1.0])
def test_nlos_angle_thick_corner_sweep(block_world, delta):
    viewer = (-1.0, -2.0)
    edge = _edge_at(block_world, (0.0, 0.0))
    beta = math.atan2(2.0, 1.0)
    target = _polar((0.0, 0.0), 1.5, beta - delta)
    assert nlos_angle(edge, viewer, target) == pytest.approx(delta, abs=1e-9)
    assert block_world.inside_wall(target) is None
    # positive angle <=> hidden behind the block
    assert block_world.blocked(viewer, target) is (delta > 0)
