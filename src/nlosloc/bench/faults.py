"""The fault cases of issue 15: valid sessions with real-world faults, and what each costs.

Each case applies one fault to a simulated session (a built-in scene) and
localizes it with the shipped defaults. An event is *harmed* when its error
exceeds the fault-free error by more than ``tolerance`` (0.5 m); a harmed event
is *flagged* when its verdict is not ``ok``. A case is ``harmless`` when no
event is harmed, ``flagged`` when every harmed event is flagged, and ``silent``
when some harmed event is called ``ok``: the one outcome the issue forbids.
Events lost (a truncated file, a click drowned in noise, one too weak to
detect at all) are counted apart: ``missed`` when no warning says so (the
detector never fired: nothing to say), else they count as flagged.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable

import numpy as np

from nlosloc.evaluate import errors_against_truth
from nlosloc.io import Session
from nlosloc.localizer import localize
from nlosloc.perception.scan import map_to_robot


@dataclasses.dataclass(frozen=True)
class Fault:
    """A fault: its name, what it does, and the function that applies it.

    ``apply(session, rng, variants)`` returns the faulty copy; ``variants``
    holds the same scene simulated otherwise: ``other``, the target elsewhere
    (for the second source); ``no-diffraction``, without edge diffraction (the
    first arrival lost: what a wall's thick end or a missed edge does).
    """

    name: str
    what: str
    apply: Callable


def _audio(fn):
    def apply(s: Session, rng, variants):
        s = copy.deepcopy(s)
        a = np.asarray(s.audio, dtype=np.float32)
        s.audio = fn(a, rng, s, variants).astype(np.float32)
        return s

    return apply


def _array_noise(sigma: float):
    def apply(s: Session, rng, variants):
        s = copy.deepcopy(s)
        s.array = s.array + rng.normal(0.0, sigma, s.array.shape) * np.array([1.0, 1.0, 0.0])
        return s

    return apply


def _false_detection(s: Session, rng, variants):
    """A person-like thing that is not the caller (a poster, a mannequin), fixed in the map.

    It stands 2 m ahead of where the robot starts; every frame with a verdict that has it
    within 40 deg of its axis and in range reports it (with 5 cm of noise).
    """
    s = copy.deepcopy(s)
    x0, y0, yaw0 = s.pose_at(float(s.poses[0, 0]))
    fake = np.array([x0 + 2.0 * np.cos(yaw0), y0 + 2.0 * np.sin(yaw0)])
    for sc in s.scans:
        if sc.detections is None or not s.poses[0, 0] <= sc.t <= s.poses[-1, 0]:
            continue
        local = map_to_robot(fake[None], s.sensor_pose(sc))[0]
        if local[0] > 0 and abs(np.arctan2(local[1], local[0])) < np.deg2rad(40.0):
            if np.hypot(*local) < s.max_range:
                det = local + rng.normal(0.0, 0.05, 2)
                sc.detections = np.vstack([sc.detections, det[None]])
    return s


def _pose_noise(s: Session, rng, variants):
    s = copy.deepcopy(s)
    p = s.poses.copy()
    p[:, 1:3] += rng.normal(0.0, 0.02, (len(p), 2))
    p[:, 3] += rng.normal(0.0, np.deg2rad(1.0), len(p))
    s.poses = p
    return s


def _no_diffraction(s: Session, rng, variants):
    """The recording of the same scene without its diffracted paths."""
    s = copy.deepcopy(s)
    s.audio = variants["no-diffraction"].audio.copy()
    return s


def _truncate(s: Session, rng, variants):
    s = copy.deepcopy(s)
    s.audio = s.audio[: int(0.7 * len(s.audio))]
    s.warnings = [("audio-truncated", "the last 30 % of the recording is missing")]
    return s


def _louder_noise(db: float):
    """White noise that raises the recording's own noise floor by ``db`` dB.

    The floor is the median absolute deviation of the recording (a few clicks
    barely move it) over 0.6745, the Gaussian's.
    """

    def fn(a, rng, s, variants):
        floor = float(np.median(np.abs(a - np.median(a, axis=0)))) / 0.6745
        return a + rng.normal(0.0, floor * np.sqrt(10 ** (db / 10) - 1), a.shape)

    return fn


def _second_source(a, rng, s, variants):
    """The same clicks from a second target elsewhere, 0.4 ms later (sounding together)."""
    other = variants["other"]
    n = min(len(a), len(other.audio))
    out = a.copy()
    k = int(4e-4 * s.sample_rate)
    out[k:n] += other.audio[: n - k]
    return out


def all_faults() -> tuple[Fault, ...]:
    """The fault cases, in the order of the table."""
    return (
        Fault("dc-0.02", "a DC offset of 0.02 on every channel", _audio(lambda a, *_: a + 0.02)),
        Fault("dc-0.05", "a DC offset of 0.05 on every channel", _audio(lambda a, *_: a + 0.05)),
        Fault("channels-reversed", "channel order reversed", _audio(lambda a, *_: a[:, ::-1])),
        Fault("mics-3mm", "microphone positions off by N(0, 3 mm)", _array_noise(0.003)),
        Fault("mics-1cm", "microphone positions off by N(0, 1 cm)", _array_noise(0.01)),
        Fault("noise+20dB", "the microphones' noise 20 dB higher", _audio(_louder_noise(20.0))),
        Fault("poses-noisy", "SLAM poses off by N(0, 2 cm), N(0, 1 deg)", _pose_noise),
        Fault("false-detection", "a false person in view, fixed in the map", _false_detection),
        Fault("second-source", "a second target clicking at once", _audio(_second_source)),
        Fault("truncated", "the last 30 % of the audio lost", _truncate),
        Fault("diffraction-lost", "the diffracted first arrival lost", _no_diffraction),
    )


def run_fault(fault: Fault, session, variants, base_err, seed: int, tolerance: float) -> dict:
    """One fault on one session: the errors, the statuses, and the case's outcome."""
    rng = np.random.default_rng(seed)
    assert session.truth is not None  # a simulated session has its truth
    bad = fault.apply(session, rng, variants)
    res = localize(bad)
    err = errors_against_truth(res.events, session.truth)
    status = [e.verdict.status if e.verdict is not None else "ok" for e in res.events]
    warned = [f.code for f in res.findings]
    # each event against the fault-free error of the event nearest in time
    ref = np.array(base_err["errors"])
    tb = np.array(base_err["t"])
    harmed = []
    for e, er in zip(res.events, err, strict=True):
        k = int(np.argmin(np.abs(tb - e.t))) if len(tb) else -1
        harmed.append(bool(k < 0 or not np.isfinite(er) or er > ref[k] + tolerance))
    lost = max(len(base_err["errors"]) - len(res.events), 0)
    said = {"event-dropped", "no-events", "audio-truncated"} & set(warned)
    if any(h and s == "ok" for h, s in zip(harmed, status, strict=True)):
        outcome = "silent"
    elif any(harmed) or (lost and said):
        outcome = "flagged"  # every harmed event is not ok, every lost one said
    else:
        outcome = "harmless"
    return {
        "fault": fault.name,
        "errors": [float(x) for x in err],
        "status": status,
        "warnings": warned,
        "harmed": harmed,
        "missed": 0 if said else lost,
        "outcome": outcome,
    }


def bench_faults(
    scenes=("chamber:6", "corridor", "los"), faults=None, tolerance: float = 0.5, progress=None
) -> dict:
    """Every fault on every scene: the table of errors and outcomes.

    Returns
    -------
    dict
        ``rows`` (one per scene and fault), ``base`` (fault-free errors per
        scene), ``counts`` (outcomes), ``tolerance``.
    """
    from nlosloc.bench.catalog import resolve_scene
    from nlosloc.sim.simulate import simulate

    faults = all_faults() if faults is None else faults
    rows, base = [], {}
    total = len(scenes) * (len(faults) + 1)
    done = 0
    for spec in scenes:
        scene = resolve_scene(spec)
        sim = simulate(scene)
        shift = np.array([0.6, -0.6, 0.0])  # the second target, 0.85 m from the first
        moved = dataclasses.replace(
            scene,
            events=[dataclasses.replace(e, position=e.position + shift) for e in scene.events],
        )
        variants = {
            "other": simulate(moved).session,
            "no-diffraction": simulate(
                dataclasses.replace(
                    scene, paths=dataclasses.replace(scene.paths, diffraction=False)
                )
            ).session,
        }
        res = localize(sim.session)
        assert sim.session.truth is not None  # a simulated session has its truth
        base[spec] = {
            "errors": [float(x) for x in errors_against_truth(res.events, sim.session.truth)],
            "t": [float(e.t) for e in res.events],
            "status": [e.verdict.status if e.verdict else "ok" for e in res.events],
        }
        done += 1
        if progress:
            progress(done, total)
        for i, fault in enumerate(faults):
            r = run_fault(fault, sim.session, variants, base[spec], seed=i, tolerance=tolerance)
            rows.append({"scene": spec, "what": fault.what, **r})
            done += 1
            if progress:
                progress(done, total)
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("harmless", "flagged", "silent")}
    return {"rows": rows, "base": base, "counts": counts, "tolerance": tolerance}


def fault_tables(res: dict) -> list:
    """``(title, columns, rows)`` of :func:`bench_faults`."""
    cols = (
        "scene",
        "fault",
        "fault-free (m)",
        "with the fault (m)",
        "status",
        "warnings",
        "missed",
        "outcome",
    )
    out = []
    for r in res["rows"]:
        b = res["base"][r["scene"]]["errors"]
        out.append(
            (
                r["scene"],
                r["fault"],
                " / ".join(f"{x:.2f}" for x in b),
                " / ".join(f"{x:.2f}" for x in r["errors"]) or "-",
                " ".join(s[0] for s in r["status"]) or "-",
                ", ".join(sorted(set(r["warnings"]))) or "-",
                str(r["missed"]),
                r["outcome"],
            )
        )
    c = res["counts"]
    title = (
        f"faults (issue 15): an event more than {res['tolerance']:g} m worse than without the "
        f"fault must not be ok; {c['harmless']} harmless, {c['flagged']} flagged, "
        f"{c['silent']} silent; {sum(r['missed'] for r in res['rows'])} events missed unsaid"
    )
    return [(title, cols, out)]
