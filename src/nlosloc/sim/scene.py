"""Scene description: walls, robot, sensors and the target's sound events.

A scene is a TOML file (format documented in ``docs/scenes.md``) or the name of
a built-in scene (``nlosloc scenes`` lists them; ``chamber:4`` picks target
position 4 of the chamber). :func:`load_scene` validates everything where it
is defined and raises :class:`~nlosloc.errors.SceneError` with a one-line
message naming the file, the key and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from nlosloc._toml import tomllib
from nlosloc.arrays import preset, preset_names
from nlosloc.boards import boards
from nlosloc.configfile import read_toml, shown
from nlosloc.errors import SceneError
from nlosloc.sim.channels import ChannelConfig
from nlosloc.sim.geometry import offset_polyline
from nlosloc.sim.propagation.paths import PathConfig
from nlosloc.sim.propagation.render import RenderConfig
from nlosloc.sim.world import World, build_world


@dataclass(frozen=True)
class Wall:
    """A vertical wall: a polyline in plan with a thickness.

    Attributes
    ----------
    name : str
    points : (V, 2) array
        Centre line, metres, map frame.
    thickness : float
        Metres; 0 makes a thin screen (straight walls only).
    reflection : float
        Pressure reflection coefficient in [0, 1].
    """

    name: str
    points: np.ndarray
    thickness: float
    reflection: float

    def outline(self) -> np.ndarray:
        """Plan outline: the ``(2, 2)`` segment of a thin screen or the polygon of a thick wall."""
        if self.thickness == 0:
            return self.points
        return offset_polyline(self.points, self.thickness)


@dataclass(frozen=True)
class CameraConfig:
    """RGB-D camera: its depth scan and target detector.

    Attributes
    ----------
    fov : float
        Horizontal field of view, radians.
    yaw : float
        Optical axis in the robot frame, radians.
    position : (2,) array
        Where the camera sits on the robot, robot frame, metres (its scans and
        detections are in a frame there, with the robot's axes: ``[scan]`` and
        ``[camera] pose`` of the session).
    max_range : float
        Metres.
    p_detect : float
        Probability of detecting a visible target in range.
    range_noise : float
        Standard deviation of depth noise, metres.
    detection_noise : float
        Standard deviation of detected positions (each axis), metres.
    rate : float
        Frame rate, Hz.
    angle_increment : float
        Angle between scan beams, radians.
    """

    fov: float = np.deg2rad(87.0)
    yaw: float = 0.0
    position: np.ndarray = field(default_factory=lambda: np.zeros(2))
    max_range: float = 6.0
    p_detect: float = 0.9
    range_noise: float = 0.01
    detection_noise: float = 0.05
    rate: float = 10.0
    angle_increment: float = np.deg2rad(0.5)

    def beam_angles(self) -> np.ndarray:
        """Beam directions in the robot frame, radians ``(B,)``."""
        n = int(np.floor(self.fov / self.angle_increment + 1e-9)) + 1
        return self.angle_min + self.angle_increment * np.arange(n)

    @property
    def angle_min(self) -> float:
        """First beam's direction in the robot frame, radians."""
        return self.yaw - 0.5 * self.fov


