"""SLAM poses and sensor mounts: interpolation and rigid transforms.

Interpolation between the rows of ``poses.csv`` (t, x, y, yaw); the rigid transforms
of a sensor frame (URDF-style ``xyz`` + ``rpy``) and of planar poses.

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


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation of fixed-axis roll, pitch, yaw (URDF's ``rpy``, REP-103): ``Rz Ry Rx``.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)``: a vector in the rotated (child) frame times it is the vector in the
        parent frame.
    """
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def mount_points(points, mount) -> np.ndarray:
    """Points in a sensor's frame, in the frame it is mounted in: ``R(rpy) p + xyz``.

    Parameters
    ----------
    points : (N, 3) array_like
        Metres, sensor frame.
    mount : (6,) array_like
        ``[x, y, z, roll, pitch, yaw]`` of the sensor frame in the parent (base) frame,
        metres and radians.

    Returns
    -------
    numpy.ndarray
        ``(N, 3)`` metres, parent frame.
    """
    m = np.asarray(mount, dtype=float)
    return np.asarray(points, dtype=float) @ rpy_matrix(*m[3:]).T + m[:3]


def compose_planar(pose, local) -> np.ndarray:
    """A planar pose composed with one given in its frame: ``pose ⊕ local``.

    Parameters
    ----------
    pose : (3,) or (N, 3) array_like
        ``[x, y, yaw]`` of a frame in its parent (e.g. the robot in the map), m, rad.
    local : (3,) array_like
        ``[x, y, yaw]`` of a child frame in that frame (e.g. a scanner on the robot).

    Returns
    -------
    numpy.ndarray
        The child frame in the parent, the shape of ``pose``; yaw wrapped to [-pi, pi).
    """
    p = np.asarray(pose, dtype=float)
    lx, ly, lyaw = (float(v) for v in np.asarray(local, dtype=float))
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    yaw = np.mod(p[..., 2] + lyaw + np.pi, 2.0 * np.pi) - np.pi
    return np.stack([p[..., 0] + c * lx - s * ly, p[..., 1] + s * lx + c * ly, yaw], axis=-1)


def invert_planar(pose) -> np.ndarray:
    """The inverse of a planar pose ``[x, y, yaw]``: ``compose_planar(pose, inv) == 0``."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([-(c * x + s * y), s * x - c * y, -yaw])


def planar_points(pose, points) -> np.ndarray:
    """Points ``(N, 2)`` given in a planar frame ``pose = [x, y, yaw]``, in its parent."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float))
    d = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([x + c * d[:, 0] - s * d[:, 1], y + s * d[:, 0] + c * d[:, 1]])
