"""The simulated sensors: audio levels and timing, depth scans, detections, SLAM poses."""

import dataclasses

import numpy as np
import pytest

from nlosloc.sim.scene import load_scene
from nlosloc.sim.signals import clicker_pulse, gabor_pulse, ricker_pulse
from nlosloc.sim.simulate import simulate
from simcache import simulated_copy as _sim


@pytest.fixture(scope="module")
def los_sim():
    scene = load_scene("los")
    cam = dataclasses.replace(scene.camera, rate=50.0)
    return simulate(dataclasses.replace(scene, camera=cam, duration=4.0))


@pytest.fixture(scope="module")
def chamber5():
    return _sim("chamber:5")


def test_scan_ranges_match_the_wall_within_noise(los_sim):
    # the side wall is 0.1 m thick around y = -1.5: its near face is y = -1.45
    scene = los_sim.scene
    hits, truth = [], []
    for scan in los_sim.session.scans:
        ang = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
        down = np.sin(ang) < -0.3
        r_true = 1.45 / -np.sin(ang[down])
        keep = r_true <= scene.camera.max_range
        hits.append(scan.ranges[down][keep])
        truth.append(r_true[keep])
    err = np.concatenate(hits) - np.concatenate(truth)
    assert np.all(np.isfinite(err))
    assert abs(err.mean()) < 3 * 0.01 / np.sqrt(len(err))
    assert err.std() == pytest.approx(0.01, rel=0.1)


def test_beams_that_see_nothing_are_null(chamber5):
    scan = chamber5.session.scans[0]
    ang = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
    # robot at the origin facing 25 deg; beams between the screen end (14 deg) and the
    # point where the reflecting wall comes within 6 m (asin(2.5/6) = 24.6 deg) see nothing
    world = ang + np.deg2rad(25.0)
    gap = (world > np.deg2rad(15.0)) & (world < np.deg2rad(22.0))
    assert gap.sum() > 5
    assert np.all(np.isnan(scan.ranges[gap]))
    seen = np.abs(world - np.deg2rad(19.5)) > np.deg2rad(6.5)
    assert np.all(np.isfinite(scan.ranges[seen]))


def test_detections_rate_and_noise(los_sim):
    scene = los_sim.scene
    dets = [s.detections for s in los_sim.session.scans]
    n = len(dets)
    rate = np.mean([len(d) == 1 for d in dets])
    p = scene.camera.p_detect
    assert abs(rate - p) < 3 * np.sqrt(p * (1 - p) / n)
    pts = np.vstack([d for d in dets if len(d)])
    # robot at the origin facing +x: robot frame = map frame
    target = scene.events[0].position[:2]
    err = pts - target
    assert np.all(np.abs(err.mean(axis=0)) < 4 * 0.05 / np.sqrt(len(pts)))
    assert err.std(axis=0) == pytest.approx([0.05, 0.05], rel=0.2)


def test_no_detection_of_a_hidden_target(chamber5):
    assert all(len(s.detections) == 0 for s in chamber5.session.scans)


def test_los_chamber_position_is_detected():
    sim = _sim("chamber:1")
    rate = np.mean([len(s.detections) for s in sim.session.scans])
    assert rate > 0.6


def test_noise_floor_and_direct_level(los_sim):
    s = los_sim.session
    scene = los_sim.scene
    first = min(p.length for p in los_sim.events[0].paths[0]) / scene.speed_of_sound + 0.3
    noise = s.audio[: int((first - 0.01) * s.sample_rate)]
    assert noise.std() == pytest.approx(scene.noise_rms, rel=0.02)
    # the direct pulse arrives with amplitude level / r at each microphone: its energy over
    # 3 ms is (level / r)^2 times the pulse's (invariant to sub-sample shifts); the wall's
    # reflection comes 4.3 ms after the direct sound
    rec = los_sim.events[0]
    pulse = clicker_pulse(s.sample_rate)[:140]
    for m in range(s.audio.shape[1]):
        direct = next(p for p in rec.paths[m] if p.kind == "direct")
        t = rec.t + direct.length / scene.speed_of_sound
        n0 = int(t * s.sample_rate) - 20
        seg = s.audio[n0 : n0 + len(pulse) + 20, m].astype(float)
        amp = np.sqrt((seg**2).sum() / (pulse**2).sum())
        assert amp * direct.length == pytest.approx(scene.source.level, rel=0.02)


def test_first_arrival_is_the_diffraction(chamber5):
    s = chamber5.session
    rec = chamber5.events[0]
    c = chamber5.scene.speed_of_sound
    for m in (0, 3, 6):
        first = min(rec.paths[m], key=lambda p: p.length)
        assert first.kind == "diffraction"
        n = int((rec.t + first.length / c) * s.sample_rate)
        before = s.audio[n - 200 : n - 20, m]
        after = s.audio[n : n + 100, m]
        assert np.max(np.abs(before)) < 5 * chamber5.scene.noise_rms
        assert np.max(np.abs(after)) > 10 * np.max(np.abs(before))


def test_same_seed_same_session_other_seed_other_noise():
    scene = load_scene("los")
    a, b = simulate(scene), simulate(scene)
    np.testing.assert_array_equal(a.session.audio, b.session.audio)
    c = simulate(dataclasses.replace(scene, seed=scene.seed + 1))
    assert not np.array_equal(a.session.audio, c.session.audio)


