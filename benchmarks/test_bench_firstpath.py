"""The first-path likelihood's cost per sound event (pytest-benchmark).

Run: python -m pytest benchmarks --benchmark-enable.

Issue 13 keeps the auditory likelihood and filter within 30 ms per event on one core.
The case: the first arrival no edge explains, in an L-shaped room of which the camera saw
six walls, four arrivals (so every anchor and every second-order pair is tried), on a
10 m x 10 m grid of 0.05 m cells (40,000 cells), as the pra-reverb sessions have it.
The bound is what it costs today, some three times the target (BENCHMARKS.md, issue 13).
"""

import numpy as np

from nlosloc.likelihood.firstpath import log_first_path
from nlosloc.likelihood.physics import PhysicsConfig
from nlosloc.perception.segments import Segment

C = 343.0


def seg(a, b):
    """A perceived wall from ``a`` to ``b``, seen from its right (its normal points there)."""
    p0, p1 = np.array(a, float), np.array(b, float)
    d = (p1 - p0) / np.hypot(*(p1 - p0))
    return Segment(p0, p1, np.array([d[1], -d[0]]), 2, 0.0)


# an L-shaped room's outline, counter-clockwise seen from inside (normals inward)
WALLS = [
    seg([0.0, 0.0], [0.0, 8.0]),
    seg([8.0, 3.0], [8.0, 0.0]),
    seg([8.0, 0.0], [0.0, 0.0]),
    seg([3.0, 8.0], [3.0, 3.0]),
    seg([3.0, 3.0], [8.0, 3.0]),
    seg([0.0, 8.0], [3.0, 8.0]),
]


def test_first_path_likelihood_of_one_event(benchmark):
    xs = np.arange(-1.0, 9.0, 0.05)
    ys = np.arange(-1.0, 9.0, 0.05)
    A = np.array([1.5, 6.0])
    first = np.deg2rad(-60.0)
    later = [(0.0021, np.deg2rad(-120.0)), (0.0043, np.deg2rad(-20.0)), (0.0065, 2.5)]
    ll = benchmark(log_first_path, xs, ys, A, first, WALLS, 0.0, later, C, PhysicsConfig())
    assert ll.shape == (len(ys), len(xs))
    assert np.isfinite(ll).all()
    if benchmark.stats is not None:
        assert benchmark.stats.stats.median < 0.2


def test_first_path_likelihood_with_walls_beyond_the_view(benchmark):
    """The same event with every wall continued 3 m past either end (12 continuations, as
    :func:`~nlosloc.perception.unseen.wall_extensions` gives where the camera saw little):
    the direct path and the legs of walls not seen are tested against them too."""
    xs = np.arange(-1.0, 9.0, 0.05)
    ys = np.arange(-1.0, 9.0, 0.05)
    A = np.array([1.5, 6.0])
    first = np.deg2rad(-60.0)
    later = [(0.0021, np.deg2rad(-120.0)), (0.0043, np.deg2rad(-20.0)), (0.0065, 2.5)]
    ext = [
        Segment(end, end + 3.0 * u, w.normal, 0, float("nan"))
        for w in WALLS
        for end, u in ((w.p1, w.direction), (w.p0, -w.direction))
    ]
    ll = benchmark(log_first_path, xs, ys, A, first, WALLS, 0.0, later, C, PhysicsConfig(), ext)
    assert ll.shape == (len(ys), len(xs))
    assert np.isfinite(ll).all()
    if benchmark.stats is not None:
        assert benchmark.stats.stats.median < 0.25
