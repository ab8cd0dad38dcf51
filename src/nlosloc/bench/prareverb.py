"""The ``pra-reverb`` suite: reverberant 3-D rooms rendered by a peer simulator, pyroomacoustics.

Every session is a non-convex room, an L-shaped room or a rectangular room
with a partition wall (a thick notch rising from one wall), extruded to a
floor and a ceiling; the target stands out of the robot's sight, so, as
pyroomacoustics does not diffract, its sound reaches the array by
reflections alone. The audio comes from pyroomacoustics' hybrid simulator
(image sources up to ``ism_order``, then its ray-tracing tail). The surfaces
share one energy absorption coefficient, Eyring's for the drawn RT60 and
then corrected on pyroomacoustics' own rendering (:func:`calibrated`): a
purely specular room outlasts the diffuse formulas. They do not scatter
(pyroomacoustics renders scattered energy as noise drawn independently per
microphone, which would land ahead of the first specular arrival).

Everything else is ours, so the session format and the camera model are
those of every other suite: the room's plan outline becomes one thin screen
per side in a scene of our simulator, with the robot, the target's events,
our camera, SLAM and noise models, simulated with no acoustics at all (no
reflection, no diffraction: the direct path is blocked, so the audio it
renders is the scene's white noise alone). Its poses, scans, detections and
noise are kept and pyroomacoustics' rendering is added to the noise.

Conventions (checked in ``tests/test_prareverb.py``): pyroomacoustics 0.10
builds an image source of amplitude ``damping / distance`` (a free-field path
gives ``1 / r``, as ours does; no ``1 / (4 pi)``), and its RIR sample ``n``
is the time ``n - frac_delay_length // 2`` samples after emission. The
source pulse is our :func:`~nlosloc.sim.simulate.source_signal` times the
level (Pa at 1 m), delayed to the emission time with our renderer's
band-limited kernel, so that clicks fall between samples as in our
simulator. The microphones are the ring at the robot's true pose when the
sound arrives (:func:`~nlosloc.sim.scene.mic_positions`).

Truth: per click the plan specular paths of order 1 and 2 to the array
centre, from our image sources (:func:`~nlosloc.sim.propagation.paths.find_paths`)
on the same plan walls: both simulators' image sources agree exactly for
the geometry (``tests/test_crosscheck.py`` in convex rooms; the suite's
test compares them in these non-convex rooms).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from scipy.signal import fftconvolve

from nlosloc.bench.recording import EventTruth, Recording, TruePath
from nlosloc.bench.rooms import rectangle_symmetry
from nlosloc.errors import SceneError
from nlosloc.sim.geometry import polygon_signed_area
from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.propagation.render import RenderConfig, render_impulse
from nlosloc.sim.scene import Scene, mic_positions, scene_from_dict
from nlosloc.sim.simulate import detectable, simulate, source_signal
from nlosloc.sim.world import World


@dataclass(frozen=True)
class PraAcoustics:
    """How pyroomacoustics renders a room.

    Attributes
    ----------
    absorption : float
        Energy absorption coefficient of every surface, in (0, 1].
    scattering : float
        Energy scattering coefficient of every surface, in [0, 1).
    ism_order : int
        Highest image-source order (the ray tracer takes over beyond it).
    ray_tracing : bool
        Whether the ray-tracing tail is rendered.
    tail : float
        Longest ray flight, s.
    receiver_radius : float
        Radius of the ray tracer's receiving spheres, m.
    hist_bin : float
        Ray tracer's energy histogram bin, s.
    energy_threshold : float
        Ray energy, relative, at which a ray is dropped.
    """

    absorption: float = 1.0
    scattering: float = 0.0
    ism_order: int = 0
    ray_tracing: bool = False
    tail: float = 1.0
    receiver_radius: float = 0.5
    hist_bin: float = 0.004
    energy_threshold: float = 1e-7


@dataclass(frozen=True)
class PraReverbConfig:
    """What the suite draws from (each ``(lo, hi)`` uniform unless noted).

    Attributes
    ----------
    n_cases, n_quick : int
        Sessions of the suite and of its quick subset.
    seed : int
        Suite seed; session ``k`` draws from ``default_rng([seed, k])``.
    block : int
        The balanced attributes (room kind, walking, sample rate, pulse) are
        dealt in shuffled blocks of this many sessions with exact proportions.
    n_walking, n_low_rate : int
        Sessions per block with a walking robot, and at ``low_rate``.
    signals : tuple of (str, int)
        Source pulses and their counts per block (``gabor`` and ``ricker`` at
        ``frequency``).
    frequency : float
        Centre frequency of the ``ricker`` and ``gabor`` pulses, Hz.
    cycles : float
        Periods of the ``gabor`` pulse.
    sample_rate, low_rate : float
        Hz.
    rt60 : (2,) tuple
        Reverberation time asked, s.
    ceiling : (2,) tuple
        Ceiling height, m.
    scattering : float
        Energy scattering coefficient of every surface. pyroomacoustics
        renders scattered energy by ray tracing as noise drawn independently
        per microphone and smeared over a histogram bin, which puts incoherent
        energy ahead of the first specular arrival: none by default.
    ism_order : int
        Image-source order of the hybrid rendering.
    tail : float
        Ray-tracing tail length, in RT60s.
    hist_bin : float
        Ray tracer's histogram bin, s (short, so that the tail does not leak
        ahead of the arrivals it follows).
    calibration_rounds : int
        Renderings of the array centre that correct the Eyring absorption so
        that the room's measured RT60 is the one asked (:func:`calibrated`;
        0 keeps Eyring's value, which a specular, non-diffuse room outlasts
        by 20-60 %).
    l_size, room_size : (2,) tuple
        Outer side of an L-shaped room, side of a partitioned one, m.
    arm_width : (2,) tuple
        Width of the L's arms, m.
    partition_at : (2,) tuple
        Where the partition rises, fraction of the room's side.
    partition_thickness : (2,) tuple
        m.
    partition_gap : (2,) tuple
        Passage left between the partition's end and the opposite wall, m.
    robot_clearance, target_clearance : float
        Least distance from the walls of the robot and (where the room
        allows) of the target, m.
    heading_spread : float
        Largest angle between the robot's heading and the hiding corner, degrees.
    walk_length, speed : (2,) tuple
        Straight walk, m; walking speed, m/s.
    n_events : (2,) tuple of int
        Clicks per session, inclusive.
    first_event, event_gap : (2,) tuple
        Time of the first click, and between clicks, s.
    tail_after : float
        Recording after the last click, s.
    snr_db : (2,) tuple
        First-arrival SNR, dB (see :func:`pra_recording`).
    snr_window : float
        Window of the first arrival for the SNR, s.
    target_height : float
        m.
    speed_of_sound : float
        m/s.
    max_tries : int
        Layouts drawn before giving up.
    """

    n_cases: int = 24
    n_quick: int = 4
    seed: int = 0
    block: int = 24
    n_walking: int = 6
    n_low_rate: int = 4
    signals: tuple = (("clicker", 16), ("ricker", 4), ("gabor", 4))
    frequency: float = 1000.0
    cycles: float = 2.0
    sample_rate: float = 48000.0
    low_rate: float = 16000.0
    rt60: tuple = (0.2, 0.8)
    ceiling: tuple = (2.4, 3.2)
    scattering: float = 0.0
    ism_order: int = 3
    tail: float = 1.5
    hist_bin: float = 1e-3
    calibration_rounds: int = 2
    l_size: tuple = (5.5, 9.0)
    room_size: tuple = (5.5, 9.0)
    arm_width: tuple = (2.2, 3.5)
    partition_at: tuple = (0.4, 0.55)
    partition_thickness: tuple = (0.1, 0.3)
    partition_gap: tuple = (1.2, 2.0)
    robot_clearance: float = 0.5
    target_clearance: float = 1.0
    heading_spread: float = 40.0
    walk_length: tuple = (0.6, 1.5)
    speed: tuple = (0.2, 0.5)
    n_events: tuple = (2, 4)
    first_event: tuple = (0.25, 0.4)
    event_gap: tuple = (0.4, 0.55)
    tail_after: float = 0.5
    snr_db: tuple = (10.0, 30.0)
    snr_window: float = 2e-3
    target_height: float = 1.0
    speed_of_sound: float = 343.0
    max_tries: int = 200

    def __post_init__(self):
        if sum(n for _, n in self.signals) != self.block:
            raise ValueError("PraReverbConfig.signals: the counts must add up to the block")
        if not 0 <= self.n_walking <= self.block or not 0 <= self.n_low_rate <= self.block:
            raise ValueError("PraReverbConfig: n_walking and n_low_rate must fit in a block")


@dataclass(frozen=True)
class PraLayout:
    """One drawn session, before any rendering.

    Attributes
    ----------
    index : int
    kind : str
        ``l-shape`` or ``partition``.
    corners : (V, 2) array
        Room outline, counter-clockwise, m (map frame).
    height : float
        Ceiling height, m.
    rt60 : float
        Reverberation time asked, s.
    acoustics : PraAcoustics
    data : dict
        Scene table of our simulator (without noise).
    walking : bool
    snr_db : float
        First-arrival SNR aimed at, dB.
    snr_window : float
        Window of the first arrival for the SNR, s.
    render_seed : int
        Seed of pyroomacoustics' random draws (its ray-tracing tail).
    tries : int
        Layouts drawn.
    """

    index: int
    kind: str
    corners: np.ndarray
    height: float
    rt60: float
    acoustics: PraAcoustics
    data: dict
    walking: bool
    snr_db: float
    snr_window: float
    render_seed: int
    tries: int

    def scene(self, noise_rms: float = 0.0) -> Scene:
        """Our scene of the session, validated, with microphone noise ``noise_rms`` (Pa)."""
        return scene_from_dict(
            dict(self.data, noise={"rms": noise_rms}), f"pra-reverb:{self.index}"
        )


@dataclass(frozen=True)
class PraResponse:
    """Impulse responses pyroomacoustics rendered from one source to some microphones.

    Attributes
    ----------
    rirs : (M, L) array
        Pressure per unit source amplitude at 1 m, 1/m.
    start : int
        Sample index, from emission, of ``rirs[:, 0]``.
    first : (M,) array
        Arrival time of each microphone's earliest visible image source, s.
    images : list of (K, 4) arrays
        Per microphone, every visible image source: ``x, y, z`` (m) and order.
    """

    rirs: np.ndarray
    start: int
    first: np.ndarray
    images: list


# ---------------------------------------------------------------------------
# public API


def pra_cases(quick: bool = False, cfg: PraReverbConfig | None = None) -> list[int]:
    """Session indices of the suite (``quick``: the first few, for smoke runs)."""
    cfg = cfg or PraReverbConfig()
    return list(range(cfg.n_quick if quick else cfg.n_cases))


def pra_recording(index: int, cfg: PraReverbConfig | None = None) -> Recording:
    """Session ``index`` of the suite, rendered by pyroomacoustics, with its truth.

    Parameters
    ----------
    index : int
        Session number, >= 0 (deterministic per index).
    cfg : PraReverbConfig, optional

    Returns
    -------
    Recording
        The session (our poses, scans, detections and noise; pyroomacoustics'
        audio), per click an :class:`EventTruth` (``los`` False, NLOS angle NaN)
        whose paths are the plan specular paths of order 1 and 2 to the array
        centre (``reflection``, earliest first), no simulation, and ``meta``:
        ``rt60_asked_s``, ``rt60_measured_s`` (T30 of the rendered responses,
        median over the ring), ``room_kind``, ``sample_rate``, ``source``,
        ``frequency`` (Hz, None for the clicker), ``snr_db_asked``,
        ``snr_db_measured`` (median over clicks) and ``snr_db_events``: the
        first arrival's SNR, its mean power over the ring in ``snr_window``
        from each microphone's earliest image-source arrival over the white
        noise's variance; and the room (``ceiling_m``, ``corners``,
        ``absorption``, ``scattering``, ``ism_order``), ``target``, ``walking``,
        ``noise_rms`` (Pa), ``render_s`` (calibration and rendering) and
        ``simulate_s`` (our simulator: poses, scans, noise), s.

    Notes
    -----
    Seeds pyroomacoustics' package-wide random generator before rendering.
    """
    cfg = cfg or PraReverbConfig()
    t0 = time.perf_counter()
    lay = calibrated(pra_layout(index, cfg), cfg.calibration_rounds)
    scene = lay.scene()
    clean, windows, responses = render_session(lay, scene)
    render_s = time.perf_counter() - t0
    noise = _noise_for_snr(clean, windows, lay.snr_db)
    t0 = time.perf_counter()
    sim = simulate(_with_noise(scene, noise))
    simulate_s = time.perf_counter() - t0
    _check_simulation(sim, scene)
    audio = sim.session.audio.astype(float) + clean
    session = sim.session
    session.audio = audio.astype(np.float32)
    session.meta = {"generator": {"suite": "pra-reverb", "index": index, "seed": scene.seed}}
    meta = _meta(lay, scene, responses, noise, _measured_snr(audio, windows, noise))
    meta.update(render_s=render_s, simulate_s=simulate_s)
    return Recording(session, event_truths(scene), sim=None, meta=meta)


def pra_layout(index: int, cfg: PraReverbConfig | None = None) -> PraLayout:
    """Draw session ``index``: room, robot, target and clicks, the target hidden throughout.

    Raises
    ------
    nlosloc.errors.SceneError
        No layout passed the checks in ``cfg.max_tries`` draws.
    """
    cfg = cfg or PraReverbConfig()
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
        raise SceneError(f"pra-reverb: index: expected an integer >= 0, got {index!r}")
    deal = _deal(index, cfg)
    rng = np.random.default_rng([cfg.seed, index])
    for tries in range(1, cfg.max_tries + 1):
        lay = _draw(rng, cfg, index, deal, tries)
        if lay is not None and hidden_throughout(lay.scene()):
            return lay
    raise SceneError(f"pra-reverb:{index}: no valid layout in {cfg.max_tries} tries")


def render_session(lay: PraLayout, scene: Scene):
    """Every click of a session as pyroomacoustics renders it, without noise.

    Parameters
    ----------
    lay : PraLayout
    scene : Scene
        ``lay.scene()``.

    Returns
    -------
    audio : (N, M) array
        Pa, the length of our simulator's recording.
    windows : list of (M, 2) int arrays
        Per click, each microphone's first-arrival window ``[start, stop)``, samples.
    responses : list of PraResponse
        One per distinct reception pose.
    """
    fs, c = scene.sample_rate, scene.speed_of_sound
    poses = reception_poses(scene)
    keys = [tuple(np.round(p, 9)) for p in poses]
    unique = list(dict.fromkeys(keys))
    mics = np.vstack([mic_positions(scene.array, np.array(k)) for k in unique])
    resp = pra_response(
        lay.corners,
        lay.height,
        scene.events[0].position,
        mics,
        fs,
        c,
        lay.acoustics,
        lay.render_seed,
    )
    m = len(scene.array)
    parts = [_rows(resp, slice(i * m, (i + 1) * m)) for i in range(len(unique))]
    pulse = source_signal(scene) * scene.source.level
    audio = np.zeros((int(np.ceil(scene.duration * fs)), m))
    windows = []
    for ev, key in zip(scene.events, keys, strict=True):
        part = parts[unique.index(key)]
        add_click(audio, part, pulse, ev.t, fs)
        windows.append(_first_window(part.first + ev.t, fs, lay.snr_window))
    return audio, windows, parts


def pra_response(corners, height, source, mics, fs, c, acoustics: PraAcoustics, seed=0):
    """Impulse responses of a room extruded from a plan polygon, by pyroomacoustics.

    Parameters
    ----------
    corners : (V, 2) array
        Plan outline, m.
    height : float
        Ceiling height, m (the floor is at z = 0).
    source : (3,) array
        m.
    mics : (M, 3) array
        m.
    fs : float
        Sample rate, a whole number of Hz.
    c : float
        Speed of sound, m/s.
    acoustics : PraAcoustics
    seed : int
        Seed of pyroomacoustics' random draws (set before rendering).

    Returns
    -------
    PraResponse
    """
    import pyroomacoustics as pra

    room = _pra_room(corners, height, fs, c, acoustics)
    room.add_source(np.asarray(source, float))
    room.add_microphone_array(np.asarray(mics, float).T)
    pra.random.seed(numpy=int(seed), libroom=int(seed))
    room.compute_rir()
    rirs = [np.asarray(r[0], float) for r in room.rir]
    out = np.zeros((len(rirs), max(len(r) for r in rirs)))
    for i, r in enumerate(rirs):
        out[i, : len(r)] = r
    images = _visible_images(room)
    first = _earliest(images, np.asarray(mics, float)) / c
    return PraResponse(out, -(pra.constants.get("frac_delay_length") // 2), first, images)


def add_click(audio: np.ndarray, resp: PraResponse, pulse, t: float, fs: float, render=None):
    """Add a pulse emitted at ``t`` and heard through ``resp`` into ``audio`` (in place).

    Parameters
    ----------
    audio : (N, M) array
        Pa; sample 0 is time 0.
    resp : PraResponse
        M responses.
    pulse : (P,) array
        Source pressure at 1 m, Pa, from emission.
    t : float
        Emission time, s (anywhere between samples: the pulse is delayed with
        our renderer's band-limited kernel).
    fs : float
        Hz.
    render : RenderConfig, optional
        Our renderer's kernel settings (default :class:`RenderConfig`).
    """
    n0, taps = render_impulse(t, 1.0, fs, render or RenderConfig())
    y = fftconvolve(resp.rirs, np.convolve(pulse, taps)[None, :], axes=1)
    start = n0 + resp.start
    a, b = max(start, 0), min(start + y.shape[1], len(audio))
    if b > a:
        audio[a:b] += y[:, a - start : b - start].T


def reception_poses(scene: Scene) -> np.ndarray:
    """True robot pose ``[x, y, yaw]`` (m, rad) as each click arrives (as simulated), ``(E, 3)``."""
    c = scene.speed_of_sound
    out = []
    for ev in scene.events:
        p0 = scene.trajectory.pose(ev.t)[0]
        out.append(scene.trajectory.pose(ev.t + np.hypot(*(ev.position[:2] - p0[:2])) / c)[0])
    return np.array(out)


def event_truths(scene: Scene, order: int = 2) -> list[EventTruth]:
    """Per click, the plan specular paths of order 1..``order`` to the array centre.

    Our image sources on the scene's walls (no diffraction, no floor or
    ceiling); the direct path is blocked by construction.
    """
    world, c = scene.world(), scene.speed_of_sound
    cfg = PathConfig(reflection_order=order, diffraction=False, combined=False)
    z = float(np.mean(scene.array[:, 2]))
    out = []
    for ev, pose in zip(scene.events, reception_poses(scene), strict=True):
        paths = sorted(find_paths(world, ev.position, [*pose[:2], z], cfg), key=lambda p: p.length)
        if any(p.kind == "direct" for p in paths):
            raise SceneError(f"{scene.source_file}: the target is in the array's line of sight")
        true = [TruePath(p.kind, ev.t + p.delay(c), p.azimuth(), p.length, p.order) for p in paths]
        x, y = float(ev.position[0]), float(ev.position[1])
        out.append(EventTruth(ev.t, x, y, False, float("nan"), true))
    return out


def hidden_throughout(scene: Scene) -> bool:
    """Whether the target is out of the camera's sight at every frame and event.

    Also out of the line of sight of the array centre and of every microphone
    at every click's reception pose, and reached by at least one first-order
    specular path at the centre.
    """
    world, cam = scene.world(), scene.camera
    frames = np.arange(0.0, scene.duration, 1.0 / cam.rate)
    target = scene.events[0].position
    times = np.concatenate([frames, [e.t for e in scene.events]])
    for x, y, yaw in scene.trajectory.pose(times):
        if detectable(np.array([x, y]), yaw, target[:2], cam, world):
            return False
    return all(_hidden_at(scene, world, pose) for pose in reception_poses(scene))


def eyring_absorption(corners, height: float, rt60: float, c: float = 343.0) -> float:
    """Energy absorption coefficient giving ``rt60`` (s) by Eyring's formula in the extruded room.

    RT60 = 24 ln(10) V / (-c S ln(1 - alpha)), V and S the room's volume (m^3)
    and surface (m^2).
    """
    area = abs(polygon_signed_area(corners))
    sides = np.asarray(corners, float) - np.roll(np.asarray(corners, float), -1, axis=0)
    surface = 2.0 * area + float(np.sum(np.hypot(*sides.T))) * height
    return float(1.0 - np.exp(-24.0 * np.log(10.0) * area * height / (c * surface * rt60)))


def calibrated(lay: PraLayout, rounds: int = 2, fs: float = 16000.0) -> PraLayout:
    """The layout with its absorption corrected so that the rendered RT60 is the one asked.

    Each round renders the response at the array centre at the first
    reception pose (at ``fs``: the decay does not depend on the rate) and
    scales ``-ln(1 - alpha)`` by the measured over the asked RT60, as
    Eyring's formula would. The walls of our scene get the matching
    pressure reflection ``sqrt(1 - alpha)`` (our simulator renders none).
    """
    scene = lay.scene()
    pose = reception_poses(scene)[0]
    centre = [[pose[0], pose[1], float(np.mean(scene.array[:, 2]))]]
    ac = lay.acoustics
    for _ in range(rounds):
        resp = pra_response(
            lay.corners,
            lay.height,
            scene.events[0].position,
            centre,
            fs,
            scene.speed_of_sound,
            ac,
            lay.render_seed,
        )
        ratio = measured_rt60(resp, fs) / lay.rt60
        alpha = 1.0 - (1.0 - ac.absorption) ** ratio
        ac = dataclasses.replace(ac, absorption=float(np.clip(alpha, 1e-3, 0.99)))
    data = dict(lay.data)
    reflection = float(np.sqrt(1.0 - ac.absorption))
    data["walls"] = [dict(w, reflection=reflection) for w in data["walls"]]
    return dataclasses.replace(lay, acoustics=ac, data=data)


def measured_rt60(resp: PraResponse, fs: float, decay_db: float = 30.0) -> float:
    """RT60 of rendered responses (Schroeder integration, T30 by default), median over them, s."""
    from pyroomacoustics.experimental import measure_rt60

    return float(np.median([measure_rt60(r, fs=fs, decay_db=decay_db) for r in resp.rirs]))


# ---------------------------------------------------------------------------
# drawing


def _deal(index: int, cfg: PraReverbConfig) -> dict:
    """The balanced attributes of session ``index``: its row of a shuffled block."""
    b, k = divmod(index, cfg.block)
    n = cfg.block
    kinds = np.array(["l-shape", "partition"] * (n // 2) + ["l-shape"] * (n % 2))
    walking = np.arange(n) < cfg.n_walking
    low = np.arange(n) < cfg.n_low_rate
    signals = np.concatenate([[name] * count for name, count in cfg.signals])
    cols = [kinds, walking, low, signals]
    rngs = [np.random.default_rng([cfg.seed, b, j]) for j in range(len(cols))]
    kind, walk, lo, sig = (r.permutation(col)[k] for r, col in zip(rngs, cols, strict=True))
    return {"kind": str(kind), "walking": bool(walk), "low_rate": bool(lo), "signal": str(sig)}


def _draw(rng, cfg: PraReverbConfig, index: int, deal: dict, tries: int) -> PraLayout | None:
    """One candidate session (None when the draw does not fit)."""
    plan = _l_shape(rng, cfg) if deal["kind"] == "l-shape" else _partition(rng, cfg)
    corners, robot_box, target_box, apex, size = plan
    if np.any(robot_box[1] <= robot_box[0]):
        return None
    robot = _draw_robot(rng, cfg, robot_box, apex, deal["walking"])
    if robot is None:
        return None
    target = rng.uniform(*_shrunk(target_box, cfg.target_clearance))
    mapping, _ = rectangle_symmetry(rng, *size)
    corners = _ccw(mapping(corners))
    session = _draw_session(rng, cfg, deal)
    rt60, height = float(rng.uniform(*cfg.rt60)), float(rng.uniform(*cfg.ceiling))
    acoustics = PraAcoustics(
        absorption=eyring_absorption(corners, height, rt60, cfg.speed_of_sound),
        scattering=cfg.scattering,
        ism_order=cfg.ism_order,
        ray_tracing=True,
        tail=cfg.tail * rt60,
        hist_bin=cfg.hist_bin,
    )
    reflection = float(np.sqrt(1.0 - acoustics.absorption))
    robot_table = _robot_table(mapping, robot, session)
    data = _scene_table(corners, reflection, robot_table, mapping([target])[0], session, cfg)
    return PraLayout(
        index=index,
        kind=deal["kind"],
        corners=corners,
        height=height,
        rt60=rt60,
        acoustics=acoustics,
        data=data,
        walking=deal["walking"],
        snr_db=float(rng.uniform(*cfg.snr_db)),
        snr_window=cfg.snr_window,
        render_seed=int(rng.integers(2**31)),
        tries=tries,
    )


def _l_shape(rng, cfg: PraReverbConfig):
    """An L in the canonical frame: the rectangle ``[0, w] x [0, h]`` less ``[a, w] x [b, h]``.

    Returns
    -------
    corners : (6, 2) array
        m.
    robot_box, target_box : ((2,), (2,)) tuples
        Lower and upper corners, m: the robot's arm beyond the inner corner
        (``x > a``, ``y < b``) and the other arm's far part (``y > b``).
    apex : (2,) array
        The inner corner, m.
    size : (2,) tuple
        ``(w, h)``, m.
    """
    u = rng.uniform
    w, h = u(*cfg.l_size), u(*cfg.l_size)
    a, b = u(*cfg.arm_width), u(*cfg.arm_width)
    corners = np.array([[0, 0], [w, 0], [w, b], [a, b], [a, h], [0, h]], float)
    rc = cfg.robot_clearance
    robot_box = (np.array([a + rc, rc]), np.array([w - rc, b - rc]))
    target_box = (np.array([0.0, b]), np.array([a, h]))
    return corners, robot_box, target_box, np.array([a, b]), (w, h)


def _partition(rng, cfg: PraReverbConfig):
    """A rectangle ``[0, w] x [0, h]`` with a partition rising from ``y = 0`` at ``x = xo``.

    The partition is a notch of the outline, ``tp`` thick, up to ``h - gap``;
    the robot is on its left below its end, the target on its right below it.
    Returns what :func:`_l_shape` returns (the apex: the end's near corner).
    """
    u = rng.uniform
    w, h = u(*cfg.room_size), u(*cfg.room_size)
    xo, tp = u(*cfg.partition_at) * w, u(*cfg.partition_thickness)
    top = h - u(*cfg.partition_gap)
    x0, x1 = xo - 0.5 * tp, xo + 0.5 * tp
    corners = np.array([[0, 0], [x0, 0], [x0, top], [x1, top], [x1, 0], [w, 0], [w, h], [0, h]])
    rc = cfg.robot_clearance
    robot_box = (np.array([rc, rc]), np.array([x0 - rc, top - rc]))
    target_box = (np.array([x1, 0.0]), np.array([w, top]))
    return corners.astype(float), robot_box, target_box, np.array([x0, top]), (w, h)


def _shrunk(box, clearance: float):
    """A box ``(lo, hi)`` shrunk by ``clearance`` on every side, or to its middle fifth."""
    lo, hi = box
    c = np.minimum(clearance, 0.4 * (hi - lo))
    return lo + c, hi - c


def _draw_robot(rng, cfg: PraReverbConfig, box, apex, walking: bool):
    """Start, end (= start when static) and unit heading ``(2,)``, canonical frame, m.

    The heading points at the hiding corner ``apex`` within ``heading_spread``
    degrees; a walk goes along it, None when it would be shorter than 0.5 m.
    """
    lo, hi = box
    p0 = rng.uniform(lo, hi)
    look = np.arctan2(*(apex - p0)[::-1]) + np.deg2rad(rng.uniform(-1, 1) * cfg.heading_spread)
    head = np.array([np.cos(look), np.sin(look)])
    if not walking:
        return p0, p0, head
    length = min(rng.uniform(*cfg.walk_length), _reach(p0, head, lo, hi))
    return (p0, p0 + length * head, head) if length >= 0.5 else None


def _reach(p, d, lo, hi) -> float:
    """How far (m) from ``p`` along unit vector ``d`` the box ``[lo, hi]`` extends."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(d > 0, (hi - p) / d, np.where(d < 0, (lo - p) / d, np.inf))
    return float(max(np.min(s), 0.0))


def _ccw(corners) -> np.ndarray:
    """A polygon's corners counter-clockwise."""
    return corners if polygon_signed_area(corners) > 0 else corners[::-1].copy()


def _draw_session(rng, cfg: PraReverbConfig, deal: dict) -> dict:
    """Click times (s), source table, sample rate, walk timing and SLAM table."""
    u = rng.uniform
    n = int(rng.integers(cfg.n_events[0], cfg.n_events[1] + 1))
    times = u(*cfg.first_event) + np.concatenate([[0.0], np.cumsum(u(*cfg.event_gap, n - 1))])
    source: dict = {"signal": deal["signal"], "level": 1.0}
    if deal["signal"] != "clicker":
        source["frequency"] = cfg.frequency
    if deal["signal"] == "gabor":
        source["cycles"] = cfg.cycles
    return {
        "times": times,
        "source": source,
        "sample_rate": cfg.low_rate if deal["low_rate"] else cfg.sample_rate,
        "walk": {"speed": float(u(*cfg.speed)), "start": float(u(0.0, times[0]))},
        "slam": {"position_noise": 0.01, "yaw_noise_deg": 0.3, "drift": float(u(0.0, 0.005))},
        "seed": int(rng.integers(2**31)),
    }


def _robot_table(mapping, robot, session: dict) -> dict:
    """The scene's ``[robot]`` table of a drawn robot (canonical frame mapped)."""
    p0, p1, head = robot
    q = mapping([p0, p1, p0 + head])
    if np.allclose(p0, p1):
        yaw = float(np.degrees(np.arctan2(*(q[2] - q[0])[::-1])))
        return {"pose": [*q[0].tolist(), yaw]}
    return {"waypoints": q[:2].tolist(), **session["walk"]}


def _scene_table(corners, reflection, robot: dict, target, session: dict, cfg) -> dict:
    """Our scene table: one thin screen per side of the outline, acoustics off."""
    n = len(corners)
    walls = [
        {
            "name": f"side{i}",
            "points": [corners[i].tolist(), corners[(i + 1) % n].tolist()],
            "thickness": 0.0,
            "reflection": reflection,
        }
        for i in range(n)
    ]
    times = session["times"]
    return {
        "name": "pra-reverb",
        "simulation": {
            "sample_rate": session["sample_rate"],
            "speed_of_sound": cfg.speed_of_sound,
            "duration": float(times[-1] + cfg.tail_after),
            "seed": session["seed"],
        },
        "propagation": {"reflection_order": 0, "diffraction": False, "combined": False},
        "walls": walls,
        "array": {"layout": "ring", "count": 8, "radius": 0.10, "height": 1.0},
        "camera": {"fov_deg": 100.0, "max_range": 6.0, "p_detect": 0.9, "rate": 10.0},
        "robot": robot,
        "slam": session["slam"],
        "source": session["source"],
        "target": {
            "height": cfg.target_height,
            "position": [float(v) for v in target],
            "times": times.tolist(),
        },
    }


# ---------------------------------------------------------------------------
# checks, rendering helpers, noise and the side record


def _hidden_at(scene: Scene, world: World, pose) -> bool:
    """Target blocked from the centre and every microphone, and a first-order path to the centre."""
    target = scene.events[0].position
    mics = mic_positions(scene.array, pose)
    if not all(world.blocked(p[:2], target[:2]) for p in [pose, *mics]):
        return False
    centre = [pose[0], pose[1], float(np.mean(scene.array[:, 2]))]
    cfg = PathConfig(reflection_order=1, diffraction=False, combined=False)
    return bool(find_paths(world, target, centre, cfg))


def _pra_room(corners, height: float, fs: float, c: float, acoustics: PraAcoustics):
    """The pyroomacoustics room: the outline extruded, every surface of one material."""
    import pyroomacoustics as pra

    ac = acoustics
    mat = pra.Material(ac.absorption, ac.scattering)
    room = pra.Room.from_corners(
        np.asarray(corners, float).T,
        fs=int(fs),
        max_order=ac.ism_order,
        materials=mat,
        air_absorption=False,
        ray_tracing=False,
    )
    room.extrude(float(height), materials=pra.Material(ac.absorption, ac.scattering))
    room.set_sound_speed(float(c))
    if ac.ray_tracing:
        room.set_ray_tracing(
            receiver_radius=ac.receiver_radius,
            energy_thres=ac.energy_threshold,
            time_thres=ac.tail,
            hist_bin_size=ac.hist_bin,
        )
    return room


def _visible_images(room) -> list:
    """Per microphone, the visible images of the room's source ``(K, 4)``: x, y, z (m), order."""
    src = room.sources[0]
    vis = np.asarray(room.visibility[0], bool)
    pts = np.vstack([np.asarray(src.images, float), np.asarray(src.orders, float)[None, :]]).T
    return [pts[v] for v in vis]


def _earliest(images: list, mics: np.ndarray) -> np.ndarray:
    """Distance (m) from each microphone to its nearest visible image source (inf: none)."""
    return np.array(
        [
            np.min(np.linalg.norm(im[:, :3] - q, axis=1), initial=np.inf)
            for im, q in zip(images, mics, strict=True)
        ]
    )


def _rows(resp: PraResponse, rows: slice) -> PraResponse:
    """The responses of some microphones."""
    return PraResponse(resp.rirs[rows], resp.start, resp.first[rows], resp.images[rows])


def _first_window(arrivals, fs: float, window: float, lead: float = 1e-4) -> np.ndarray:
    """Sample windows ``(M, 2)``: ``lead`` s before each arrival time (s) to ``window`` s after."""
    a = np.floor((np.asarray(arrivals) - lead) * fs).astype(int)
    return np.column_stack([a, a + int(round((window + lead) * fs))])


def _window_power(audio: np.ndarray, windows) -> float:
    """Mean power of ``audio`` ``(N, M)`` over each microphone's window, Pa^2."""
    return float(np.mean([np.mean(audio[a:b, m] ** 2) for m, (a, b) in enumerate(windows)]))


def _noise_for_snr(clean: np.ndarray, windows, snr_db: float) -> float:
    """White noise RMS (Pa) putting the first arrivals' power ``snr_db`` above its variance.

    The power is that of each click's first arrival (the median over clicks).
    """
    power = np.median([_window_power(clean, w) for w in windows])
    return float(np.sqrt(power / 10 ** (snr_db / 10)))


def _measured_snr(audio: np.ndarray, windows, noise: float) -> list[float]:
    """Per click, the first arrival's SNR read off the noisy audio, dB.

    The window's power less the noise variance, measured before the first
    arrival of the first click, over that variance.
    """
    floor = float(np.mean(audio[: max(int(np.min(windows[0][:, 0])), 1)] ** 2))
    floor = floor if floor > 0 else noise**2
    return [
        float(10 * np.log10(max(_window_power(audio, w) - floor, 1e-30) / floor)) for w in windows
    ]


def _with_noise(scene: Scene, noise: float) -> Scene:
    """The scene with microphone noise ``noise`` (Pa RMS)."""
    return dataclasses.replace(scene, noise_rms=noise)


def _check_simulation(sim, scene: Scene):
    """Our simulator rendered no sound (the direct path blocked) at the poses the peer used."""
    poses = reception_poses(scene)
    for rec, pose in zip(sim.events, poses, strict=True):
        if rec.centre_paths or any(rec.paths):
            raise RuntimeError(f"{scene.source_file}: our simulator found a direct path")
        if not np.allclose(rec.pose, pose, rtol=0.0, atol=1e-12):
            raise RuntimeError(f"{scene.source_file}: the reception poses differ from ours")


def _meta(lay: PraLayout, scene: Scene, responses, noise: float, snr: list[float]) -> dict:
    """The recording's side record (JSON-ready)."""
    import pyroomacoustics as pra

    ac = lay.acoustics
    return {
        "simulator": f"pyroomacoustics {pra.__version__}",
        "rt60_asked_s": lay.rt60,
        "rt60_measured_s": measured_rt60(responses[0], scene.sample_rate),
        "room_kind": lay.kind,
        "sample_rate": scene.sample_rate,
        "source": scene.source.signal,
        "frequency": None if scene.source.signal == "clicker" else scene.source.frequency,
        "snr_db_asked": lay.snr_db,
        "snr_db_measured": float(np.median(snr)),
        "snr_db_events": snr,
        "ceiling_m": lay.height,
        "corners": lay.corners.tolist(),
        "absorption": ac.absorption,
        "absorption_eyring": eyring_absorption(
            lay.corners, lay.height, lay.rt60, scene.speed_of_sound
        ),
        "scattering": ac.scattering,
        "ism_order": ac.ism_order,
        "target": scene.events[0].position.tolist(),
        "walking": lay.walking,
        "n_events": len(scene.events),
        "noise_rms": noise,
        "tries": lay.tries,
    }
