"""Input checks at the public boundary of :mod:`nlosloc.perception`.

One small helper per input kind; each raises :class:`PerceptionError` with a
message that says what was expected and what came.
"""

from __future__ import annotations

import numpy as np

from nlosloc.errors import NlosError


class PerceptionError(NlosError, ValueError):
    """Malformed input to the depth-perception functions (shape, NaN, range)."""


def as_pose(pose, name: str = "pose") -> np.ndarray:
    """Validate a robot pose.

    Parameters
    ----------
    pose : array_like
        ``[x, y, yaw]`` in the map frame (metres, metres, radians).
    name : str
        Used in the error message.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` float64.
    """
    arr = np.asarray(pose, dtype=float)
    if arr.shape != (3,):
        raise PerceptionError(f"{name}: expected [x, y, yaw] of shape (3,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PerceptionError(f"{name}: expected finite [x, y, yaw], got {arr.tolist()}")
    return arr


def as_points(points, name: str = "points") -> np.ndarray:
    """Validate plan points: ``(N, 2)`` finite floats, metres."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise PerceptionError(f"{name}: expected (N, 2) points, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PerceptionError(f"{name}: expected finite coordinates, got NaN or inf")
    return arr


def as_positive(value, name: str, *, allow_zero: bool = False) -> float:
    """Validate a finite positive (or non-negative) scalar."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PerceptionError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        want = ">= 0" if allow_zero else "> 0"
        raise PerceptionError(f"{name}: expected a finite number {want}, got {value!r}")
    return v


def as_scan(scan, name: str = "scan") -> tuple[float, float, np.ndarray]:
    """Validate a depth scan (any object with ``angle_min``, ``angle_increment``, ``ranges``).

    Parameters
    ----------
    scan : nlosloc.io.Scan or similar
        Beam i points at ``angle_min + i * angle_increment`` (robot frame, rad);
        ``ranges`` in metres, NaN or +inf where the beam saw nothing.
    name : str
        Used in the error message.

    Returns
    -------
    angle_min : float
        Radians.
    angle_increment : float
        Radians, > 0.
    ranges : (B,) array
        Metres; every "nothing seen" value is NaN.
    """
    for attr in ("angle_min", "angle_increment", "ranges"):
        if not hasattr(scan, attr):
            raise PerceptionError(
                f"{name}: expected a scan with angle_min, angle_increment and ranges, "
                f"got {type(scan).__name__} without {attr!r}"
            )
    amin = float(scan.angle_min)
    inc = float(scan.angle_increment)
    if not np.isfinite(amin):
        raise PerceptionError(f"{name}.angle_min: expected a finite angle, got {amin}")
    if not np.isfinite(inc) or inc <= 0:
        raise PerceptionError(f"{name}.angle_increment: expected a finite angle > 0, got {inc}")
    r = np.asarray(scan.ranges, dtype=float)
    if r.ndim != 1 or len(r) < 2:
        raise PerceptionError(
            f"{name}.ranges: expected (B,) ranges with B >= 2, got shape {r.shape}"
        )
    if np.any(r < 0) or np.any(r == -np.inf):
        raise PerceptionError(f"{name}.ranges: expected ranges >= 0 (NaN where nothing was seen)")
    r = np.where(np.isfinite(r), r, np.nan)
    return amin, inc, r
