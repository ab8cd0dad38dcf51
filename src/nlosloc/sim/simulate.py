"""Simulate a capture session from a scene: audio, SLAM poses, depth scans, detections.

Physics uses the true robot pose; ``poses.csv`` gets the pose SLAM would
report (with the scene's SLAM error). Every random draw comes from the scene's
seed, one independent stream per sensor, so changing one sensor's noise does
not reshuffle the others.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import soundfile as sf

from nlosloc.errors import SceneError
from nlosloc.io import Scan, Session
from nlosloc.sim.channels import apply_channels
from nlosloc.sim.geometry import ray_cast, wrap_angle
from nlosloc.sim.propagation.paths import Path, find_paths
from nlosloc.sim.propagation.render import render_paths
from nlosloc.sim.scene import Scene, mic_positions
from nlosloc.sim.signals import clap_pulse, clicker_pulse, gabor_pulse, ricker_pulse, voice_pulse
from nlosloc.sim.world import World


@dataclass
class EventRecord:
    """What the simulator did for one sound event (ground truth for tests and plots).

    Attributes
    ----------
    t : float
        Emission time, s.
    source : (3,) array
        Target position, metres, map frame.
    pose : (3,) array
        True robot pose during reception ``[x, y, yaw]``.
    mics : (M, 3) array
        Microphone positions in the map frame, metres.
    paths : list of list of Path
        Per microphone, every path rendered.
    centre_paths : list of Path
        Paths to the array centre (for plots and truth files).
    """

    t: float
    source: np.ndarray
    pose: np.ndarray
    mics: np.ndarray
    paths: list = field(default_factory=list)
    centre_paths: list = field(default_factory=list)


@dataclass
class Simulation:
    """A simulated session and the ground truth behind it."""

    scene: Scene
    session: Session
    events: list[EventRecord]
    true_poses: np.ndarray


def source_signal(scene: Scene) -> np.ndarray:
    """The scene's source pulse at its sample rate, peak 1, starting at emission."""
    src, fs = scene.source, scene.sample_rate
    if src.signal == "clicker":
        return clicker_pulse(fs)
    if src.signal == "ricker":
        return ricker_pulse(fs, src.frequency)
    if src.signal == "gabor":
        return gabor_pulse(fs, src.frequency, src.cycles)
    if src.signal == "voice":
        return voice_pulse(fs, seed=scene.seed)
    if src.signal == "clap":
        return clap_pulse(fs, seed=scene.seed)
    try:
        x, wav_fs = sf.read(src.file, dtype="float64", always_2d=True)
    except (sf.LibsndfileError, RuntimeError) as e:
        raise SceneError(f"{src.file}: unreadable source WAV: {e}") from None
    if wav_fs != int(round(fs)):
        raise SceneError(f"{src.file}: sample rate {wav_fs} Hz, expected the scene's {fs:g} Hz")
    x = x[:, 0]
    peak = np.max(np.abs(x)) if len(x) else 0.0
    if not np.isfinite(peak) or peak == 0:
        raise SceneError(f"{src.file}: source WAV is silent or not finite")
    return x / peak


def simulate(scene: Scene, progress=None) -> Simulation:
    """Simulate a session.

    Parameters
    ----------
    scene : Scene
    progress : callable, optional
        Called as ``progress(done, total)`` after each event.

    Returns
    -------
    Simulation
    """
    # one stream per draw; a new draw takes a new child, so the others stay as they were
    rng_audio, rng_pose, rng_scan, rng_det, rng_mics = (
        np.random.default_rng(s) for s in np.random.SeedSequence(scene.seed).spawn(5)
    )
    world = scene.world()
    fs, c = scene.sample_rate, scene.speed_of_sound
    n_samples = int(np.ceil(scene.duration * fs))
    n_mics = len(scene.array)
    audio = np.zeros((n_samples, n_mics))
    pulse = source_signal(scene) * scene.source.level

    records = []
    for k, ev in enumerate(scene.events):
        # the robot pose when the sound reaches it (it may be walking)
        p0 = scene.trajectory.pose(ev.t)[0]
        t_rx = ev.t + np.hypot(*(ev.position[:2] - p0[:2])) / c
        pose = scene.trajectory.pose(t_rx)[0]
        mics = mic_positions(scene.array, pose)
        rec = EventRecord(t=ev.t, source=ev.position, pose=pose, mics=mics)
        for m in range(n_mics):
            paths = find_paths(world, ev.position, mics[m], scene.paths)
            rec.paths.append(paths)
            n0, ir = render_paths(paths, fs, c, scene.render, t_offset=ev.t)
            if len(ir) == 0:
                continue
            sig = np.convolve(ir, pulse)
            _add(audio[:, m], n0, sig)
        centre = np.array([*pose[:2], float(np.mean(scene.array[:, 2]))])
        rec.centre_paths = find_paths(world, ev.position, centre, scene.paths)
        records.append(rec)
        if progress is not None:
            progress(k + 1, len(scene.events))
    audio = apply_channels(audio, fs, scene.channels, rng_mics)
    if scene.noise_rms > 0:
        audio += rng_audio.normal(0.0, scene.noise_rms, audio.shape)

    pose_t = np.arange(0.0, scene.duration + 1e-9, 1.0 / scene.slam.rate)
    if pose_t[-1] < scene.duration:
        pose_t = np.append(pose_t, scene.duration)
    true_poses = scene.trajectory.pose(pose_t)
    reported = _slam_poses(true_poses, pose_t, scene, rng_pose)

    scans = _scans(scene, world, rng_scan, rng_det)
    mount = np.zeros(6)
    mount[:2] = scene.camera.position
    session = Session(
        audio=audio.astype(np.float32),
        sample_rate=fs,
        start_time=0.0,
        array=scene.array.copy(),
        poses=np.column_stack([pose_t, reported]),
        scans=scans,
        max_range=scene.camera.max_range,
        p_detect=scene.camera.p_detect,
        speed_of_sound=c,
        truth=np.array([[e.t, e.position[0], e.position[1]] for e in scene.events]),
        meta={"generator": {"scene": scene.name, "seed": scene.seed}},
        scan_mount=mount,
        camera_mount=mount.copy(),
    )
    return Simulation(scene=scene, session=session, events=records, true_poses=true_poses)


