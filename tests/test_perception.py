"""Depth perception: scan points, segments, occluding edges, occupancy map, visibility.

Hand cases on synthetic scans ray-cast against known walls, the issue's accuracy
requirement on the built-in scenes (edges within 5 cm, wall orientations within 2
degrees, 1 cm range noise, several noise seeds), invariants of the grid, an oracle
for the polar visibility test, and the errors at the boundary.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from nlosloc.io import Scan
from nlosloc.perception import (
    OccupancyGrid,
    PerceptionError,
    SensorModel,
    associate_diffraction,
    associate_reflection,
    build_map,
    detectable_mask,
    detectable_region,
    extract_segments,
    interpolate_pose,
    map_to_robot,
    occluding_edges,
    perceive,
    pose_to_matrix,
    robot_to_map,
    scan_points,
    scan_segments,
    split_merge_thresholds,
    trace_beams,
)
from nlosloc.perception.unseen import wall_extensions
from nlosloc.poses import PoseError
from nlosloc.sim.geometry import point_segment_distance, ray_cast
from nlosloc.sim.propagation.paths import find_paths
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import detectable, simulate

DEG = math.pi / 180.0
SEEDS = range(6)  # noise seeds of the built-in scene checks
PATHS = load_scene("chamber").paths  # reflections and diffraction, for the true arrivals

# --------------------------------------------------------------------------- helpers


def synth_scan(walls, pose, *, fov=90 * DEG, inc=0.5 * DEG, max_range=6.0, noise=0.0, rng=None):
    """Ray-cast a scan against walls given as ``[(a, b), ...]`` segments (map frame)."""
    a = np.array([w[0] for w in walls], dtype=float)
    b = np.array([w[1] for w in walls], dtype=float)
    n = int(np.floor(fov / inc + 1e-9)) + 1
    amin = -0.5 * fov
    ang = amin + inc * np.arange(n)
    r = ray_cast(np.asarray(pose[:2], float), pose[2] + ang, a, b, max_range=max_range)
    hit = np.isfinite(r)
    if noise > 0:
        r = r + rng.normal(0.0, noise, n)
    return Scan(0.0, amin, inc, np.where(hit, r, np.nan), None)


def orientation_error(angle, truth_deg):
    """Smallest difference between two line orientations, degrees."""
    d = abs(math.degrees(angle) - truth_deg) % 180.0
    return min(d, 180.0 - d)


@functools.cache
def sim_scene(name: str, seed: int, range_noise: float = 0.01):
    """A built-in scene simulated with a given noise seed (scans do not need the audio paths)."""
    scene = load_scene(name)
    scene = dataclasses.replace(
        scene,
        seed=seed,
        camera=dataclasses.replace(scene.camera, range_noise=range_noise),
        paths=dataclasses.replace(scene.paths, reflection_order=0, diffraction=False),
    )
    return simulate(scene)


def session_map(sim, poses=None, **kwargs):
    s = sim.session
    P = s.poses if poses is None else poses
    return build_map(s.scans, lambda t: interpolate_pose(P, t), s.max_range, **kwargs)


# --------------------------------------------------------------------------- frames


def test_scan_points_both_frames():
    scan = Scan(0.0, -0.5 * math.pi, 0.5 * math.pi, np.array([1.0, np.nan, 2.0]), None)
    pose = [1.0, 2.0, 0.5 * math.pi]
    pts = scan_points(scan, pose)
    np.testing.assert_array_equal(pts.beam, [0, 2])
    np.testing.assert_allclose(pts.robot, [[0.0, -1.0], [0.0, 2.0]], atol=1e-12)
    # robot y axis is map -x when yaw = 90 deg
    np.testing.assert_allclose(pts.map, [[2.0, 2.0], [-1.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(pts.ranges, [1.0, 2.0])
    np.testing.assert_allclose(pts.origin, [1.0, 2.0])


def test_inf_range_is_a_null_beam():
    scan = Scan(0.0, 0.0, 0.1, np.array([1.0, np.inf, 2.0]), None)
    np.testing.assert_array_equal(scan_points(scan, [0, 0, 0]).beam, [0, 2])


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-10, 10),
    st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=1, max_size=8),
)
def test_transforms_round_trip(x, y, yaw, pts):
    p = np.array(pts)
    q = robot_to_map(p, [x, y, yaw])
    np.testing.assert_allclose(map_to_robot(q, [x, y, yaw]), p, atol=1e-9)
    h = pose_to_matrix([x, y, yaw]) @ np.column_stack([p, np.ones(len(p))]).T
    np.testing.assert_allclose(h[:2].T, q, atol=1e-9)
    np.testing.assert_allclose(np.hypot(*(q - [x, y]).T), np.hypot(*p.T), atol=1e-9)


def test_interpolate_pose_linear_and_shortest_arc():
    poses = np.array([[0.0, 0.0, 0.0, 3.0], [1.0, 2.0, -4.0, -3.0]])
    out = interpolate_pose(poses, 0.25)
    np.testing.assert_allclose(out[:2], [0.5, -1.0])
    # 3 -> -3 rad goes the short way through pi (0.283 rad), not back through 0
    short = 2 * math.pi - 6.0
    assert out[2] == pytest.approx(math.remainder(3.0 + 0.25 * short, 2 * math.pi), abs=1e-12)
    np.testing.assert_allclose(interpolate_pose(poses, [0.0, 1.0])[:, :2], [[0, 0], [2, -4]])
    with pytest.raises(PoseError, match=r"outside the pose span \[0, 1\] s"):
        interpolate_pose(poses, 1.5)


# --------------------------------------------------------------------------- segments


def test_straight_wall_noise_free_is_one_exact_segment():
    scan = synth_scan([((3.0, -5.0), (3.0, 5.0))], [0.0, 0.0, 0.0])
    pts, segs = scan_segments(scan, [0.0, 0.0, 0.0])
    assert len(segs) == 1
    s = segs[0]
    assert s.n_points == len(pts) == 181
    np.testing.assert_allclose(s.p0, [3.0, -3.0], atol=1e-9)
    np.testing.assert_allclose(s.p1, [3.0, 3.0], atol=1e-9)
    assert s.orientation == pytest.approx(0.5 * math.pi, abs=1e-9)
    np.testing.assert_allclose(s.normal, [-1.0, 0.0], atol=1e-9)  # toward the sensor
    assert s.length == pytest.approx(6.0, abs=1e-9)
    assert s.rms < 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_straight_wall_with_1cm_noise(seed):
    rng = np.random.default_rng(seed)
    pose = [0.5, -0.2, 10 * DEG]
    scan = synth_scan([((1.0, 2.0), (4.0, 5.0))], pose, fov=120 * DEG, noise=0.01, rng=rng)
    _, segs = scan_segments(scan, pose, range_noise=0.01)
    assert len(segs) == 1
    s = segs[0]
    assert orientation_error(s.orientation, 45.0) < 0.5
    # the wall's line: y = x + 1
    assert abs(s.p0[1] - s.p0[0] - 1.0) < 0.03
    assert abs(s.p1[1] - s.p1[0] - 1.0) < 0.03
    assert 0.002 < s.rms < 0.012
    assert s.normal @ (np.array(pose[:2]) - s.midpoint) > 0


def test_l_corner_gives_two_segments_meeting_at_the_corner():
    walls = [((3.0, -5.0), (3.0, 1.0)), ((3.0, 1.0), (-5.0, 1.0))]
    scan = synth_scan(walls, [0.0, 0.0, 0.0], fov=120 * DEG)
    _, segs = scan_segments(scan, [0.0, 0.0, 0.0])
    assert len(segs) == 2
    a, b = segs
    assert orientation_error(a.orientation, 90.0) < 1e-6
    assert orientation_error(b.orientation, 0.0) < 1e-6
    np.testing.assert_allclose(a.p1, [3.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(b.p0, [3.0, 1.0], atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_l_corner_with_1cm_noise(seed):
    rng = np.random.default_rng(100 + seed)
    walls = [((3.0, -5.0), (3.0, 1.0)), ((3.0, 1.0), (-5.0, 1.0))]
    scan = synth_scan(walls, [0.0, 0.0, 0.0], fov=120 * DEG, noise=0.01, rng=rng)
    _, segs = scan_segments(scan, [0.0, 0.0, 0.0])
    assert len(segs) == 2
    assert orientation_error(segs[0].orientation, 90.0) < 1.0
    assert orientation_error(segs[1].orientation, 0.0) < 1.0
    assert np.hypot(*(segs[0].p1 - [3.0, 1.0])) < 0.03
    assert np.hypot(*(segs[1].p0 - [3.0, 1.0])) < 0.03


def test_gap_splits_a_wall_and_its_ends_are_occluding_edges():
    # a door from y = -0.4 to 0.4 in the wall x = 3, a far wall at x = 5.5 behind it
    walls = [((3.0, -5.0), (3.0, -0.4)), ((3.0, 0.4), (3.0, 5.0)), ((5.5, -1.0), (5.5, 1.0))]
    pose = [0.0, 0.0, 0.0]
    scan = synth_scan(walls, pose)
    _, segs = scan_segments(scan, pose)
    assert len(segs) == 3
    low, far, high = segs
    assert low.p1[1] == pytest.approx(-0.4, abs=0.03)
    assert high.p0[1] == pytest.approx(0.4, abs=0.03)
    np.testing.assert_allclose([far.p0[0], far.p1[0]], [5.5, 5.5], atol=1e-9)
    edges = occluding_edges(scan, pose, segs, max_range=6.0)
    assert [(e.segment, e.side) for e in edges] == [(0, +1), (2, -1)]
    # the refined point is within half a beam spacing (3 m * 0.25 deg) of the true end
    half = 3.0 * 0.25 * DEG / math.cos(math.atan(0.4 / 3.0)) ** 2
    assert np.hypot(*(edges[0].point - [3.0, -0.4])) <= half + 1e-9
    assert np.hypot(*(edges[1].point - [3.0, 0.4])) <= half + 1e-9
    for e in edges:
        assert e.depth_jump == pytest.approx(2.5, abs=0.05)


def test_null_beams_split_a_wall_the_breakpoint_test_would_join():
    # a 0.6 m opening in the wall x = 5.5 with nothing behind it: 6.2 deg of null beams,
    # less than the 10 deg incidence limit, so the distance test alone would join the ends
    walls = [((5.5, -3.0), (5.5, -0.3)), ((5.5, 0.3), (5.5, 3.0))]
    pose = [0.0, 0.0, 0.0]
    scan = synth_scan(walls, pose, fov=60 * DEG)
    pts, segs = scan_segments(scan, pose)
    assert len(segs) == 2
    assert len(extract_segments(pts.map, origin=pts.origin)) == 1  # without the beam indices
    assert len(scan_segments(scan, pose, max_missing=20)[1]) == 1
    edges = occluding_edges(scan, pose, segs, max_range=6.0)
    assert [e.side for e in edges] == [+1, -1]
    assert all(e.depth_jump == math.inf for e in edges)
    half = 5.5 * 0.25 * DEG / math.cos(math.atan(0.3 / 5.5)) ** 2
    assert np.hypot(*(edges[0].point - [5.5, -0.3])) <= half + 1e-9
    assert np.hypot(*(edges[1].point - [5.5, 0.3])) <= half + 1e-9


def test_null_beyond_the_end_gives_infinite_jump():
    walls = [((3.0, -5.0), (3.0, 0.5))]
    scan = synth_scan(walls, [0.0, 0.0, 0.0])
    _, segs = scan_segments(scan, [0.0, 0.0, 0.0])
    edges = occluding_edges(scan, [0.0, 0.0, 0.0], segs, max_range=6.0)
    assert len(edges) == 1
    assert edges[0].depth_jump == math.inf
    assert edges[0].side == +1
    assert np.hypot(*(edges[0].point - [3.0, 0.5])) < 3.1 * 0.25 * DEG
    assert edges[0].bearing == pytest.approx(math.atan2(0.5, 3.0), abs=0.3 * DEG)


def test_field_of_view_and_range_limits_are_not_edges():
    # the wall y = 2 runs out of range on one side and out of the view on the other
    walls = [((0.0, 2.0), (20.0, 2.0))]
    scan = synth_scan(walls, [0.0, 0.0, 0.0], fov=120 * DEG)
    assert np.isnan(scan.ranges[0])
    assert np.isfinite(scan.ranges[-1])
    _, segs = scan_segments(scan, [0.0, 0.0, 0.0])
    assert len(segs) == 1
    assert occluding_edges(scan, [0.0, 0.0, 0.0], segs, max_range=6.0) == []
    # without max_range, running out of range counts as the surface ending
    assert len(occluding_edges(scan, [0.0, 0.0, 0.0], segs)) == 1


def test_a_wall_goes_on_past_the_view_but_not_past_its_edge():
    """Issue 13, section 3: a wall beyond the field of view is unknown, not absent.

    From the origin facing +x (90 degree view), a screen x = 1.5 (y from -4 to 0.5) and a
    back wall x = 3. The screen is seen from y = -1.5 (the view's edge) to its end at 0.5,
    past which the beams cross x = 1.5 free; the back wall from y = 1.0 (the screen's
    shadow) to 3.0 (the view's edge)."""
    walls = [((1.5, -4.0), (1.5, 0.5)), ((3.0, -6.0), (3.0, 6.0))]
    pose = [0.0, 0.0, 0.0]
    scan = synth_scan(walls, pose, inc=0.25 * DEG)
    _, segs = scan_segments(scan, pose)
    grid = OccupancyGrid(resolution=0.05)
    grid.update(scan, pose, max_range=6.0)
    screen = next(w for w in segs if abs(w.p0[0] - 1.5) < 0.05)
    back = next(w for w in segs if abs(w.p0[0] - 3.0) < 0.05)
    ext = wall_extensions([screen, back], grid, max_reach=5.0)

    def reach(wall, y_end):
        """Length of the continuation from the wall's end nearest ``y_end`` (0 if none)."""
        end = min((wall.p0, wall.p1), key=lambda p: abs(p[1] - y_end))
        return max((e.length for e in ext if np.allclose(e.p0, end)), default=0.0)

    # past the screen's true end the camera saw free space: no continuation (or a
    # clearance's worth)
    assert reach(screen, 0.5) <= 0.1 + 1e-9
    # its other end is the view's edge: it goes on through unknown space, the whole reach
    assert reach(screen, -1.5) == pytest.approx(5.0, abs=0.03)
    # the back wall goes on past the view (y > 3) and behind the screen's shadow (y < 1)
    assert reach(back, 3.0) == pytest.approx(5.0, abs=0.03)
    assert reach(back, 1.0) == pytest.approx(5.0, abs=0.03)
    for e in ext:
        # along the wall's line, facing the same way
        w = screen if abs(e.p0[0] - 1.5) < 0.05 else back
        assert abs(float(w.normal @ (e.p1 - w.p0))) < 1e-9
        np.testing.assert_allclose(e.normal, w.normal)
    with pytest.raises(PerceptionError, match="free_threshold"):
        wall_extensions([screen], grid, free_threshold=0.6)


def test_thresholds_follow_the_noise_level():
    th = split_merge_thresholds(0.01)
    assert (th.sigma, th.split_tol, th.gap) == pytest.approx((0.01, 0.04, 0.03))
    assert split_merge_thresholds(0.0).split_tol == pytest.approx(0.004)  # the 1 mm floor
    # a shallow bend: two walls meeting 2 cm proud of their chord
    walls = [((2.0, -1.5), (2.02, 0.0)), ((2.02, 0.0), (2.0, 1.5))]
    scan = synth_scan(walls, [0.0, 0.0, 0.0], fov=70 * DEG)
    assert len(scan_segments(scan, [0.0, 0.0, 0.0], range_noise=0.002)[1]) == 2
    assert len(scan_segments(scan, [0.0, 0.0, 0.0], range_noise=0.01)[1]) == 1


def test_one_outlier_does_not_split_a_wall():
    scan = synth_scan([((3.0, -5.0), (3.0, 5.0))], [0.0, 0.0, 0.0])
    r = scan.ranges.copy()
    r[90] -= 0.08  # 8 sigma at 1 cm
    scan = dataclasses.replace(scan, ranges=r)
    _, segs = scan_segments(scan, [0.0, 0.0, 0.0], range_noise=0.01)
    assert len(segs) == 1
    assert orientation_error(segs[0].orientation, 90.0) < 0.05


def test_segments_from_robot_frame_points_face_the_origin():
    pts = np.column_stack([np.linspace(-1, 1, 21), np.full(21, 2.0)])
    (s,) = extract_segments(pts, range_noise=0.0)
    np.testing.assert_allclose(s.normal, [0.0, -1.0], atol=1e-12)
    assert s.distance([[0.0, 0.0]])[0] == pytest.approx(2.0)
    assert s.ray_range([0.0, 0.0], 0.5 * math.pi) == pytest.approx(2.0)
    assert s.ray_range([0.0, 0.0], -0.5 * math.pi) == math.inf
    assert (s.first, s.last) == (0, 20)


def test_too_few_points_give_no_segment():
    pts = np.array([[2.0, 0.0], [2.0, 0.01], [2.0, 0.02]])
    assert extract_segments(pts, min_points=5) == []


# --------------------------------------------------------------------------- built-in scenes


@pytest.mark.parametrize("seed", SEEDS)
def test_chamber_edge_and_walls_from_every_scan(seed):
    sim = sim_scene("chamber:5", seed)
    pose = sim.session.poses[0, 1:]
    edge_true = sim.scene.world().edges[0].apex
    np.testing.assert_allclose(edge_true, [2.0, 0.5])
    for scan in sim.session.scans:
        pts, segs = scan_segments(scan, pose, range_noise=0.01)
        edges = occluding_edges(scan, pose, segs, max_range=sim.session.max_range)
        assert len(edges) == 1
        assert np.hypot(*(edges[0].point - edge_true)) < 0.05
        assert edges[0].depth_jump == math.inf
        occluder = segs[edges[0].segment]
        assert orientation_error(occluder.orientation, 90.0) < 2.0
        reflector = [s for s in segs if abs(s.midpoint[1] - 2.5) < 0.1]
        assert len(reflector) == 1
        assert orientation_error(reflector[0].orientation, 0.0) < 2.0


def _anchor_id(a):
    return f"anchor={a[0]:g}"


@pytest.mark.parametrize("anchor", [(0.0, 0.0), (0.025, 0.025), (0.013, 0.031)], ids=_anchor_id)
@pytest.mark.parametrize("seed", SEEDS)
def test_chamber_edge_and_walls_from_the_map(seed, anchor):
    sim = sim_scene("chamber:5", seed)
    pm = session_map(sim, anchor=anchor)
    ends = [e for e in pm.edges if e.kind == "end"]
    assert len(pm.edges) == len(ends) == 1
    assert np.hypot(*(ends[0].point - [2.0, 0.5])) < 0.05
    (w,) = ends[0].walls
    assert orientation_error(pm.walls[w].orientation, 90.0) < 2.0
    np.testing.assert_allclose(ends[0].solid_direction, [0.0, -1.0], atol=0.05)
    assert len(pm.walls) == 2
    reflector = [s for s in pm.walls if abs(s.midpoint[1] - 2.5) < 0.1]
    assert len(reflector) == 1
    assert orientation_error(reflector[0].orientation, 0.0) < 2.0


@pytest.mark.parametrize("seed", SEEDS)
def test_corridor_corner_and_walls_from_the_map_with_slam_poses(seed):
    sim = sim_scene("corridor", seed)
    assert np.abs(sim.session.poses[:, 1:3] - sim.true_poses[:, :2]).max() > 0.02  # SLAM error
    corner = np.array([6.0, 2.0])
    assert any(np.allclose(e.apex, corner) for e in sim.scene.world().edges)
    pm = session_map(sim)
    assert len(pm.edges) == 1
    assert np.hypot(*(pm.edges[0].point - corner)) < 0.05
    assert len(pm.walls) == 3
    truths = {0.0: 2, 90.0: 1}  # y = 0 and y = 2, x = 8
    for w in pm.walls:
        err = {t: orientation_error(w.orientation, t) for t in truths}
        best = min(err, key=err.get)
        assert err[best] < 2.0
        truths[best] -= 1
    assert truths == {0.0: 0, 90.0: 0}


@pytest.mark.parametrize("seed", SEEDS)
def test_corridor_map_with_true_poses_is_better_than_a_cell(seed):
    # what the method adds to the SLAM error: the corner within half a cell
    sim = sim_scene("corridor", seed)
    pm = session_map(sim, poses=np.column_stack([sim.session.poses[:, 0], sim.true_poses]))
    assert len(pm.edges) == 1
    assert np.hypot(*(pm.edges[0].point - [6.0, 2.0])) < 0.025
    for w in pm.walls:
        assert min(orientation_error(w.orientation, t) for t in (0.0, 90.0)) < 0.2


# --------------------------------------------------------------------------- occupancy grid


def _midpoint_cells(start, d, length):
    """Oracle: the cell of the midpoint between consecutive grid-line crossings."""
    ts = [0.0, length]
    for ax in (0, 1):
        if d[ax] != 0:
            k = np.arange(-200, 200)
            t = (k - start[ax]) / d[ax]
            ts += list(t[(t > 0) & (t < length)])
    ts = np.sort(ts)
    mid = 0.5 * (ts[:-1] + ts[1:])
    return {tuple(c) for c in np.floor(start + mid[:, None] * d).astype(int)}


def test_trace_beams_matches_a_crossing_oracle():
    rng = np.random.default_rng(7)
    for _ in range(50):
        start = rng.uniform(-5, 5, 2)
        a = rng.uniform(-math.pi, math.pi)
        d = np.array([[math.cos(a), math.sin(a)]])
        length = rng.uniform(0.1, 40.0)
        crossed, hits = trace_beams(start, d, np.array([length]), np.array([True]))
        got = {tuple(c) for c in crossed}
        assert got == _midpoint_cells(start, d[0], length)
        assert tuple(hits[0]) == tuple(np.floor(start + length * d[0]).astype(int))


def test_a_beam_frees_its_cells_and_occupies_its_hit():
    g = OccupancyGrid(0.1)
    scan = Scan(0.0, -0.01, 0.01, np.array([np.nan, 2.0, np.nan]), None)
    g.update(scan, [0.05, 0.05, 0.0], max_range=3.0)
    xs, ys = g.cell_centres()
    row = int(np.argmin(np.abs(ys - 0.05)))
    p = g.probability()[row]
    on = (xs > 0.0) & (xs < 2.0)
    assert np.all(p[on] == pytest.approx(0.4))
    assert p[int(np.argmin(np.abs(xs - 2.05)))] == pytest.approx(0.7)
    assert p[xs > 3.2].tolist() == pytest.approx([0.5] * int(np.sum(xs > 3.2)))
    np.testing.assert_allclose(g.occupied_points(), [[2.05, 0.05]], atol=1e-9)
    means, counts = g.return_means()
    np.testing.assert_allclose(means, [[2.05, 0.05]], atol=1e-9)
    np.testing.assert_array_equal(counts, [1])
    # cells are updated once per scan, however many beams cross them
    assert g.logodds.min() == pytest.approx(SensorModel().l_miss)


def test_probabilities_stay_clamped_in_0_1():
    rng = np.random.default_rng(3)
    model = SensorModel()
    g = OccupancyGrid(0.05, model)
    walls = [((3.0, -5.0), (3.0, 5.0)), ((-5.0, 2.0), (5.0, 2.0))]
    for _ in range(40):
        pose = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)]
        g.update(synth_scan(walls, pose, noise=0.01, rng=rng), pose, 6.0)
    p = g.probability()
    assert p.min() >= model.p_min - 1e-12
    assert p.max() <= model.p_max + 1e-12
    assert p.min() == pytest.approx(model.p_min)  # saturated
    assert p.max() == pytest.approx(model.p_max)
    assert np.all(g.free_mask() <= g.known_mask())
    assert not np.any(g.free_mask() & g.occupied_mask())


