"""Built-in scenes simulated once per test run, handed out as deep copies.

Simulating a scene takes 0.1-0.4 s and a dozen test modules need the same few;
a test gets its own copy, so it may change it freely.
"""

import copy
import functools

from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate


@functools.cache
def _simulated(spec: str):
    return simulate(load_scene(spec))


def simulated_copy(spec: str):
    """A fresh copy of ``simulate(load_scene(spec))`` (simulated on the first call only)."""
    return copy.deepcopy(_simulated(spec))
