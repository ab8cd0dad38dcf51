"""Procedurally generated indoor layouts: the ``rooms`` benchmark suite.

Scene ``rooms:K`` (``rooms:K@SEED``) is a rectangular room 3-10 m a side with
thick reflecting walls and one occluder: a thin screen partition, a thick
partition wall (whose free end has two corners) or an L-shaped partition
(a corridor corner). The robot, static or walking a short straight path,
is on one side; the target is hidden behind the occluder at a drawn NLOS
angle. Every draw comes from ``numpy.random.default_rng([seed, K])``; a
layout is redrawn until the target is out of the camera's sight at every
frame, out of the array's line of sight at every event, and reached by a
first-order diffraction over the occluder and a specular reflection off an
outer wall (bounded tries, then :class:`~nlosloc.errors.SceneError`).

The noise is set so that the first arrival's SNR, as the auditory front end
measures it, is a drawn value: the first arrival is rendered at the
microphones and measured with the front end's own band, onset and window
rules (:func:`_noise_for_snr`), without simulating the session. On the 50
default scenes the front end then measures the aimed SNR within 2 dB (mean
and standard deviation: clicker +0.2 and 0.6 dB, ricker 0.0 and 0.4, gabor
-0.4 and 0.7), except in one, where it takes a later arrival for the first;
``tests/test_rooms.py`` checks two scenes.

The layout and what was drawn (:func:`room_info`) need no validation; the
scene (:func:`room_scene`) goes through
:func:`~nlosloc.sim.scene.scene_from_dict` like a TOML scene, with source file
``rooms:K``.

The layout is built in a canonical frame (occluder rising from the wall
``y = 0``, robot on the side ``x`` small) and then mapped by one of the
eight symmetries of the rectangle, so the occluder may stand on any wall.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from nlosloc.arrays import ring
from nlosloc.audio.band import band_from_psd, event_and_noise_psd
from nlosloc.audio.config import ArrivalConfig
from nlosloc.audio.frontend import centroid_from_psd, windows_for_band
from nlosloc.audio.onset import leading_edge
from nlosloc.errors import SceneError
from nlosloc.sim.geometry import cross2, point_segment_distance
from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.propagation.render import RenderConfig, render_paths
from nlosloc.sim.scene import CameraConfig, Scene, Trajectory, Wall, mic_positions, scene_from_dict
from nlosloc.sim.signals import clicker_pulse, gabor_pulse, ricker_pulse
from nlosloc.sim.simulate import detectable
from nlosloc.sim.world import World, build_world, nlos_angle


@dataclass(frozen=True)
class RoomConfig:
    """Ranges the generator draws from (each ``(lo, hi)`` uniform unless noted).

    Attributes
    ----------
    size : (2,) tuple
        Interior side length, metres.
    wall_thickness, partition_thickness : (2,) tuple
        Metres.
    reflection : (2,) tuple
        Pressure reflection coefficient of every wall.
    kinds : tuple of str
        Occluder kinds, drawn with equal probability.
    p_static : float
        Probability that the robot stands still.
    speed : (2,) tuple
        Walking speed, m/s.
    walk_length : (2,) tuple
        Length of the straight walk, metres.
    clearance : float
        Least distance of the robot path and the target from any wall, metres.
    nlos_deg : (2,) tuple
        Angle of the target behind the shadow boundary at the start, degrees.
    target_distance : (2,) tuple
        Target distance from the occluding edge, metres.
    n_events : (2,) tuple of int
        Number of sound events, inclusive.
    event_gap : (2,) tuple
        Time between events, s.
    snr_db : (2,) tuple
        First-arrival SNR, dB.
    signals : tuple of (str, float)
        Source signals and their probabilities.
    sample_rate : float
        Hz.
    speed_of_sound : float
        m/s.
    max_tries : int
        Layouts drawn before giving up.
    """

    size: tuple = (3.0, 10.0)
    wall_thickness: tuple = (0.1, 0.3)
    partition_thickness: tuple = (0.1, 0.3)
    reflection: tuple = (0.6, 0.95)
    kinds: tuple = ("thin-screen", "thick-wall", "l-corner")
    p_static: float = 0.6
    speed: tuple = (0.2, 0.5)
    walk_length: tuple = (0.6, 2.0)
    clearance: float = 0.3
    nlos_deg: tuple = (5.0, 75.0)
    target_distance: tuple = (0.8, 3.5)
    n_events: tuple = (3, 5)
    event_gap: tuple = (1.5, 2.0)
    snr_db: tuple = (15.0, 30.0)
    signals: tuple = (("clicker", 0.6), ("gabor", 0.2), ("ricker", 0.2))
    sample_rate: float = 48000.0
    speed_of_sound: float = 343.0
    max_tries: int = 200

    def __post_init__(self):
        ranges = ("size", "wall_thickness", "partition_thickness", "reflection", "speed")
        ranges += ("walk_length", "nlos_deg", "target_distance", "n_events", "event_gap")
        for name in ranges:
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"RoomConfig.{name}: expected 0 < lo <= hi, got {(lo, hi)}")
        unknown = set(self.kinds) - {"thin-screen", "thick-wall", "l-corner"}
        if not self.kinds or unknown:
            raise ValueError(f"RoomConfig.kinds: unknown or none: {sorted(unknown)}")
        if not 0 <= self.p_static <= 1 or self.max_tries < 1:
            raise ValueError(
                f"RoomConfig: expected 0 <= p_static <= 1 and max_tries >= 1, "
                f"got {self.p_static}, {self.max_tries}"
            )


@dataclass(frozen=True)
class _Layout:
    """A drawn room: its scene table and what the checks need, built as the scene loader would.

    Attributes
    ----------
    data : dict
        Scene table for :func:`~nlosloc.sim.scene.scene_from_dict` (without noise).
    meta : dict
        What was drawn, for the side record.
    world : World
    trajectory : Trajectory
    camera : CameraConfig
    array : (M, 3) array
        Microphones in the robot frame, metres.
    target : (3,) array
        Target position, metres.
    times : (E,) array
        Event times, s.
    paths : PathConfig
        Paths the checks look for.
    occluder : int
        Index of the occluding wall.
    """

    data: dict
    meta: dict
    world: World
    trajectory: Trajectory
    camera: CameraConfig
    array: np.ndarray
    target: np.ndarray
    times: np.ndarray
    paths: PathConfig
    occluder: int

    @property
    def lead(self) -> int:
        """Samples rendered before a first arrival: its band-limiting kernel's pre-ringing."""
        return 2 * RenderConfig().half_width


