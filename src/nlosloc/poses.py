"""SLAM poses: interpolation between the rows of ``poses.csv`` (t, x, y, yaw).

Pure numeric; used by the session reader, the perception and the filter alike.
"""

from __future__ import annotations

import numpy as np

from nlosloc.errors import NlosError


class PoseError(NlosError, ValueError):
    """Malformed poses or a time outside their span."""


def interpolate_pose(poses, t) -> np.ndarray:
    """Pose at time(s) ``t`` from SLAM rows ``t, x, y, yaw``.

    Linear in x and y, shortest arc in yaw, as the session format specifies;
    no extrapolation.

    Parameters
    ----------
    poses : (N, 4) array_like
        Rows ``t, x, y, yaw`` (s, m, m, rad) with increasing ``t``.
    t : float or (M,) array_like
        Query times, s.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` for a scalar ``t``, else ``(M, 3)``: ``[x, y, yaw]``.

    Raises
    ------
    PoseError
        For malformed poses or a time outside ``[poses[0, 0], poses[-1, 0]]``.
    """
    P = np.asarray(poses, dtype=float)
    if P.ndim != 2 or P.shape[1] != 4 or len(P) == 0:
        raise PoseError(f"poses: expected (N, 4) rows t, x, y, yaw, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise PoseError("poses: expected finite values, got NaN or inf")
    if np.any(np.diff(P[:, 0]) <= 0):
        raise PoseError("poses: expected increasing times")
    tq = np.asarray(t, dtype=float)
    scalar = tq.ndim == 0
    tq = np.atleast_1d(tq)
    t0, t1 = P[0, 0], P[-1, 0]
    bad = ~np.isfinite(tq) | (tq < t0) | (tq > t1)
    if np.any(bad):
        raise PoseError(f"t: time {tq[bad][0]} s is outside the pose span [{t0:g}, {t1:g}] s")
    if len(P) == 1:
        out = np.repeat(P[:1, 1:], len(tq), axis=0)
    else:
        i = np.clip(np.searchsorted(P[:, 0], tq, side="right") - 1, 0, len(P) - 2)
        a, b = P[i], P[i + 1]
        w = (tq - a[:, 0]) / (b[:, 0] - a[:, 0])
        xy = a[:, 1:3] + w[:, None] * (b[:, 1:3] - a[:, 1:3])
        # shortest arc: yaw = yaw_a + w * wrap(yaw_b - yaw_a), wrapped to [-pi, pi)
        dyaw = np.mod(b[:, 3] - a[:, 3] + np.pi, 2.0 * np.pi) - np.pi
        yaw = np.mod(a[:, 3] + w * dyaw + np.pi, 2.0 * np.pi) - np.pi
        out = np.column_stack([xy, yaw])
    return out[0] if scalar else out
