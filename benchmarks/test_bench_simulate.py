"""Simulator speed (pytest-benchmark). Run: python -m pytest benchmarks --benchmark-enable.

The target of issue 2: the built-in chamber session (8 microphones, 3 clicks, 2 s at
48 kHz) in under 1 s on one core.
"""

import dataclasses

import numpy as np
import pytest

from nlosloc.bench.frontend import ring_array
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate


@pytest.fixture(scope="module")
def chamber():
    return load_scene("chamber")


def test_simulate_chamber(benchmark, chamber):
    benchmark.pedantic(simulate, args=(chamber,), rounds=5, iterations=1, warmup_rounds=1)
    if benchmark.stats is not None:
        assert benchmark.stats.stats.min < 1.0


@pytest.mark.parametrize("order", [0, 1, 2, 3])
def test_simulate_chamber_by_reflection_order(benchmark, chamber, order):
    scene = dataclasses.replace(
        chamber, paths=dataclasses.replace(chamber.paths, reflection_order=order)
    )
    benchmark.pedantic(simulate, args=(scene,), rounds=3, iterations=1)


@pytest.mark.parametrize("mics", [4, 8, 16, 32])
def test_simulate_chamber_by_microphones(benchmark, chamber, mics):
    scene = dataclasses.replace(chamber, array=ring_array(mics))
    benchmark.pedantic(simulate, args=(scene,), rounds=3, iterations=1)


def test_simulate_corridor(benchmark):
    scene = load_scene("corridor")
    sim = benchmark.pedantic(simulate, args=(scene,), rounds=2, iterations=1)
    assert sim.session.audio.shape == (int(np.ceil(scene.duration * scene.sample_rate)), 8)
