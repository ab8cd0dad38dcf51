"""Real rigs in (issue 16): bags, trajectories, boards, and their parts against known answers.

The round trips write real ROS 2 bags with ``rosbags`` (tests/rigbag.py: the way
respeaker_ros, a laser driver, a depth camera, a SLAM node and a detector write
theirs) from simulated sessions, import them with one command, and compare the
estimates with the original session's.
"""

import io
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from nlosloc.boards import (
    board,
    boards,
    from_odas,
    from_pyroomacoustics,
    to_odas,
    to_pyroomacoustics,
)
from nlosloc.errors import SessionError
from nlosloc.io import read_session
from nlosloc.localizer import localize
from nlosloc.poses import rpy_matrix
from nlosloc.rigs.arrayspec import array_spec
from nlosloc.rigs.chunks import assemble
from nlosloc.rigs.depth import depth_to_scan, fill_invalid
from nlosloc.rigs.pcm import decode_pcm, encode_pcm
from nlosloc.rigs.rosbag import BagOptions, read_bag
from nlosloc.rigs.tf import TransformTree
from nlosloc.rigs.trajectories import base_trajectory, read_trajectory
from rigbag import OPTICAL, rig_session, write_bag

# --- PCM -------------------------------------------------------------------------------


def test_pcm_known_bytes():
    assert decode_pcm(b"\x00\x80\xff\x7f", 1, "S16LE")[:, 0].tolist() == [-1.0, 32767 / 32768]
    assert decode_pcm(b"\x80\x00", 1, "S16BE")[0, 0] == -1.0
    assert decode_pcm(b"\xff\xff\x7f\x00\x00\x80", 1, "S24LE")[:, 0].tolist() == pytest.approx(
        [8388607 / 8388608, -1.0]
    )
    assert decode_pcm(b"\x80\x00", 1, "U8")[:, 0].tolist() == [0.0, -1.0]
    # interleaved: frame k holds channel 0 then channel 1
    x = decode_pcm(np.array([1, 2, 3, 4], dtype="<i2").tobytes(), 2, "S16LE") * 32768
    assert x.tolist() == [[1, 2], [3, 4]]


