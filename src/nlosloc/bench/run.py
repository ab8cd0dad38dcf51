"""``nlosloc bench``: the suites, the speed of each stage, and the simulator against a peer.

* :func:`bench_suites` runs every case of the chosen suites (each simulated
  once, every method on the same session), in parallel with ``jobs`` or on a
  Dask cluster, and summarises them (:mod:`nlosloc.bench.report`);
* :func:`bench_speed` times every stage per sound event and per camera frame
  on one session, as the grid grows (8 to 24 m at 5 cm) and as the array
  grows (4 to 16 microphones), with the peak memory of each run;
* :func:`bench_crosscheck` compares our image sources with pyroomacoustics'
  (:mod:`nlosloc.bench.crosscheck`).

Run on one core (``taskset -c 0 nlosloc bench ...``) for the times that the
speed targets refer to.
"""

from __future__ import annotations

import dataclasses
import time
import tracemalloc
from typing import Any

import numpy as np

from nlosloc.bench.report import (
    ACCURACY_COLUMNS,
    ARRIVAL_COLUMNS,
    CONFIDENCE_COLUMNS,
    DOA_COLUMNS,
    TIMING_COLUMNS,
    accuracy_rows,
    arrival_rows,
    case_rows,
    confidence_rows,
    doa_rows,
    event_stages,
    split_stages,
    summarize,
    timing_rows,
    variation_arrival_rows,
    variation_rows,
)


def bench_suites(
    suites, quick: bool = False, jobs: int = 1, dask=None, progress=None, data=None
) -> dict:
    """Run the suites' cases and summarise them.

    Parameters
    ----------
    suites : sequence of str
        Suite names (:func:`nlosloc.bench.suites.suite_names`).
    quick : bool
        A small subset of each suite.
    jobs : int
        Cases run in parallel on this machine.
    dask : str or distributed.Client, optional
        Run the cases on this Dask cluster instead.
    progress : callable, optional
        ``progress(done, total)`` per case.
    data : Path, optional
        Folder of recorded sessions with truth for the ``fullwave`` suite; the
        suite is skipped (with a line in ``skipped``) when it is None or absent.

    Returns
    -------
    dict
        ``results`` (one per case, in order), ``summary`` and ``skipped``
        (one line per suite left out, and why).
    """
    from pathlib import Path

    from nlosloc.bench.parallel import run_map
    from nlosloc.bench.suites import run_case, suite_cases

    skipped = []
    if "fullwave" in suites and (data is None or not Path(data).exists()):
        why = "no --data folder given" if data is None else f"no such folder {data}"
        skipped.append(f"fullwave: skipped, {why} (the dev set is ../shared/fullwave)")
        data = None
    cases = [c for s in suites for c in suite_cases(s, quick, data=data)]
    results = run_map(run_case, cases, jobs=jobs, dask=dask, progress=progress)
    return {"results": results, "summary": summarize(results), "skipped": skipped}


def _session_stage_ms(session, cfg, repeat: int = 5) -> dict:
    """Per-event and per-frame milliseconds of each stage (best of ``repeat``), and peak MiB."""
    from nlosloc.localizer import localize
    from nlosloc.timing import StageTimer

    best = None
    for _ in range(repeat):
        timer = StageTimer()
        res = localize(session, cfg, timer=timer)
        total = sum(v for v in timer.seconds.values())
        if best is None or total < best[0]:
            best = (total, timer, res)
    if best is None:  # no run at all: nothing to measure
        raise ValueError(f"repeat: expected an integer >= 1, got {repeat!r}")
    _, timer, res = best
    frames = max(sum(s.detections is not None for s in session.scans), 1)
    events = max(len(res.events), 1)
    per_event, per_frame = split_stages(timer.seconds, events, frames)
    tracemalloc.start()
    localize(session, cfg)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    audio_s = session.audio.shape[0] / session.sample_rate
    return {
        "grid": list(res.grid.shape),
        "cells": int(np.prod(res.grid.shape)),
        "events": len(res.events),
        "frames": frames,
        "audio_s": float(audio_s),
        "per_event_ms": per_event,
        "per_event_total_ms": float(sum(per_event.values())),
        # the detector runs over the whole stream: its cost is per second of audio, and the
        # rest is the work each sound event adds
        "detector_ms_per_audio_s": float(
            1e3 * timer.seconds.get("event detection", 0.0) / max(audio_s, 1e-9)
        ),
        "per_event_after_detection_ms": float(
            sum(v for k, v in per_event.items() if k != "event detection")
        ),
        "per_frame_ms": per_frame,
        "per_frame_total_ms": float(sum(per_frame.values())),
        "peak_mib": float(peak),
    }