def _add(buf: np.ndarray, n0: int, sig: np.ndarray):
    """Add ``sig`` into ``buf`` starting at sample ``n0``, clipped to the buffer."""
    a, b = max(n0, 0), min(n0 + len(sig), len(buf))
    if b > a:
        buf[a:b] += sig[a - n0 : b - n0]


def _slam_poses(true_poses, t, scene: Scene, rng) -> np.ndarray:
    """Poses as SLAM reports them: drift (random walk) plus white noise."""
    sl = scene.slam
    out = true_poses.copy()
    if sl.drift > 0:
        dt = np.diff(t, prepend=t[0])
        out[:, :2] += np.cumsum(
            rng.normal(0, 1, (len(t), 2)) * sl.drift * np.sqrt(dt)[:, None], axis=0
        )
    if sl.position_noise > 0:
        out[:, :2] += rng.normal(0.0, sl.position_noise, (len(t), 2))
    if sl.yaw_noise > 0:
        out[:, 2] += rng.normal(0.0, sl.yaw_noise, len(t))
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def target_position(scene: Scene, t: float) -> np.ndarray:
    """Where the target is at time ``t``: at its latest event's position (its first before it)."""
    times = np.array([e.t for e in scene.events])
    i = max(int(np.searchsorted(times, t, side="right")) - 1, 0)
    return scene.events[i].position


def _scans(scene: Scene, world: World, rng_scan, rng_det) -> list[Scan]:
    cam = scene.camera
    beams = cam.beam_angles()
    times = np.arange(0.0, scene.duration, 1.0 / cam.rate)
    scans = []
    for t in times:
        x, y, yaw = scene.trajectory.pose(t)[0]
        # the camera sits at cam.position on the robot, its axes the robot's
        px, py = (float(v) for v in cam.position)
        origin = np.array(
            [x + np.cos(yaw) * px - np.sin(yaw) * py, y + np.sin(yaw) * px + np.cos(yaw) * py]
        )
        ranges = ray_cast(
            origin, yaw + beams, world.faces_a, world.faces_b, max_range=cam.max_range
        )
        hit = np.isfinite(ranges)
        ranges = np.where(hit, ranges + rng_scan.normal(0.0, cam.range_noise, len(ranges)), np.nan)
        ranges = np.where(hit, np.clip(ranges, 0.0, None), np.nan)
        dets = np.zeros((0, 2))
        target = target_position(scene, t)[:2]
        if detectable(origin, yaw, target, cam, world) and rng_det.random() < cam.p_detect:
            c_, s_ = np.cos(yaw), np.sin(yaw)
            d = target - origin
            local = np.array([c_ * d[0] + s_ * d[1], -s_ * d[0] + c_ * d[1]])
            dets = (local + rng_det.normal(0.0, cam.detection_noise, 2))[None, :]
        scans.append(Scan(float(t), cam.angle_min, cam.angle_increment, ranges, dets))
    return scans


def detectable(origin, yaw: float, target, cam, world: World) -> bool:
    """Whether the camera at ``origin`` facing ``yaw`` could see ``target``.

    In the field of view, within range and with a clear line of sight.
    """
    d = np.asarray(target, float) - np.asarray(origin, float)
    r = float(np.hypot(*d))
    if r > cam.max_range:
        return False
    bearing = float(wrap_angle(np.arctan2(d[1], d[0]) - yaw - cam.yaw))
    if abs(bearing) > 0.5 * cam.fov:
        return False
    return not world.blocked(origin, target)


def truth_paths_jsonl(sim: Simulation) -> str:
    """Ground truth of the paths to the array centre, one JSON line per event."""
    c = sim.scene.speed_of_sound
    lines = []
    for k, rec in enumerate(sim.events):
        yaw = rec.pose[2]
        items = []
        for p in sorted(rec.centre_paths, key=lambda p: p.length):
            az = p.azimuth()
            items.append(
                {
                    "kind": p.kind,
                    "vertical": p.vertical,
                    "arrival": rec.t + p.delay(c),
                    "length": p.length,
                    "gain": p.gain,
                    "azimuth_map": az,
                    "azimuth_robot": float(wrap_angle(az - yaw)),
                    "elevation": p.elevation,
                    "points": np.round(p.points, 6).tolist(),
                    "edge": p.edge,
                    "edge2": p.edge2,
                    "faces": list(p.faces),
                }
            )
        lines.append(
            json.dumps({"event": k, "t": rec.t, "pose": rec.pose.tolist(), "paths": items})
        )
    return "\n".join(lines) + "\n"


__all__ = ["EventRecord", "Path", "Simulation", "simulate", "source_signal", "truth_paths_jsonl"]
