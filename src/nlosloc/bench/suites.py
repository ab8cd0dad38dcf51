"""Benchmark suites: seeded sets of simulated sessions, and one case measured end to end.

A :class:`Case` names a scene, a seed and a variation (target moved, noise
raised). :func:`run_case` simulates it once and runs every method on the same
session, so that the methods are compared on identical recordings; it returns
plain numbers (JSON-ready), one row per sound event and method, with the
truth each row is judged against, the direction errors of the arrivals beside
the Cramér–Rao bound and a pyroomacoustics peer on the same windows, and the
time spent in every stage.

Suites (:func:`suite_cases`):

* ``chamber``: the nine positions of the built-in chamber, several noise seeds;
* ``corridor``: the moving-robot L corridor with the target at several places
  in the other arm;
* ``noisy``: the chamber positions with the noise 10 dB higher;
* ``los``: targets in plain view (the ``los`` scene moved about, and chamber 1);
* ``rooms``: procedurally generated rooms (:mod:`nlosloc.bench.rooms`);
* ``sources``: band-limited pulses, a voiced call, a clap, MEMS channels;
* ``arrays``: the commodity layouts (:mod:`nlosloc.arrays`) at 16 and 48 kHz;
* ``pra-reverb``: reverberant non-convex rooms rendered by pyroomacoustics
  (:mod:`nlosloc.bench.prareverb`), the target reached by reflections only;
* ``fullwave``: sessions with truth read from a folder, such as the full-wave
  dev set (:mod:`nlosloc.bench.fullwave`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from nlosloc.arrays import preset, preset_names
from nlosloc.bench.catalog import resolve_scene
from nlosloc.bench.recording import EventTruth, Recording, TruePath, turn_angle_deg
from nlosloc.filter import credible_level
from nlosloc.sim.channels import mems_channels
from nlosloc.sim.geometry import point_in_polygon, points_in_polygon
from nlosloc.sim.scene import Event, Scene, SourceConfig
from nlosloc.sim.simulate import simulate

if TYPE_CHECKING:
    from nlosloc.audio.frontend import EventAnalysis
from nlosloc.localizer import EventResult


@dataclass(frozen=True)
class Case:
    """One benchmark session.

    Attributes
    ----------
    suite : str
    spec : str
        Scene spec for :func:`nlosloc.bench.catalog.resolve_scene` (``chamber:4``, ``rooms:12``...).
    seed : int
        Seed of the noise, detections and SLAM errors.
    target : tuple of float or None
        Moves the target (every event) to this plan position, m.
    noise_db : float
        Raises the microphone noise by this much, dB (the SNR falls by as much).
    source : str or None
        Replaces the pulse: ``ricker:F`` (Hz), ``gabor:F:CYCLES``, ``voice``,
        ``clap`` or ``clicker``.
    array : str or None
        Replaces the array by a commodity layout (:func:`nlosloc.arrays.preset`).
    sample_rate : float or None
        Replaces the sample rate, Hz.
    mems : bool
        Gives the microphones the spread of real MEMS parts
        (:func:`nlosloc.sim.channels.mems_channels`).
    """

    suite: str
    spec: str
    seed: int = 0
    target: tuple | None = None
    noise_db: float = 0.0
    source: str | None = None
    array: str | None = None
    sample_rate: float | None = None
    mems: bool = False

    @property
    def name(self) -> str:
        """A short label, e.g. ``corridor@1 (6.6, 4.0)``."""
        s = f"{self.spec}@{self.seed}"
        if self.target is not None:
            s += f" ({self.target[0]:.1f}, {self.target[1]:.1f})"
        if self.noise_db:
            s += f" +{self.noise_db:.0f} dB noise"
        for label in (self.source, self.array):
            if label is not None:
                s += f" {label}"
        if self.sample_rate is not None:
            s += f" {self.sample_rate / 1000:g} kHz"
        if self.mems:
            s += " MEMS"
        return s


def suite_names() -> tuple[str, ...]:
    """The suites, in the order they are run."""
    return (
        "chamber",
        "corridor",
        "corridor-target",
        "noisy",
        "los",
        "rooms",
        "sources",
        "arrays",
        "pra-reverb",
        "fullwave",
    )


def suite_cases(name: str, quick: bool = False, data=None) -> list[Case]:
    """The cases of suite ``name`` (``quick``: a small subset for smoke runs).

    ``data`` is the folder of recorded sessions with truth for ``fullwave``
    (:func:`nlosloc.bench.fullwave.session_dirs`); without it that suite has
    no case.
    """
    seeds = (0,) if quick else (0, 1, 2)
    if name == "chamber":
        return [Case("chamber", f"chamber:{k}", s) for k in range(1, 10) for s in seeds]
    if name == "corridor-target":
        # the scene as it is, its own target at (7, 5): issue 4's corridor figure, over seeds
        return [Case("corridor-target", "corridor", s) for s in range(2 if quick else 10)]
    if name == "noisy":
        return [
            Case("noisy", f"chamber:{k}", s, noise_db=10.0) for k in range(1, 10) for s in seeds[:2]
        ]
    if name == "corridor":
        spots = [(7.0, 5.0), (6.6, 4.0), (7.4, 6.5), (7.0, 3.3)]
        spots = spots[:2] if quick else spots
        return [Case("corridor", "corridor", s, t) for t in spots for s in seeds[:2]]
    if name == "los":
        spots = [(3.0, 0.5), (2.0, -0.8), (4.5, 1.5)]
        cases = [Case("los", "los", s, t) for t in spots for s in seeds[:2]]
        return cases + [Case("los", "chamber:1", s) for s in seeds]
    if name == "rooms":
        return [Case("rooms", f"rooms:{i}", 0) for i in range(8 if quick else 50)]
    if name == "sources":
        return _source_cases(quick)
    if name == "arrays":
        return _array_cases(quick)
    if name == "pra-reverb":
        from nlosloc.bench.prareverb import pra_cases

        return [Case("pra-reverb", f"pra:{i}") for i in pra_cases(quick)]
    if name == "fullwave":
        if data is None:
            return []
        from nlosloc.bench.fullwave import session_dirs

        dirs = session_dirs(data)
        return [Case("fullwave", f"fullwave:{d}") for d in dirs[: 3 if quick else None]]
    raise ValueError(f"suite: expected one of {', '.join(suite_names())}, got {name!r}")


def _source_cases(quick: bool) -> list[Case]:
    """Pulses of other shapes and bands, and real MEMS channels, on the chamber and corridor.

    A Ricker at 1 kHz (0.3–2.5 kHz), a 1 kHz Gabor pulse of 2 cycles
    (band-limited to about 2.2 kHz), a voiced call (300–3400 Hz), a hand clap,
    and the clicker heard through a MEMS array's gain, phase and self-noise.
    """
    sources = ("ricker:1000", "gabor:1000:2", "voice", "clap")
    specs = ["chamber:2", "chamber:5", "chamber:8", "corridor"]
    if not quick:
        specs += ["chamber:3", "chamber:4", "chamber:6", "chamber:7", "chamber:9"]
    cases = [Case("sources", sp, 0, source=src) for src in sources for sp in specs]
    return cases + [Case("sources", sp, 0, mems=True) for sp in specs]


def _array_cases(quick: bool) -> list[Case]:
    """The commodity layouts at 16 and 48 kHz, with MEMS channels, on the chamber and rooms."""
    specs = ["chamber:2", "chamber:5", "chamber:8", "rooms:0"]
    if not quick:
        specs += ["chamber:4", "chamber:6", "chamber:9", "rooms:1", "rooms:2", "rooms:3"]
    layouts = [p for p in preset_names() if p != "ring8-100"]
    rates = (16000.0, 48000.0)
    return [
        Case("arrays", sp, 0, array=a, sample_rate=fs, mems=True)
        for a in layouts[: 2 if quick else None]
        for fs in rates
        for sp in specs
    ]


def case_scene(case: Case) -> Scene:
    """The scene of a case, with its seed and variation applied."""
    scene = dataclasses.replace(resolve_scene(case.spec), seed=case.seed)
    if case.target is not None:
        xy = np.asarray(case.target, float)
        events = [Event(e.t, np.array([xy[0], xy[1], e.position[2]])) for e in scene.events]
        scene = dataclasses.replace(scene, events=events)
    if case.noise_db:
        scene = dataclasses.replace(scene, noise_rms=scene.noise_rms * 10 ** (case.noise_db / 20))
    if case.source is not None:
        scene = dataclasses.replace(scene, source=_source(case.source, scene.source.level))
    if case.array is not None:
        height = float(np.mean(scene.array[:, 2]))
        scene = dataclasses.replace(scene, array=preset(case.array, height))
    if case.sample_rate is not None:
        scene = dataclasses.replace(scene, sample_rate=float(case.sample_rate))
    if case.mems:
        scene = dataclasses.replace(scene, channels=mems_channels())
    return scene


def _source(spec: str, level: float) -> SourceConfig:
    """A source from ``ricker:F``, ``gabor:F:CYCLES``, ``voice``, ``clap`` or ``clicker``."""
    name, *args = spec.split(":")
    if name == "ricker" and len(args) == 1:
        return SourceConfig("ricker", frequency=float(args[0]), level=level)
    if name == "gabor" and len(args) == 2:
        return SourceConfig("gabor", frequency=float(args[0]), cycles=float(args[1]), level=level)
    if name in ("voice", "clap", "clicker") and not args:
        return SourceConfig(name, level=level)
    raise ValueError(
        f"case source: expected ricker:F, gabor:F:CYCLES, voice, clap or clicker, got {spec!r}"
    )


def event_truths(sim) -> list[EventTruth]:
    """LOS or not, the NLOS angle and the true paths of every simulated click.

    The NLOS angle is how far the target lies past the shadow boundary of the
    edge its earliest diffracted path goes over, seen from the array centre:
    the turning angle of the path at its edges (summed over both for an
    edge-to-edge path), positive in the shadow and negative (the same angle,
    on the lit side) when the direct path is open. NaN when no edge diffracts
    toward the array (or, in view, none within 90 degrees). Floor and ceiling
    paths are left out of the paths.
    """
    c = sim.scene.speed_of_sound
    out = []
    for rec in sim.events:
        paths = sorted(rec.centre_paths, key=lambda p: p.length)
        los = bool(paths) and paths[0].kind == "direct"
        diff = next((p for p in paths if p.kind.startswith("diffraction") and not p.faces), None)
        angle = float("nan")
        if diff is not None:
            pts = diff.points[::-1]  # array -> edges -> target
            angle = sum(turn_angle_deg(*pts[i - 1 : i + 2]) for i in range(1, len(pts) - 1))
            # in view, an edge far off to the side says nothing of an angle to it
            angle = (-angle if angle <= 90.0 else float("nan")) if los else angle
        true_paths = [
            TruePath(
                p.kind, rec.t + p.delay(c), p.azimuth(), p.length, p.order, path_spectrum(sim, p)
            )
            for p in paths
            if p.vertical == "none"
        ]
        out.append(
            EventTruth(rec.t, float(rec.source[0]), float(rec.source[1]), los, angle, true_paths)
        )
    return out


def path_spectrum(sim, path, nfft: int = 2048):
    """``(freqs, dB)`` of one path's transfer function as the simulator renders it."""
    from nlosloc.sim.propagation.render import render_paths

    fs = sim.session.sample_rate
    _, ir = render_paths([path], fs, sim.scene.speed_of_sound, sim.scene.render)
    h = np.abs(np.fft.rfft(ir, max(nfft, len(ir))))
    f = np.fft.rfftfreq(max(nfft, len(ir)), 1 / fs)
    return f, 20 * np.log10(np.maximum(h, 1e-30))


