"""Grid RBE: the grid, prediction (eq. 1), correction (eq. 2), estimates and the wrapper.

Invariants over random likelihood sequences (hypothesis): the belief is never
NaN, never negative and sums to 1, and an observation that would annihilate it
is reported and down-weighted. Analytic cases: a uniform prior times a Gaussian
likelihood is that Gaussian; two Gaussian likelihoods multiply to the product
Gaussian; a delta predicts to the documented sigma; walls stop the mass.
Oracles: the free-space pass against a naive loop; the wrapper against the pure
functions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from nlosloc.filter import (
    BeliefError,
    FilterConfig,
    FilterError,
    FreeSpace,
    Grid,
    GridError,
    GridFilter,
    LikelihoodError,
    box_cascade,
    entropy,
    extended_box,
    map_estimate,
    mean_cov,
    modes,
    motion_sigma,
    normalize,
    predict,
    regrid,
    resample_nearest,
    uniform,
    update,
    update_log,
)
from nlosloc.filter.rbe import _RunPass

# --------------------------------------------------------------------------- helpers


@pytest.fixture
def rng():
    return np.random.default_rng(20240504)


def gaussian(grid: Grid, mean, cov) -> np.ndarray:
    """Unnormalised Gaussian density at the cell centres."""
    d = grid.centres() - np.asarray(mean, dtype=float)
    icov = np.linalg.inv(np.asarray(cov, dtype=float))
    return np.exp(-0.5 * np.einsum("...i,ij,...j->...", d, icov, d))


def delta(grid: Grid, point) -> np.ndarray:
    b = np.zeros(grid.shape)
    b[grid.index_of(point)] = 1.0
    return b


def assert_valid(b, shape=None):
    assert np.all(np.isfinite(b))
    assert b.min() >= 0.0
    assert abs(b.sum() - 1.0) < 1e-9
    if shape is not None:
        assert b.shape == shape


def naive_pass(b, free, axis, r, alpha):
    """The free-space pass by its definition, a loop over sources."""
    B, F = (b, free) if axis == 1 else (b.T, free.T)
    out = np.zeros_like(B)
    n = B.shape[1]
    for row in range(B.shape[0]):
        for x in range(n):
            if not F[row, x]:
                continue
            lo, hi = x, x
            while lo > 0 and F[row, lo - 1]:
                lo -= 1
            while hi < n - 1 and F[row, hi + 1]:
                hi += 1
            ks = [(y, 1.0 if abs(y - x) <= r else alpha) for y in range(lo, hi + 1)]
            ks = [(y, w) for y, w in ks if abs(y - x) <= r + 1]
            z = sum(w for _, w in ks)
            for y, w in ks:
                out[row, y] += B[row, x] * w / z
    return out if axis == 1 else out.T


G8 = Grid((0.025, 0.025), (160, 160), 0.05)  # 8 m x 8 m at 5 cm


# --------------------------------------------------------------------------- grid


def test_grid_coordinates():
    g = Grid((1.0, -2.0), (3, 4), 0.5)
    np.testing.assert_allclose(g.xs, [1.0, 1.5, 2.0, 2.5])
    np.testing.assert_allclose(g.ys, [-2.0, -1.5, -1.0])
    c = g.centres()
    assert c.shape == (3, 4, 2)
    np.testing.assert_allclose(c[2, 1], [1.5, -1.0])
    assert g.extent == (0.75, 2.75, -2.25, -0.75)
    assert g.corner == (0.75, -2.25)
    assert (g.ny, g.nx, g.size, g.cell_area) == (3, 4, 12, 0.25)


def test_grid_index_of_and_contains():
    g = Grid((1.0, -2.0), (3, 4), 0.5)
    iy, ix = g.index_of(g.centres())
    np.testing.assert_array_equal(iy, np.repeat(np.arange(3)[:, None], 4, axis=1))
    np.testing.assert_array_equal(ix, np.repeat(np.arange(4)[None, :], 3, axis=0))
    # half-open cells: the lower edge belongs to the cell, the upper to the next
    assert g.index_of([0.75, -2.25]) == (0, 0)
    assert g.index_of([1.25, -2.25]) == (0, 1)
    np.testing.assert_array_equal(
        g.contains([[0.75, -2.25], [2.75, -1.0], [2.7499, -0.7501], [0.0, 0.0]]),
        [True, False, True, False],
    )
    with pytest.raises(GridError, match="inside the grid"):
        g.index_of([[1.0, -2.0], [10.0, 0.0]])
    assert g.index_of([10.0, 10.0], clip=True) == (2, 3)
    with pytest.raises(GridError, match=r"\(\.\.\., 2\)"):
        g.index_of([1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"origin": (0.0, np.nan), "shape": (2, 2)}, "origin"),
        ({"origin": (0.0, 0.0), "shape": (0, 2)}, "shape"),
        ({"origin": (0.0, 0.0), "shape": (2,)}, "shape"),
        ({"origin": (0.0, 0.0), "shape": (2, 2), "resolution": 0.0}, "resolution"),
        ({"origin": (0.0, 0.0), "shape": (2, 2), "resolution": "a"}, "resolution"),
        ({"origin": (0.0, 0.0), "shape": (10, 10), "max_cells": 50}, "max_cells"),
    ],
)
def test_grid_validation(kwargs, match):
    with pytest.raises(GridError, match=match):
        Grid(**kwargs)


def test_grid_covering_points_and_bounds():
    pts = np.array([[0.12, -0.31], [2.49, 1.0]])
    g = Grid.covering(pts, 0.05, margin=0.5)
    x0, x1, y0, y1 = g.extent
    assert x0 <= 0.12 - 0.5
    assert x1 >= 2.49 + 0.5
    assert y0 <= -0.81
    assert y1 >= 1.5
    assert x1 - x0 < 2.37 + 1.0 + 2 * 0.05 + 1e-9
    # edges on the lattice anchor + k res
    for e in g.extent:
        assert abs(e / 0.05 - round(e / 0.05)) < 1e-9
    assert g.contains(pts).all()
    assert Grid.covering((0.12, 2.49, -0.31, 1.0), 0.05, margin=0.5) == g
    a = Grid.covering(pts, 0.05, margin=0.0, anchor=(0.01, 0.02))
    assert abs((a.corner[0] - 0.01) / 0.05 - round((a.corner[0] - 0.01) / 0.05)) < 1e-9
    with pytest.raises(GridError, match="bounds"):
        Grid.covering((1.0, 0.0, 0.0, 1.0))
    with pytest.raises(GridError, match="at least one point"):
        Grid.covering(np.zeros((0, 2)))


def test_grid_from_corner_matches_occupancy_convention():
    g = Grid.from_corner((-1.0, 2.0), (4, 5), 0.1)
    assert g.corner == pytest.approx((-1.0, 2.0))
    np.testing.assert_allclose(g.xs, -1.0 + 0.1 * (np.arange(5) + 0.5))


def test_grid_grown_to_keeps_the_lattice():
    g = Grid.covering((0.0, 2.0, 0.0, 1.0), 0.05, margin=0.2)
    h = g.grown_to([[3.0, -1.0]], margin=0.5)
    assert h.contains([[3.0, -1.0], [3.45, -1.45]]).all()
    assert h.extent[0] <= g.extent[0] + 1e-12
    assert h.extent[1] >= g.extent[1] - 1e-12
    off = (np.asarray(g.origin) - np.asarray(h.origin)) / 0.05
    np.testing.assert_allclose(off, np.round(off), atol=1e-9)
    assert g.grown_to([[1.0, 0.5]], margin=0.1) is g


def test_regrid_conserves_mass_and_places_it(rng):
    old = Grid.covering((0.0, 2.0, 0.0, 1.0), 0.05, margin=0.0)
    b = rng.random(old.shape) ** 4
    b /= b.sum()
    new = old.grown_to((-1.0, 3.0, -0.5, 2.0), margin=0.0)
    eps = 1e-6
    out = regrid(b, old, new, eps=eps)
    assert_valid(out, new.shape)
    # the old cells, found by their centres, keep their mass (up to the floor)
    iy, ix = new.index_of(old.centres())
    n_new = new.size - old.size
    floor = (eps / new.size) / (1 + eps * n_new / new.size)
    np.testing.assert_allclose(out[iy, ix], b / (1 + eps * n_new / new.size), rtol=1e-9)
    outside = np.ones(new.shape, bool)
    outside[iy, ix] = False
    np.testing.assert_allclose(out[outside], floor, rtol=1e-9)


def test_regrid_to_another_resolution_and_shrinking():
    old = Grid((0.025, 0.025), (4, 6), 0.05)
    b = np.arange(24, dtype=float).reshape(4, 6)
    coarse = Grid((0.05, 0.05), (2, 3), 0.1)  # each coarse cell = 2 x 2 old cells
    out = regrid(b, old, coarse, eps=0.0)
    expect = b.reshape(2, 2, 3, 2).sum(axis=(1, 3))
    np.testing.assert_allclose(out, expect / expect.sum(), rtol=1e-12)
    # a grid over the left half only: the right half's mass is dropped
    half = Grid((0.025, 0.025), (4, 3), 0.05)
    out = regrid(b, old, half, eps=0.0)
    np.testing.assert_allclose(out, b[:, :3] / b[:, :3].sum(), rtol=1e-12)
    far = Grid((10.0, 10.0), (2, 2), 0.05)
    with pytest.raises(GridError, match="overlapping"):
        regrid(b, old, far, eps=0.0)
    np.testing.assert_allclose(regrid(b, old, far, eps=1e-6), 0.25)


def test_resample_nearest():
    occ = Grid.from_corner((0.0, 0.0), (2, 2), 0.1)
    mask = np.array([[True, False], [False, True]])
    fine = Grid.from_corner((0.0, 0.0), (4, 5), 0.05)
    out = resample_nearest(mask, occ, fine, fill=False)
    expect = np.kron(mask, np.ones((2, 2), bool))
    np.testing.assert_array_equal(out[:, :4], expect)
    assert not out[:, 4].any()  # off the occupancy grid
    with pytest.raises(GridError, match="field"):
        resample_nearest(mask[:1], occ, fine)


# --------------------------------------------------------------------------- normalise


def test_normalize_and_uniform():
    b = normalize(np.full((3, 4), 1e308))
    np.testing.assert_allclose(b, 1 / 12)
    assert normalize([[0.0, 2.0], [2.0, 0.0]])[0, 1] == 0.5
    free = np.array([[True, False], [True, True]])
    np.testing.assert_allclose(uniform(Grid((0, 0), (2, 2)), free), free / 3)
    np.testing.assert_allclose(uniform(Grid((0, 0), (2, 2))), 0.25)


@pytest.mark.parametrize(
    ("belief", "match"),
    [
        ([1.0, 2.0], "2-D"),
        ([[1.0, np.nan]], "finite"),
        ([[1.0, -1e-3]], ">= 0"),
        ([[0.0, 0.0]], "all zeros"),
    ],
)
def test_normalize_rejects(belief, match):
    with pytest.raises(BeliefError, match=match):
        normalize(belief)


# --------------------------------------------------------------------------- prediction


def test_motion_sigma_is_taylor_diffusion():
    # sigma^2 = v^2 tau dt
    assert motion_sigma(2.0, 0.5, 0.25) == pytest.approx(0.5 * math.sqrt(0.5))
    assert motion_sigma(0.0, 1.0) == 0.0
    with pytest.raises(FilterError, match="dt"):
        motion_sigma(-1.0, 1.0)


@pytest.mark.parametrize("variance", [0.01, 0.2, 0.5, 0.9, 1.0, 2.3, 7.0, 33.3, 400.0])
def test_box_cascade_has_the_variance(variance):
    total = 0.0
    for r, alpha in box_cascade(variance):
        assert 0.0 <= alpha <= 1.0
        k = np.r_[alpha, np.ones(2 * r + 1), alpha]
        k /= k.sum()
        j = np.arange(-r - 1, r + 2)
        total += k @ j**2
    assert total == pytest.approx(variance, rel=1e-12)
    r, alpha = extended_box(variance)
    assert r * (r + 1) / 3 <= variance < (r + 1) * (r + 2) / 3


@pytest.mark.parametrize("sigma_cells", [0.3, 0.8, 1.0, 2.5, 6.0, 12.0])
def test_predict_spreads_a_delta_to_the_documented_sigma(sigma_cells):
    g = Grid((0.0, 0.0), (201, 201), 0.05)
    centre = (5.0, 5.0)
    speed, dt, tau = 0.4, 0.7, 1.3
    dt = (sigma_cells * g.resolution / speed) ** 2 / tau  # sigma = speed sqrt(tau dt)
    out = predict(delta(g, centre), g, dt, speed, time_scale=tau, eps=0.0)
    assert_valid(out)
    mean, cov = mean_cov(out, g)
    sigma = motion_sigma(dt, speed, tau)
    np.testing.assert_allclose(mean, centre, atol=1e-12)
    np.testing.assert_allclose(cov, sigma**2 * np.eye(2), rtol=1e-9, atol=1e-15)
    if sigma_cells >= 1.0:
        # the shape: within 7 % of the Gaussian's peak (a three-box cascade)
        ref = gaussian(g, centre, sigma**2 * np.eye(2))
        ref /= ref.sum()
        assert np.abs(out.sum(0) - ref.sum(0)).max() < 0.07 * ref.sum(0).max()


def test_predict_composes_in_time():
    # variance linear in dt: two half steps are one step (eq. 1 is a semigroup)
    g = Grid((0.0, 0.0), (121, 121), 0.05)
    b0 = delta(g, (3.0, 3.0))
    one = predict(b0, g, 2.0, 0.1, eps=0.0)
    two = predict(predict(b0, g, 1.0, 0.1, eps=0.0), g, 1.0, 0.1, eps=0.0)
    np.testing.assert_allclose(mean_cov(one, g)[1], mean_cov(two, g)[1], rtol=1e-9, atol=1e-15)
    # the shapes: three boxes against six, both near the Gaussian
    np.testing.assert_allclose(one, two, atol=0.1 * one.max())


def test_predict_conserves_mass_and_keeps_the_floor(rng):
    free = rng.random(G8.shape) > 0.1
    b = rng.random(G8.shape) * free
    eps = 1e-6
    out = predict(b, G8, 0.8, 0.3, free, eps=eps)
    assert_valid(out)
    assert np.all(out[~free] == 0)
    assert out[free].min() >= eps / free.sum() * (1 - 1e-12)
    # dt = 0, eps = 0: the identity (normalised)
    np.testing.assert_allclose(predict(b, G8, 0.0, 0.3, free, eps=0.0), b / b.sum(), rtol=1e-12)


def test_predict_removes_mass_on_occupied_cells():
    g = Grid((0.0, 0.0), (20, 20), 0.05)
    free = np.ones(g.shape, bool)
    free[5:8, 5:8] = False
    b = np.ones(g.shape)
    b[6, 6] = 1e6  # a prior that did not know of the wall
    out = predict(b, g, 1.0, 0.05, free, eps=0.0)
    assert out[~free].max() == 0
    np.testing.assert_allclose(out[free].sum(), 1.0)
    # nothing left on free cells: the uniform belief over them
    only_wall = np.where(free, 0.0, 1.0)
    np.testing.assert_allclose(predict(only_wall, g, 0.0, 0.0, free, eps=0.0), free / free.sum())


def test_closed_wall_blocks_diffusion():
    g = Grid((0.0, 0.0), (60, 60), 0.05)
    free = np.ones(g.shape, bool)
    # a one-cell-thick closed box around rows/cols 20..39, and a diagonal (8-connected) one
    free[19, 19:41] = free[40, 19:41] = free[19:41, 19] = free[19:41, 40] = False
    inside = np.zeros(g.shape, bool)
    inside[20:40, 20:40] = True
    iy, ix = np.indices(g.shape)
    free[iy + ix == 15] = False  # a diagonal (8-connected) wall cutting off a corner
    corner = iy + ix < 15
    b = delta(g, (2.5, 0.6))  # outside both
    space = FreeSpace(free)
    for eps, n in ((0.0, 40), (1e-6, 40)):
        out = b
        for _ in range(n):  # sigma = 5 cells per step, far wider than the walls
            out = predict(out, g, 1.0, 0.25, space, eps=eps)
        assert_valid(out)
        assert out[inside].sum() <= n * eps * inside.sum() / free.sum() + 1e-300
        assert out[corner].sum() <= n * eps * corner.sum() / free.sum() + 1e-300
        assert out[~free].max() == 0
    # with a one-cell door in the box, mass gets in
    free[25, 40] = True
    out = b
    for _ in range(10):
        out = predict(out, g, 1.0, 0.25, free, eps=0.0)
    assert out[inside].sum() > 1e-4


@pytest.mark.parametrize(("r", "alpha"), [(0, 0.3), (2, 0.0), (3, 0.7), (40, 0.5)])
@pytest.mark.parametrize("axis", [0, 1])
def test_free_space_pass_matches_naive_loop(rng, r, alpha, axis):
    free = rng.random((17, 23)) > 0.2
    b = rng.random(free.shape) * free
    got = _RunPass(FreeSpace(free), axis, r, alpha)(b)
    np.testing.assert_allclose(got, naive_pass(b, free, axis, r, alpha), atol=1e-14)


def test_predict_with_freespace_equals_mask(rng):
    free = rng.random(G8.shape) > 0.05
    b = rng.random(G8.shape)
    a = predict(b, G8, 0.5, 0.2, free)
    s = predict(b, G8, 0.5, 0.2, FreeSpace(free))
    np.testing.assert_array_equal(a, s)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"dt": -1.0}, FilterError, "dt"),
        ({"speed": -0.1}, FilterError, "speed"),
        ({"eps": 1.0}, FilterError, "eps"),
        ({"passes": 0}, FilterError, "passes"),
        ({"free": np.ones((3, 3), bool)}, GridError, "mask"),
        ({"free": np.ones((4, 5), int)}, GridError, "bool"),
        ({"free": np.zeros((4, 5), bool)}, GridError, "free cell"),
        ({"free": FreeSpace(None, (5, 4))}, GridError, "FreeSpace"),
        ({"belief": np.ones((5, 4))}, BeliefError, "shape"),
    ],
)
def test_predict_rejects(kwargs, error, match):
    g = Grid((0.0, 0.0), (4, 5))
    args = {"belief": np.ones(g.shape), "grid": g, "dt": 1.0, "speed": 0.1, **kwargs}
    with pytest.raises(error, match=match):
        predict(**args)


# --------------------------------------------------------------------------- correction


def test_uniform_prior_times_gaussian_is_the_gaussian():
    mu, cov = np.array([3.1, 4.7]), np.array([[0.09, 0.03], [0.03, 0.04]])
    post, rep = update(uniform(G8), gaussian(G8, mu, cov))
    assert not rep.downweighted
    m, c = mean_cov(post, G8)
    np.testing.assert_allclose(m, mu, atol=1e-9)
    np.testing.assert_allclose(c, cov, rtol=1e-6, atol=1e-12)
    # evidence = sum p l = (2 pi sqrt|S|) / (N cell area)
    expect = 2 * np.pi * np.sqrt(np.linalg.det(cov)) / (G8.size * G8.cell_area)
    assert rep.evidence == pytest.approx(expect, rel=1e-6)
    assert rep.log_evidence == pytest.approx(math.log(expect), rel=1e-6)


def test_two_gaussian_likelihoods_multiply_to_the_product_gaussian():
    m1, s1 = np.array([3.0, 4.0]), np.array([[0.2, 0.05], [0.05, 0.1]])
    m2, s2 = np.array([3.6, 3.8]), np.array([[0.05, -0.02], [-0.02, 0.3]])
    b, _ = update(uniform(G8), gaussian(G8, m1, s1))
    b, _ = update_log(b, np.log(gaussian(G8, m2, s2)))
    # S = (S1^-1 + S2^-1)^-1, m = S (S1^-1 m1 + S2^-1 m2)
    i1, i2 = np.linalg.inv(s1), np.linalg.inv(s2)
    s = np.linalg.inv(i1 + i2)
    m = s @ (i1 @ m1 + i2 @ m2)
    got_m, got_s = mean_cov(b, G8)
    np.testing.assert_allclose(got_m, m, atol=1e-8)
    np.testing.assert_allclose(got_s, s, rtol=1e-6)


@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1.0, 1e200, 1e300])
def test_update_ignores_the_likelihood_scale(rng, scale):
    prior = normalize(rng.random((12, 9)))
    lik = rng.random((12, 9)) + 0.1
    ref, _ = update(prior, lik)
    post, rep = update(prior, lik * scale)
    np.testing.assert_allclose(post, ref, rtol=1e-12)
    assert rep.relative_evidence == pytest.approx(update(prior, lik)[1].relative_evidence)
    log_post, _ = update_log(prior, np.log(lik) + math.log(scale))
    np.testing.assert_allclose(log_post, ref, rtol=1e-12)


def test_all_zero_likelihood_is_reported_and_the_belief_kept(rng):
    prior = normalize(rng.random((6, 7)))
    post, rep = update(prior, np.zeros((6, 7)))
    np.testing.assert_allclose(post, prior, rtol=1e-14)
    assert rep.downweighted
    assert rep.weight > 0
    assert "all-zero" in rep.reason
    assert rep.evidence == 0
    assert rep.log_evidence == -math.inf
    post, rep = update_log(prior, np.full((6, 7), -np.inf))
    np.testing.assert_allclose(post, prior, rtol=1e-14)
    assert rep.downweighted
    assert "all-zero" in rep.reason


def test_likelihood_zero_where_the_belief_is():
    prior = np.zeros((6, 7))
    prior[:3] = 1.0
    prior = normalize(prior)
    lik = np.where(prior > 0, 0.0, 1.0)
    post, rep = update(prior, lik)
    assert rep.downweighted
    assert rep.relative_evidence == 0
    assert_valid(post)
    np.testing.assert_allclose(post, prior, atol=1e-15)


def test_conflicting_observation_is_downweighted_to_min_evidence():
    prior = np.full((5, 5), 1e-20)
    prior[0, 0] = 1.0
    prior = normalize(prior)
    lik = np.zeros((5, 5))
    lik[4, 4] = 7.0
    post, rep = update(prior, lik, min_evidence=1e-9)
    rho = prior[4, 4]
    assert rep.relative_evidence == pytest.approx(rho)
    assert rep.downweighted
    assert "below min_evidence" in rep.reason
    w = (1e-9 - rho) / (1 - rho)
    assert rep.weight == pytest.approx(w)
    # p' = ((1 - w) p l / max l + w p) / min_evidence
    expect = ((1 - w) * prior * lik / 7.0 + w * prior) / 1e-9
    np.testing.assert_allclose(post, expect, rtol=1e-9)
    assert post[0, 0] > 0.9  # the belief survives
    # above the threshold it is a plain Bayes update
    post, rep = update(prior, lik, min_evidence=1e-30)
    assert not rep.downweighted
    assert post[4, 4] == pytest.approx(1.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_likelihood_is_rejected(rng, bad):
    prior = normalize(rng.random((4, 4)))
    lik = rng.random((4, 4))
    lik[1, 2] = bad
    post, rep = update(prior, lik)
    np.testing.assert_allclose(post, prior, rtol=1e-14)
    assert rep.downweighted
    assert rep.weight == 1.0
    assert "non-finite" in rep.reason
    post, rep = update_log(prior, np.log(lik))
    np.testing.assert_allclose(post, prior, rtol=1e-14)
    assert "non-finite" in rep.reason


def test_log_likelihood_minus_inf_is_a_zero():
    prior = uniform(Grid((0, 0), (2, 2)))
    post, rep = update_log(prior, [[0.0, -np.inf], [-np.inf, -np.inf]])
    np.testing.assert_array_equal(post, [[1.0, 0.0], [0.0, 0.0]])
    assert not rep.downweighted


@pytest.mark.parametrize(
    ("lik", "match"),
    [
        (np.ones((3, 3)), r"shape \(4, 4\)"),
        (-np.ones((4, 4)), ">= 0"),
        ("abc", "numeric"),
    ],
)
def test_update_rejects_invalid_likelihood(lik, match):
    with pytest.raises(LikelihoodError, match=match):
        update(np.ones((4, 4)), lik)
    assert issubclass(LikelihoodError, ValueError)


def test_update_rejects_bad_min_evidence():
    with pytest.raises(FilterError, match="min_evidence"):
        update(np.ones((2, 2)), np.ones((2, 2)), min_evidence=0.0)


# --------------------------------------------------------------------------- properties

SPECIAL = st.sampled_from([0.0, 1e-320, 1e-300, 1e-200, 1e-12, 0.5, 1.0, 3.0, 1e100, 1e300])
VALUES = st.one_of(SPECIAL, st.floats(0.0, 1e300, allow_nan=False, allow_infinity=False))
SHAPE = (6, 7)
KINDS = st.sampled_from(["random", "zeros", "anti", "tiny", "huge", "nan", "log"])


@st.composite
def observation(draw):
    kind = draw(KINDS)
    arr = draw(hnp.arrays(float, SHAPE, elements=VALUES))
    dt = draw(st.sampled_from([0.0, 0.01, 0.3, 2.0]))
    return kind, arr, dt


def make_likelihood(kind, arr, belief):
    if kind == "zeros":
        return np.zeros(SHAPE)
    if kind == "anti":  # zero exactly where the belief has mass
        return np.where(belief > 0, 0.0, arr + 1.0)
    if kind == "tiny":
        return arr * 1e-300
    if kind == "huge":
        with np.errstate(over="ignore"):
            return np.minimum(arr * 1e300, 1e308)
    if kind == "nan":
        out = arr.copy()
        out[0, 0] = np.nan
        return out
    return arr


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(
    steps=st.lists(observation(), min_size=1, max_size=12),
    use_predict=st.booleans(),
    eps=st.sampled_from([0.0, 1e-9, 1e-3]),
)
def test_belief_stays_a_distribution(steps, use_predict, eps):
    g = Grid((0.0, 0.0), SHAPE, 0.05)
    free = np.ones(SHAPE, bool)
    free[2, 1:5] = False
    b = uniform(g, free)
    for kind, arr, dt in steps:
        if use_predict:
            b = predict(b, g, dt, 0.1, free, eps=eps)
            assert_valid(b, SHAPE)
        lik = make_likelihood(kind, arr, b)
        prior = b
        if kind == "log":
            with np.errstate(divide="ignore"):
                b, rep = update_log(b, np.log(lik))
        else:
            b, rep = update(b, lik)
        assert_valid(b, SHAPE)
        assert 0.0 <= rep.weight <= 1.0
        if kind in ("zeros", "anti", "nan") or not np.any(lik > 0):
            assert rep.downweighted
            assert rep.reason
        if kind in ("zeros", "nan"):
            np.testing.assert_allclose(b, prior, rtol=1e-12, atol=1e-300)
        if rep.downweighted and kind != "nan":
            # p' - p = (1 - w)(p l / max l - rho p) / min_evidence: it moves by at most
            # 2 (1 - w) rho / min_evidence, nothing when the evidence is 0
            bound = 2 * (1 - rep.weight) * rep.relative_evidence / 1e-12
            assert np.abs(b - prior).sum() <= bound + 1e-9


# --------------------------------------------------------------------------- estimates


def test_mean_cov_and_map_of_a_known_distribution():
    g = Grid((0.0, 0.0), (3, 4), 1.0)
    b = np.zeros(g.shape)
    b[0, 0], b[2, 3], b[1, 1] = 0.25, 0.25, 0.5  # (0,0), (3,2), (1,1)
    mean, cov = mean_cov(b * 7.0, g)
    np.testing.assert_allclose(mean, [1.25, 1.0])
    # E[x^2] = 0.25*9 + 0.5 = 2.75; E[y^2] = 0.25*4 + 0.5 = 1.5; E[xy] = 0.25*6 + 0.5 = 2
    np.testing.assert_allclose(cov, [[2.75 - 1.5625, 2.0 - 1.25], [2.0 - 1.25, 1.5 - 1.0]])
    np.testing.assert_allclose(map_estimate(b, g), [1.0, 1.0])


def test_entropy():
    g = Grid((0.0, 0.0), (10, 13))
    assert entropy(uniform(g)) == pytest.approx(math.log(130))
    assert entropy(uniform(g), base=2) == pytest.approx(math.log2(130))
    assert entropy(delta(g, (0.0, 0.0))) == 0.0
    assert entropy(np.array([[1.0, 1.0, 0.0, 0.0]])) == pytest.approx(math.log(2))


def test_modes_of_a_two_gaussian_mixture():
    m1, m2 = np.array([2.0, 3.0]), np.array([5.5, 4.2])
    s1, s2 = np.diag([0.09, 0.04]), np.array([[0.16, 0.05], [0.05, 0.1]])
    p1 = gaussian(G8, m1, s1)
    p2 = gaussian(G8, m2, s2)
    b = 0.65 * p1 / p1.sum() + 0.35 * p2 / p2.sum()
    b = predict(b, G8, 0.0, 0.0, eps=1e-6)  # with the floor
    found = modes(b, G8)
    assert len(found) == 2
    assert found[0].mass == pytest.approx(0.65, abs=0.05)
    assert found[1].mass == pytest.approx(0.35, abs=0.05)
    np.testing.assert_allclose(found[0].position, m1, atol=G8.resolution + 1e-9)
    np.testing.assert_allclose(found[1].position, m2, atol=G8.resolution + 1e-9)
    np.testing.assert_allclose(found[0].cov, s1, rtol=0.1, atol=1e-4)
    np.testing.assert_allclose(found[1].mean, m2, atol=0.05)
    assert modes(b, G8, min_mass=0.5)[0].mass == found[0].mass
    assert len(modes(b, G8, max_modes=1)) == 1


def test_modes_of_flat_and_single_beliefs():
    g = Grid((0.0, 0.0), (30, 40), 0.05)
    flat = modes(uniform(g), g)
    assert len(flat) == 1
    assert flat[0].mass == pytest.approx(1.0)
    one = modes(gaussian(g, (1.0, 0.7), 0.01 * np.eye(2)) + 1e-9, g)
    assert len(one) == 1
    assert one[0].mass > 0.99
    np.testing.assert_allclose(one[0].position, (1.0, 0.7), atol=0.05)


# --------------------------------------------------------------------------- wrapper


def test_wrapper_equals_pure_functions(rng):
    g = Grid((0.0, 0.0), (50, 60), 0.05)
    free = rng.random(g.shape) > 0.1
    cfg = FilterConfig(speed=0.3, time_scale=0.5, eps=1e-5, min_evidence=1e-10)
    f = GridFilter(g, free=free, t0=0.0, config=cfg)
    b = uniform(g, free)
    times = np.cumsum(rng.uniform(0.0, 0.5, size=6))
    liks = [rng.random(g.shape) ** 3 for _ in times]
    last = 0.0
    for k, (t, lik) in enumerate(zip(times, liks, strict=True)):
        f.predict(t)
        b = predict(b, g, t - last, 0.3, free, time_scale=0.5, eps=1e-5)
        last = t
        if k % 2:
            rep_f = f.update(lik)
            b, rep = update(b, lik, min_evidence=1e-10)
        else:
            rep_f = f.update_log(np.log(lik))
            b, rep = update_log(b, np.log(lik), min_evidence=1e-10)
        assert rep_f == rep
        np.testing.assert_array_equal(f.belief, b)
    new = g.grown_to([[4.0, 3.5]], margin=0.2)
    f.regrid(new)
    b = regrid(b, g, new, eps=1e-5)
    np.testing.assert_array_equal(f.belief, b)
    est = f.estimate()
    np.testing.assert_array_equal(est.map, map_estimate(b, new))
    np.testing.assert_array_equal(est.mean, mean_cov(b, new)[0])
    np.testing.assert_array_equal(est.cov, mean_cov(b, new)[1])
    assert est.entropy == entropy(b)
    assert [m.mass for m in est.modes] == [m.mass for m in modes(b, new, cfg.min_mass)]
    assert est.t == times[-1]


def test_wrapper_time_history_and_errors():
    g = Grid((0.0, 0.0), (40, 40), 0.05)
    f = GridFilter(g, speed=0.2)
    assert f.config.speed == 0.2
    assert f.config.eps == 1e-6
    f.predict(3.0)  # the first prediction only sets the time
    np.testing.assert_allclose(f.belief, uniform(g))
    assert f.t == 3.0
    with pytest.raises(FilterError, match="time"):
        f.predict(2.0)
    h0 = f.estimate().entropy
    rep = f.update(gaussian(g, (1.0, 1.0), 0.01 * np.eye(2)))
    assert f.last_report is rep
    assert not rep.downweighted
    assert f.estimate().entropy < h0
    f.predict(5.0)
    assert f.estimate().entropy > f.history[-2].entropy  # diffusion adds uncertainty
    rep = f.update(np.zeros(g.shape))
    assert rep.downweighted
    t, h = f.entropy_history()
    assert [s.kind for s in f.history] == ["init", "predict", "update", "predict", "update"]
    assert np.isnan(t[0])
    assert t[-1] == 5.0
    assert h[0] == pytest.approx(math.log(1600))
    with pytest.raises(ValueError, match="read-only"):
        f.belief[0, 0] = 1.0


def test_wrapper_validation():
    g = Grid((0.0, 0.0), (4, 4))
    with pytest.raises(FilterError, match="Grid"):
        GridFilter(np.zeros((4, 4)))
    with pytest.raises(BeliefError, match="prior"):
        GridFilter(g, prior=np.zeros((4, 4)))
    with pytest.raises(FilterError, match="speed"):
        FilterConfig(speed=-1.0)
    with pytest.raises(FilterError, match="passes"):
        FilterConfig(passes=0)
    with pytest.raises(FilterError, match="min_evidence"):
        GridFilter(g, config=FilterConfig(min_evidence=1.0))


def test_point_estimate_is_the_heaviest_mode_not_the_mean():
    """Two modes of mass 0.6 and 0.4, 4 m apart: the point sits on the heavier (to 1 cm),
    the mean 1.6 m from it; the reported spread about the point counts the other mode."""
    g = Grid((0.0, 0.0), (100, 120), 0.05)
    X, Y = np.meshgrid(g.xs, g.ys)
    a = np.exp(-((X - 1.0) ** 2 + (Y - 2.0) ** 2) / (2 * 0.1**2))
    b = np.exp(-((X - 5.0) ** 2 + (Y - 2.0) ** 2) / (2 * 0.1**2))
    prior = 0.6 * a / a.sum() + 0.4 * b / b.sum()
    est = GridFilter(g, prior=prior).estimate()
    assert np.hypot(*(est.point - [1.0, 2.0])) < 0.01
    assert est.mean[0] == pytest.approx(0.6 * 1.0 + 0.4 * 5.0, abs=0.01)
    # E[(x - p)^2] = 0.4 * 4^2 + sigma^2 about the heavier mode
    assert est.point_cov[0, 0] == pytest.approx(0.4 * 16 + 0.1**2, rel=0.01)
    assert est.point_cov[0, 0] > est.cov[0, 0]


def test_a_crescent_mode_is_estimated_on_its_ridge():
    """A belief along a half circle of radius 2 m with its peak at the top: one mode (the
    raster's bumps along the ridge merged), whose mean falls 0.5 m or more inside the arc
    while its core's stays within 8 cm of the arc, at the peak's bearing."""
    g = Grid((-3.0, -1.0), (100, 120), 0.05)
    X, Y = np.meshgrid(g.xs, g.ys)
    r, th = np.hypot(X, Y), np.arctan2(Y, X)
    prior = np.exp(-((r - 2.0) ** 2) / (2 * 0.08**2)) * np.exp(-((th - np.pi / 2) ** 2) / 2.0)
    prior = prior * (Y > 0)
    est = GridFilter(g, prior=prior + 1e-12).estimate()
    assert len(est.modes) == 1
    assert abs(np.hypot(*est.mean) - 2.0) > 0.5
    assert abs(np.hypot(*est.point) - 2.0) < 0.08
    assert abs(np.arctan2(est.point[1], est.point[0]) - np.pi / 2) < 0.02