# ---------------------------------------------------------------------------
# public API


def room_scene(index: int, seed: int = 0, cfg: RoomConfig | None = None) -> Scene:
    """Scene ``rooms:index`` of the suite drawn with ``seed``.

    Parameters
    ----------
    index : int
        Scene number, >= 0.
    seed : int
        Suite seed, >= 0; the draws come from ``default_rng([seed, index])``.
    cfg : RoomConfig, optional
        Ranges to draw from (default :class:`RoomConfig`).

    Returns
    -------
    Scene
        Validated by :func:`~nlosloc.sim.scene.scene_from_dict`, its source file
        the spec (``rooms:K`` or ``rooms:K@SEED``).
    """
    return room(index, seed, cfg)[0]


def room_info(index: int, seed: int = 0, cfg: RoomConfig | None = None) -> dict:
    """What was drawn for scene ``rooms:index`` (JSON-serialisable; no scene is validated).

    Returns
    -------
    dict
        ``kind`` (``thin-screen``, ``thick-wall`` or ``l-corner``), ``size``
        (interior ``[x, y]`` extent, m), ``nlos_angle_deg`` (target behind the
        occluding edge seen from the array centre at the first event, degrees),
        ``nlos_angles_deg`` (per event), ``walking`` (bool), ``signal``,
        ``frequency`` (Hz, None for the clicker), ``snr_db`` (aimed first-arrival
        SNR, dB), ``noise_rms`` (Pa), ``edge`` (plan position of the occluding
        edge at the first event, m), ``target`` (plan position, m) and ``tries``
        (layouts drawn).
    """
    return _generate(index, seed, cfg or RoomConfig())[1]


def room(index: int, seed: int = 0, cfg: RoomConfig | None = None) -> tuple[Scene, dict]:
    """Scene and side record of ``rooms:index`` from one draw (see :func:`room_scene`)."""
    data, info = _generate(index, seed, cfg or RoomConfig())
    return scene_from_dict(data, _spec(index, seed)), info