@dataclass(frozen=True)
class Trajectory:
    """Robot trajectory: a static pose, or waypoints followed at constant speed.

    Attributes
    ----------
    waypoints : (W, 2) array
        Plan positions, metres (one row for a static robot).
    yaw : float or None
        Static heading, radians; None to face along the path.
    speed : float
        m/s along the path.
    start : float
        Session time at which the robot leaves the first waypoint, s.
    """

    waypoints: np.ndarray
    yaw: float | None = 0.0
    speed: float = 0.0
    start: float = 0.0

    def pose(self, t) -> np.ndarray:
        """True pose ``[x, y, yaw]`` at times ``t`` (s) -> ``(N, 3)`` (metres, radians)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        wp = self.waypoints
        if len(wp) == 1 or self.speed == 0:
            xy = np.repeat(wp[:1], len(t), axis=0)
            heading = np.full(len(t), self.yaw if self.yaw is not None else 0.0)
            return np.column_stack([xy, heading])
        seg = np.diff(wp, axis=0)
        seglen = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(seglen)])
        s = np.clip((t - self.start) * self.speed, 0.0, cum[-1])
        i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        frac = (s - cum[i]) / seglen[i]
        xy = wp[i] + frac[:, None] * seg[i]
        heading = (
            np.arctan2(seg[i, 1], seg[i, 0]) if self.yaw is None else np.full(len(t), self.yaw)
        )
        return np.column_stack([xy, heading])


@dataclass(frozen=True)
class SlamConfig:
    """Error of the poses that SLAM reports (physics always uses the true pose).

    Attributes
    ----------
    position_noise : float
        White noise on x and y, metres (standard deviation).
    yaw_noise : float
        White noise on yaw, radians.
    drift : float
        Random-walk drift of x and y, metres per sqrt(second).
    rate : float
        Pose rate written to ``poses.csv``, Hz.
    """

    position_noise: float = 0.0
    yaw_noise: float = 0.0
    drift: float = 0.0
    rate: float = 30.0


@dataclass(frozen=True)
class SourceConfig:
    """The target's sound.

    Attributes
    ----------
    signal : str
        ``clicker``, ``ricker``, ``gabor``, ``voice`` (a call in the 300–3400 Hz
        band), ``clap`` or ``wav``.
    frequency : float
        Centre frequency for ``ricker`` and ``gabor``, Hz.
    cycles : float
        Length of a ``gabor`` pulse in periods (its band narrows as it grows).
    file : Path or None
        WAV file for ``wav`` (its first channel).
    level : float
        Peak pressure of the direct sound at 1 m, Pa.
    """

    signal: str = "clicker"
    frequency: float = 3000.0
    cycles: float = 3.0
    file: Path | None = None
    level: float = 1.0


@dataclass(frozen=True)
class Event:
    """One sound event: emission time (s) and position ``[x, y, z]`` (m, map frame)."""

    t: float
    position: np.ndarray


@dataclass(frozen=True)
class Scene:
    """Everything the simulator needs. Build with :func:`load_scene`.

    Attributes
    ----------
    name, description : str
    source_file : str
        Where the scene came from (file path or ``builtin:NAME``), for messages.
    sample_rate : float
        Hz.
    speed_of_sound : float
        m/s.
    duration : float
        Length of the recording, s.
    seed : int
        Seed of every random draw (noise, detections, SLAM error).
    walls : list of Wall
    paths : PathConfig
    render : RenderConfig
    array : (M, 3) array
        Microphone positions in the robot frame, metres.
    camera : CameraConfig
    trajectory : Trajectory
    slam : SlamConfig
    source : SourceConfig
    events : list of Event
    noise_rms : float
        Microphone self-noise, Pa RMS (white, independent per channel).
    positions : (P, 2) array
        Numbered target positions of the scene (1-based in names), metres.
    channels : ChannelConfig
        Gain, phase and self-noise spread of the microphones (ideal by default).
    """

    name: str
    description: str
    source_file: str
    sample_rate: float
    speed_of_sound: float
    duration: float
    seed: int
    walls: list[Wall]
    paths: PathConfig
    render: RenderConfig
    array: np.ndarray
    camera: CameraConfig
    trajectory: Trajectory
    slam: SlamConfig
    source: SourceConfig
    events: list[Event]
    noise_rms: float
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    channels: ChannelConfig = field(default_factory=ChannelConfig)

    def world(self) -> World:
        """The walls' reflecting faces and diffracting edges."""
        return build_world([w.outline() for w in self.walls], [w.reflection for w in self.walls])


# ---------------------------------------------------------------------------
# TOML loading and validation


