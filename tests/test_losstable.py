"""The shipped BTM loss tables against BTM computed afresh."""

import numpy as np
import pytest

from nlosloc.likelihood import losstable
from nlosloc.likelihood.losstable import compute_table, loss_table, table_axes, theta_bins


@pytest.mark.slow
@pytest.mark.parametrize(
    ("wedge", "theta_deg"), [(2 * np.pi, 200.0), (2 * np.pi, 300.0), (1.5 * np.pi, 235.0)]
)
def test_shipped_table_is_btm(wedge, theta_deg):
    # a drift guard (the shipped file against the code that wrote it), not a physics check:
    # BTM itself is checked against analytic results in test_btm_physics.py
    theta = np.deg2rad(theta_deg)
    step = np.deg2rad(5.0)
    theta = theta_bins(wedge, step)[np.argmin(np.abs(theta_bins(wedge, step) - theta))]
    assert losstable._key(round(wedge, 6), theta) in losstable._shipped()
    psis, ells, freqs, shipped = loss_table(round(wedge, 6), theta, 343.0)
    fresh = compute_table(wedge, theta, 343.0)
    assert shipped.shape == fresh.shape == (len(psis), len(ells), len(freqs))
    assert np.max(np.abs(shipped - fresh)) < 1e-3  # dB (stored as float32)


@pytest.mark.slow
def test_speed_of_sound_rescales_the_frequency_axis():
    # the loss depends on f L / c only: a table at 343 m/s read at c = 330 m/s holds the
    # loss at the frequencies f 330 / 343
    wedge, theta = 2 * np.pi, theta_bins(2 * np.pi, np.deg2rad(5.0))[10]
    psis, ells, freqs, tab = loss_table(round(wedge, 6), theta, 330.0)
    _, _, f0 = table_axes(wedge, theta)
    assert np.allclose(freqs, f0 * 330.0 / 343.0)
    fresh = compute_table(wedge, theta, 330.0)
    # fresh[:, :, k] is at f0[k] with c = 330; the shipped column k is at freqs[k]: compare
    # the shipped column with the fresh one interpolated to the same frequency
    for i in (0, 15, 29):
        for j in (0, 4):
            assert np.interp(freqs[4:-4], f0, fresh[i, j]) == pytest.approx(
                tab[i, j, 4:-4], abs=0.3
            )


def test_bilinear_reading_is_scipys_regular_grid_interpolator():
    """Inside the axes and beyond them (linear extrapolation from the edge cells)."""
    from scipy.interpolate import RegularGridInterpolator

    from nlosloc.likelihood.losstable import _bilinear

    rng = np.random.default_rng(5)
    xs, ys = np.linspace(1e-3, 1.2, 30), np.log(np.geomspace(0.2, 6.0, 5))
    v = rng.normal(size=(30, 5)).cumsum(axis=0)
    x = rng.uniform(-0.3, 1.5, 5000)
    y = rng.uniform(ys[0] - 1.0, ys[-1] + 1.0, 5000)
    ref = RegularGridInterpolator((xs, ys), v, bounds_error=False, fill_value=None)
    got = _bilinear(xs, ys, v, x, y)
    assert np.max(np.abs(got - ref(np.stack([x, y], axis=-1)))) < 1e-9


def test_theta_bins_are_the_multiples_of_the_step_inside_the_open_wedge():
    # a thin screen at 5 degrees: 185 .. 355 (180 is the shadow boundary, 360 the face)
    np.testing.assert_allclose(np.rad2deg(theta_bins(2 * np.pi, np.deg2rad(5.0))),
                               np.arange(185.0, 356.0, 5.0), atol=1e-9)  # fmt: skip
    # a right-angle corner at 10 degrees: 190 .. 260 (270 is the face)
    np.testing.assert_allclose(np.rad2deg(theta_bins(1.5 * np.pi, np.deg2rad(10.0))),
                               np.arange(190.0, 261.0, 10.0), atol=1e-9)  # fmt: skip