def rooms_suite(n: int = 50, seed: int = 0) -> list[str]:
    """Specs of the first ``n`` scenes: ``rooms:0`` ... (``rooms:K@SEED`` for a non-zero seed)."""
    _check_int("n", n)
    _check_int("seed", seed)
    return [_spec(k, seed) for k in range(n)]


def parse_room_spec(spec: str) -> tuple[int, int]:
    """``(index, seed)`` of a spec ``rooms:K`` or ``rooms:K@SEED``."""
    m = re.fullmatch(r"rooms:(\d+)(?:@(\d+))?", str(spec).strip())
    if m is None:
        raise SceneError(f"{spec}: expected rooms:K or rooms:K@SEED with K, SEED integers >= 0")
    return int(m.group(1)), int(m.group(2) or 0)


def room_from_spec(spec: str) -> Scene:
    """The scene of a spec ``rooms:K`` or ``rooms:K@SEED``."""
    return room_scene(*parse_room_spec(spec))


# ---------------------------------------------------------------------------
# generation


def _spec(index: int, seed: int) -> str:
    return f"rooms:{index}" if seed == 0 else f"rooms:{index}@{seed}"


def _check_int(name: str, v):
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
        raise SceneError(f"rooms: {name}: expected an integer >= 0, got {v!r}")


def _generate(index: int, seed: int, cfg: RoomConfig) -> tuple[dict, dict]:
    """Draw layouts until one passes the checks -> ``(scene table, side record)``."""
    _check_int("index", index)
    _check_int("seed", seed)
    rng = np.random.default_rng([seed, index])
    spec = _spec(index, seed)
    # what the suite should balance is drawn once; the layout is redrawn until it fits
    kind = str(cfg.kinds[rng.integers(len(cfg.kinds))])
    static = bool(rng.random() < cfg.p_static)
    for tries in range(1, cfg.max_tries + 1):
        lay = _draw(rng, cfg, kind, static)
        if lay is None:
            continue
        checked = _check(lay)
        if checked is None:
            continue
        centre_paths, edges = checked
        data = dict(lay.data, name=spec.replace(":", "-").replace("@", "-"))
        noise = _noise_for_snr(lay, centre_paths)
        if noise is None:
            continue
        data["noise"] = {"rms": noise}
        info = _info(lay, edges, noise, tries)
        data["description"] = _describe(info)
        return data, info
    raise SceneError(
        f"{spec}: no valid {kind} layout in {cfg.max_tries} tries (target hidden, with "
        "diffraction and reflection paths at every event and a first arrival that stands "
        "out of the noise); widen the RoomConfig ranges"
    )


def _draw(rng, cfg: RoomConfig, kind: str, static: bool) -> _Layout | None:
    """One candidate room, or None when the draw does not fit."""
    u = rng.uniform
    # the room and its occluder, in the canonical frame
    w, h = u(*cfg.size), u(*cfg.size)
    t = u(*cfg.wall_thickness)
    occ, geom = _occluder(rng, kind, w, h, t, cfg)
    walls = _outer_walls(rng, w, h, t, cfg) + [occ]
    world = _world(walls)
    # the robot: a pose facing the edge, or a straight walk toward it
    robot = _draw_robot(rng, cfg, kind, geom, h, static)
    if robot is None:
        return None
    p0, p1, head = robot
    # the target behind the edge seen from the robot's start
    target = _draw_target(rng, cfg, world, _occluding_apex(kind, geom, p0), p0, w, h)
    if target is None or _in_pocket(geom, target):
        return None
    # what the session sounds like
    session = _draw_session(rng, cfg)
    # the canonical layout turned to one of the room's eight orientations
    mapping, size = rectangle_symmetry(rng, w, h)
    for wall in walls:
        wall["points"] = _lists(mapping(wall["points"]))
    q = mapping([p0, p1, p0 + head])
    if static:
        yaw = float(np.arctan2(*(q[2] - q[0])[::-1]))
        trajectory = Trajectory(waypoints=q[:1], yaw=yaw)
        session["robot"] = {"pose": [*_lists(q[0]), float(np.rad2deg(yaw))]}
    else:
        trajectory = Trajectory(q[:2], None, session["walk"]["speed"], session["walk"]["start"])
        session["robot"] = {"waypoints": _lists(q[:2]), **session["walk"]}
    target = mapping([target])[0]
    data = _scene_table(walls, session, target)
    meta = {"kind": kind, "size": [float(size[0]), float(size[1])], "walking": not static}
    meta.update({k: session[k] for k in ("signal", "frequency", "snr_db")})
    return _Layout(
        data=data,
        meta=meta,
        world=_world(walls),
        trajectory=trajectory,
        camera=CameraConfig(
            fov=np.deg2rad(data["camera"]["fov_deg"]),
            max_range=data["camera"]["max_range"],
            p_detect=data["camera"]["p_detect"],
            rate=data["camera"]["rate"],
        ),
        array=ring(data["array"]["count"], data["array"]["radius"], data["array"]["height"]),
        target=np.array([*target, data["target"]["height"]]),
        times=np.array(data["target"]["times"]),
        # the checks need no wall-and-edge combinations (they are later and weaker)
        paths=PathConfig(reflection_order=2, diffraction=True, combined=False),
        occluder=len(walls) - 1,
    )


