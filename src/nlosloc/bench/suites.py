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
* ``rooms``: procedurally generated rooms (:mod:`nlosloc.bench.rooms`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from nlosloc.bench.catalog import resolve_scene
from nlosloc.sim.scene import Event, Scene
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
    """

    suite: str
    spec: str
    seed: int = 0
    target: tuple | None = None
    noise_db: float = 0.0

    @property
    def name(self) -> str:
        """A short label, e.g. ``corridor@1 (6.6, 4.0)``."""
        s = f"{self.spec}@{self.seed}"
        if self.target is not None:
            s += f" ({self.target[0]:.1f}, {self.target[1]:.1f})"
        if self.noise_db:
            s += f" +{self.noise_db:.0f} dB noise"
        return s


def suite_names() -> tuple[str, ...]:
    """The suites, in the order they are run."""
    return ("chamber", "corridor", "corridor-target", "noisy", "los", "rooms")


def suite_cases(name: str, quick: bool = False) -> list[Case]:
    """The cases of suite ``name`` (``quick``: a small subset for smoke runs)."""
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
    raise ValueError(f"suite: expected one of {', '.join(suite_names())}, got {name!r}")


def case_scene(case: Case) -> Scene:
    """The scene of a case, with its seed and variation applied."""
    scene = dataclasses.replace(resolve_scene(case.spec), seed=case.seed)
    if case.target is not None:
        xy = np.asarray(case.target, float)
        events = [Event(e.t, np.array([xy[0], xy[1], e.position[2]])) for e in scene.events]
        scene = dataclasses.replace(scene, events=events)
    if case.noise_db:
        scene = dataclasses.replace(scene, noise_rms=scene.noise_rms * 10 ** (case.noise_db / 20))
    return scene


@dataclass
class EventTruth:
    """What a click really was, seen from the array centre."""

    t: float
    x: float
    y: float
    los: bool
    nlos_angle_deg: float
    paths: list = field(default_factory=list, repr=False)


def event_truths(sim) -> list[EventTruth]:
    """LOS or not, and the NLOS angle, of every simulated click.

    The NLOS angle is how far the target lies past the shadow boundary of the
    edge its earliest diffracted path goes over, seen from the array centre:
    the turning angle of the path at the edge, positive in the shadow and
    negative (the same angle, on the lit side) when the direct path is open.
    NaN when no edge diffracts toward the array (or, in view, none within 90°).
    """
    out = []
    for rec in sim.events:
        paths = sorted(rec.centre_paths, key=lambda p: p.length)
        los = bool(paths) and paths[0].kind == "direct"
        diff = next((p for p in paths if p.kind == "diffraction"), None)
        angle = float("nan")
        if diff is not None:
            t, e, a = diff.points[0], diff.points[1], diff.points[-1]
            turn = np.arctan2(*(t - e)[::-1]) - np.arctan2(*(e - a)[::-1])
            angle = float(np.degrees(abs(np.angle(np.exp(1j * turn)))))
            # in view, an edge far off to the side says nothing of an angle to it
            angle = (-angle if angle <= 90.0 else float("nan")) if los else angle
        out.append(EventTruth(rec.t, float(rec.source[0]), float(rec.source[1]), los, angle))
    return out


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
    n = int(round(window * fs))
    finders = [PraDirectionFinder(m, s.array, c, fs, 64) for m in ("SRP", "NormMUSIC")]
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
    """Simulate a case once and measure every method on it.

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
        events, total), ``doa`` rows and ``simulate_s``.
    """
    from nlosloc.localizer import METHODS, LocalizeConfig, localize
    from nlosloc.observe import observe_session
    from nlosloc.timing import StageTimer

    methods = METHODS if methods is None else tuple(methods)
    t0 = time.perf_counter()
    sim = simulate(case_scene(case))
    sim_s = time.perf_counter() - t0
    truths = event_truths(sim)
    rows, timing, analyses = [], {}, None
    frames = sum(sc.detections is not None for sc in sim.session.scans)
    # the front end and perception do not depend on the method: once, shared by all
    shared = StageTimer()
    cfg0 = LocalizeConfig()
    t = time.perf_counter()
    observations = observe_session(sim.session, cfg0.observe, timer=shared)
    observe_s = time.perf_counter() - t
    for method in methods:
        timer = StageTimer()
        for stage in shared.seconds:
            timer.seconds[stage] = shared.seconds[stage]
            timer.calls[stage] = shared.calls[stage]
        t = time.perf_counter()
        res = localize(
            sim.session,
            dataclasses.replace(cfg0, method=method),
            timer=timer,
            observed=observations,
        )
        total = time.perf_counter() - t + observe_s
        timing[method] = {
            "total_s": total,
            "events": len(res.events),
            "frames": frames,
            "stages": timer.as_dict(),
        }
        if analyses is None:
            analyses = [_analysis(e) for e in res.events]
        for e in res.events:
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
                }
            )
    return {
        "case": {**dataclasses.asdict(case), "name": case.name},
        "clicks": len(truths),
        "truth": [dataclasses.asdict(t) | {"paths": None} for t in truths],
        "events": rows,
        "timing": timing,
        "doa": _doa_rows(sim, analyses or []) if doa else [],
        "simulate_s": sim_s,
    }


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