def case_recording(case: Case) -> Recording:
    """The session of a case with its truth: simulated, read or rendered by a peer."""
    if case.spec.startswith("fullwave:"):
        from pathlib import Path

        from nlosloc.bench.fullwave import read_recording

        return read_recording(Path(case.spec.removeprefix("fullwave:")))
    if case.spec.startswith("pra:"):
        from nlosloc.bench.prareverb import pra_recording

        return pra_recording(int(case.spec.removeprefix("pra:")))
    sim = simulate(case_scene(case))
    meta = {}
    if case.spec.startswith("rooms:"):
        from nlosloc.bench.rooms import parse_room_spec, room_info

        w, h = room_info(*parse_room_spec(case.spec))["size"]
        meta["corners"] = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]  # the interior, m
    return Recording(sim.session, event_truths(sim), sim=sim, meta=meta)


def _doa_rows(sim, analyses, window: float = 2e-3) -> list[dict]:
    """Direction errors of the first two arrivals of every event: ours, the CRB, the peers.

    Ours is the front end's refined direction; the peers (pyroomacoustics SRP
    and NormMUSIC) get ``window`` s from 4 samples before our onset.
    """
    from nlosloc.bench.arrivals import score_arrivals
    from nlosloc.bench.bounds import crb_azimuth_uca
    from nlosloc.bench.peers import PraDirectionFinder

    s = sim.session
    fs, c = s.sample_rate, s.speed_of_sound
    radius = float(np.median(np.hypot(s.array[:, 0], s.array[:, 1])))
    nfft = 64
    n = max(int(round(window * fs)), 2 * nfft)  # at 16 kHz 2 ms is shorter than two frames
    finders = [PraDirectionFinder(m, s.array, c, fs, nfft) for m in ("SRP", "NormMUSIC")]
    rows = []
    scores = score_arrivals(sim, analyses)
    for k, an in enumerate(analyses):
        for j, arr in enumerate(an.arrivals[:2]):
            sc = next((x for x in scores if x.index == j and _same_event(x, k, an, sim)), None)
            if sc is None or sc.kind == "missing":
                continue
            true_az = arr.azimuth - np.deg2rad(sc.azimuth_error)
            rho = max(10 ** (arr.snr_db / 10) - 1, 1e-3)
            f_lo, f_hi = an.band
            crb = crb_azimuth_uca(len(s.array), radius, rho, 1e-3, f_lo, f_hi, c)
            row = {
                "arrival": j + 1,
                "snr_db": float(arr.snr_db),
                "ours_deg": float(sc.azimuth_error),
                "crb_deg": float(np.degrees(crb)),
            }
            n0 = int(round((arr.onset - s.start_time) * fs)) - 4
            frames = np.asarray(s.audio[max(n0, 0) : max(n0, 0) + n].T, dtype=float)
            for f in finders:
                az = f.locate(frames, fs, an.band)
                row[f"{f.name}_deg"] = float(np.degrees(np.angle(np.exp(1j * (az - true_az)))))
            rows.append(row)
    return rows