def _draw_robot(rng, cfg: RoomConfig, kind: str, geom: dict, h, static: bool):
    """Start ``p0``, end ``p1`` (= ``p0`` when static) and unit heading ``(2,)``, canonical frame.

    None when the free box is empty or the walk would be shorter than 0.5 m.
    """
    u = rng.uniform
    lo, hi = _robot_box(kind, geom, h, cfg.clearance)
    if np.any(hi <= lo):
        return None
    p0 = u(lo, hi)
    look = _unit(_occluding_apex(kind, geom, p0) - p0)
    head = _rotate(look, np.deg2rad(u(-35.0, 35.0) if static else u(-60.0, 60.0)))
    length = min(u(*cfg.walk_length), _reach(p0, head, lo, hi))
    if static:
        return p0, p0, head
    return (p0, p0 + length * head, head) if length >= 0.5 else None


def _draw_target(rng, cfg: RoomConfig, world: World, apex, p0, w, h):
    """Target ``(2,)`` (m) behind the edge at ``apex``, or None when it does not fit.

    Along the shadow boundary seen from ``p0`` turned toward the wedge by a
    drawn NLOS angle, at a drawn distance from the edge.
    """
    u = rng.uniform
    edge = _edge_at(world, apex)
    sb = _unit(apex - p0)
    side = float(np.sign(cross2(sb, edge.solid_direction))) or 1.0
    # not beyond the wedge's face (3 degrees off it)
    open_deg = np.rad2deg(min(_angle(sb, edge.face0), _angle(sb, edge.face1))) - 3.0
    if open_deg <= cfg.nlos_deg[0]:
        return None
    d = _rotate(sb, side * np.deg2rad(u(cfg.nlos_deg[0], min(cfg.nlos_deg[1], open_deg))))
    c = cfg.clearance
    r_max = _reach(apex, d, np.array([c, c]), np.array([w - c, h - c]))
    if r_max <= cfg.target_distance[0]:
        return None
    target = apex + u(cfg.target_distance[0], min(cfg.target_distance[1], r_max)) * d
    return target if _free(world, target, c) else None


def _draw_session(rng, cfg: RoomConfig) -> dict:
    """Event times (s), source table, aimed SNR (dB), SLAM drift, seed and walk timing."""
    u = rng.uniform
    n_ev = int(rng.integers(cfg.n_events[0], cfg.n_events[1] + 1))
    times = u(0.3, 1.0) + np.concatenate([[0.0], np.cumsum(u(*cfg.event_gap, n_ev - 1))])
    names, probs = zip(*cfg.signals, strict=True)
    signal = str(names[rng.choice(len(names), p=np.array(probs) / np.sum(probs))])
    source = {"signal": signal, "level": 1.0}
    if signal == "gabor":
        source.update(frequency=1000.0, cycles=2.0)
    elif signal == "ricker":
        source["frequency"] = float(u(2000.0, 4000.0))
    snr_db, drift = float(u(*cfg.snr_db)), float(u(0.0, 0.005))
    seed = int(rng.integers(2**31))
    walk = {"speed": float(u(*cfg.speed)), "start": float(u(0.0, times[0]))}
    return {
        "times": times,
        "source": source,
        "signal": signal,
        "frequency": source.get("frequency"),
        "snr_db": snr_db,
        "slam": {"position_noise": 0.01, "yaw_noise_deg": 0.3, "drift": drift},
        "seed": seed,
        "walk": walk,
        "sample_rate": cfg.sample_rate,
        "speed_of_sound": cfg.speed_of_sound,
    }


