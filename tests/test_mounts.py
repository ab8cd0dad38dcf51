"""Session format 2: sensor mounts and a channel map, used everywhere (issue 16).

A session written with the array, the scan and the camera mounted off the robot's
origin (and the microphones among other channels of the file) must localize exactly
as the same recording written in the base frame (format 1); a simulated camera off
the origin must put the map's walls where the world has them; and every malformed
mount is one line naming the key.
"""

import copy
import math
import re

import numpy as np
import pytest
import soundfile as sf

from nlosloc.errors import SessionError
from nlosloc.io import read_session, write_session
from nlosloc.localizer import localize
from nlosloc.observe import observe_session
from nlosloc.poses import compose_planar, invert_planar, mount_points, rpy_matrix
from nlosloc.sim.scene import load_scene, scene_from_dict
from nlosloc.sim.simulate import simulate
from simcache import simulated_copy

ARRAY_MOUNT = np.array([0.05, -0.02, 0.30, 0.0, 0.0, 0.7])
SCAN_YAW = 0.4
CAMERA_MOUNT = np.array([0.10, -0.05, 0.50, 0.0, 0.0, 0.3])


def test_rpy_matrix_is_urdf_fixed_axis():
    # yaw a quarter turn: the child's x axis is the parent's y
    np.testing.assert_allclose(rpy_matrix(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # pitch a quarter turn: x goes to -z (right-handed about y)
    np.testing.assert_allclose(rpy_matrix(0, math.pi / 2, 0) @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    # the camera-optical frame (rpy -pi/2, 0, -pi/2): its z (forward) is the body's x
    opt = rpy_matrix(-math.pi / 2, 0, -math.pi / 2)
    np.testing.assert_allclose(opt @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(opt @ [1, 0, 0], [0, -1, 0], atol=1e-12)  # x right
    r = rpy_matrix(0.3, -0.2, 1.1)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_planar_compose_and_invert():
    a = np.array([1.0, 2.0, 0.5])
    b = np.array([0.3, -0.4, -1.0])
    ab = compose_planar(a, b)
    # the child's origin is a's point b, its yaw the sum
    c, s = math.cos(0.5), math.sin(0.5)
    np.testing.assert_allclose(ab, [1 + c * 0.3 + s * 0.4, 2 + s * 0.3 - c * 0.4, -0.5])
    np.testing.assert_allclose(compose_planar(a, invert_planar(a)), 0, atol=1e-12)
    np.testing.assert_allclose(compose_planar(invert_planar(a), a), 0, atol=1e-12)


def _mounted_copy(session, folder):
    """``session`` written as format 2: array, scan and camera off the origin, 10 channels."""
    write_session(session, folder)
    # the scan in a frame turned SCAN_YAW on the robot (no offset: the same beams),
    # the detections in the camera's frame
    toml = (folder / "session.toml").read_text()
    lines = (folder / "scans.jsonl").read_text().splitlines()
    import json

    rel = compose_planar(invert_planar(CAMERA_MOUNT[[0, 1, 5]]), [0.0, 0.0, 0.0])
    c, s = math.cos(rel[2]), math.sin(rel[2])
    out = []
    for line in lines:
        o = json.loads(line)
        o["angle_min"] -= SCAN_YAW
        for d in o.get("detections", []):
            x, y = d["x"], d["y"]
            d["x"], d["y"] = rel[0] + c * x - s * y, rel[1] + s * x + c * y
        out.append(json.dumps(o))
    (folder / "scans.jsonl").write_text("\n".join(out) + "\n")
    # the microphones in the array's own frame
    r = rpy_matrix(*ARRAY_MOUNT[3:])
    local = (session.array - ARRAY_MOUNT[:3]) @ r
    positions = "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in p) + "]" for p in local)
    positions += "]"
    # a processed channel first and a playback channel last (as the ReSpeaker USB's)
    audio = np.asarray(session.audio, dtype=np.float32)
    rng = np.random.default_rng(0)
    wide = np.column_stack(
        [audio.mean(axis=1), audio, rng.normal(0, 0.1, len(audio)).astype(np.float32)]
    )
    sf.write(folder / "audio.wav", wide, int(session.sample_rate), subtype="FLOAT")
    toml = toml.replace('"nlosloc-session/1"', '"nlosloc-session/2"')
    toml = re.sub(r"positions = .*", f"positions = {positions}", toml)
    chans = list(range(2, 2 + len(audio[0])))
    xyz, rpy = ARRAY_MOUNT[:3].tolist(), ARRAY_MOUNT[3:].tolist()
    toml = toml.replace(
        "[camera]\n",
        f"channels = {chans}\npose = {{xyz = {xyz}, rpy = {rpy}}}\n\n[camera]\n"
        f"pose = {{xyz = {CAMERA_MOUNT[:3].tolist()}, rpy = {CAMERA_MOUNT[3:].tolist()}}}\n",
    )
    toml += f"\n[scan]\npose = {{xyz = [0.0, 0.0, 0.4], rpy = [0.0, 0.0, {SCAN_YAW}]}}\n"
    (folder / "session.toml").write_text(toml)


def test_mounted_session_reads_into_the_base_frame(tmp_path):
    base = simulated_copy("chamber:5").session
    _mounted_copy(base, tmp_path / "v2")
    s2 = read_session(tmp_path / "v2")
    np.testing.assert_allclose(s2.array, base.array, atol=1e-12)
    np.testing.assert_array_equal(s2.audio, base.audio)
    np.testing.assert_allclose(s2.scan_mount[[0, 1, 5]], [0, 0, SCAN_YAW])
    np.testing.assert_allclose(s2.camera_mount, CAMERA_MOUNT)
    # every scan and detection lands where the base session's does in the map
    for a, b in zip(base.scans, s2.scans, strict=True):
        pa, pb = base.sensor_pose(a), s2.sensor_pose(b)
        ang_a = pa[2] + a.angle_min
        ang_b = pb[2] + b.angle_min
        assert math.isclose(math.remainder(ang_a - ang_b, 2 * math.pi), 0, abs_tol=1e-12)
        if a.detections is not None and len(a.detections):
            ma = pa[:2] + a.detections @ rpy_matrix(0, 0, pa[2])[:2, :2].T
            mb = pb[:2] + b.detections @ rpy_matrix(0, 0, pb[2])[:2, :2].T
            np.testing.assert_allclose(ma, mb, atol=1e-12)


def test_mounted_session_localizes_as_the_base_frame_one(tmp_path):
    base = simulated_copy("chamber:5").session
    _mounted_copy(base, tmp_path / "v2")
    r1 = localize(read_session(tmp_path / "v2"))
    r0 = localize(base)
    assert len(r0.events) == len(r1.events) > 0
    for a, b in zip(r0.events, r1.events, strict=True):
        assert (a.kind, a.verdict.status) == (b.kind, b.verdict.status)
        assert math.hypot(a.x - b.x, a.y - b.y) < 1e-6


def test_mounted_session_writes_back_the_same(tmp_path):
    base = simulated_copy("chamber:5").session
    _mounted_copy(base, tmp_path / "v2")
    s2 = read_session(tmp_path / "v2")
    write_session(s2, tmp_path / "again")
    s3 = read_session(tmp_path / "again")
    assert "nlosloc-session/2" in (tmp_path / "again/session.toml").read_text()
    np.testing.assert_allclose(s3.array, s2.array, atol=1e-12)
    np.testing.assert_allclose(s3.scan_mount, s2.scan_mount)
    np.testing.assert_allclose(s3.camera_mount, s2.camera_mount)
    for a, b in zip(s2.scans, s3.scans, strict=True):
        if a.detections is not None:
            np.testing.assert_allclose(a.detections, b.detections, atol=1e-12)


def _camera_off_origin(position):
    scene = load_scene("chamber:5")
    from nlosloc._toml import tomllib
    from nlosloc.sim.scene import builtin_scene_text

    data = tomllib.loads(builtin_scene_text("chamber"))
    data["camera"]["position"] = list(position)
    scene = scene_from_dict(data, "chamber-offset", position=5)
    return simulate(scene)


def test_simulated_camera_off_origin_maps_the_edge_where_it_is():
    """A camera 0.3 m right of and 0.2 m ahead of the robot's origin: with its mount the
    occluder's end lands on (2.0, 0.5); read as if at the origin, it does not."""
    sim = _camera_off_origin([0.2, -0.3])
    assert np.allclose(sim.session.scan_mount[:2], [0.2, -0.3])
    edge = np.array([2.0, 0.5])
    ob = observe_session(sim.session)[0]
    assert ob.diffraction is not None
    assert np.hypot(*(ob.diffraction.point - edge)) < 0.03
    wrong = copy.deepcopy(sim.session)
    wrong.scan_mount = np.zeros(6)
    wrong.camera_mount = np.zeros(6)
    obw = observe_session(wrong)[0]
    tied = obw.diffraction is not None and obw.diffraction.point is not None
    # misplaced by the offset, the edge is either not where the sound bends or far off
    assert not tied or np.hypot(*(obw.diffraction.point - edge)) > 0.25
    est = localize(sim.session).events[-1]
    truth = sim.session.truth[-1, 1:]
    base = localize(simulated_copy("chamber:5").session).events[-1]
    # as accurate as the camera at the origin (the views differ a little)
    assert math.hypot(est.x - truth[0], est.y - truth[1]) < 0.15
    assert math.hypot(base.x - truth[0], base.y - truth[1]) < 0.15


def test_mount_round_trips_through_the_writer(tmp_path):
    sim = _camera_off_origin([0.2, -0.3])
    write_session(sim.session, tmp_path / "s")
    text = (tmp_path / "s/session.toml").read_text()
    assert 'format = "nlosloc-session/2"' in text
    s = read_session(tmp_path / "s")
    np.testing.assert_allclose(s.scan_mount, sim.session.scan_mount)
    np.testing.assert_allclose(mount_points(np.zeros((1, 3)), s.camera_mount)[0, :2], [0.2, -0.3])


BAD_MOUNTS = {
    "v1 with a pose": (
        ("nlosloc-session/2", "nlosloc-session/1"),
        ("[camera]\n", "pose = {xyz = [0.1, 0, 0]}\n\n[camera]\n"),
        r"session\.toml: array\.pose: sensor mounts need format = 'nlosloc-session/2'",
    ),
    "v1 with channels": (
        ("nlosloc-session/2", "nlosloc-session/1"),
        ("[camera]\n", "channels = [1, 2, 3, 4, 5, 6, 7, 8]\n\n[camera]\n"),
        r"array\.channels: a channel map needs format = 'nlosloc-session/2'",
    ),
    "optical frame": (
        ("max_range", "pose = {rpy = [-1.5708, 0.0, -1.5708]}\nmax_range"),
        ("", ""),
        r"camera\.pose\.rpy: roll -1\.57, pitch 0 rad: the camera's frame must be level",
    ),
    "unknown pose key": (
        ("max_range", "pose = {xyz = [0.1, 0, 0], yaw = 0.3}\nmax_range"),
        ("", ""),
        r"camera\.pose: expected a table \{xyz = \[x, y, z\], rpy = \[roll, pitch, yaw\]\}",
    ),
    "short xyz": (
        ("max_range", "pose = {xyz = [0.1, 0]}\nmax_range"),
        ("", ""),
        r"camera\.pose\.xyz: expected 3 numbers, got \[0\.1, 0\]",
    ),
    "channels short": (
        ("[camera]\n", "channels = [1, 2, 3]\n\n[camera]\n"),
        ("", ""),
        r"array\.channels: 3 channels for 8 microphones",
    ),
    "channel beyond the file": (
        ("[camera]\n", "channels = [1, 2, 3, 4, 5, 6, 7, 12]\n\n[camera]\n"),
        ("", ""),
        r"audio\.wav: array\.channels names channel 12, the file has 8",
    ),
    "channel repeated": (
        ("[camera]\n", "channels = [1, 1, 3, 4, 5, 6, 7, 8]\n\n[camera]\n"),
        ("", ""),
        r"array\.channels: expected distinct channel numbers from 1",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_MOUNTS))
def test_bad_mount_is_one_line_naming_the_key(tmp_path, case):
    base = simulated_copy("chamber:5").session
    write_session(base, tmp_path / "s")
    p = tmp_path / "s/session.toml"
    text = p.read_text().replace("nlosloc-session/1", "nlosloc-session/2")
    for old, new in BAD_MOUNTS[case][:2]:
        if old:
            text = text.replace(old, new, 1)
    p.write_text(text)
    with pytest.raises(SessionError) as e:
        read_session(tmp_path / "s")
    assert "\n" not in str(e.value)
    assert re.search(BAD_MOUNTS[case][2], str(e.value)), str(e.value)


@pytest.mark.parametrize("axis_deg", [90.0, 180.0])
def test_camera_fov_limits_the_no_detection_region_to_the_cameras_cone(axis_deg):
    """A full-circle scan (a lidar) of a round room 3 m across, a camera of 60 deg looking
    at ``axis_deg`` in the scan's frame (180: across the scan's seam at +-pi): the
    no-detection likelihood covers the cells within 30 deg of that axis, no others."""
    from nlosloc.io import Scan
    from nlosloc.likelihood.visual import log_camera

    n = 720
    scan = Scan(0.0, -math.pi, 2 * math.pi / n, np.full(n, 3.0), np.zeros((0, 2)))
    xs = ys = np.linspace(-2.5, 2.5, 101)
    ll = log_camera(
        scan, [0.0, 0.0, 0.0], 6.0, 0.9, xs, ys, fov=math.radians(60), axis=math.radians(axis_deg)
    )
    X, Y = np.meshgrid(xs, ys)
    bearing = np.degrees(np.arctan2(Y, X))
    off = np.abs((bearing - axis_deg + 180) % 360 - 180)
    r = np.hypot(X, Y)
    inside = (off < 29) & (r > 0.1) & (r < 2.9)
    outside = (off > 31) & (r > 0.1)
    assert np.all(ll[inside] == pytest.approx(math.log(0.1)))
    assert np.all(ll[outside] == 0.0)


def test_camera_fov_reads_writes_and_needs_format_2(tmp_path):
    base = simulated_copy("chamber:5").session
    s = copy.deepcopy(base)
    s.camera_fov = math.radians(60)
    write_session(s, tmp_path / "s")
    assert "fov = " in (tmp_path / "s/session.toml").read_text()
    assert read_session(tmp_path / "s").camera_fov == pytest.approx(math.radians(60))
    p = tmp_path / "s/session.toml"
    text = p.read_text().replace("nlosloc-session/2", "nlosloc-session/1")
    p.write_text("\n".join(x for x in text.splitlines() if not x.startswith("pose = ")))
    with pytest.raises(SessionError, match=r"camera\.fov: needs format = 'nlosloc-session/2'"):
        read_session(tmp_path / "s")