def bench_speed(
    spec: str = "chamber:4", extents=(8.0, 12.0, 16.0, 24.0), mics=(4, 8, 16), progress=None
) -> dict:
    """Time per stage as the grid and the array grow, with peak memory.

    The grid is ``extent`` m a side (5 cm cells) about the session's map; a
    first run fills the caches so that the times are those of a running
    localizer.
    """
    from nlosloc.bench.catalog import resolve_scene
    from nlosloc.bench.frontend import ring_array
    from nlosloc.localizer import LocalizeConfig, localize
    from nlosloc.sim.simulate import simulate

    scene = resolve_scene(spec)
    session = simulate(scene).session
    localize(session, LocalizeConfig(max_extent=extents[0]))  # warm the caches
    total = len(extents) + len(mics)
    out: dict[str, Any] = {"scene": spec, "by_grid": [], "by_mics": []}
    done = 0
    for ext in extents:
        # a margin as wide as the grid, so that the grid is the full ``ext`` a side
        row = _session_stage_ms(session, LocalizeConfig(max_extent=ext, margin=ext))
        out["by_grid"].append({"extent_m": ext, **row})
        done += 1
        if progress:
            progress(done, total)
    for m in mics:
        s = simulate(dataclasses.replace(scene, array=ring_array(m))).session
        row = _session_stage_ms(s, LocalizeConfig(max_extent=extents[0]))
        out["by_mics"].append({"mics": m, **row})
        done += 1
        if progress:
            progress(done, total)
    return out


def bench_crosscheck(orders=(2, 3, 4), progress=None) -> list[dict]:
    """Our image sources and renderer against pyroomacoustics' ISM (shoebox and polygon)."""
    from nlosloc.bench.crosscheck import crosscheck_ism

    jobs = [(room, k) for room in ("shoebox", "polygon") for k in orders]
    out = []
    for done, (room, k) in enumerate(jobs, start=1):
        t = time.perf_counter()
        r = crosscheck_ism(room, order=k, repeat=3)
        r["wall_s"] = time.perf_counter() - t
        out.append(r)
        if progress:
            progress(done, len(jobs))
    return out


