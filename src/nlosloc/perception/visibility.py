"""Where the camera could have seen the target in one frame.

The detectable region is the field of view, intersected with the visibility
polygon of the scan (each beam reaches its first surface) and the camera's
range: a star-shaped polygon around the sensor. :func:`detectable_mask` is
the same region tested per grid cell in polar form, vectorised, for the
no-detection likelihood of the filter.
"""

from __future__ import annotations

import numpy as np

from nlosloc.angles import wrap_angle
from nlosloc.perception._validate import PerceptionError, as_pose, as_positive, as_scan


def _beams(scan, pose, max_range, fov, axis=None):
    """Kept beams: robot-frame angles ``(K,)``, reaches ``(K,)`` (m), pose, increment.

    With ``fov``, the beams within ``fov / 2`` of ``axis`` (the camera's optical axis
    in the scan's frame; default the scan's centre), in increasing angle (a cone across
    a full-circle scan's seam is rolled to be one run).
    """
    amin, inc, r = as_scan(scan)
    p = as_pose(pose)
    rmax = as_positive(max_range, "max_range")
    ang = amin + inc * np.arange(len(r))
    # each beam reaches min(range, max_range); a null beam reaches max_range
    reach = np.where(np.isfinite(r), np.minimum(r, rmax), rmax)
    if fov is not None:
        f = as_positive(fov, "fov")
        centre = amin + 0.5 * inc * (len(r) - 1) if axis is None else float(axis)
        keep = np.abs(wrap_angle(ang - centre)) <= 0.5 * f + 1e-9
        if np.count_nonzero(keep) < 2:
            raise PerceptionError(
                f"fov: {f:g} rad keeps fewer than two beams of a scan spaced {inc:g} rad"
            )
        if keep[0] and keep[-1] and not keep.all():  # the cone spans the scan's seam
            j = int(np.flatnonzero(~keep)[-1]) + 1
            ang = np.concatenate([ang[j:], ang[:j] + 2.0 * np.pi])
            reach, keep = np.roll(reach, -j), np.roll(keep, -j)
        ang, reach = ang[keep], reach[keep]
    return ang, reach, p, inc


def _full_circle(ang: np.ndarray, inc: float) -> bool:
    return (ang[-1] - ang[0]) + inc >= 2.0 * np.pi - 1e-9


def detectable_region(
    scan, pose, max_range: float, fov: float | None = None, axis: float | None = None
) -> np.ndarray:
    """Polygon of the region the camera saw in a frame, map frame.

    Field of view ∩ visibility polygon of the scan ∩ max range: the sensor,
    then the end of each beam at ``min(range, max_range)`` (``max_range`` for
    a null beam), in beam order.

    Parameters
    ----------
    scan : nlosloc.io.Scan
        Ranges in metres, NaN where nothing was seen.
    pose : (3,) array_like
        ``[x, y, yaw]`` at the scan's time, map frame.
    max_range : float
        Metres.
    fov : float, optional
        Field of view of the detector, radians, centred on ``axis``; default
        the scan's own span.
    axis : float, optional
        The detector's optical axis in the scan's frame, radians (a camera beside
        a wider scanner); default the scan's centre.

    Returns
    -------
    numpy.ndarray
        ``(K, 2)`` polygon vertices, metres (the sensor first, unless the scan
        covers the full circle).
    """
    ang, reach, p, inc = _beams(scan, pose, max_range, fov, axis)
    a = p[2] + ang
    ends = p[None, :2] + reach[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    if _full_circle(ang, inc):
        return ends
    return np.vstack([p[None, :2], ends])


def detectable_mask(
    scan, pose, max_range: float, xs, ys, fov: float | None = None, axis: float | None = None
) -> np.ndarray:
    """Which grid cell centres lie in the detectable region.

    Polar test: a cell at range ``rho`` and robot-frame bearing ``phi`` is
    detectable when ``phi`` lies within the scan's span and ``rho`` is below
    the reach of the nearest beam, ``i = round((phi - phi_0) / dphi)``. It
    agrees with :func:`detectable_region` except within a beam width of the
    polygon's boundary.

    Parameters
    ----------
    scan : nlosloc.io.Scan
    pose : (3,) array_like
        ``[x, y, yaw]``, map frame.
    max_range : float
        Metres.
    xs : (nx,) array_like
        Cell centres along x, metres.
    ys : (ny,) array_like
        Cell centres along y, metres.
    fov, axis : float, optional
        As in :func:`detectable_region`.

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)`` bool.
    """
    ang, reach, p, inc = _beams(scan, pose, max_range, fov, axis)
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    for name, v in (("xs", xs), ("ys", ys)):
        if v.ndim != 1:
            raise PerceptionError(
                f"{name}: expected a 1-D array of cell centres, got shape {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise PerceptionError(f"{name}: expected finite coordinates, got NaN or inf")
    dx = xs[None, :] - p[0]
    dy = ys[:, None] - p[1]
    rho = np.hypot(dx, dy)
    # bearing from the first beam, counter-clockwise, in [0, 2 pi)
    a = np.mod(np.arctan2(dy, dx) - (p[2] + ang[0]), 2.0 * np.pi)
    n = len(ang)
    k = np.rint(a / inc).astype(np.int64)
    if _full_circle(ang, inc):
        inside = np.ones(a.shape, dtype=bool)
        k %= n
    else:
        span = ang[-1] - ang[0]
        # a point a hair before the first beam wraps to ~2 pi
        inside = (a <= span + 1e-12) | (a >= 2.0 * np.pi - 1e-12)
        k = np.where(a >= 2.0 * np.pi - 1e-12, 0, np.clip(k, 0, n - 1))
    return inside & (rho < reach[k])