def _scene_table(walls: list, session: dict, target) -> dict:
    """The scene table (shaped like a TOML scene) of a drawn room, without noise."""
    return {
        "simulation": {
            "sample_rate": session["sample_rate"],
            "speed_of_sound": session["speed_of_sound"],
            "duration": float(session["times"][-1] + 0.5),
            "seed": session["seed"],
        },
        "propagation": {"reflection_order": 2, "diffraction": True, "combined": True},
        "walls": walls,
        "array": {"layout": "ring", "count": 8, "radius": 0.10, "height": 1.0},
        "camera": {"fov_deg": 100.0, "max_range": 6.0, "p_detect": 0.9, "rate": 10.0},
        "robot": session["robot"],
        "slam": session["slam"],
        "source": session["source"],
        "target": {"height": 1.0, "position": _lists(target), "times": _lists(session["times"])},
    }


def _world(walls: list) -> World:
    """Faces and edges of scene wall tables (as :meth:`nlosloc.sim.scene.Scene.world`)."""
    outlines = [
        Wall(d["name"], np.asarray(d["points"], float), d["thickness"], d["reflection"]).outline()
        for d in walls
    ]
    return build_world(outlines, [d["reflection"] for d in walls])


def _outer_walls(rng, w, h, t, cfg: RoomConfig) -> list[dict]:
    """Thick walls around the interior ``[0, w] x [0, h]`` (metres): two L-shaped halves.

    Each L ends inside the other (or on its outside face), so no end corner
    faces the room: the room has no diffracting edge of its own.
    """
    lines = [
        [[-t, -0.5 * t], [w + 0.5 * t, -0.5 * t], [w + 0.5 * t, h + t]],
        [[w + t, h + 0.5 * t], [-0.5 * t, h + 0.5 * t], [-0.5 * t, -t]],
    ]
    refl = rng.uniform(*cfg.reflection, len(lines))
    return [
        {"name": f"outer{i}", "points": p, "thickness": float(t), "reflection": float(r)}
        for i, (p, r) in enumerate(zip(lines, refl, strict=True))
    ]


def _occluder(rng, kind: str, w, h, t, cfg: RoomConfig):
    """The occluder in the canonical frame: rising from the wall ``y = 0`` at ``x = x_o``.

    Its foot is inside that wall (the foot's corners face no free space).

    Returns
    -------
    wall : dict
        Scene wall table.
    geom : dict
        ``xo``, ``tp`` (thickness), ``top`` (height of the free end, or of
        the L's inner corner), metres; for the L, ``pocket``: ``(x, y)`` such
        that the closed-off quarter is ``x > pocket[0], y < pocket[1]``.
    """
    u = rng.uniform
    foot = -0.5 * t
    if kind == "l-corner":
        tp = u(*cfg.partition_thickness)
        xo, yc = u(0.35, 0.6) * w, u(0.35, 0.6) * h
        pts = [[xo, foot], [xo, yc], [w + 0.5 * t, yc]]
        geom = {"xo": xo, "tp": tp, "top": yc + 0.5 * tp, "pocket": (xo, yc)}
    else:
        tp = 0.0 if kind == "thin-screen" else u(*cfg.partition_thickness)
        xo, top = u(0.4, 0.6) * w, min(u(0.45, 0.7) * h, h - 1.0)
        pts = [[xo, foot], [xo, top]]
        geom = {"xo": xo, "tp": tp, "top": top}
    wall = {"name": "occluder", "points": pts, "thickness": float(tp)}
    wall["reflection"] = float(u(*cfg.reflection))
    return wall, geom


def _robot_box(kind: str, geom: dict, h, clearance: float):
    """Lower and upper corners ``(2,)`` of the robot's free box on the side ``x < x_o``, metres.

    In the L it stays 0.2 m below the inner corner, out of the arm the target is in.
    """
    lo = np.array([clearance, clearance])
    top = geom["top"] - 0.2 if kind == "l-corner" else h - clearance
    return lo, np.array([geom["xo"] - 0.5 * geom["tp"] - clearance, top])


