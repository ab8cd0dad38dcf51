"""Grid RBE speed (pytest-benchmark). Run: python -m pytest benchmarks --benchmark-enable.

Issue 4's budget: per sound event, front end + likelihoods + update on an 8 m x 8 m
grid at 5 cm within 30 ms; per camera frame within 5 ms. The filter's share,
predict + update, should sit well under 5 ms at 8 m x 8 m (160 x 160 cells);
16 m x 16 m (320 x 320) shows how it scales with the number of cells.
"""

import numpy as np
import pytest

from nlosloc.filter import FreeSpace, Grid, GridFilter, modes, predict, update, update_log

SIZES = {"8m": 160, "16m": 320}  # cells per side at 5 cm


def _fast(benchmark, limit):
    if benchmark.stats is not None:
        assert benchmark.stats.stats.median < limit


def _room(n: int):
    """A grid with walls: an outer wall, an L-shaped corner and a corridor wall."""
    g = Grid((0.025, 0.025), (n, n), 0.05)
    free = np.ones(g.shape, bool)
    free[[0, -1], :] = free[:, [0, -1]] = False
    free[n // 2, : 2 * n // 3] = False
    free[n // 2 : 5 * n // 6, 2 * n // 3] = False
    free[n // 5, n // 4 : n - 1] = False
    return g, free


def _likelihood(g: Grid, rng) -> np.ndarray:
    """A ray-like likelihood (narrow in angle, wide in range) times a broad one."""
    c = g.centres()
    d = c - np.array([2.0, 2.0])
    ang = np.arctan2(d[..., 1], d[..., 0])
    lik = np.exp(-0.5 * ((ang - 0.7) / 0.05) ** 2) + 1e-3
    return lik * (1.0 + 0.1 * rng.random(g.shape))


@pytest.fixture(params=list(SIZES), scope="module")
def room(request):
    g, free = _room(SIZES[request.param])
    rng = np.random.default_rng(1)
    return request.param, g, free, FreeSpace(free), _likelihood(g, rng)


def _belief(g, space, lik):
    b = predict(np.ones(g.shape), g, 1.0, 0.1, space)
    return update(b, lik)[0]


def test_predict_update_per_event(benchmark, room):
    """A sound event 1 s after the last: sigma = 0.5 m / s * 1 s = 10 cells."""
    name, g, free, space, lik = room
    b0 = _belief(g, space, lik)

    def step():
        b = predict(b0, g, 1.0, 0.5, space)
        return update(b, lik)

    post, rep = benchmark(step)
    assert not rep.downweighted
    _fast(benchmark, {"8m": 5e-3, "16m": 25e-3}[name])


def test_predict_update_per_camera_frame(benchmark, room):
    """A camera frame 1/30 s after the last (sigma under a cell) with a log-likelihood."""
    name, g, free, space, lik = room
    b0 = _belief(g, space, lik)
    loglik = np.log(lik)

    def step():
        b = predict(b0, g, 1 / 30, 0.5, space)
        return update_log(b, loglik)

    benchmark(step)
    _fast(benchmark, {"8m": 3e-3, "16m": 15e-3}[name])


def test_predict_with_a_new_mask(benchmark, room):
    """The map changed: the free-space passes are rebuilt from the bool mask."""
    name, g, free, space, lik = room
    b0 = _belief(g, space, lik)
    benchmark(predict, b0, g, 1.0, 0.5, free)
    _fast(benchmark, {"8m": 8e-3, "16m": 40e-3}[name])


def test_update_only(benchmark, room):
    name, g, free, space, lik = room
    b0 = _belief(g, space, lik)
    benchmark(update, b0, lik)
    _fast(benchmark, {"8m": 1e-3, "16m": 5e-3}[name])


def test_modes(benchmark, room):
    name, g, free, space, lik = room
    b0 = _belief(g, space, lik)
    benchmark(modes, b0, g)
    _fast(benchmark, {"8m": 10e-3, "16m": 50e-3}[name])


def test_gridfilter_step(benchmark, room):
    """The wrapper's step (predict + update + history entropy), as the orchestrator calls it."""
    name, g, free, space, lik = room
    f = GridFilter(g, speed=0.5, free=free, t0=0.0)

    def step():
        f.predict(f.t + 1.0)
        return f.update(lik)

    benchmark(step)
    _fast(benchmark, {"8m": 6e-3, "16m": 30e-3}[name])
