"""Likelihoods elongated along a ray: narrow in angle, wide in range."""

from __future__ import annotations

import numpy as np


def log_ray(
    xs, ys, origin, direction: float, sigma_angle: float, range_scale: float, floor: float = 1e-3
) -> np.ndarray:
    """Log-likelihood of a target along a ray from ``origin``.

    l(x) = floor + (1 - floor) exp(-dphi^2 / (2 sigma^2)) exp(-r^2 / (2 s^2)) for r > 0

    with dphi the angle between the ray and the cell seen from the origin and
    r the cell's distance from it: narrow in angle (``sigma_angle``), wide in
    range (a half-normal prior of scale ``range_scale``). Cells behind the
    origin get the floor.

    Parameters
    ----------
    xs, ys : (nx,), (ny,) arrays
        Cell-centre coordinates, metres, map frame.
    origin : (2,) array
        Metres.
    direction : float
        Ray direction, rad (map frame).
    sigma_angle : float
        rad.
    range_scale : float
        m.
    floor : float
        Likelihood everywhere else (so that one wrong observation cannot zero
        the belief).

    Returns
    -------
    (ny, nx) array
    """
    dx = xs[None, :] - origin[0]
    dy = ys[:, None] - origin[1]
    r = np.hypot(dx, dy)
    dphi = np.angle(np.exp(1j * (np.arctan2(dy, dx) - direction)))
    core = np.exp(-0.5 * (dphi / sigma_angle) ** 2 - 0.5 * (r / range_scale) ** 2)
    core = np.where(np.abs(dphi) < np.pi / 2, core, 0.0)
    return np.log(floor + (1.0 - floor) * core)


def log_gaussian(xs, ys, mean, cov, floor: float = 1e-6) -> np.ndarray:
    """Log of a 2-D Gaussian (unnormalised, peak 1) over the grid, with a floor."""
    dx = xs[None, :] - mean[0]
    dy = ys[:, None] - mean[1]
    inv = np.linalg.inv(np.asarray(cov, dtype=float))
    q = inv[0, 0] * dx * dx + 2 * inv[0, 1] * dx * dy + inv[1, 1] * dy * dy
    return np.log(floor + (1.0 - floor) * np.exp(-0.5 * q))