def _occluding_apex(kind: str, geom: dict, p) -> np.ndarray:
    """The edge that bounds the shadow seen from plan point ``p`` (canonical frame), metres.

    A thick end has two corners: the near one occludes for a robot below the
    end, the far one for a robot that sees the end face.
    """
    xo, tp, top = geom["xo"], geom["tp"], geom["top"]
    if kind == "l-corner":
        return np.array([xo - 0.5 * tp, top])
    return np.array([xo + (0.5 * tp if p[1] > top else -0.5 * tp), top])


def _in_pocket(geom: dict, p) -> bool:
    """Whether plan point ``p`` is in the quarter the L closes off."""
    return "pocket" in geom and p[0] > geom["pocket"][0] and p[1] < geom["pocket"][1]


def rectangle_symmetry(rng, w, h):
    """One of the eight symmetries of the rectangle ``[0, w] x [0, h]``.

    Returns
    -------
    mapping : callable
        ``(N, 2)`` points -> ``(N, 2)`` points, metres.
    size : (2,) tuple
        Extent of the mapped interior, metres.
    """
    swap, flip_x, flip_y = rng.random(3) < 0.5

    def mapping(points):
        p = np.array(points, dtype=float).reshape(-1, 2)
        if flip_x:
            p[:, 0] = w - p[:, 0]
        if flip_y:
            p[:, 1] = h - p[:, 1]
        return p[:, ::-1] if swap else p

    return mapping, ((h, w) if swap else (w, h))


def _edge_at(world: World, apex):
    """The diffracting edge of ``world`` at plan point ``apex``."""
    d = [np.hypot(*(e.apex - apex)) for e in world.edges]
    i = int(np.argmin(d))
    if d[i] > 1e-9:
        raise RuntimeError(f"rooms: no edge at ({apex[0]:g}, {apex[1]:g})")
    return world.edges[i]


def _free(world: World, p, clearance: float) -> bool:
    """Whether plan point ``p`` is outside every wall and ``clearance`` (m) from every face."""
    if world.inside_wall(p) is not None:
        return False
    return bool(point_segment_distance(p, world.faces_a, world.faces_b).min() >= clearance)


def _reach(p, d, lo, hi) -> float:
    """How far (m) from ``p`` along unit vector ``d`` the box ``[lo, hi]`` extends."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(d > 0, (hi - p) / d, np.where(d < 0, (lo - p) / d, np.inf))
    return float(max(np.min(s), 0.0))


def _unit(v) -> np.ndarray:
    """``v`` scaled to unit length."""
    return np.asarray(v, dtype=float) / np.hypot(*v)


def _rotate(v, a: float) -> np.ndarray:
    """Vector ``v`` turned counter-clockwise by ``a`` radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _angle(u, v) -> float:
    """Angle between two vectors, radians in ``[0, pi]``."""
    return float(np.arccos(np.clip(np.dot(_unit(u), _unit(v)), -1.0, 1.0)))


def _lists(a):
    """Nested lists of Python floats (for the scene table and JSON)."""
    return np.asarray(a, dtype=float).tolist()


# ---------------------------------------------------------------------------
# checks, noise and the side record


def _reception_pose(trajectory: Trajectory, t: float, source, c: float) -> np.ndarray:
    """True robot pose when a sound emitted at ``t`` from ``source`` arrives (as simulated)."""
    p0 = trajectory.pose(t)[0]
    return trajectory.pose(t + np.hypot(*(np.asarray(source)[:2] - p0[:2])) / c)[0]


def _check(lay: _Layout):
    """Whether the target is hidden and reached by diffraction and reflection at every event.

    Returns
    -------
    (centre_paths, edges) or None
        Per event, every path to the array centre and the edge of the
        shortest first-order diffraction over the occluder; None when a check fails.
    """
    world, target, occ = lay.world, lay.target, lay.occluder
    c = lay.data["simulation"]["speed_of_sound"]
    frames = np.arange(0.0, lay.data["simulation"]["duration"], 1.0 / lay.camera.rate)
    for x, y, yaw in lay.trajectory.pose(np.concatenate([frames, lay.times])):
        if detectable(np.array([x, y]), yaw, target[:2], lay.camera, world):
            return None
    centre_paths, edges = [], []
    z = float(np.mean(lay.array[:, 2]))
    for t in lay.times:
        pose = _reception_pose(lay.trajectory, t, target, c)
        centre = np.array([pose[0], pose[1], z])
        if not all(
            world.blocked(m[:2], target[:2]) for m in [centre, *mic_positions(lay.array, pose)]
        ):
            return None
        paths = find_paths(world, target, centre, lay.paths)
        diff = [
            p
            for p in paths
            if p.kind == "diffraction" and p.edge is not None and world.edges[p.edge].wall == occ
        ]
        refl = [
            p
            for p in paths
            if p.kind == "reflection" and any(world.face_wall[f] != occ for f in p.faces)
        ]
        if not diff or not refl:
            return None
        centre_paths.append(paths)
        nearest = min(diff, key=lambda p: p.length).edge
        assert nearest is not None  # a diffraction path carries its edge
        edges.append(world.edges[nearest])
    return centre_paths, edges


