"""The published auditory likelihoods: diffraction (eqs. 5–6), reflection (eqs. 7–8), direct.

Each is elongated along a ray — narrow in angle, wide in range — because sound
gives a direction better than a distance (section 3.5).
"""

from __future__ import annotations

import numpy as np

from nlosloc.likelihood.rays import log_ray


def diffraction_direction(origin, edge_point, side: int, nlos_angle: float) -> float:
    """The diffraction direction beyond the edge (eq. 6).

    theta_d = theta_hat_d + bearing of the edge: the NLOS angle turns the line
    of sight past the edge into the hidden side.
    """
    v = np.asarray(edge_point, float) - np.asarray(origin, float)
    # eq. 6: theta_d = theta_hat_d + atan(y_d / x_d), turned toward the hidden side
    return float(np.arctan2(v[1], v[0]) + side * nlos_angle)


def log_diffraction(
    xs, ys, origin, edge_point, side: int, nlos_angle: float, sigma_angle: float, range_scale: float
) -> np.ndarray:
    """Diffraction likelihood: a ray from the diffraction point at theta_d (eqs. 5–6)."""
    theta = diffraction_direction(origin, edge_point, side, nlos_angle)
    return log_ray(xs, ys, np.asarray(edge_point, float), theta, sigma_angle, range_scale)


def reflection_direction(origin, point, wall_direction: float) -> float:
    """Direction of the sound's path before it hit the wall, seen from the reflection point.

    Mirror geometry (eqs. 7–8): the arrival's ray from the array to the
    reflection point, mirrored in the wall, continues toward the source:
    theta_w = theta_hat_r + atan(y_r / x_r), theta_r = 2 theta_hat_r + atan(y_r / x_r).
    """
    d = np.asarray(point, float) - np.asarray(origin, float)
    d = d / np.hypot(*d)
    t = np.array([np.cos(wall_direction), np.sin(wall_direction)])
    n = np.array([-t[1], t[0]])
    r = d - 2.0 * (d @ n) * n
    return float(np.arctan2(r[1], r[0]))


def log_reflection(
    xs, ys, origin, point, wall_direction: float, sigma_angle: float, range_scale: float
) -> np.ndarray:
    """Reflection likelihood: a ray from the reflection point along the mirrored direction."""
    theta = reflection_direction(origin, point, wall_direction)
    return log_ray(xs, ys, np.asarray(point, float), theta, sigma_angle, range_scale)


def log_direct(xs, ys, origin, azimuth: float, sigma_angle: float, range_scale: float):
    """LOS likelihood: a ray from the array along the direct sound's direction."""
    return log_ray(xs, ys, np.asarray(origin, float), azimuth, sigma_angle, range_scale)
