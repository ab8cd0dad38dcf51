"""Second-order (edge-pair) diffraction rendering speed (pytest-benchmark).

Run: python -m pytest benchmarks --benchmark-enable.

The pair paths of one microphone of the built-in chamber (one ``render_paths`` call: 16
edge-pair paths, several of them along a wall's end face) with the rules sized for the
fine grid, evaluated together as render.py does and one at a time, and with the
full-accuracy rules of btm2_bin_integrals (the cost before the fast rules: ~10 ms a
path). Budget: well under 1 ms a path batched, so the chamber session stays under 1 s.
"""

import pytest

from nlosloc.sim.propagation.btm2 import btm2_fine_response, btm2_fine_responses
from nlosloc.sim.propagation.paths import find_paths
from nlosloc.sim.scene import load_scene, mic_positions


@pytest.fixture(scope="module")
def pairs():
    """The edge pairs, speed of sound, fine step, duration and emission time of one call."""
    scene = load_scene("chamber")
    ev = scene.events[0]
    mic = mic_positions(scene.array, scene.trajectory.pose(ev.t)[0])[0]
    paths = find_paths(scene.world(), ev.position, mic, scene.paths)
    geoms = [p.pair for p in paths if p.pair is not None]
    assert geoms
    step = 1.0 / (scene.render.oversample * scene.sample_rate)
    return geoms, scene.speed_of_sound, step, scene.render.diffraction_duration, ev.t


def _per_path(benchmark, n, limit):
    if benchmark.stats is not None:
        assert benchmark.stats.stats.median / n < limit


def test_pair_paths_of_one_microphone_batched(benchmark, pairs):
    geoms, c, step, dur, t = pairs
    benchmark(btm2_fine_responses, geoms, c, step, dur, [t] * len(geoms))
    _per_path(benchmark, len(geoms), 1.5e-3)


def test_pair_path_alone(benchmark, pairs):
    geoms, c, step, dur, t = pairs
    benchmark(btm2_fine_responses, geoms[:1], c, step, dur, [t])
    _per_path(benchmark, 1, 4e-3)


def test_pair_path_full_accuracy(benchmark, pairs):
    geoms, c, step, dur, t = pairs
    benchmark.pedantic(btm2_fine_response, args=(geoms[0], c, step, dur, t, False), rounds=5)