def _pulse(source: dict, fs: float) -> np.ndarray:
    """The source table's pulse, peak ``level`` (Pa at 1 m), as the simulator renders it."""
    if source["signal"] == "gabor":
        x = gabor_pulse(fs, source["frequency"], source["cycles"])
    elif source["signal"] == "ricker":
        x = ricker_pulse(fs, source["frequency"])
    else:
        x = clicker_pulse(fs)
    return source["level"] * x


def _band_power(x: np.ndarray, fs: float, band) -> float:
    """In-band power of a Hann-windowed frame (per sample, Parseval), Pa^2."""
    n = len(x)
    nfft = int(2 ** np.ceil(np.log2(n)))
    win = np.hanning(n + 2)[1:-1]
    spec = np.fft.rfft(x * win, nfft)
    f = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (f >= band[0]) & (f <= band[1])
    return float(2.0 * (np.abs(spec[sel]) ** 2).sum() / (nfft * (win**2).sum()))


def _rendered(paths, pulse, fs: float, c: float, start: int, n: int) -> np.ndarray:
    """Samples ``start .. start + n`` (from the emission) of the pulse sent along ``paths``, Pa."""
    paths = [p for p in paths if p.length / c * fs < start + n]
    out = np.zeros(n)
    if not paths:
        return out
    # coarser than the simulator (4 fine bins a sample: within 2 %), for an estimate
    n0, ir = render_paths(paths, fs, c, RenderConfig(oversample=4, diffraction_duration=n / fs))
    y = np.convolve(ir, pulse)
    a, b = max(start, n0), min(start + n, n0 + len(y))
    if b > a:
        out[a - start : b - start] = y[a - n0 : b - n0]
    return out


def _noise_for_snr(lay: _Layout, centre_paths, rounds: int = 8, tol: float = 0.05):
    """Noise RMS (Pa) that puts the first arrival ``lay.meta["snr_db"]`` above the in-band noise.

    Each event is rendered and measured as the front end measures it: the
    band where the event stands 6 dB above the noise, the first arrival's
    leading-edge onset, and the in-band power over the microphones of the
    direction window from there. White noise of variance s^2 holds
    s^2 (f_hi - f_lo) / (fs / 2) of it in the band; as band and onset move
    with the noise, s is found by fixed-point steps (median over events).

    Returns
    -------
    float or None
        Pa; None when an event does not stand out of that noise in any band
        or the steps do not settle within ``rounds`` to ``tol`` (log ratio).
    """
    sim = lay.data["simulation"]
    fs = sim["sample_rate"]
    heard, which = _first_arrivals(lay, centre_paths)
    rng = np.random.default_rng(sim["seed"])
    n = len(lay.array)
    white = (rng.standard_normal((len(heard[0][0]), n)), rng.standard_normal((int(0.1 * fs), n)))
    gain = 10 ** (lay.meta["snr_db"] / 20)
    s = np.median([np.sqrt(np.mean(y[: int(2e-3 * fs)] ** 2)) for y, _ in heard]) / gain
    windows: list[ArrivalConfig | None] = [None] * len(heard)
    for step in range(rounds):
        ratios = []
        for k, (y, mics) in enumerate(heard):
            # the centre's signal on every channel, with independent noise
            seg, noise = y[:, None] + s * white[0], s * white[1]
            psd = event_and_noise_psd(seg, noise, fs)  # the band and the centroid from one pair
            band = band_from_psd(*psd, fs)
            if band == (max(100.0, 0.01 * fs), 0.45 * fs):  # nothing stands out
                return None
            frac = (band[1] - band[0]) / (0.5 * fs)
            wcfg = windows[k]
            if wcfg is None:  # sized by the spectral centroid, which the noise hardly moves
                wcfg = windows_for_band(ArrivalConfig(), band, centroid_from_psd(*psd, band))
                windows[k] = wcfg
            onset = leading_edge(y, lay.lead, s * np.sqrt(frac), int(round(wcfg.frame * fs)))
            s0 = max(int(np.floor(onset)) - 4, 0)
            win = mics[:, s0 : s0 + int(round(wcfg.direction_window * fs))]
            ratios.append(np.mean([_band_power(w, fs, band) for w in win]) / frac)
        ratios = [ratios[k] for k in which]
        new = float(np.sqrt(np.median(ratios))) / gain
        if abs(np.log(new / s)) < tol:
            return new
        # from the first guess in one step, then damped (the band narrows as the noise grows)
        s = new if step == 0 else float(np.sqrt(s * new))
    return None