def test_a_moving_robots_map_grows():
    sim = sim_scene("corridor", 0)
    s = sim.session
    g = OccupancyGrid()
    area, known, walls = [], [], []
    for k, scan in enumerate(s.scans):
        g.update(scan, interpolate_pose(s.poses, scan.t), s.max_range)
        x0, x1, y0, y1 = g.extent
        area.append((x1 - x0) * (y1 - y0))
        known.append(int(g.known_mask().sum()))
        if k in (0, len(s.scans) - 1):
            walls.append(sum(w.length for w in perceive(g).walls))
    assert np.all(np.diff(area) >= 0)
    assert area[-1] > area[0]
    assert np.all(np.diff(known) >= 0)
    assert known[-1] > 1.3 * known[0]
    assert walls[1] > walls[0] + 2.0  # metres of wall found


def test_map_finds_a_convex_corner_seen_from_both_sides():
    # a box with its corner at (3, 1), the robot passing it from below and from the side
    box = [((3.0, 1.0), (5.0, 1.0)), ((5.0, 1.0), (5.0, 3.0)), ((5.0, 3.0), (3.0, 3.0))]
    box += [((3.0, 3.0), (3.0, 1.0))]
    poses = [[1.0, -0.5, 45 * DEG], [1.5, -1.0, 60 * DEG], [1.0, 0.0, 30 * DEG]]
    scans = [dataclasses.replace(synth_scan(box, p), t=float(k)) for k, p in enumerate(poses)]
    table = np.column_stack([np.arange(3.0), np.array(poses)])
    pm = build_map(scans, lambda t: interpolate_pose(table, t), 6.0)
    corners = [e for e in pm.edges if e.kind == "corner"]
    assert len(corners) == 1
    assert np.hypot(*(corners[0].point - [3.0, 1.0])) < 0.05
    np.testing.assert_allclose(corners[0].solid_direction, [math.sqrt(0.5)] * 2, atol=0.05)
    assert corners[0].is_corner


