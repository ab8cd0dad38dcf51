"""Speed benchmarks (``nlosloc bench``).

For now: the simulator, on the built-in ``chamber`` session, and how its time
grows with the reflection order and the number of microphones. Times are the
best of ``repeat`` runs of the whole :func:`nlosloc.sim.simulate.simulate` call
(path finding, BTM, rendering, convolution, noise, scans), on one core.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np

from nlosloc.bench.catalog import resolve_scene
from nlosloc.sim.scene import Scene
from nlosloc.sim.simulate import simulate


def ring_array(n: int, radius: float = 0.10, height: float = 1.0) -> np.ndarray:
    """Uniform circular array of ``n`` microphones, ``(n, 3)`` metres in the robot frame."""
    phi = 2 * np.pi * np.arange(n) / n
    return np.column_stack([radius * np.cos(phi), radius * np.sin(phi), np.full(n, height)])


def time_simulation(scene: Scene, repeat: int = 3) -> dict:
    """Best wall-clock time of simulating ``scene`` and the paths it rendered.

    Returns
    -------
    dict
        ``seconds`` (best of ``repeat``), ``paths`` (mean paths per event and
        microphone) and ``diffraction_paths`` (of those, rendered with BTM).
    """
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        sim = simulate(scene)
        best = min(best, time.perf_counter() - t)
    per = [ps for rec in sim.events for ps in rec.paths]
    return {
        "seconds": best,
        "paths": float(np.mean([len(ps) for ps in per])),
        "diffraction_paths": float(np.mean([sum(p.edge is not None for p in ps) for ps in per])),
    }


def bench_simulate(
    scene_spec: str = "chamber",
    orders=(0, 1, 2, 3),
    mic_counts=(4, 8, 16),
    repeat: int = 3,
    progress=None,
) -> dict:
    """Time the simulator over reflection orders and microphone counts.

    Parameters
    ----------
    scene_spec : str
        Scene to simulate (default the built-in chamber: 8 mics, 3 clicks, 2 s).
    orders : sequence of int
        Reflection orders to try (with 8 microphones).
    mic_counts : sequence of int
        Ring sizes to try (at the scene's reflection order).
    repeat : int
        Runs per configuration; the best is kept.
    progress : callable, optional
        ``progress(done, total)``.

    Returns
    -------
    dict
        ``{"baseline": {...}, "by_order": [...], "by_mics": [...], "cpu": str}``
        with times in seconds.
    """
    scene = resolve_scene(scene_spec)
    total = 1 + len(orders) + len(mic_counts)
    done = 0

    def tick():
        nonlocal done
        done += 1
        if progress:
            progress(done, total)

    base = time_simulation(scene, repeat)
    tick()
    audio_s = scene.duration
    out: dict[str, Any] = {
        "scene": scene_spec,
        "baseline": {
            "mics": len(scene.array),
            "events": len(scene.events),
            "audio_seconds": audio_s,
            "sample_rate": scene.sample_rate,
            "reflection_order": scene.paths.reflection_order,
            **base,
        },
        "by_order": [],
        "by_mics": [],
        "cpu": os.uname().machine,
    }
    for k in orders:
        s = dataclasses.replace(scene, paths=dataclasses.replace(scene.paths, reflection_order=k))
        out["by_order"].append({"reflection_order": k, **time_simulation(s, repeat)})
        tick()
    for m in mic_counts:
        s = dataclasses.replace(scene, array=ring_array(m))
        out["by_mics"].append({"mics": m, **time_simulation(s, repeat)})
        tick()
    return out


def scene_at_snr(spec: str, snr_db: float, seed: int = 0) -> Scene:
    """A scene with its noise set so that the first arrival's SNR is ``snr_db``.

    The SNR is measured by the front end (in-band power over the first
    arrival's first millisecond against the in-band noise) on a nearly
    noiseless run, then the noise is scaled to reach the target.
    """
    from nlosloc.audio.frontend import analyse_audio

    scene = resolve_scene(spec)
    quiet = dataclasses.replace(scene, noise_rms=1e-5, seed=seed)
    an = analyse_audio(simulate(quiet).session)
    snr0 = float(np.median([e.arrivals[0].snr_db for e in an if e.arrivals]))
    return dataclasses.replace(scene, noise_rms=1e-5 * 10 ** ((snr0 - snr_db) / 20), seed=seed)


def _scene(spec: str, snr: float | None, seed: int) -> Scene:
    """The scene with a seed, and with its noise set for ``snr`` (dB) unless None."""
    if snr is None:
        return dataclasses.replace(resolve_scene(spec), seed=seed)
    return scene_at_snr(spec, snr, seed)


def bench_doa(
    positions=range(1, 10), snrs=(None, 10.0), windows=(1e-3, 2e-3), seeds=(0,), progress=None
) -> list[dict]:
    """Direction-finding accuracy and time: our SRP-PHAT against pyroomacoustics' SRP, NormMUSIC.

    Every method gets the same window of every detected arrival (the first two
    of each event): ``window`` s from 4 samples before the onset the front end
    found. Errors are against the true path matched by the scorer.

    Parameters
    ----------
    positions : iterable of int
        Chamber positions.
    snrs : iterable of float or None
        First-arrival SNR (dB) to set; None keeps the scene's noise.
    windows : iterable of float
        Window lengths, s.
    seeds : iterable of int
    progress : callable, optional

    Returns
    -------
    list of dict
        One row per (method, window, snr): ``rms_deg``, ``max_deg``, ``median_ms``, ``n``.
    """
    from nlosloc.audio.beamform import SrpPhat
    from nlosloc.audio.frontend import analyse_audio
    from nlosloc.bench.arrivals import score_arrivals
    from nlosloc.bench.peers import PraDirectionFinder

    rows: dict = {}
    jobs = [(k, snr, seed) for k in positions for snr in snrs for seed in seeds]
    for done, (k, snr, seed) in enumerate(jobs, start=1):
        spec = f"chamber:{k}"
        scene = _scene(spec, snr, seed)
        sim = simulate(scene)
        s = sim.session
        fs, c = s.sample_rate, s.speed_of_sound
        analyses = analyse_audio(s)
        scores = score_arrivals(sim, analyses)
        for an, rec_k in zip(analyses, range(len(sim.events)), strict=False):
            for j, arr in enumerate(an.arrivals[:2]):
                sc = next(x for x in scores if x.event == rec_k and x.index == j)
                if sc.kind == "missing":
                    continue
                true_az = arr.azimuth - np.deg2rad(sc.azimuth_error)
                for w in windows:
                    n = int(round(w * fs))
                    nfft = 32 if n <= 48 else 64
                    finders: list[SrpPhat | PraDirectionFinder] = [
                        SrpPhat(s.array, c),
                        PraDirectionFinder("SRP", s.array, c, fs, nfft),
                        PraDirectionFinder("NormMUSIC", s.array, c, fs, nfft),
                    ]
                    n0 = int(round((arr.onset - s.start_time) * fs)) - 4
                    frames = np.asarray(s.audio[n0 : n0 + n].T, dtype=float)
                    for f in finders:
                        t = time.perf_counter()
                        az = f.locate(frames, fs, an.band)
                        dt = time.perf_counter() - t
                        err = float(np.degrees(np.angle(np.exp(1j * (az - true_az)))))
                        key = (f.name, w, "scene" if snr is None else snr)
                        rows.setdefault(key, {"err": [], "t": []})
                        rows[key]["err"].append(err)
                        rows[key]["t"].append(dt)
        if progress:
            progress(done, len(jobs))
    out = []
    for (name, w, snr), v in rows.items():
        e = np.array(v["err"])
        out.append(
            {
                "method": name,
                "window_ms": w * 1e3,
                "snr": snr,
                "n": len(e),
                "rms_deg": float(np.sqrt(np.mean(e**2))),
                "max_deg": float(np.max(np.abs(e))),
                "median_ms": float(np.median(v["t"]) * 1e3),
            }
        )
    return out


def bench_frontend(
    positions=range(1, 10), snrs=(None, 20.0, 10.0), seeds=(0, 1), progress=None
) -> list[dict]:
    """Accuracy of the auditory front end on the chamber, beside the Cramér–Rao bound.

    Parameters
    ----------
    positions : iterable of int
    snrs : iterable of float or None
        First-arrival SNR to set (dB); None keeps the scene's own noise.
    seeds : iterable of int
    progress : callable, optional

    Returns
    -------
    list of dict
        One row per (snr, arrival rank): RMS and max direction error (deg), RMS and
        max onset error (samples), misses, the median CRB (deg) for the arrivals'
        own SNR, band and 1 ms window, the published NLOS test's accuracy and the
        front end's time per event (ms).
    """
    from nlosloc.audio.frontend import FrontEndConfig, analyse_audio
    from nlosloc.bench.arrivals import score_arrivals, summarize
    from nlosloc.bench.bounds import crb_azimuth_uca

    cfg = FrontEndConfig()
    out = []
    jobs = [(snr, k, seed) for snr in snrs for k in positions for seed in seeds]
    acc: dict = {}
    for done, (snr, k, seed) in enumerate(jobs, start=1):
        spec = f"chamber:{k}"
        scene = _scene(spec, snr, seed)
        sim = simulate(scene)
        t = time.perf_counter()
        analyses = analyse_audio(sim.session, cfg)
        dt = (time.perf_counter() - t) / max(len(analyses), 1)
        a = acc.setdefault(snr, {"scores": [], "crb": {0: [], 1: []}, "dec": [], "t": []})
        a["scores"] += score_arrivals(sim, analyses)
        a["t"].append(dt)
        radius = float(np.median(np.hypot(scene.array[:, 0], scene.array[:, 1])))
        for an in analyses:
            a["dec"].append(an.published_nlos_test() == (k > 1))
            for j, arr in enumerate(an.arrivals[:2]):
                rho = 10 ** (arr.snr_db / 10) - 1  # the measured SNR counts the noise too
                a["crb"][j].append(
                    np.degrees(
                        crb_azimuth_uca(
                            len(scene.array),
                            radius,
                            max(rho, 1e-3),
                            cfg.arrivals.direction_window,
                            an.band[0],
                            an.band[1],
                            scene.speed_of_sound,
                        )
                    )
                )
        if progress:
            progress(done, len(jobs))
    for snr, a in acc.items():
        summ = summarize(a["scores"])
        for j, s in summ.items():
            out.append(
                {
                    "snr": "scene" if snr is None else snr,
                    "arrival": j + 1,
                    **s,
                    "crb_deg": float(np.median(a["crb"][j])) if a["crb"][j] else float("nan"),
                    "nlos_test_accuracy": float(np.mean(a["dec"])),
                    "ms_per_event": float(np.median(a["t"]) * 1e3),
                }
            )
    return out


def tables(part: str, res) -> list:
    """Tables of a bench result (``part``: simulate, frontend or doa).

    Returns
    -------
    list of (title, columns, rows)
        Cells as strings (see :func:`rich_table` and
        :func:`nlosloc.bench.report.markdown_table`).
    """

    def table(title, cols, rows):
        return (title, tuple(cols), [tuple(r) for r in rows])

    def timing_row(key, r):
        return (
            str(r[key]),
            f"{r['seconds']:.3f}",
            f"{r['paths']:.1f}",
            f"{r['diffraction_paths']:.1f}",
        )

    if part == "simulate":
        b = res["baseline"]
        head = table(
            f"simulate {res['scene']}: {b['mics']} mics, {b['events']} clicks, "
            f"{b['audio_seconds']:g} s at {b['sample_rate'] / 1000:g} kHz",
            ("reflection order", "seconds", "paths per mic and click", "of which BTM"),
            [timing_row("reflection_order", b)],
        )
        cols = ("seconds", "paths per mic and click", "of which BTM")
        return [
            head,
            table(
                "time vs reflection order (8 mics)",
                ("order", *cols),
                [timing_row("reflection_order", r) for r in res["by_order"]],
            ),
            table(
                "time vs microphones (the scene's order)",
                ("mics", *cols),
                [timing_row("mics", r) for r in res["by_mics"]],
            ),
        ]
    if part == "frontend":
        return [
            table(
                "front end on the chamber (first two arrivals)",
                (
                    "SNR",
                    "arrival",
                    "n",
                    "missed",
                    "az RMS (deg)",
                    "az max",
                    "CRB (deg)",
                    "onset RMS (smp)",
                    "onset max",
                    "NLOS test",
                    "ms/event",
                ),
                [
                    (
                        str(r["snr"]),
                        str(r["arrival"]),
                        str(r["n"]),
                        str(r["missing"]),
                        f"{r['azimuth_rms_deg']:.2f}",
                        f"{r['azimuth_max_deg']:.2f}",
                        f"{r['crb_deg']:.3f}",
                        f"{r['onset_rms_samples']:.2f}",
                        f"{r['onset_max_samples']:.2f}",
                        f"{100 * r['nlos_test_accuracy']:.0f} %",
                        f"{r['ms_per_event']:.0f}",
                    )
                    for r in res
                ],
            )
        ]
    return [
        table(
            "direction finders on the same arrival windows",
            ("method", "window (ms)", "SNR", "n", "RMS (deg)", "max (deg)", "ms per call"),
            [
                (
                    r["method"],
                    f"{r['window_ms']:.0f}",
                    str(r["snr"]),
                    str(r["n"]),
                    f"{r['rms_deg']:.2f}",
                    f"{r['max_deg']:.2f}",
                    f"{r['median_ms']:.2f}",
                )
                for r in sorted(res, key=lambda r: (str(r["snr"]), r["window_ms"], r["method"]))
            ],
        )
    ]


def rich_table(title: str, cols, rows):
    """A rich table of string cells."""
    from rich.table import Table

    t = Table(title=title)
    for c in cols:
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(*r)
    return t
