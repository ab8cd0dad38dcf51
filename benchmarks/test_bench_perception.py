"""Depth-perception speed (pytest-benchmark). Run: python -m pytest benchmarks --benchmark-enable.

Targets of issue 3: one ~200-beam scan into a 10 m x 10 m grid at 5 cm in a few
ms; the detectable mask of an 8 m x 8 m grid at 5 cm in a few ms.
"""

import math

import numpy as np
import pytest

from nlosloc.io import Scan
from nlosloc.perception import (
    OccupancyGrid,
    build_map,
    detectable_mask,
    extract_segments,
    interpolate_pose,
    scan_points,
)
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate


@pytest.fixture(scope="module")
def chamber():
    sim = simulate(load_scene("chamber:5"))
    return sim.session.scans[0], sim.session.poses[0, 1:]


@pytest.fixture(scope="module")
def corridor():
    return simulate(load_scene("corridor")).session


def _fast(benchmark, limit):
    if benchmark.stats is not None:
        assert benchmark.stats.stats.median < limit


def test_occupancy_update_200_beams(benchmark, chamber):
    scan, pose = chamber
    assert len(scan.ranges) == 201
    grid = OccupancyGrid(0.05)
    # size the grid to 10 m x 10 m (and more) first, so that the benchmark never grows it
    n = 720
    ring = Scan(0.0, -math.pi, 2 * math.pi / n, np.full(n, np.nan), None)
    grid.update(ring, [2.0, 0.0, 0.0], max_range=5.0)
    ny, nx = grid.shape
    assert ny * grid.resolution >= 10.0
    assert nx * grid.resolution >= 10.0
    benchmark(grid.update, scan, pose, 6.0)
    assert grid.shape == (ny, nx)
    _fast(benchmark, 5e-3)


def test_extract_segments_200_beams(benchmark, chamber):
    scan, pose = chamber
    pts = scan_points(scan, pose)
    segs = benchmark(extract_segments, pts.map, origin=pts.origin, range_noise=0.01)
    assert len(segs) == 2
    _fast(benchmark, 5e-3)


def test_detectable_mask_8m_at_5cm(benchmark, chamber):
    scan, pose = chamber
    xs = -2.0 + 0.05 * (np.arange(160) + 0.5)
    ys = -4.0 + 0.05 * (np.arange(160) + 0.5)
    m = benchmark(detectable_mask, scan, pose, 6.0, xs, ys)
    assert m.shape == (160, 160)
    _fast(benchmark, 5e-3)


def test_build_map_corridor_walk(benchmark, corridor):
    s = corridor
    pm = benchmark.pedantic(
        build_map,
        args=(s.scans, lambda t: interpolate_pose(s.poses, t), s.max_range),
        rounds=3,
        iterations=1,
    )
    assert len(pm.walls) == 3