# --------------------------------------------------------------------------- visibility


def _boundary_distance(points, polygon):
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    return np.array([point_segment_distance(p, a, b).min() for p in points])


@pytest.mark.parametrize(("name", "k"), [("chamber:5", 0), ("corridor", 0), ("corridor", 60)])
def test_mask_agrees_with_the_polygon(name, k):
    sim = sim_scene(name, 0)
    scan = sim.session.scans[k]
    pose = interpolate_pose(sim.session.poses, scan.t)
    poly = detectable_region(scan, pose, sim.session.max_range)
    rng = np.random.default_rng(11)
    # around the sensor, out a little past the range and the field of view
    rr = 6.5 * np.sqrt(rng.uniform(0, 1, 3000))
    half = 0.5 * (len(scan.ranges) - 1) * scan.angle_increment + 10 * DEG
    aa = pose[2] + scan.angle_min + half - 10 * DEG + rng.uniform(-half, half, 3000)
    pts = pose[:2] + np.column_stack([rr * np.cos(aa), rr * np.sin(aa)])
    xs, ys = pts[:, 0], pts[:, 1]
    # the mask of a 1 x N "grid" through each point
    mask = np.array([detectable_mask(scan, pose, 6.0, [x], [y])[0, 0] for x, y in pts])
    inside = MplPath(poly).contains_points(pts)
    rho = np.hypot(xs - pose[0], ys - pose[1])
    near = _boundary_distance(pts, poly) < np.maximum(rho * scan.angle_increment, 1e-3)
    assert np.count_nonzero(inside & ~near) > 500
    assert np.count_nonzero(~inside & ~near) > 500
    np.testing.assert_array_equal(mask[~near], inside[~near])


