"""Speed benchmarks (``nlosloc bench``).

For now: the simulator, on the built-in ``chamber`` session, and how its time
grows with the reflection order and the number of microphones. Times are the
best of ``repeat`` runs of the whole :func:`nlosloc.simulate.simulate` call
(path finding, BTM, rendering, convolution, noise, scans), on one core.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from nlosloc.scene import Scene, load_scene
from nlosloc.simulate import simulate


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
        "diffraction_paths": float(np.mean([sum(p.wedge is not None for p in ps) for ps in per])),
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
    scene = load_scene(scene_spec)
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
    out = {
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
