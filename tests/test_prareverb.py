"""The ``pra-reverb`` suite: reverberant non-convex rooms rendered by pyroomacoustics.

Geometry is checked on every session without rendering; the conventions
(amplitude, timing) on a free field against our simulator; one small session
is rendered (twice) for determinism, its RT60, SNR, truth and scans.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from scipy.signal import filtfilt, firwin

from nlosloc.bench.crosscheck import rir_arrivals
from nlosloc.bench.prareverb import (
    PraAcoustics,
    PraReverbConfig,
    add_click,
    pra_cases,
    pra_layout,
    pra_recording,
    pra_response,
    reception_poses,
)
from nlosloc.sim.geometry import point_segment_distance, ray_cast
from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.scene import mic_positions, scene_from_dict
from nlosloc.sim.signals import clicker_pulse
from nlosloc.sim.simulate import detectable, simulate

pra = pytest.importorskip("pyroomacoustics")

# a static, 16 kHz session with two clicks: the cheapest to render
SMALL = 22


@pytest.fixture(scope="module")
def layouts():
    return [pra_layout(k) for k in pra_cases()]


@pytest.fixture(scope="module")
def small():
    return pra_recording(SMALL)


def test_suite_size_and_balance(layouts):
    cfg = PraReverbConfig()
    assert len(pra_cases()) >= 20
    assert pra_cases(quick=True) == [0, 1, 2, 3]
    assert Counter(lay.kind for lay in layouts) == {"l-shape": 12, "partition": 12}
    assert sum(lay.walking for lay in layouts) == cfg.n_walking
    rates = Counter(lay.data["simulation"]["sample_rate"] for lay in layouts)
    assert rates == {48000.0: 20, 16000.0: 4}
    assert Counter(lay.data["source"]["signal"] for lay in layouts) == dict(cfg.signals)
    for lay in layouts:
        assert 0.2 <= lay.rt60 <= 0.8
        assert 2.4 <= lay.height <= 3.2
        assert 10.0 <= lay.snr_db <= 30.0
        assert 2 <= len(lay.data["target"]["times"]) <= 4
        assert lay.data["simulation"]["duration"] <= 2.5
    assert SMALL in pra_cases()
    assert not layouts[SMALL].walking


def test_layouts_are_deterministic(layouts):
    again = pra_layout(7)
    assert np.array_equal(again.corners, layouts[7].corners)
    assert again.data == layouts[7].data
    assert again.render_seed == layouts[7].render_seed


@pytest.mark.parametrize("k", pra_cases())
def test_target_out_of_sight_and_reached_by_reflections(layouts, k):
    scene = layouts[k].scene()
    world = scene.world()
    target = scene.events[0].position
    assert all(np.array_equal(e.position, target) for e in scene.events)
    # never seen by the camera, nor in the line of sight of the array at any click
    frames = np.arange(0.0, scene.duration, 1.0 / scene.camera.rate)
    for x, y, yaw in scene.trajectory.pose(frames):
        assert world.blocked([x, y], target[:2])
        assert not detectable(np.array([x, y]), yaw, target[:2], scene.camera, world)
    cfg = PathConfig(reflection_order=2, diffraction=False, combined=False)
    for pose in reception_poses(scene):
        assert world.blocked(pose[:2], target[:2])
        for m in mic_positions(scene.array, pose):
            assert world.blocked(m[:2], target[:2])
        paths = find_paths(world, target, [pose[0], pose[1], 1.0], cfg)
        assert paths
        assert all(p.kind == "reflection" for p in paths)
        assert min(p.order for p in paths) == 1
    # at least half a metre from every wall (a metre where the room allows)
    d = point_segment_distance(target[:2], world.faces_a, world.faces_b)
    assert d.min() >= 0.4


def _one_mic_scene(t: float, distance: float, fs: float) -> dict:
    """Our scene of a free field: one microphone at the origin, the target ``distance`` away."""
    return {
        "simulation": {"sample_rate": fs, "duration": t + 0.1, "seed": 1},
        "propagation": {"reflection_order": 0, "diffraction": False},
        "array": {"layout": "custom", "positions": [[0.0, 0.0, 1.0]]},
        "robot": {"pose": [0.0, 0.0, 0.0]},
        "target": {"height": 1.0, "position": [distance, 0.0], "times": [t]},
    }


@pytest.mark.parametrize("fs", [48000.0, 16000.0])
def test_free_field_time_and_amplitude_match_ours(fs):
    t, r, c = 0.1234567, 2.0, 343.0
    ours = simulate(scene_from_dict(_one_mic_scene(t, r, fs), "free-field")).session.audio[:, 0]
    # pyroomacoustics: a big anechoic room around the same source and microphone
    corners = np.array([[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]])
    anechoic = PraAcoustics(absorption=1.0, ism_order=0, ray_tracing=False)
    resp = pra_response(corners, 10.0, [r, 0.0, 1.0], [[0.0, 0.0, 1.0]], fs, c, anechoic)
    delta = np.zeros((len(ours), 1))
    add_click(delta, resp, np.array([1.0]), t, fs)
    times, amps = rir_arrivals(delta[:, 0], 0, [t + r / c], fs)
    assert times[0] == pytest.approx((t + r / c) * fs, abs=1.0)
    assert times[0] == pytest.approx((t + r / c) * fs, abs=0.05)  # in fact much closer
    assert amps[0] == pytest.approx(1.0 / r, rel=0.05)
    # the clicker through both: one waveform below 0.8 Nyquist (pyroomacoustics' own
    # fractional delay filter adds to our kernel's roll-off above)
    theirs = np.zeros((len(ours), 1))
    add_click(theirs, resp, clicker_pulse(fs), t, fs)
    h = firwin(101, 0.8)
    a, b = filtfilt(h, 1.0, ours.astype(float)), filtfilt(h, 1.0, theirs[:, 0])
    assert np.max(np.abs(b - a)) < 0.01 * np.max(np.abs(a))


def test_image_sources_agree_with_ours_in_the_non_convex_rooms(layouts):
    for k in (0, 2):  # an L and a partitioned room
        lay = layouts[k]
        scene = lay.scene()
        mics = mic_positions(scene.array, reception_poses(scene)[0])
        target = scene.events[0].position
        ism = PraAcoustics(absorption=0.2, ism_order=2, ray_tracing=False)
        resp = pra_response(lay.corners, lay.height, target, mics, 16000.0, 343.0, ism)
        cfg = PathConfig(reflection_order=2, diffraction=False, combined=False)
        for m, images in zip(mics, resp.images, strict=True):
            plan = images[np.abs(images[:, 2] - target[2]) < 1e-6]  # no floor or ceiling
            theirs = np.sort(np.linalg.norm(plan[:, :3] - m, axis=1))
            ours = np.sort([p.length for p in find_paths(scene.world(), target, m, cfg)])
            np.testing.assert_allclose(theirs, ours, atol=1e-5)


def test_rendering_is_deterministic(small):
    again = pra_recording(SMALL)
    assert np.array_equal(again.session.audio, small.session.audio)
    assert again.meta["rt60_measured_s"] == small.meta["rt60_measured_s"]


def test_rt60_snr_and_meta(small):
    m = small.meta
    assert m["rt60_measured_s"] == pytest.approx(m["rt60_asked_s"], rel=0.25)
    assert m["snr_db_measured"] == pytest.approx(m["snr_db_asked"], abs=1.5)
    assert m["room_kind"] in ("l-shape", "partition")
    assert m["sample_rate"] == small.session.sample_rate == 16000.0
    assert m["source"] in ("clicker", "ricker", "gabor")
    assert len(m["snr_db_events"]) == len(small.truths)
    # the audio is in the session, reverberant: energy long after each click
    audio = small.session.audio
    assert audio.dtype == np.float32
    assert audio.shape[1] == 8
    fs = small.session.sample_rate
    t1 = small.truths[0].paths[0].time
    late = audio[int((t1 + 0.1) * fs) : int((t1 + 0.15) * fs)]
    noise = audio[: int(0.2 * fs)]
    assert np.mean(late.astype(float) ** 2) > 3 * np.mean(noise.astype(float) ** 2)


def test_truth_paths(small):
    c = small.session.speed_of_sound
    lay = pra_layout(SMALL)
    scene = lay.scene()
    assert np.allclose(small.session.truth[:, 0], [e.t for e in scene.events])
    for tr, ev in zip(small.truths, scene.events, strict=True):
        assert tr.t == ev.t
        assert (tr.x, tr.y) == tuple(ev.position[:2])
        assert not tr.los
        assert np.isnan(tr.nlos_angle_deg)
        assert {p.kind for p in tr.paths} == {"reflection"}
        assert {p.order for p in tr.paths} <= {1, 2}
        assert tr.paths[0].order == 1
        lengths = [p.length for p in tr.paths]
        assert lengths == sorted(lengths)
        for p in tr.paths:
            assert p.time == pytest.approx(tr.t + p.length / c, abs=1e-12)


def test_scans_see_the_walls_pyroomacoustics_renders(small):
    lay = pra_layout(SMALL)
    scene = lay.scene()
    room = pra.Room.from_corners(lay.corners.T, fs=16000)
    room.extrude(lay.height)
    # the vertical walls' floor edges, as pyroomacoustics holds them
    sides = [w.corners for w in room.walls if np.ptp(w.corners[2]) > 0]
    floor = [s[:2, s[2] < 1e-9].T for s in sides]
    a = np.array([f[0] for f in floor])
    b = np.array([f[1] for f in floor])
    cam = scene.camera
    assert len(small.session.scans) == int(np.ceil(scene.duration * cam.rate))
    for scan in small.session.scans:
        x, y, yaw = scene.trajectory.pose(scan.t)[0]
        angles = yaw + scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
        expect = ray_cast(np.array([x, y]), angles, a, b, max_range=cam.max_range)
        seen = np.isfinite(scan.ranges)
        assert np.array_equal(seen, np.isfinite(expect))
        assert np.max(np.abs(scan.ranges[seen] - expect[seen])) < 6 * cam.range_noise
        assert scan.detections is None or len(scan.detections) == 0