def test_mask_on_a_grid_is_the_pointwise_mask():
    sim = sim_scene("chamber:5", 0)
    scan, pose = sim.session.scans[0], sim.session.poses[0, 1:]
    xs = np.arange(-2.0, 6.0, 0.05) + 0.025
    ys = np.arange(-4.0, 4.0, 0.05) + 0.025
    m = detectable_mask(scan, pose, 6.0, xs, ys)
    assert m.shape == (160, 160)
    for iy, ix in [(80, 40), (100, 100), (5, 150), (90, 79)]:
        assert m[iy, ix] == detectable_mask(scan, pose, 6.0, xs[ix : ix + 1], ys[iy : iy + 1])[0, 0]


def test_known_targets_inside_and_outside():
    los = sim_scene("los", 0)
    scan, pose = los.session.scans[0], los.session.poses[0, 1:]
    target = los.scene.events[0].position[:2]
    assert detectable_mask(scan, pose, 6.0, [target[0]], [target[1]])[0, 0]
    assert MplPath(detectable_region(scan, pose, 6.0)).contains_point(target)
    ch = sim_scene("chamber:5", 0)
    scan, pose = ch.session.scans[0], ch.session.poses[0, 1:]
    hidden = ch.scene.positions[4]
    np.testing.assert_allclose(hidden, [3.4422, 0.0875])
    assert not detectable_mask(scan, pose, 6.0, [hidden[0]], [hidden[1]])[0, 0]
    assert not MplPath(detectable_region(scan, pose, 6.0)).contains_point(hidden)


