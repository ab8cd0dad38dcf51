"""A depth image's rows around the horizon as a horizontal scan (as depthimage_to_laserscan).

A pixel ``(u, v)`` of depth ``z`` (along the optical axis) is the point
``z [(u - cx) / fx, (v - cy) / fy, 1]`` of the camera-optical frame (x right, y
down, z forward; ``K`` of ``sensor_msgs/CameraInfo``). In the scan's level frame
(the camera's body frame, x forward, z up) the ray of column ``u`` is horizontal
at the row where its vertical component vanishes; the scan takes, per column, the
nearest return within ``rows`` of that row, and its horizontal distance and bearing.
Columns are resampled onto beams of equal angle (nearest column), as the session
format's scans have.
"""

from __future__ import annotations

import numpy as np


def depth_to_scan(depth, K, R_level_optical, rows: int = 4, max_range: float = 100.0):
    """Horizontal ranges from a depth image.

    Parameters
    ----------
    depth : (H, W) array
        Metres along the optical axis; 0, NaN or inf where there is no return.
    K : (3, 3) array_like
        Camera matrix (``fx, 0, cx; 0, fy, cy; 0, 0, 1``), pixels.
    R_level_optical : (3, 3) array
        Rotation of the optical frame in the scan's level frame (a level camera's is
        ``rpy = (-pi/2, 0, -pi/2)``: ``[[0, 0, 1], [-1, 0, 0], [0, -1, 0]]``).
    rows : int
        Rows either side of the horizon row taken per column.
    max_range : float
        m; farther returns are dropped.

    Returns
    -------
    angle_min, angle_increment : float
        rad, in the level frame.
    ranges : (B,) array
        m, NaN for no return; ``B`` = W (one beam per column).

    Raises
    ------
    ValueError
        When no row of the image is horizontal (a camera looking up or down).
    """
    d = np.asarray(depth, dtype=float)
    H, W = d.shape
    K = np.asarray(K, dtype=float).reshape(3, 3)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    R = np.asarray(R_level_optical, dtype=float)
    u = np.arange(W, dtype=float)
    a = (u - cx) / fx
    # vertical component of R @ [a, b, 1] is zero at b = -(R20 a + R22) / R21
    if abs(R[2, 1]) < 1e-6:
        raise ValueError("depth image: the camera's rows are never horizontal (rolled 90 deg?)")
    b = -(R[2, 0] * a + R[2, 2]) / R[2, 1]
    v0 = cy + fy * b
    if np.all((v0 < -0.5) | (v0 > H - 0.5)):
        raise ValueError(
            "depth image: the horizon is outside the image (camera pitched beyond its "
            "vertical field of view)"
        )
    best = np.full(W, np.inf)
    for dv in range(-rows, rows + 1):
        v = np.rint(v0 + dv).astype(int)
        ok = (v >= 0) & (v < H)
        z = np.full(W, np.nan)
        z[ok] = d[v[ok], np.flatnonzero(ok)]
        bb = (v - cy) / fy
        pts = np.stack([a * z, bb * z, z], axis=0)  # optical frame (3, W)
        lev = R @ pts
        r = np.hypot(lev[0], lev[1])
        good = np.isfinite(z) & (z > 0) & (r <= max_range)
        best = np.where(good & (r < best), r, best)
    # bearing of each column's horizontal ray in the level frame
    ray = R @ np.stack([a, b, np.ones(W)], axis=0)
    bearing = np.arctan2(ray[1], ray[0])
    lo, hi = float(np.min(bearing)), float(np.max(bearing))
    inc = (hi - lo) / max(W - 1, 1)
    beams = lo + inc * np.arange(W)
    order = np.argsort(bearing)
    idx = np.clip(np.searchsorted(bearing[order], beams), 0, W - 1)
    prev = np.clip(idx - 1, 0, W - 1)
    near = np.where(
        np.abs(bearing[order][prev] - beams) < np.abs(bearing[order][idx] - beams), prev, idx
    )
    ranges = best[order][near]
    # a column with no valid pixel is an invalid reading (0 in the image), not a
    # free beam: it takes its valid neighbours' nearer range (fill_invalid)
    return (
        lo,
        inc,
        fill_invalid(np.where(np.isfinite(ranges), ranges, np.nan), ~np.isfinite(ranges)),
    )


def fill_invalid(ranges, invalid, reach: int = 3) -> np.ndarray:
    """Invalid beams filled from their valid neighbours within ``reach`` beams.

    The session format's ``null`` says a beam saw nothing within range (free space
    along it); an invalid reading (a depth camera's 0, REP-117's NaN) says nothing,
    and is most often at a surface's silhouette. A run of invalid beams between two
    valid ones is filled: by linear interpolation when the two lie on one surface
    (within 5 % + 5 cm of each other), else with the nearer one's range (an edge
    between a near and a far surface: the near one blocks). A run next to a beam of
    no return, or wider than ``2 * reach``, stays NaN.

    Parameters
    ----------
    ranges : (B,) array
        m, NaN where there is no range.
    invalid : (B,) bool array
        Beams whose reading is invalid (not "no return").
    reach : int

    Returns
    -------
    (B,) array
    """
    r = np.asarray(ranges, dtype=float).copy()
    bad = np.asarray(invalid, dtype=bool)
    i, n = 0, len(r)
    while i < n:
        if not bad[i]:
            i += 1
            continue
        j = i
        while j < n and bad[j]:
            j += 1
        lo, hi = i - 1, j  # the valid beams either side of the run [i, j)
        if lo >= 0 and hi < n and j - i <= 2 * reach and np.isfinite(r[lo]) and np.isfinite(r[hi]):
            a, b = r[lo], r[hi]
            if abs(a - b) <= 0.05 * min(a, b) + 0.05:
                r[i:j] = a + (b - a) * (np.arange(i, j) - lo) / (hi - lo)
            else:
                r[i:j] = min(a, b)
        else:
            r[i:j] = np.nan
        i = j
    return r