@pytest.mark.parametrize(
    ("subtype", "fmt"),
    [("PCM_16", "S16LE"), ("PCM_24", "S24LE"), ("PCM_32", "S32LE"), ("FLOAT", "F32LE")],
)
def test_pcm_decodes_as_libsndfile_does(tmp_path, subtype, fmt):
    """A WAV's data chunk decoded by us equals libsndfile's reading of the file."""
    x = np.random.default_rng(0).uniform(-0.9, 0.9, (257, 3))
    buf = io.BytesIO()
    sf.write(buf, x, 16000, subtype=subtype, format="WAV")
    raw = buf.getvalue()
    pos = raw.index(b"data") + 8
    ours = decode_pcm(raw[pos : pos + 257 * 3 * (int(fmt[1:3]) // 8)], 3, fmt)
    theirs, _ = sf.read(io.BytesIO(raw), dtype="float32", always_2d=True)
    np.testing.assert_allclose(ours, theirs, atol=1e-7)
    assert np.abs(decode_pcm(encode_pcm(x, fmt), 3, fmt) - x).max() < 2 / 32768


@pytest.mark.parametrize("bad", ["S12LE", "F16LE", "S16", "mp3"])
def test_pcm_unknown_format_is_refused(bad):
    with pytest.raises(ValueError, match="sample format"):
        decode_pcm(b"\x00\x00", 1, bad)


def test_pcm_partial_frame_is_refused():
    with pytest.raises(ValueError, match="not a whole number of 2-channel S16LE frames"):
        decode_pcm(b"\x00\x00\x00", 2, "S16LE")


# --- chunks --------------------------------------------------------------------------


def _chunked(drops, stamped, jitter=0.01, seed=1):
    rng = np.random.default_rng(seed)
    fs, n, K = 16000, 1024, 300
    sig = rng.normal(0, 1, (n * K, 2)).astype(np.float32)
    keep = [k for k in range(K) if k not in drops]
    lag = 0 if stamped else 1
    t = np.array([100.0 + (k + lag) * n / fs + 0.004 + rng.exponential(jitter / 3) for k in keep])
    return sig, [sig[k * n : (k + 1) * n] for k in keep], t, fs, n


@pytest.mark.parametrize("stamped", [False, True])
def test_dropped_chunks_are_found_from_the_sample_count(stamped):
    sig, chunks, t, fs, n = _chunked({50, 51, 120, 299 - 1}, stamped)
    audio, start, gaps = assemble(chunks, t, fs, stamped)
    assert [(g.index, g.samples) for g in gaps] == [(50 * n, 2 * n), (120 * n, n), (298 * n, n)]
    assert audio.shape == sig.shape
    kept = np.ones(len(sig), bool)
    for k in (50, 51, 120, 298):
        kept[k * n : (k + 1) * n] = False
    np.testing.assert_array_equal(audio[kept], sig[kept])
    assert np.all(audio[~kept] == 0)
    # the start: 100 s plus the least delay (4 ms and a little)
    assert 100.004 <= start < 100.006


def test_jitter_alone_is_no_drop():
    _, chunks, t, fs, _ = _chunked(set(), False, jitter=0.02)
    assert assemble(chunks, t, fs, False)[2] == []


def test_a_gap_beyond_max_gap_is_refused():
    sig, chunks, t, fs, n = _chunked(set(), True)
    t = t.copy()
    t[100:] += 120.0
    with pytest.raises(ValueError, match="a gap of 120 s before chunk 100"):
        assemble(chunks, t, fs, True)


# --- TF ------------------------------------------------------------------------------


def _q(yaw):
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def test_tf_chain_against_hand_worked_poses():
    tree = TransformTree()
    tree.add("map", "odom", 0.0, [1, 0, 0], _q(math.pi / 2), static=False)
    tree.add("map", "odom", 10.0, [1, 0, 0], _q(math.pi / 2), static=False)
    for t in np.linspace(0, 10, 11):
        tree.add("odom", "base_link", t, [0.1 * t, 0, 0], _q(0.1 * t), static=False)
    tree.add("base_link", "laser", 0.0, [0.2, 0, 0.3], _q(0.0), static=True)
    # base at t = 5: odom (0.5, 0, yaw 0.5) in a map where odom sits at (1, 0), turned 90 deg
    np.testing.assert_allclose(
        tree.planar("map", "base_link", [5.0])[0], [1, 0.5, 2.0708], atol=1e-4
    )
    # halfway between samples: linear translation, slerped yaw
    np.testing.assert_allclose(
        tree.planar("odom", "base_link", [2.5])[0], [0.25, 0, 0.25], atol=1e-9
    )
    lz = tree.planar("map", "laser", [5.0])[0]
    np.testing.assert_allclose(
        lz[:2], [1 + 0.2 * math.cos(2.0708), 0.5 + 0.2 * math.sin(2.0708)], atol=1e-4
    )
    np.testing.assert_allclose(
        tree.static_mount("base_link", "laser"), [0.2, 0, 0.3, 0, 0, 0], atol=1e-12
    )
    # the inverse lookup: the map's origin seen from the base at t = 0
    np.testing.assert_allclose(
        tree.planar("base_link", "map", [0.0])[0], [0, 1, -math.pi / 2], atol=1e-12
    )
    assert tree.span("map", "laser") == (0.0, 10.0)


def test_tf_refuses_extrapolation_and_two_parents():
    tree = TransformTree()
    tree.add("odom", "base_link", 1.0, [0, 0, 0], _q(0), static=False)
    tree.add("odom", "base_link", 2.0, [1, 0, 0], _q(0), static=False)
    with pytest.raises(ValueError, match=r"time 2\.5.* outside the transforms' span"):
        tree.planar("odom", "base_link", [2.5])
    with pytest.raises(ValueError, match="two parents"):
        tree.add("map", "base_link", 1.0, [0, 0, 0], _q(0), static=True)
    with pytest.raises(ValueError, match="no transform between 'odom' and 'camera'"):
        tree.planar("odom", "camera", [1.0])


# --- depth ---------------------------------------------------------------------------


def _K(W, H, fx):
    return [[fx, 0, (W - 1) / 2], [0, fx, (H - 1) / 2], [0, 0, 1]]


def test_depth_of_a_wall_ahead_is_its_horizontal_range():
    """A level camera 3 m from a wall across its view: range 3 / cos(bearing)."""
    W, H, fx = 160, 120, 80.0
    R = rpy_matrix(*OPTICAL)
    amin, inc, r = depth_to_scan(np.full((H, W), 3.0), _K(W, H, fx), R)
    ang = amin + inc * np.arange(W)
    assert amin == pytest.approx(-math.atan((W - 1) / 2 / fx))
    assert np.nanmax(np.abs(r - 3 / np.cos(ang))) < 0.02


def test_depth_of_a_pitched_camera_reads_the_horizon_row():
    """Pitched down 0.2 rad, the horizon lies fx tan(0.2) rows above the centre; the
    image holds a vertical wall 2 m ahead (depth 2 / cos of the pixel's off-axis
    angle below the horizon would be wrong): the scan still reads 2 m straight ahead."""
    W, H, f = 64, 200, 100.0
    pitch = 0.2
    R = rpy_matrix(0, pitch, 0) @ rpy_matrix(*OPTICAL)  # the level frame -> optical
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    K = np.array(_K(W, H, f))
    rays = np.stack([(u - K[0, 2]) / f, (v - K[1, 2]) / f, np.ones_like(u, float)], axis=-1)
    lev = rays @ R.T  # each pixel's ray in the level frame
    depth = 2.0 / lev[..., 0]  # z (optical) of the point on the wall x = 2
    amin, inc, r = depth_to_scan(depth, K, R, rows=0)
    ang = amin + inc * np.arange(W)
    assert np.nanmax(np.abs(r - 2 / np.cos(ang))) < 0.03
    with pytest.raises(ValueError, match="horizon is outside the image"):
        depth_to_scan(depth, K, rpy_matrix(0, 1.2, 0) @ rpy_matrix(*OPTICAL))


def test_invalid_beams_are_filled_only_inside_a_surface():
    nan = np.nan
    r = np.array([2.0, nan, nan, 2.09, 5.0, nan, 1.0, nan, nan, 4.0])
    bad = np.array([0, 1, 1, 0, 0, 1, 0, 1, 0, 0], bool)
    out = fill_invalid(r, bad)
    np.testing.assert_allclose(out[:4], [2.0, 2.03, 2.06, 2.09])  # one surface: interpolated
    assert out[5] == 1.0  # an edge: the nearer surface blocks
    assert np.isnan(out[7])  # next to a beam of no return: stays no return


# --- trajectories ----------------------------------------------------------------------


def _base_path():
    t = np.linspace(0, 5, 26)
    return t, np.column_stack([0.3 * t, 0.1 * t**2]), 0.2 * t


def _optical_tum(tmp_path, mount):
    """A visual SLAM system's TUM file: its optical frame, in its first optical frame."""
    t, xy, yaw = _base_path()
    Rb = np.array([rpy_matrix(0, 0, y) for y in yaw])
    pb = np.column_stack([xy, np.zeros(len(t))])
    Rc = Rb @ rpy_matrix(*mount[3:])
    pc = pb + Rb @ mount[:3]
    R0, p0 = Rc[0].T, -Rc[0].T @ pc[0]
    Rw, pw = R0 @ Rc, pc @ R0.T + p0
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(Rw).as_quat()
    lines = ["# timestamp tx ty tz qx qy qz qw"] + [
        " ".join(f"{v:.9f}" for v in (ti, *pi, *qi)) for ti, pi, qi in zip(t, pw, q, strict=True)
    ]
    (tmp_path / "orb.tum").write_text("\n".join(lines) + "\n")
    return tmp_path / "orb.tum"


def test_optical_trajectory_becomes_the_bases():
    import tempfile
    from pathlib import Path

    mount = np.array([0.1, 0.0, 0.5, *OPTICAL])
    with tempfile.TemporaryDirectory() as d:
        path = _optical_tum(Path(d), mount)
        t, R, p = read_trajectory(path, "tum")
        out = base_trajectory(t, R, p, "0.1 0 0.5 -1.5707963267948966 0 -1.5707963267948966")
        tt, xy, yaw = _base_path()
        np.testing.assert_allclose(out, np.column_stack([tt, xy, yaw]), atol=1e-6)
        # read as the robot's own: refused, with the hint
        with pytest.raises(SessionError, match="camera's .*trajectory.*--camera-to-base optical"):
            base_trajectory(t, R, p, None, where=str(path))


def test_kitti_needs_times_and_csv_reads(tmp_path):
    M = np.hstack([np.eye(3), [[1.0], [2.0], [0.0]]])
    (tmp_path / "k.txt").write_text(
        " ".join(map(str, M.ravel())) + "\n" + " ".join(map(str, M.ravel())) + "\n"
    )
    with pytest.raises(SessionError, match="KITTI trajectory has no times"):
        read_trajectory(tmp_path / "k.txt", "kitti")
    (tmp_path / "times.txt").write_text("0.0\n0.5\n")
    t, R, p = read_trajectory(tmp_path / "k.txt", "kitti", tmp_path / "times.txt")
    assert t.tolist() == [0.0, 0.5]
    assert p[1].tolist() == [1.0, 2.0, 0.0]
    (tmp_path / "p.csv").write_text("t,x,y,yaw\n0,1,2,0.5\n1,1.5,2,0.6\n")
    t, R, p = read_trajectory(tmp_path / "p.csv", "csv")
    np.testing.assert_allclose(base_trajectory(t, R, p)[1], [1, 1.5, 2, 0.6])
    (tmp_path / "bad.tum").write_text("0 0 0 0 0 0 0 2\n")
    with pytest.raises(SessionError, match="pose 1: quaternion qx qy qz qw is not of unit norm"):
        read_trajectory(tmp_path / "bad.tum", "tum")


# --- boards ----------------------------------------------------------------------------


def test_boards_have_their_published_geometry():
    b = boards()
    r6 = np.hypot(*b["respeaker-6mic"].positions[:, :2].T)
    np.testing.assert_allclose(r6, 0.0463, atol=1e-4)  # "R = 0.0463m"
    rc = np.hypot(*b["matrix-creator"].positions[:, :2].T)
    np.testing.assert_allclose(rc, math.hypot(0.020091, 0.048504), atol=1e-6)
    g = np.unique(np.round(b["uma16"].positions[:, :2], 4))
    np.testing.assert_allclose(np.diff(g), 0.042, atol=1e-9)  # the 42 mm grid
    assert board("respeaker-usb").channels == (2, 3, 4, 5)
    assert board("respeaker-usb").file_channels == 6
    assert len(board("uma8").positions) == 7
    assert board("uma8").file_channels == 8
    assert len(b) >= 8
    for bd in b.values():  # every board is a valid session array
        assert max(bd.channels) <= bd.file_channels
        d = np.linalg.norm(bd.positions[:, None] - bd.positions[None], axis=-1)
        assert np.min(d + np.eye(len(d))) >= 0.01


def test_odas_and_pyroomacoustics_round_trip():
    for bd in boards().values():
        pos, ch, n = from_odas(to_odas(bd.positions, bd.channels, bd.file_channels))
        np.testing.assert_allclose(pos, bd.positions, atol=1e-6)
        assert (ch, n) == (list(bd.channels), bd.file_channels)
        np.testing.assert_array_equal(
            from_pyroomacoustics(to_pyroomacoustics(bd.positions)), bd.positions
        )
    text = """# a hand-written ODAS file
    raw: { fS = 16000; nChannels = 6; }
    mapping: { map: (2, 3, 4, 5); }
    general: { samplerate: { mu = 16000; }; mics = (
        # Microphone 2
        { mu = ( -0.032, +0.000, +0.000 ); direction = ( +0.000, +0.000, +1.000 ); },
        { mu = ( +0.000, -0.032, +0.000 ); }, { mu = ( +0.032, +0.000, +0.000 ); },
        { mu = ( +0.000, +0.032, +0.000 ); } ); };"""
    pos, ch, n = from_odas(text)
    np.testing.assert_allclose(pos, board("respeaker-usb").positions)
    assert ch == [2, 3, 4, 5]
    assert n == 6
    import pyroomacoustics as pra

    R = pra.circular_2D_array([0, 0], 6, 0.0, 0.0463)
    np.testing.assert_allclose(from_pyroomacoustics(R)[:, 2], 0.0)
    with pytest.raises(ValueError, match="map has 2 channels for 4 microphones"):
        from_odas(text.replace("(2, 3, 4, 5)", "(2, 3)"))


def test_array_spec_resolves_a_stream():
    usb = array_spec("respeaker-usb")
    assert usb.resolve(6, "x")[1] == [2, 3, 4, 5]  # the full 6-channel stream
    assert usb.resolve(4, "x")[1] == [1, 2, 3, 4]  # respeaker_ros's audio_raw
    with pytest.raises(SessionError, match="the audio has 8 channels; respeaker-usb has 4"):
        usb.resolve(8, "x")
    assert array_spec("respeaker-usb", [1, 2, 3, 4]).resolve(6, "x")[1] == [1, 2, 3, 4]


# --- bags ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rig():
    return rig_session()


def _estimates(session):
    return np.array([[e.x, e.y] for e in localize(session).events])


@pytest.mark.slow
def test_respeaker_ros_bag_localizes_as_the_session_it_came_from(rig, tmp_path):
    """respeaker_ros's /audio_raw (S16LE, no header), a laser in its own frame, TF from a
    SLAM node, detections in the camera's optical frame, MCAP; a dropped chunk."""
    bag = write_bag(rig, tmp_path / "bag", gain=0.5 / np.abs(rig.audio).max(), drop_chunks=(5,))
    s, rep = read_bag(
        bag, BagOptions(array=array_spec("respeaker-usb"), array_frame="respeaker_base")
    )
    assert rep.topics["audio"] == "/audio_raw"
    assert rep.topics["scan"] == "/scan"
    assert any("1024 samples (0.064 s) dropped at" in w for w in rep.warnings)
    np.testing.assert_allclose(s.array, rig.array, atol=1e-12)
    np.testing.assert_allclose(s.scan_mount[[0, 1, 5]], [0.12, -0.05, 0.0], atol=1e-12)
    # the audio starts 0.25 s into the epoch second plus the least receive delay (3 ms+)
    assert 0.253 <= s.start_time < 0.256
    assert sum(x.detections is not None for x in s.scans) == len(rig.scans)
    e0, e1 = _estimates(rig), _estimates(s)
    assert e0.shape == e1.shape == (3, 2)
    assert np.max(np.hypot(*(e0 - e1).T)) < 1e-3


@pytest.mark.slow
def test_stamped_six_channel_depth_bag_localizes_as_its_session(rig, tmp_path):
    """AudioDataStamped, the ReSpeaker USB's 6 channels (F32LE), depth images in the
    camera's optical frame, sqlite3."""
    bag = write_bag(rig, tmp_path / "bag", storage="sqlite3", stream="usb6", depth=True)
    opts = BagOptions(
        array=array_spec("respeaker-usb"), array_frame="respeaker_base", camera_fov=1.5
    )
    with pytest.raises(SessionError, match="depth images carry no range limit"):
        read_bag(bag, opts)
    opts.max_range = rig.max_range
    s, rep = read_bag(bag, opts)
    assert rep.topics["depth"] == "/camera/depth/image_rect_raw"
    assert not rep.warnings
    np.testing.assert_allclose(s.audio, rig.audio, atol=1e-6)  # channels 2-5 of 6
    assert abs(s.start_time - 0.25) < 1e-6  # capture stamps
    assert s.camera_fov == 1.5
    # the detector's camera: its optical frame's forward axis, level, 0.5 m up
    np.testing.assert_allclose(s.camera_mount, [0.12, -0.05, 0.5, 0, 0, 0], atol=1e-9)
    e0, e1 = _estimates(rig), _estimates(s)
    assert np.max(np.hypot(*(e0 - e1).T)) < 0.1


def test_bag_errors_are_one_line(rig, tmp_path):
    bag = write_bag(rig, tmp_path / "bag", storage="sqlite3")
    spec = array_spec("respeaker-usb")
    cases = [
        (BagOptions(array=spec, audio_topic="/nope"), r"no topic '/nope' \(audio\)"),
        (
            BagOptions(array=spec, audio_topic="/scan"),
            r"topic '/scan' is sensor_msgs/msg/LaserScan",
        ),
        (BagOptions(array=spec, audio_info_topic="/nope"), r"no topic '/nope' \(audio info\)"),
        (
            BagOptions(array=spec, base_frame="base_footprint"),
            r"poses: no frame 'base_footprint' in /tf \(frames: base_link, ",
        ),
        (BagOptions(array=array_spec("uma16")), r"the audio has 4 channels; uma16 has 16"),
    ]
    for opts, what in cases:
        with pytest.raises(SessionError, match=what) as e:
            read_bag(bag, opts)
        assert "\n" not in str(e.value)
    with pytest.raises(SessionError, match="no such bag"):
        read_bag(tmp_path / "missing", BagOptions(array=spec))
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk/metadata.yaml").write_text("rosbag2_bagfile_information: 7\n")
    with pytest.raises(SessionError, match="not a readable ROS 2 bag"):
        read_bag(tmp_path / "junk", BagOptions(array=spec))


@pytest.mark.slow
def test_import_commands_one_line_each(rig, tmp_path):
    bag = write_bag(rig, tmp_path / "bag")
    cmd = [sys.executable, "-m", "nlosloc"]
    r = subprocess.run(
        cmd
        + [
            "import",
            "rosbag",
            str(bag),
            "--out",
            str(tmp_path / "s"),
            "--array",
            "respeaker-usb",
            "--array-frame",
            "respeaker_base",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "4 microphones at 16000 Hz" in r.stdout
    s = read_session(tmp_path / "s")
    assert 'format = "nlosloc-session/2"' in (tmp_path / "s/session.toml").read_text()
    assert np.max(np.hypot(*(_estimates(s) - _estimates(rig)).T)) < 1e-3
    # files: the same audio as a WAV, the poses as a TUM file of an optical frame
    sf.write(
        tmp_path / "rec.wav",
        np.column_stack([rig.audio.mean(axis=1), rig.audio]),
        16000,
        subtype="FLOAT",
    )
    lines = ["# t x y z qx qy qz qw"] + [
        f"{t} {x} {y} 0 0 0 {math.sin(a / 2)} {math.cos(a / 2)}" for t, x, y, a in rig.poses
    ]
    (tmp_path / "p.tum").write_text("\n".join(lines) + "\n")
    shutil.copy(tmp_path / "s/scans.jsonl", tmp_path / "scans.jsonl")
    r = subprocess.run(
        cmd
        + [
            "import",
            "files",
            "--audio",
            str(tmp_path / "rec.wav"),
            "--audio-start",
            "0",
            "--poses",
            str(tmp_path / "p.tum"),
            "--array",
            "respeaker-usb",
            "--channels",
            "2,3,4,5",
            "--array-pose",
            "0 0 1 0 0 0",
            "--out",
            str(tmp_path / "f"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    f = read_session(tmp_path / "f")
    np.testing.assert_allclose(f.audio, rig.audio, atol=1e-7)
    np.testing.assert_allclose(f.poses, rig.poses, atol=1e-9)
    np.testing.assert_allclose(f.array, rig.array, atol=1e-12)  # the board 1 m up
    # bad input: one line, exit 2
    r = subprocess.run(
        cmd
        + [
            "import",
            "rosbag",
            str(tmp_path / "nope"),
            "--out",
            str(tmp_path / "x"),
            "--array",
            "uma8",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert "no such bag" in r.stderr
    r = subprocess.run(
        cmd + ["import", "rosbag", str(bag), "--out", str(tmp_path / "x"), "--array", "nope"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "neither a board" in r.stderr
    r = subprocess.run(cmd + ["arrays", "respeaker-usb"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "channels = [2, 3, 4, 5]" in r.stdout


@pytest.mark.slow
def test_moving_robot_bag_localizes_as_its_session(tmp_path):
    """The robot drives 0.9 m at 0.3 m/s through the clicks: the poses come back through
    map -> odom (1 Hz, drifting) -> base_link (50 Hz) at the importer's 50 Hz."""
    rig = rig_session(duration=3.0, waypoints=[[0.0, 0.0], [0.8, 0.4]], speed=0.3)
    assert np.hypot(*(rig.poses[-1, 1:3] - rig.poses[0, 1:3])) > 0.85
    bag = write_bag(rig, tmp_path / "bag")
    s, _ = read_bag(
        bag, BagOptions(array=array_spec("respeaker-usb"), array_frame="respeaker_base")
    )
    # the imported poses are the session's, on the bag's clock (0.25 s into its second)
    t = s.poses[:, 0]
    np.testing.assert_allclose(s.poses[:, 1:3], rig.pose_at(t - 0.25)[:, :2], atol=1e-6)
    e0, e1 = _estimates(rig), _estimates(s)
    assert e0.shape == e1.shape == (3, 2)
    assert np.max(np.hypot(*(e0 - e1).T)) < 0.05