def test_mask_agrees_with_the_simulators_line_of_sight():
    sim = sim_scene("chamber:5", 0)
    scan, pose = sim.session.scans[0], sim.session.poses[0, 1:]
    world, cam = sim.scene.world(), sim.scene.camera
    rng = np.random.default_rng(5)
    pts = rng.uniform([-1, -4], [7, 4], (1500, 2))
    truth = np.array([detectable(pose[:2], pose[2], p, cam, world) for p in pts])
    mask = np.array([detectable_mask(scan, pose, 6.0, [p[0]], [p[1]])[0, 0] for p in pts])
    poly = detectable_region(scan, pose, 6.0)
    rho = np.hypot(*(pts - pose[:2]).T)
    near = _boundary_distance(pts, poly) < rho * scan.angle_increment + 0.04  # 4 sigma of range
    assert np.count_nonzero(truth & ~near) > 100
    np.testing.assert_array_equal(mask[~near], truth[~near])


def test_narrower_fov_keeps_the_central_beams():
    scan = synth_scan([((3.0, -5.0), (3.0, 5.0))], [0.0, 0.0, 0.0])
    poly = detectable_region(scan, [0.0, 0.0, 0.0], 6.0, fov=30 * DEG)
    assert len(poly) == 1 + 61
    ang = np.arctan2(poly[1:, 1], poly[1:, 0])
    assert ang.min() == pytest.approx(-15 * DEG)
    assert ang.max() == pytest.approx(15 * DEG)
    m = detectable_mask(scan, [0, 0, 0], 6.0, [2.0, 2.9], [0.0, 1.5], fov=30 * DEG)
    # rows are ys: (2, 0) and (2.9, 0) in view; (2, 1.5) at 37 deg and (2.9, 1.5) at 27 deg not
    assert m.tolist() == [[True, True], [False, False]]
    assert detectable_mask(scan, [0, 0, 0], 6.0, [2.9], [1.5])[0, 0]