def test_walking_robot_poses_and_slam_error():
    scene = load_scene("corridor")
    scene = dataclasses.replace(
        scene, slam=dataclasses.replace(scene.slam, drift=0.0, position_noise=0.02)
    )
    sim = simulate(scene)
    poses = sim.session.poses
    t = poses[:, 0]
    # true path: from (0.5, 1) at t = 0.5 s along +x at 0.4 m/s until x = 4.5
    x_true = np.clip(0.5 + 0.4 * (t - 0.5), 0.5, 4.5)
    np.testing.assert_allclose(sim.true_poses[:, 0], x_true, atol=1e-12)
    err = poses[:, 1:3] - sim.true_poses[:, :2]
    assert err.std(axis=0) == pytest.approx([0.02, 0.02], rel=0.15)
    assert np.all(np.diff(t) > 0)
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(scene.duration)


def test_floor_reflection_adds_a_path_from_below():
    scene = load_scene("los")
    on = dataclasses.replace(scene, paths=dataclasses.replace(scene.paths, floor_reflection=0.8))
    rec = simulate(on).events[0]
    floor = [p for p in rec.paths[0] if p.vertical == "floor" and p.kind == "direct"]
    assert len(floor) == 1
    d = rec.mics[0][:2] - rec.source[:2]
    assert floor[0].length == pytest.approx(np.hypot(np.hypot(*d), 2.0))
    assert floor[0].elevation < 0


@pytest.mark.parametrize(
    ("pulse", "lo", "hi"),
    [
        (lambda fs: clicker_pulse(fs), 500.0, 9000.0),
        (lambda fs: gabor_pulse(fs, 1000.0, 2.0), 300.0, 2300.0),
        (lambda fs: ricker_pulse(fs, 2000.0), 400.0, 5000.0),
    ],
)
def test_pulse_bands(pulse, lo, hi):
    """At least 90 % of each pulse's energy lies in its documented band."""
    fs = 48000.0
    x = pulse(fs)
    assert np.max(np.abs(x)) == pytest.approx(1.0)
    spec = np.abs(np.fft.rfft(x, 1 << 15)) ** 2
    f = np.fft.rfftfreq(1 << 15, 1 / fs)
    frac = spec[(f >= lo) & (f <= hi)].sum() / spec.sum()
    assert frac > 0.9


def test_two_storey_array_layout(tmp_path):
    text = load_scene_text("los").replace(
        'layout = "ring"', 'layout = "two-storey"\nheights = [0.9, 1.1]'
    )
    f = tmp_path / "two.toml"
    f.write_text(text)
    scene = load_scene(f)
    assert scene.array.shape == (16, 3)
    assert sorted(set(scene.array[:, 2])) == [0.9, 1.1]
    np.testing.assert_allclose(np.hypot(scene.array[:, 0], scene.array[:, 1]), 0.10)


def load_scene_text(name):
    from nlosloc.sim.scene import builtin_scene_text

    return builtin_scene_text(name)


def test_wav_source_signal_is_used(tmp_path):
    import soundfile as sf

    fs = 48000
    t = np.arange(int(0.002 * fs)) / fs
    burst = 0.5 * np.sin(2 * np.pi * 1500 * t) * np.hanning(len(t))
    sf.write(tmp_path / "burst.wav", burst, fs)
    text = load_scene_text("los").replace(
        'signal = "clicker"', 'signal = "wav"\nfile = "burst.wav"'
    )
    (tmp_path / "s.toml").write_text(text)
    sim = simulate(load_scene(tmp_path / "s.toml"))
    rec = sim.events[0]
    direct = next(p for p in rec.paths[0] if p.kind == "direct")
    n0 = int((rec.t + direct.length / sim.scene.speed_of_sound) * fs) - 20
    seg = sim.session.audio[n0 : n0 + len(t) + 40, 0].astype(float)
    # normalised to peak 1, scaled by level / r: energy ratio gives the amplitude
    ref = burst / np.max(np.abs(burst))
    amp = np.sqrt((seg**2).sum() / (ref**2).sum())
    assert amp * direct.length == pytest.approx(sim.scene.source.level, rel=0.02)
    # and its spectrum peaks at the burst's frequency
    f = np.fft.rfftfreq(4096, 1 / fs)
    assert f[np.argmax(np.abs(np.fft.rfft(seg, 4096)))] == pytest.approx(1500, abs=30)


@pytest.mark.parametrize(
    ("k", "angle"), list(enumerate([-20, 5, 12, 20, 30, 40, 50, 65, 80], start=1))
)
def test_chamber_positions_have_their_documented_nlos_angles(k, angle):
    from nlosloc.sim.world import nlos_angle

    scene = load_scene(f"chamber:{k}")
    world = scene.world()
    (edge,) = [e for e in world.edges if np.allclose(e.apex, [2.0, 0.5])]
    robot = scene.trajectory.pose(0.0)[0, :2]
    target = scene.events[0].position[:2]
    assert np.degrees(nlos_angle(edge, robot, target)) == pytest.approx(angle, abs=0.05)
    assert np.hypot(*(target - edge.apex)) == pytest.approx(1.5, abs=1e-3)
    # in view exactly when the NLOS angle is negative
    assert world.blocked(robot, target) == (angle > 0)