def _same_event(score, k: int, an, sim) -> bool:
    """Whether a score belongs to analysis ``k`` (scores number the simulated events)."""
    rec = sim.events[score.event]
    return abs(rec.t - an.t) < 0.1 and an.t >= rec.t


def run_case(case: Case, methods=None, doa: bool = True) -> dict:
    """Make (or read) a case's recording once and measure every method on it.

    Parameters
    ----------
    case : Case
    methods : sequence of str, optional
        Default: every method of :data:`nlosloc.localizer.METHODS`.
    doa : bool
        Also measure the direction finders (ours, the CRB, pyroomacoustics).

    Returns
    -------
    dict
        ``case`` (its fields and name), ``events`` (rows: method, t, error_m,
        decided kind, truth los and NLOS angle, first-arrival SNR), ``clicks``,
        ``timing`` per method (seconds per stage with call counts, frames,
        events, total), ``doa`` rows, ``arrivals`` (the first arrivals scored
        against the true paths, :func:`nlosloc.bench.arrivals.score_paths`),
        ``meta`` of the recording and ``simulate_s`` (time to make it).
    """
    from nlosloc.bench.arrivals import score_paths
    from nlosloc.checks import check_session
    from nlosloc.localizer import METHODS, LocalizeConfig, localize
    from nlosloc.observe import observe_session
    from nlosloc.timing import StageTimer
    from nlosloc.timing import stage as stage_of

    methods = METHODS if methods is None else tuple(methods)
    t0 = time.perf_counter()
    recording = case_recording(case)
    sim_s = time.perf_counter() - t0
    session, truths = recording.session, recording.truths
    rows, timing, analyses = [], {}, None
    frames = sum(sc.detections is not None for sc in session.scans)
    # the front end and perception do not depend on the method: once, shared by all
    shared = StageTimer()
    cfg0 = LocalizeConfig()
    t = time.perf_counter()
    try:
        observations = observe_session(session, cfg0.observe, timer=shared)
        with stage_of(shared, "checks"):
            findings = check_session(session, [o.analysis for o in observations])
    except Exception as crash:  # the front end or perception crashed: every method with it
        observations, failed = None, f"{type(crash).__name__}: {crash}"
    observe_s = time.perf_counter() - t
    for method in methods:
        if observations is None:
            timing[method] = {"error": failed, "frames": frames}
            continue
        timer = StageTimer()
        for stage in shared.seconds:
            timer.seconds[stage] = shared.seconds[stage]
            timer.calls[stage] = shared.calls[stage]
        t = time.perf_counter()
        # (the beliefs are kept where the room's outline is known: their mass outside it)
        outline = recording.meta.get("corners")
        levels: list[float] = []
        try:
            res = localize(
                session,
                dataclasses.replace(cfg0, method=method),
                timer=timer,
                observed=observations,
                keep_beliefs=outline is not None,
                on_event=lambda e, b, g, out=levels: out.append(_truth_level(truths, e, b, g)),
                findings=findings,
            )
        except Exception as crash:  # a crash is a result to report (its clicks count as missed)
            timing[method] = {"error": f"{type(crash).__name__}: {crash}", "frames": frames}
            continue
        total = time.perf_counter() - t + observe_s
        timing[method] = {
            "total_s": total,
            "events": len(res.events),
            "frames": frames,
            "stages": timer.as_dict(),
        }
        if analyses is None:
            analyses = [_analysis(e) for e in res.events]
        views = _viewpoints([session.pose_at(e.t)[:2] for e in res.events])
        for e, view, level in zip(res.events, views, levels, strict=True):
            k = _truth_of(truths, e.t)
            tr = truths[k] if k is not None else None
            an = _analysis(e)
            rows.append(
                {
                    "method": method,
                    "t": float(e.t),
                    "click": k,
                    "error_m": float(np.hypot(e.x - tr.x, e.y - tr.y)) if tr else float("nan"),
                    "kind": e.kind,
                    "truth_los": tr.los if tr else None,
                    "nlos_angle_deg": tr.nlos_angle_deg if tr else float("nan"),
                    "snr_db": float(an.first.snr_db) if an.first is not None else float("nan"),
                    "outside": _outside(recording, e.x, e.y),
                    "mass_outside": _mass_outside(outline, e),
                    "viewpoints": view,
                    "level": level,
                    "sigma_m": float(e.sigma),
                    "status": e.verdict.status if e.verdict is not None else None,
                    "reasons": [r.code for r in e.verdict.reasons] if e.verdict else [],
                }
            )
    return {
        "case": {**dataclasses.asdict(case), "name": case.name},
        "clicks": len(truths),
        "truth": [dataclasses.asdict(t) | {"paths": None} for t in truths],
        "events": rows,
        "timing": timing,
        "doa": _doa_rows(recording.sim, analyses or []) if doa and recording.sim else [],
        "arrivals": [dataclasses.asdict(r) for r in score_paths(truths, analyses or [])],
        "meta": recording.meta,
        "simulate_s": sim_s,
    }