def test_region_uses_max_range_for_null_beams():
    scan = Scan(0.0, -0.1, 0.1, np.array([np.nan, 2.0, 9.0]), None)
    poly = detectable_region(scan, [1.0, 0.0, 0.0], max_range=5.0)
    np.testing.assert_allclose(np.hypot(*(poly[1:] - [1.0, 0.0]).T), [5.0, 2.0, 5.0])
    np.testing.assert_allclose(poly[0], [1.0, 0.0])


# --------------------------------------------------------------------------- association


@pytest.mark.parametrize("seed", SEEDS)
def test_true_arrivals_associate_to_the_edge_and_the_reflector(seed):
    sim = sim_scene("chamber:5", seed)
    pose = sim.session.poses[0, 1:]
    scan = sim.session.scans[0]
    _, segs = scan_segments(scan, pose)
    scan_edges = occluding_edges(scan, pose, segs, max_range=6.0)
    pm = session_map(sim)
    # the true first diffraction and reflection paths to the array centre
    centre = np.array([*pose[:2], 1.0])
    found = find_paths(sim.scene.world(), sim.scene.events[0].position, centre, PATHS)
    paths = {p.kind: p for p in sorted(found, key=lambda p: -p.length)}
    diff, refl = paths["diffraction"], paths["reflection"]  # the shortest of each kind
    for edges in (scan_edges, pm.edges):
        a = associate_diffraction(pose[:2], diff.azimuth(), edges)
        assert a.matched
        assert np.hypot(*(a.point - diff.points[1])) < 0.05  # (2.0, 0.5)
        assert abs(a.bearing_error) < 1.0 * DEG
    for walls in (segs, pm.walls):
        r = associate_reflection(pose[:2], refl.azimuth(), walls)
        assert r.matched
        assert np.hypot(*(r.point - refl.points[1])) < 0.05  # (1.75, 2.5)
        assert orientation_error(r.wall_orientation, 0.0) < 2.0