def _first_arrivals(lay: _Layout, centre_paths):
    """What the array hears at each distinct reception pose.

    The first 40 ms at the centre and 6 ms at each microphone, both from
    ``lay.lead`` samples before the first arrival at the centre; the
    microphones get the diffraction (and the first-order reflection when the
    centre hears one that early).

    Returns
    -------
    heard : list of ((n,) array, (M, n_mic) array)
        Pa, per distinct pose (one for a static robot).
    which : list of int
        Index into ``heard`` of each event.
    """
    sim = lay.data["simulation"]
    fs, c = sim["sample_rate"], sim["speed_of_sound"]
    pulse = _pulse(lay.data["source"], fs)
    n_span, n_mic = int(ArrivalConfig().span * fs), lay.lead + int(0.006 * fs)
    heard: list[tuple[np.ndarray, np.ndarray]] = []
    which: list[int] = []
    seen: dict[tuple, int] = {}
    for t, paths in zip(lay.times, centre_paths, strict=True):
        pose = _reception_pose(lay.trajectory, t, lay.target, c)
        key = tuple(np.round(pose, 9))
        if key not in seen:
            first = int(np.floor(min(p.length for p in paths) / c * fs)) - lay.lead
            early = any(p.kind == "reflection" and p.length / c * fs < first + n_mic for p in paths)
            cfg = PathConfig(reflection_order=int(early), diffraction=True, combined=False)
            mics = [
                _rendered(find_paths(lay.world, lay.target, m, cfg), pulse, fs, c, first, n_mic)
                for m in mic_positions(lay.array, pose)
            ]
            seen[key] = len(heard)
            heard.append((_rendered(paths, pulse, fs, c, first, n_span), np.array(mics)))
        which.append(seen[key])
    return heard, which


def _info(lay: _Layout, edges, noise_rms: float, tries: int) -> dict:
    """The side record of :func:`room_info`."""
    c = lay.data["simulation"]["speed_of_sound"]
    angles = [
        float(
            np.rad2deg(
                nlos_angle(e, _reception_pose(lay.trajectory, t, lay.target, c)[:2], lay.target[:2])
            )
        )
        for e, t in zip(edges, lay.times, strict=True)
    ]
    return {
        **{k: lay.meta[k] for k in ("kind", "size")},
        "nlos_angle_deg": angles[0],
        "nlos_angles_deg": angles,
        **{k: lay.meta[k] for k in ("walking", "signal", "frequency", "snr_db")},
        "noise_rms": noise_rms,
        "edge": _lists(edges[0].apex),
        "target": _lists(lay.target[:2]),
        "tries": tries,
    }


def _describe(info: dict) -> str:
    """One-line description of a generated room."""
    kind = {"thin-screen": "thin screen", "thick-wall": "thick partition wall"}.get(
        info["kind"], "L-shaped corner"
    )
    sig = info["signal"] + (f" {info['frequency']:.0f} Hz" if info["frequency"] else "")
    return (
        f"Generated room {info['size'][0]:.1f} x {info['size'][1]:.1f} m, occluder "
        f"{info['kind']} ({kind}); the target is {info['nlos_angle_deg']:.0f} deg behind the "
        f"edge at ({info['edge'][0]:.2f}, {info['edge'][1]:.2f}); the robot "
        f"{'walks' if info['walking'] else 'stands'}; {sig} at ~{info['snr_db']:.0f} dB SNR."
    )