def _viewpoints(positions, spacing: float = 0.25) -> list[int]:
    """Per event, how many distinct places the robot heard the session's clicks from so far.

    A click heard ``spacing`` m or more from every earlier viewpoint is a new one.
    """
    seen: list[np.ndarray] = []
    out = []
    for p in positions:
        p = np.asarray(p, float)
        if all(np.hypot(*(p - q)) >= spacing for q in seen):
            seen.append(p)
        out.append(len(seen))
    return out


def _outside(recording: Recording, x: float, y: float) -> bool | None:
    """Whether an estimate lies outside the room's outline (None: the outline is not known)."""
    corners = recording.meta.get("corners")
    if corners is None:
        return None
    return not point_in_polygon(np.array([x, y]), np.asarray(corners, float))


def _mass_outside(outline, event: EventResult) -> float | None:
    """The share of the event's posterior belief on cells outside the room's outline.

    None when the outline (``(V, 2)`` m) is not known or the belief was not kept. A
    cell is inside when its centre is (the even-odd rule over the outline's edges).
    """
    if outline is None or event.posterior is None or event.grid is None:
        return None
    X, Y = np.meshgrid(event.grid.xs, event.grid.ys)
    inside = points_in_polygon(X, Y, outline)
    total = float(event.posterior.sum())
    return float(event.posterior[~inside].sum() / total) if total > 0 else None


def _truth_level(truths: list[EventTruth], event: EventResult, belief, grid) -> float:
    """The HPD level of the truth in the event's posterior (NaN: no truth), 0..1.

    Over many events a calibrated belief gives levels uniform on [0, 1]: the
    truth lies in the ``a`` credible region a share ``a`` of the time.
    """
    k = _truth_of(truths, event.t)
    if k is None:
        return float("nan")
    return credible_level(belief, grid, (truths[k].x, truths[k].y))


def _analysis(event: EventResult) -> EventAnalysis:
    """The front end's analysis behind an event of a result (each one is a sound event)."""
    obs = event.observation
    assert obs is not None  # a LocalizeResult's events all come from sound events
    return obs.analysis


def _truth_of(truths: list[EventTruth], t: float, window: float = 0.1) -> int | None:
    """Index of the click an event timed at ``t`` belongs to (emitted at most ``window`` before)."""
    best = None
    for k, tr in enumerate(truths):
        if tr.t <= t <= tr.t + window:
            best = k
    return best