def test_unmatched_arrivals_say_why_and_have_no_point():
    sim = sim_scene("chamber:5", 0)
    pose = sim.session.poses[0, 1:]
    pm = session_map(sim)
    a = associate_diffraction(pose[:2], -60 * DEG, pm.edges)
    assert a.point is None
    assert a.index is None
    assert math.isnan(a.bearing_error)
    assert a.reason.startswith("no edge within 5.0 deg of -60.0 deg (nearest")
    assert associate_diffraction(pose[:2], 0.0, []).reason == "no edges in view"
    r = associate_reflection(pose[:2], math.pi, pm.walls)  # behind the robot: nothing mapped
    assert r.point is None
    assert r.reason == "the ray at 180.0 deg meets no wall from its front"
    # from behind the reflector, its front faces away: no reflection point either
    assert not associate_reflection([3.0, 4.0], -90 * DEG, pm.walls).matched


# --------------------------------------------------------------------------- bad input

GOOD_SCAN = Scan(0.0, -0.5, 0.1, np.array([1.0, 2.0, np.nan, 3.0]), None)


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        ([0.0, 0.0], r"^pose: expected \[x, y, yaw\] of shape \(3,\), got shape \(2,\)$"),
        ([0.0, np.nan, 0.0], r"^pose: expected finite \[x, y, yaw\], got \[0\.0, nan, 0\.0\]$"),
        ([[0.0, 0.0, 0.0]], r"got shape \(1, 3\)"),
    ],
)
def test_bad_pose(pose, match):
    for call in (
        lambda: scan_points(GOOD_SCAN, pose),
        lambda: OccupancyGrid().update(GOOD_SCAN, pose, 6.0),
        lambda: detectable_region(GOOD_SCAN, pose, 6.0),
        lambda: detectable_mask(GOOD_SCAN, pose, 6.0, [0.0], [0.0]),
    ):
        with pytest.raises(PerceptionError, match=match):
            call()


