"""The ``rooms`` suite: 50 generated rooms build, repeat, and keep the target hidden.

Geometry is checked on every default scene from the validated ``Scene`` itself
(independently of the generator's own checks); audio is simulated for two.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from nlosloc.bench.rooms import (
    RoomConfig,
    parse_room_spec,
    room,
    room_from_spec,
    room_info,
    room_scene,
    rooms_suite,
)
from nlosloc.errors import SceneError
from nlosloc.sim.geometry import point_segment_distance
from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.scene import Scene, mic_positions
from nlosloc.sim.simulate import detectable, simulate
from nlosloc.sim.world import nlos_angle


@pytest.fixture(scope="module")
def suite() -> list[tuple[Scene, dict]]:
    return [room(k) for k in range(50)]


def _fingerprint(scene: Scene) -> list:
    """Everything drawn, as plain numbers."""
    t = scene.trajectory
    return [
        [(w.name, w.points.tolist(), w.thickness, w.reflection) for w in scene.walls],
        [(e.t, e.position.tolist()) for e in scene.events],
        t.waypoints.tolist(),
        t.yaw,
        t.speed,
        t.start,
        scene.noise_rms,
        scene.seed,
        scene.duration,
        (scene.source.signal, scene.source.frequency, scene.source.cycles),
        (scene.slam.position_noise, scene.slam.yaw_noise, scene.slam.drift),
    ]


def _reception_pose(scene: Scene, ev) -> np.ndarray:
    p0 = scene.trajectory.pose(ev.t)[0]
    delay = np.hypot(*(ev.position[:2] - p0[:2])) / scene.speed_of_sound
    return scene.trajectory.pose(ev.t + delay)[0]


# ---------------------------------------------------------------------------
# specs


def test_suite_specs():
    assert rooms_suite() == [f"rooms:{k}" for k in range(50)]
    assert rooms_suite(3, seed=7) == ["rooms:0@7", "rooms:1@7", "rooms:2@7"]
    assert parse_room_spec("rooms:12") == (12, 0)
    assert parse_room_spec("rooms:12@3") == (12, 3)


@pytest.mark.parametrize(
    "spec", ["rooms", "rooms:", "rooms:x", "rooms:-1", "rooms:1@", "chamber:3"]
)
def test_bad_spec(spec):
    with pytest.raises(SceneError, match="expected rooms:K or rooms:K@SEED"):
        room_from_spec(spec)


@pytest.mark.parametrize(("index", "seed"), [(-1, 0), (1.5, 0), (True, 0), (0, -2)])
def test_bad_index_or_seed(index, seed):
    with pytest.raises(SceneError, match="expected an integer >= 0"):
        room_scene(index, seed)


def test_bad_config():
    with pytest.raises(ValueError, match=r"RoomConfig.size: expected 0 < lo <= hi"):
        RoomConfig(size=(10.0, 3.0))
    with pytest.raises(ValueError, match="RoomConfig.kinds"):
        RoomConfig(kinds=("cave",))


def test_gives_up_with_a_clear_error():
    cfg = RoomConfig(target_distance=(30.0, 40.0), max_tries=3)  # never fits a 10 m room
    with pytest.raises(SceneError, match=r"rooms:4: no valid \S+ layout in 3 tries"):
        room_info(4, cfg=cfg)


# ---------------------------------------------------------------------------
# the 50 default scenes


@pytest.mark.slow
def test_all_build(suite):
    assert len(suite) == 50
    for k, (scene, info) in enumerate(suite):
        assert scene.source_file == f"rooms:{k}"
        assert scene.sample_rate == 48000.0
        assert scene.array.shape == (8, 3)
        np.testing.assert_allclose(np.hypot(*scene.array[:, :2].T), 0.1)
        assert scene.camera.fov == pytest.approx(np.deg2rad(100.0))
        assert scene.paths.reflection_order == 2
        assert 3 <= len(scene.events) <= 5
        times = np.array([e.t for e in scene.events])
        assert np.all((np.diff(times) >= 1.5) & (np.diff(times) <= 2.0))
        assert scene.duration > times[-1]
        assert scene.slam.position_noise == 0.01
        assert np.rad2deg(scene.slam.yaw_noise) == pytest.approx(0.3)
        assert 0 <= scene.slam.drift <= 0.005
        assert scene.noise_rms > 0
        assert info["kind"] in scene.description
        assert {"kind", "size", "nlos_angle_deg", "walking", "signal"} <= set(info)
        assert json.loads(json.dumps(info)) == info


def test_sizes_and_walls(suite):
    for scene, info in suite:
        outer = [w for w in scene.walls if w.name.startswith("outer")]
        t = outer[0].thickness
        assert 0.1 <= t <= 0.3
        lo = np.min([w.outline().min(axis=0) for w in outer], axis=0)
        hi = np.max([w.outline().max(axis=0) for w in outer], axis=0)
        size = hi - lo - 2 * t  # interior between the walls' inner faces
        np.testing.assert_allclose(size, info["size"], atol=1e-9)
        assert np.all((size >= 3.0) & (size <= 10.0))
        assert all(0.6 <= w.reflection <= 0.95 for w in scene.walls)
        occ = scene.walls[-1]
        assert occ.name == "occluder"
        assert (occ.thickness == 0) == (info["kind"] == "thin-screen")
        assert len(occ.points) == (3 if info["kind"] == "l-corner" else 2)


def test_target_hidden_and_reached_by_diffraction_and_reflection(suite):
    cfg = PathConfig(reflection_order=2, diffraction=True, combined=False)
    for scene, info in suite:
        world = scene.world()
        occ = len(scene.walls) - 1
        target = scene.events[0].position
        assert all(np.array_equal(e.position, target) for e in scene.events)
        # the camera never sees it
        for x, y, yaw in scene.trajectory.pose(np.arange(0.0, scene.duration, 0.1)):
            assert not detectable(np.array([x, y]), yaw, target[:2], scene.camera, world)
        for k, ev in enumerate(scene.events):
            pose = _reception_pose(scene, ev)
            centre = np.array([*pose[:2], 1.0])
            for m in [centre, *mic_positions(scene.array, pose)]:
                assert world.blocked(m[:2], target[:2]), scene.source_file
            paths = find_paths(world, target, centre, cfg)
            kinds = Counter(p.kind for p in paths)
            assert kinds["direct"] == 0
            diff = [p for p in paths if p.kind == "diffraction" and world.edges[p.edge].wall == occ]
            assert diff, f"{scene.source_file}: no diffraction over the occluder at event {k}"
            assert any(
                p.kind == "reflection" and any(world.face_wall[f] != occ for f in p.faces)
                for p in paths
            ), f"{scene.source_file}: no reflection off an outer wall at event {k}"
            edge = world.edges[min(diff, key=lambda p: p.length).edge]
            angle = np.rad2deg(nlos_angle(edge, pose[:2], target[:2]))
            assert angle == pytest.approx(info["nlos_angles_deg"][k], abs=1e-6)
            assert angle > 0  # on the shadow side
            if k == 0:
                np.testing.assert_allclose(edge.apex, info["edge"], atol=1e-12)
                assert info["nlos_angle_deg"] == info["nlos_angles_deg"][0]


def test_robot_keeps_clear_of_walls(suite):
    for scene, info in suite:
        world = scene.world()
        wp = scene.trajectory.waypoints
        assert (len(wp) == 2) == info["walking"]
        if info["walking"]:
            length = float(np.hypot(*(wp[1] - wp[0])))
            assert 0.5 <= length <= 2.0
            assert 0.2 <= scene.trajectory.speed <= 0.5
        for s in np.linspace(0.0, 1.0, 21):
            p = wp[0] + s * (wp[-1] - wp[0])
            assert world.inside_wall(p) is None
            assert point_segment_distance(p, world.faces_a, world.faces_b).min() >= 0.3 - 1e-9


def test_suite_distribution(suite):
    infos = [info for _, info in suite]
    walking = sum(i["walking"] for i in infos)
    assert 10 <= walking <= 40  # at least 20 % each
    assert set(Counter(i["kind"] for i in infos)) == {"thin-screen", "thick-wall", "l-corner"}
    angles = np.array([i["nlos_angle_deg"] for i in infos])
    assert angles.min() < 15.0
    assert angles.max() > 40.0
    signals = Counter(i["signal"] for i in infos)
    assert signals["clicker"] > max(signals["gabor"], signals["ricker"]) > 0
    for scene, info in suite:
        src = scene.source
        if src.signal == "gabor":
            assert (src.frequency, src.cycles) == (1000.0, 2.0)
        if src.signal == "ricker":
            assert 2000.0 <= src.frequency <= 4000.0
        assert 15.0 <= info["snr_db"] <= 30.0


# ---------------------------------------------------------------------------
# repeatability


def test_same_seed_same_scene(suite):
    scene, info = suite[7]
    again = room_from_spec("rooms:7")
    assert _fingerprint(again) == _fingerprint(scene)
    assert again.description == scene.description
    assert room_info(7) == info
    assert _fingerprint(room_scene(7, seed=3)) == _fingerprint(room_from_spec("rooms:7@3"))


def test_different_seeds_or_indices_differ(suite):
    a = _fingerprint(suite[7][0])
    assert a != _fingerprint(room_scene(7, seed=1))
    assert a != _fingerprint(suite[8][0])


# ---------------------------------------------------------------------------
# audio: two scenes simulated


def test_simulated_snr_and_no_detections(suite):
    from nlosloc.audio.frontend import analyse_audio

    # the shortest static clicker scene and the shortest walking one with another signal
    static = [r for r in suite if not r[1]["walking"] and r[1]["signal"] == "clicker"]
    walking = [r for r in suite if r[1]["walking"] and r[1]["signal"] != "clicker"]
    for scene, info in (
        min(static, key=lambda r: r[0].duration),
        min(walking, key=lambda r: r[0].duration),
    ):
        sim = simulate(scene)
        assert all(sc.detections is None or len(sc.detections) == 0 for sc in sim.session.scans)
        an = analyse_audio(sim.session)
        assert len(an) == len(scene.events)
        snr = np.median([e.arrivals[0].snr_db for e in an])
        assert snr == pytest.approx(info["snr_db"], abs=2.0), scene.source_file