def tables(part: str, res) -> list:
    """Tables (title, columns, rows) of a part: suites, speed or crosscheck."""
    if part == "suites":
        s = res["summary"]
        angle = []
        for name, v in s["suites"].items():
            for m, mv in v["methods"].items():
                bins = mv["by_nlos_angle"]
                if any(b["n"] for b in bins):
                    angle.append((name, m, *(_cell(b) for b in bins)))
        snr, moving, outside = [], [], []
        for name, v in s["suites"].items():
            for m, mv in v["methods"].items():
                mo = mv.get("mass_outside", {})
                if mo.get("n"):
                    outside.append(
                        (
                            name,
                            m,
                            str(mo["n"]),
                            f"{100 * mo['first_median']:.0f} ({100 * mo['first_mean']:.0f})",
                            f"{100 * mo['last_median']:.0f} ({100 * mo['last_mean']:.0f})",
                        )
                    )
                if any(b["n"] for b in mv["by_snr"]):
                    snr.append((name, m, *(_cell(b) for b in mv["by_snr"])))
                views = mv.get("by_viewpoints", [])
                if sum(b["n"] for b in views[1:]):  # (a suite heard from more than one place)
                    moving.append((name, m, *(_cell(b) for b in views)))
        heads, sheads, vheads = [], [], []
        for v in s["suites"].values():
            for mv in v["methods"].values():
                heads = [f"{b['lo']:.0f}..{b['hi']:.0f} deg" for b in mv["by_nlos_angle"]]
                sheads = [f"{b['lo']:.0f}..{b['hi']:.0f} dB" for b in mv["by_snr"]]
                vheads = [
                    f"{b['lo']}" if b["hi"] == b["lo"] + 1 else f"{b['lo']}+"
                    for b in mv.get("by_viewpoints", [])
                ]
                break
            break
        acc = accuracy_rows(s)
        per_suite = [
            (f"localization error per sound event: {name}", ACCURACY_COLUMNS[1:], rows)
            for name in s["suites"]
            if (rows := [r[1:] for r in acc if r[0] == name])
        ]
        return [
            *per_suite,
            (
                "confidence (physics): credible-region coverage, verdicts, ok beyond 3 sigma",
                CONFIDENCE_COLUMNS,
                confidence_rows(s),
            ),
            ("median error (m, n) against the NLOS angle", ("suite", "method", *heads), angle),
            (
                "median error (m, n) against the first arrival's SNR",
                ("suite", "method", *sheads),
                snr,
            ),
            (
                "median error (m, n) against the viewpoints heard from so far",
                ("suite", "method", *vheads),
                moving,
            ),
            (
                "the belief outside the room, median (mean) over the cases, %",
                ("suite", "method", "cases", "after the first event", "after the last"),
                outside,
            ),
            ("direction of arrival beside the Cramér–Rao bound", DOA_COLUMNS, doa_rows(s)),
            ("first arrivals against the true paths", ARRIVAL_COLUMNS, arrival_rows(s)),
            ("per recorded or peer-rendered session", *case_rows(res["results"])),
            ("per source and array", *variation_rows(res["results"])),
            (
                "arrivals per source and array",
                ("suite / variation", *ARRIVAL_COLUMNS[1:]),
                variation_arrival_rows(res["results"]),
            ),
            ("time per stage over the suites", TIMING_COLUMNS, timing_rows(s)),
        ]
    if part == "speed":
        cols = (
            "grid / mics",
            "cells",
            *event_stages(),
            "all (ms/event)",
            "all but detection (ms/event)",
            "detector (ms per s of audio)",
            "camera + map (ms/frame)",
            "peak (MiB)",
        )

        def row(label, r):
            pe = r["per_event_ms"]
            return (
                label,
                str(r["cells"]),
                *(f"{pe.get(k, 0.0):.1f}" for k in event_stages()),
                f"{r['per_event_total_ms']:.1f}",
                f"{r['per_event_after_detection_ms']:.1f}",
                f"{r['detector_ms_per_audio_s']:.1f}",
                f"{r['per_frame_total_ms']:.2f}",
                f"{r['peak_mib']:.0f}",
            )

        return [
            (
                f"time per stage on {res['scene']} (physics), as the grid grows (5 cm cells)",
                cols,
                [row(f"{r['extent_m']:g} m", r) for r in res["by_grid"]],
            ),
            (
                "... and as the array grows (8 m grid)",
                cols,
                [row(f"{r['mics']} mics", r) for r in res["by_mics"]],
            ),
        ]
    if part == "crosscheck":
        cols = (
            "room",
            "order",
            "paths ours / pra",
            "unmatched",
            "path dt max (smp)",
            "path dB max",
            "RIR dt max (smp)",
            "RIR dB max",
            "ours (ms)",
            "pra (ms)",
        )
        rows = [
            (
                r["room"],
                str(r["order"]),
                f"{r['n_ours']} / {r['n_pra']}",
                str(r["n_unmatched_ours"] + r["n_unmatched_pra"]),
                f"{r['paths_max_dt_samples']:.4f}",
                f"{r['paths_max_dlevel_db']:.5f}",
                f"{r['rir_max_dt_samples']:.4f}",
                f"{r['rir_max_dlevel_db']:.3f}",
                f"{1e3 * (r['time_ours_paths_s'] + r['time_ours_render_s']):.1f}",
                f"{1e3 * (r['time_pra_ism_s'] + r['time_pra_rir_s']):.1f}",
            )
            for r in res
        ]
        return [("simulator against pyroomacoustics' image-source model", cols, rows)]
    raise ValueError(f"part: expected suites, speed or crosscheck, got {part!r}")


def _cell(b: dict) -> str:
    return "–" if not b["n"] else f"{b['median_m']:.2f} ({b['n']})"