@pytest.mark.parametrize(
    ("scan", "match"),
    [
        (Scan(0.0, 0.0, 0.1, np.zeros((2, 2)), None), r"ranges: expected \(B,\) ranges"),
        (Scan(0.0, 0.0, 0.1, np.array([1.0, -1.0]), None), r"ranges: expected ranges >= 0"),
        (Scan(0.0, 0.0, 0.0, np.array([1.0, 1.0]), None), r"angle_increment: expected .*> 0"),
        (Scan(0.0, np.nan, 0.1, np.array([1.0, 1.0]), None), r"angle_min: expected a finite"),
        (object(), r"expected a scan with angle_min, angle_increment and ranges"),
    ],
)
def test_bad_scan(scan, match):
    with pytest.raises(PerceptionError, match=match):
        scan_points(scan, [0.0, 0.0, 0.0])


def test_bad_points_and_parameters():
    with pytest.raises(PerceptionError, match=r"^points: expected \(N, 2\) points, got shape"):
        extract_segments(np.zeros((5, 3)))
    with pytest.raises(PerceptionError, match=r"points: expected finite coordinates"):
        extract_segments(np.full((5, 2), np.nan))
    with pytest.raises(PerceptionError, match=r"range_noise: expected a finite number >= 0"):
        extract_segments(np.zeros((5, 2)), range_noise=-0.01)
    with pytest.raises(PerceptionError, match=r"min_points: expected an integer >= 2, got 1"):
        extract_segments(np.zeros((5, 2)), min_points=1)
    with pytest.raises(PerceptionError, match=r"beams: expected \(5,\) integer beam indices"):
        extract_segments(np.zeros((5, 2)), beams=[0, 1, 2])
    with pytest.raises(PerceptionError, match=r"beams: expected increasing beam indices"):
        extract_segments(np.zeros((5, 2)), beams=[0, 1, 1, 2, 3])
    with pytest.raises(PerceptionError, match=r"resolution: expected a finite number > 0"):
        OccupancyGrid(0.0)
    with pytest.raises(PerceptionError, match=r"SensorModel\.p_hit: expected a number in"):
        SensorModel(p_hit=0.4)
    with pytest.raises(PerceptionError, match=r"would grow to \d+ x \d+ cells .* max_cells = 1000"):
        OccupancyGrid(max_cells=1000).update(GOOD_SCAN, [0, 0, 0], max_range=6.0)
    with pytest.raises(PerceptionError, match=r"max_range: expected a finite number > 0"):
        OccupancyGrid().update(GOOD_SCAN, [0, 0, 0], max_range=np.nan)
    with pytest.raises(PerceptionError, match=r"xs: expected a 1-D array of cell centres"):
        detectable_mask(GOOD_SCAN, [0, 0, 0], 6.0, np.zeros((2, 2)), [0.0])
    with pytest.raises(PerceptionError, match=r"fov: .* keeps fewer than two beams"):
        detectable_region(GOOD_SCAN, [0, 0, 0], 6.0, fov=0.01)
    with pytest.raises(PoseError, match=r"poses: expected \(N, 4\) rows"):
        interpolate_pose(np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match=r"poses: expected finite values"):
        interpolate_pose(np.array([[0.0, 0, 0, np.nan], [1.0, 0, 0, 0]]), 0.5)


def test_segments_must_come_from_the_scan():
    scan = synth_scan([((3.0, -5.0), (3.0, 0.5))], [0.0, 0.0, 0.0])
    _, segs = scan_segments(scan, [0.0, 0.0, 0.0])
    short = Scan(0.0, -0.1, 0.1, np.array([3.0, 3.0, 3.0]), None)
    with pytest.raises(
        PerceptionError, match=r"segments\[0\]: points 0\.\.\d+ are not in this scan"
    ):
        occluding_edges(short, [0.0, 0.0, 0.0], segs)
    map_wall = dataclasses.replace(segs[0], first=None, last=None)
    with pytest.raises(PerceptionError, match=r"expected a segment from this scan's points"):
        occluding_edges(scan, [0.0, 0.0, 0.0], [map_wall])