class _Table:
    """A TOML table with typed, validated access that names file and key in errors."""

    def __init__(self, data: dict, file: str, prefix: str = ""):
        self.data = data
        self.file = file
        self.prefix = prefix

    def key(self, k: str) -> str:
        return f"{self.prefix}{k}"

    def fail(self, k: str, msg: str):
        raise SceneError(f"{self.file}: {self.key(k)}: {msg}")

    def sub(self, k: str) -> _Table:
        v = self.data.get(k, {})
        if not isinstance(v, dict):
            self.fail(k, f"expected a table, got {type(v).__name__}")
        return _Table(v, self.file, f"{self.key(k)}.")

    def number(self, k, default=None, *, lo=None, hi=None, lo_open=False, required=False):
        if k not in self.data:
            if required:
                self.fail(k, "missing required key")
            return default
        v = self.data[k]
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(k, f"expected a number, got {v!r}")
        try:
            v = float(v)
        except OverflowError:
            self.fail(k, "expected a finite number, got an integer too large for a float")
        if not np.isfinite(v):
            self.fail(k, f"expected a finite number, got {v}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.fail(k, f"expected {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            self.fail(k, f"expected <= {hi:g}, got {v:g}")
        return v

    def integer(self, k, default=None, *, lo=None, hi=None):
        v = self.data.get(k, default)
        if k in self.data and (isinstance(v, bool) or not isinstance(v, int)):
            self.fail(k, f"expected an integer, got {v!r}")
        if v is not None and lo is not None and v < lo:
            self.fail(k, f"expected >= {lo}, got {shown(v)}")
        if v is not None and hi is not None and v > hi:
            self.fail(k, f"expected <= {hi}, got {shown(v)}")
        return v

    def boolean(self, k, default):
        v = self.data.get(k, default)
        if not isinstance(v, bool):
            self.fail(k, f"expected true or false, got {v!r}")
        return v

    def string(self, k, default=None, choices=None):
        v = self.data.get(k, default)
        if v is not None and not isinstance(v, str):
            self.fail(k, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            self.fail(k, f"expected one of {', '.join(choices)}, got {v!r}")
        return v

    def array(
        self, k, width, default=None, *, required=False, min_rows=1, bound=1e4, max_rows=10_000
    ):
        """A ``(rows, width)`` array (or ``(rows,)`` without ``width``) of finite numbers.

        Every value's magnitude is at most ``bound`` (metres, seconds) and there
        are ``min_rows`` to ``max_rows`` rows.
        """
        if k not in self.data:
            if required:
                self.fail(k, "missing required key")
            return default
        v = self.data[k]
        shown = repr(v)[:60]
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError, OverflowError):
            if width is None:
                self.fail(k, f"expected a list of numbers, got {shown}")
            self.fail(k, f"expected a list of [{', '.join('v' * width)}] numbers, got {shown}")
        if width is None:
            arr = arr.reshape(-1)
            if arr.ndim != 1:
                self.fail(k, "expected a list of numbers")
        elif arr.ndim == 1 and arr.size == width:
            arr = arr[None, :]
        if width is not None and (arr.ndim != 2 or arr.shape[1] != width):
            self.fail(k, f"expected a list of {width}-element lists, got shape {arr.shape}")
        if not min_rows <= len(arr) <= max_rows:
            self.fail(k, f"expected {min_rows} to {max_rows} entries, got {len(arr)}")
        if not np.all(np.isfinite(arr)):
            self.fail(k, "expected finite numbers")
        if np.any(np.abs(arr) > bound):
            self.fail(k, f"expected numbers in [-{bound:g}, {bound:g}]")
        return arr


def builtin_scene_names() -> list[str]:
    """Names of the built-in scenes, sorted."""
    pkg = resources.files("nlosloc.sim") / "scenes"
    return sorted(p.name[:-5] for p in pkg.iterdir() if p.name.endswith(".toml"))


def builtin_scene_text(name: str) -> str:
    """TOML text of a built-in scene."""
    if name not in builtin_scene_names():
        raise SceneError(
            f"unknown scene {name!r}: expected a TOML file or one of "
            f"{', '.join(builtin_scene_names())}"
        )
    return (resources.files("nlosloc.sim") / "scenes" / f"{name}.toml").read_text()


def describe_builtin(name: str) -> str:
    """One-line description of a built-in scene."""
    data = tomllib.loads(builtin_scene_text(name))
    return str(data.get("description", "")).strip().splitlines()[0]


def load_scene(spec: str | Path) -> Scene:
    """Load and validate a scene.

    Parameters
    ----------
    spec : str or Path
        A TOML file, a built-in scene name, ``NAME:K`` to place the target
        at numbered position K of the scene (the bench's generated rooms are
        resolved by :func:`nlosloc.bench.catalog.resolve_scene`).

    Returns
    -------
    Scene
    """
    spec = str(spec)
    position = None
    base_dir = Path.cwd()
    p = Path(spec)
    if p.suffix == ".toml" or p.exists():
        data = read_toml(p, SceneError, "scene")
        file = str(p)
        base_dir = p.resolve().parent
    else:
        name, _, pos = spec.partition(":")
        file = f"builtin:{name}"
        data = tomllib.loads(builtin_scene_text(name))
        if pos:
            try:
                position = int(pos)
            except ValueError:
                raise SceneError(f"{spec}: expected NAME:K with K a position number") from None
        base_dir = Path(str(resources.files("nlosloc.sim") / "scenes"))
    return scene_from_dict(data, file, base_dir=base_dir, position=position)


def scene_from_dict(data: dict, file: str, base_dir: Path | None = None, position=None) -> Scene:
    """Validate a parsed scene table (see :func:`load_scene`)."""
    root = _Table(data, file)
    base_dir = base_dir or Path.cwd()
    sim = root.sub("simulation")
    fs = sim.number("sample_rate", 48000.0, lo=8000.0, hi=384000.0)
    c = sim.number("speed_of_sound", 343.0, lo=200.0, hi=400.0)
    seed = sim.integer("seed", 0, lo=0)

    walls = _walls(root)
    prop = root.sub("propagation")
    floor = prop.boolean("floor", False)
    ceiling = prop.boolean("ceiling", False)
    paths = PathConfig(
        reflection_order=prop.integer("reflection_order", 2, lo=0, hi=6),
        diffraction=prop.boolean("diffraction", True),
        combined=prop.boolean("combined", True),
        second_order_diffraction=prop.boolean("second_order_diffraction", True),
        floor_reflection=prop.number("floor_reflection", 0.9, lo=0, hi=1) if floor else None,
        ceiling_height=prop.number("ceiling_height", 2.6, lo=0, lo_open=True, hi=100.0)
        if ceiling
        else None,
        ceiling_reflection=prop.number("ceiling_reflection", 0.8, lo=0, hi=1),
    )
    render = RenderConfig(
        oversample=prop.integer("oversample", 8, lo=1, hi=64),
        diffraction_duration=prop.number("diffraction_duration", 0.01, lo=0, lo_open=True, hi=1.0),
    )
    array = _array(root.sub("array"))
    camera = _camera(root.sub("camera"))
    trajectory = _trajectory(root.sub("robot"))
    sl = root.sub("slam")
    slam = SlamConfig(
        position_noise=sl.number("position_noise", 0.0, lo=0, hi=10.0),
        yaw_noise=np.deg2rad(sl.number("yaw_noise_deg", 0.0, lo=0, hi=180.0)),
        drift=sl.number("drift", 0.0, lo=0, hi=1.0),
        rate=sl.number("rate", 30.0, lo=0, lo_open=True, hi=1000.0),
    )
    source = _source(root.sub("source"), base_dir)
    positions, events, event_keys = _events(root, position)
    noise = root.sub("noise").number("rms", 0.0, lo=0, hi=1e3)
    last = max(e.t for e in events)
    duration = sim.number("duration", last + 0.5, lo=0, lo_open=True, hi=600.0)
    if duration <= last:
        sim.fail("duration", f"expected longer than the last event at {last:g} s, got {duration:g}")
    samples = duration * fs * len(array)
    if samples > 3e8:  # the simulator renders the whole recording in memory (8 bytes a sample)
        sim.fail(
            "duration",
            f"{duration:g} s at {fs:g} Hz on {len(array)} microphones is {samples:.3g} samples; "
            "expected at most 3e8",
        )

    scene = Scene(
        name=root.string("name", Path(file).stem),
        description=str(root.string("description", "")).strip(),
        source_file=file,
        sample_rate=fs,
        speed_of_sound=c,
        duration=duration,
        seed=seed,
        walls=walls,
        paths=paths,
        render=render,
        array=array,
        camera=camera,
        trajectory=trajectory,
        slam=slam,
        source=source,
        events=events,
        noise_rms=noise,
        positions=positions,
        channels=_channels(root.sub("channels")),
    )
    _check_placement(scene, event_keys)
    return scene


def _walls(root: _Table) -> list[Wall]:
    raw = root.data.get("walls", [])
    if not isinstance(raw, list):
        root.fail("walls", "expected an array of tables [[walls]]")
    walls = []
    for i, w in enumerate(raw):
        if not isinstance(w, dict):
            root.fail(f"walls[{i}]", "expected a table")
        t = _Table(w, root.file, f"walls[{i}].")
        pts = t.array("points", 2, required=True, min_rows=2)
        seglen = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(seglen < 1e-6):
            t.fail("points", f"wall of zero length (segment {int(np.argmin(seglen))})")
        seg = np.diff(pts, axis=0) / seglen[:, None]
        turn = np.einsum("ij,ij->i", seg[:-1], seg[1:])
        if np.any(turn < -0.999):
            t.fail("points", f"wall doubles back on itself at point {int(np.argmin(turn)) + 1}")
        thickness = t.number("thickness", 0.0, lo=0, hi=10.0)
        if thickness == 0 and len(pts) > 2:
            t.fail("thickness", "expected > 0 for a polyline wall (thin screens must be straight)")
        walls.append(
            Wall(
                name=t.string("name", f"wall{i}"),
                points=pts,
                thickness=thickness,
                reflection=t.number("reflection", 0.95, lo=0, hi=1),
            )
        )
    return walls


def _channels(t: _Table) -> ChannelConfig:
    return ChannelConfig(
        gain_db_std=t.number("gain_db_std", 0.0, lo=0, hi=6),
        delay_std=t.number("delay_us_std", 0.0, lo=0, hi=1000) * 1e-6,
        lowcut_hz=t.number("lowcut_hz", 0.0, lo=0, hi=1000),
        lowcut_spread=t.number("lowcut_spread", 0.0, lo=0, hi=1),
        self_noise_rms=t.number("self_noise_rms", 0.0, lo=0, hi=1e3),
        self_noise_corner_hz=t.number("self_noise_corner_hz", 1000.0, lo=0, lo_open=True, hi=1e5),
    )


def _array(t: _Table) -> np.ndarray:
    layout = t.string("layout", "ring", choices=("ring", "two-storey", "custom", "preset"))
    if layout == "custom":
        return t.array("positions", 3, required=True)
    if layout == "preset":
        name = t.string("preset", choices=(*preset_names(), *boards()))
        if name is None:
            t.fail("preset", "missing required key for layout = 'preset'")
        return preset(str(name), t.number("height", 1.0, lo=0, hi=10.0))
    n = t.integer("count", 8, lo=2, hi=1024)
    radius = t.number("radius", 0.10, lo=0, lo_open=True, hi=2.0)
    offset = np.deg2rad(t.number("offset_deg", 0.0, lo=-3600.0, hi=3600.0))
    phi = offset + 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([radius * np.cos(phi), radius * np.sin(phi)])
    if layout == "ring":
        z = t.number("height", 1.0, lo=0, hi=10.0)
        return np.column_stack([ring, np.full(n, z)])
    heights = t.array("heights", None, np.array([0.95, 1.05]))
    if len(heights) != 2:
        t.fail("heights", f"expected two storey heights, got {len(heights)}")
    # the upper storey is turned by half the pitch, as on the belt device
    phi2 = phi + np.pi / n
    ring2 = np.column_stack([radius * np.cos(phi2), radius * np.sin(phi2)])
    return np.vstack(
        [
            np.column_stack([ring, np.full(n, heights[0])]),
            np.column_stack([ring2, np.full(n, heights[1])]),
        ]
    )


def _camera(t: _Table) -> CameraConfig:
    return CameraConfig(
        fov=np.deg2rad(t.number("fov_deg", 87.0, lo=1.0, hi=360.0)),
        yaw=np.deg2rad(t.number("yaw_deg", 0.0, lo=-3600.0, hi=3600.0)),
        position=_camera_position(t),
        max_range=t.number("max_range", 6.0, lo=0, lo_open=True, hi=100.0),
        p_detect=t.number("p_detect", 0.9, lo=0, hi=1),
        range_noise=t.number("range_noise", 0.01, lo=0, hi=10.0),
        detection_noise=t.number("detection_noise", 0.05, lo=0, hi=10.0),
        rate=t.number("rate", 10.0, lo=0, lo_open=True, hi=120.0),
        angle_increment=np.deg2rad(t.number("angle_increment_deg", 0.5, lo=0.01, hi=10.0)),
    )


def _camera_position(t: _Table) -> np.ndarray:
    pos = t.array("position", None, np.zeros(2))
    if len(pos) != 2 or np.any(np.abs(pos) > 2.0):
        t.fail("position", f"expected [x, y] within 2 m of the robot's origin, got {pos.tolist()}")
    return np.asarray(pos, dtype=float)


def _trajectory(t: _Table) -> Trajectory:
    if "waypoints" in t.data:
        wp = t.array("waypoints", 2, min_rows=2)
        if np.any(np.hypot(*np.diff(wp, axis=0).T) < 1e-6):
            t.fail("waypoints", "expected distinct consecutive waypoints")
        yaw = t.number("yaw_deg", None, lo=-3600.0, hi=3600.0)
        return Trajectory(
            waypoints=wp,
            yaw=None if yaw is None else np.deg2rad(yaw),
            speed=t.number("speed", 0.5, lo=0, lo_open=True, hi=10.0),
            start=t.number("start", 0.0, lo=0, hi=600.0),
        )
    pose = t.array("pose", None, np.array([0.0, 0.0, 0.0]))
    if len(pose) != 3:
        t.fail("pose", f"expected [x, y, yaw_deg], got {len(pose)} numbers")
    return Trajectory(waypoints=pose[None, :2], yaw=float(np.deg2rad(pose[2])))


def _source(t: _Table, base_dir: Path) -> SourceConfig:
    sig = t.string(
        "signal", "clicker", choices=("clicker", "ricker", "gabor", "voice", "clap", "wav")
    )
    file = None
    if sig == "wav":
        name = t.string("file")
        if name is None:
            t.fail("file", "missing required key for signal = 'wav'")
        file = (base_dir / name).resolve()
        if not file.is_file():
            t.fail("file", f"no such WAV file: {file}")
    return SourceConfig(
        signal=sig,
        frequency=t.number("frequency", 3000.0, lo=20.0, hi=20000.0),
        cycles=t.number("cycles", 3.0, lo=0.5, hi=100.0),
        file=file,
        level=t.number("level", 1.0, lo=0, lo_open=True, hi=1e6),
    )


def _events(root: _Table, position):
    tgt = root.sub("target")
    positions = tgt.array("positions", 2, np.zeros((0, 2)), min_rows=0)
    height = tgt.number("height", 1.0, lo=0, hi=10.0)
    if position is None and "position" in tgt.data:
        v = tgt.data["position"]
        position = (
            v if isinstance(v, int) and not isinstance(v, bool) else tgt.array("position", 2)[0]
        )
    if isinstance(position, int):
        if len(positions) == 0:
            tgt.fail("position", f"the scene has no numbered target positions, got {position}")
        if not 1 <= position <= len(positions):
            tgt.fail(
                "position", f"expected a position number in 1..{len(positions)}, got {position}"
            )
        where = positions[position - 1]
    elif position is not None:
        where = np.asarray(position, float)
    else:
        where = None
    raw = root.data.get("events")
    events = []
    keys = []  # the scene key that placed each event, for messages
    if raw is None:
        times = tgt.array("times", None, required=True)
        if where is None:
            tgt.fail("position", "missing required key (or give [[events]] with positions)")
        events = [Event(float(ti), np.array([*where, height])) for ti in times]
        keys = ["target.position"] * len(events)
    else:
        if not isinstance(raw, list):
            root.fail("events", "expected an array of tables [[events]]")
        if len(raw) > 10_000:
            root.fail("events", f"expected at most 10000 events, got {len(raw)}")
        for i, e in enumerate(raw):
            et = _Table(e if isinstance(e, dict) else {}, root.file, f"events[{i}].")
            ti = et.number("t", required=True, lo=0, hi=600.0)
            p = et.array("position", 2, None)
            if p is None and where is None:
                et.fail("position", "missing required key (no [target] position either)")
            xy = where if p is None else p[0]
            events.append(Event(ti, np.array([*xy, et.number("z", height, lo=0, hi=10.0)])))
            keys.append("target.position" if p is None else f"events[{i}].position")
    if not events:
        root.fail("events", "expected at least one sound event")
    times = np.array([e.t for e in events])
    if np.any(times < 0) or np.any(np.diff(times) <= 0):
        root.fail("events" if raw is not None else "target.times", "expected increasing times >= 0")
    return positions, events, keys


def _check_placement(scene: Scene, event_keys=None):
    """Reject targets or microphones inside a wall, anywhere on the trajectory."""
    world = scene.world()
    for i, e in enumerate(scene.events):
        w = world.inside_wall(e.position[:2])
        if w is not None:
            key = event_keys[i] if event_keys else f"events[{i}].position"
            raise SceneError(
                f"{scene.source_file}: {key}: target at "
                f"({e.position[0]:g}, {e.position[1]:g}) is inside wall {scene.walls[w].name!r}"
            )
    t = np.linspace(0.0, scene.duration, max(int(scene.duration * 20), 2))
    poses = scene.trajectory.pose(t)
    for pose in poses[:: max(len(poses) // 200, 1)]:
        mics = mic_positions(scene.array, pose)
        for m, p in enumerate(mics):
            w = world.inside_wall(p[:2])
            if w is not None:
                raise SceneError(
                    f"{scene.source_file}: array: microphone {m} at ({p[0]:.3f}, {p[1]:.3f}) "
                    f"is inside wall {scene.walls[w].name!r}"
                )


def mic_positions(array: np.ndarray, pose) -> np.ndarray:
    """Microphone positions in the map frame.

    Parameters
    ----------
    array : (M, 3) array
        Positions in the robot frame, metres.
    pose : (3,) array
        Robot pose ``[x, y, yaw]`` (metres, radians).

    Returns
    -------
    numpy.ndarray
        ``(M, 3)`` positions in the map frame, metres.
    """
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty_like(array, dtype=float)
    out[:, 0] = x + c * array[:, 0] - s * array[:, 1]
    out[:, 1] = y + s * array[:, 0] + c * array[:, 1]
    out[:, 2] = array[:, 2]
    return out
