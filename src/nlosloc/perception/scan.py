"""Depth scans to plan points: frames, poses and their interpolation.

A scan is the depth camera's horizontal slice in the robot frame (x forward,
y left, REP-103), origin at the robot origin; beam i points at
``angle_min + i * angle_increment`` (see ``shared/spec/session-format.md``).
A pose ``[x, y, yaw]`` places the robot frame in the map frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.perception._validate import PerceptionError, as_points, as_pose, as_scan


def pose_to_matrix(pose) -> np.ndarray:
    """Homogeneous transform robot -> map of a pose.

    Parameters
    ----------
    pose : (3,) array_like
        ``[x, y, yaw]``, metres and radians (map frame).

    Returns
    -------
    numpy.ndarray
        ``(3, 3)``: ``[[cos, -sin, x], [sin, cos, y], [0, 0, 1]]``.
    """
    x, y, yaw = as_pose(pose)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def robot_to_map(points, pose) -> np.ndarray:
    """Transform robot-frame points into the map frame.

    Parameters
    ----------
    points : (N, 2) array_like
        Metres, robot frame.
    pose : (3,) array_like
        ``[x, y, yaw]`` (metres, radians).

    Returns
    -------
    numpy.ndarray
        ``(N, 2)`` metres, map frame: ``p_map = R(yaw) p_robot + t``.
    """
    p = as_points(points)
    x, y, yaw = as_pose(pose)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]])


def map_to_robot(points, pose) -> np.ndarray:
    """Transform map-frame points into the robot frame (inverse of :func:`robot_to_map`).

    Parameters
    ----------
    points : (N, 2) array_like
        Metres, map frame.
    pose : (3,) array_like
        ``[x, y, yaw]`` (metres, radians).

    Returns
    -------
    numpy.ndarray
        ``(N, 2)`` metres, robot frame: ``p_robot = R(yaw)^T (p_map - t)``.
    """
    p = as_points(points)
    x, y, yaw = as_pose(pose)
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = p[:, 0] - x, p[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def beam_angles(scan) -> np.ndarray:
    """Direction of every beam in the robot frame, radians ``(B,)``."""
    amin, inc, r = as_scan(scan)
    return amin + inc * np.arange(len(r))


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
    PerceptionError
        For malformed poses or a time outside ``[poses[0, 0], poses[-1, 0]]``.
    """
    P = np.asarray(poses, dtype=float)
    if P.ndim != 2 or P.shape[1] != 4 or len(P) == 0:
        raise PerceptionError(f"poses: expected (N, 4) rows t, x, y, yaw, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise PerceptionError("poses: expected finite values, got NaN or inf")
    if np.any(np.diff(P[:, 0]) <= 0):
        raise PerceptionError("poses: expected increasing times")
    tq = np.asarray(t, dtype=float)
    scalar = tq.ndim == 0
    tq = np.atleast_1d(tq)
    t0, t1 = P[0, 0], P[-1, 0]
    bad = ~np.isfinite(tq) | (tq < t0) | (tq > t1)
    if np.any(bad):
        raise PerceptionError(f"t: time {tq[bad][0]} s is outside the pose span [{t0:g}, {t1:g}] s")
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


@dataclass(frozen=True)
class ScanPoints:
    """The finite returns of one scan, in both frames.

    Attributes
    ----------
    robot : (N, 2) array
        Metres, robot frame, in beam order.
    map : (N, 2) array
        Metres, map frame.
    beam : (N,) int array
        Index of each point's beam in the scan (increasing).
    ranges : (N,) array
        Metres.
    angles : (N,) array
        Beam directions in the robot frame, radians.
    origin : (2,) array
        Sensor (robot) position in the map frame, metres.
    pose : (3,) array
        ``[x, y, yaw]`` used for the transform.
    """

    robot: np.ndarray
    map: np.ndarray
    beam: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    origin: np.ndarray
    pose: np.ndarray

    def __len__(self) -> int:
        return len(self.beam)


def scan_points(scan, pose) -> ScanPoints:
    """Points of a scan's finite beams in the robot and map frames.

    Polar to Cartesian, ``p_robot = r (cos phi_i, sin phi_i)`` with
    ``phi_i = angle_min + i * angle_increment``, then ``p_map = R(yaw) p_robot + t``.

    Parameters
    ----------
    scan : nlosloc.io.Scan
        Ranges in metres, NaN (or +inf) where the beam saw nothing.
    pose : (3,) array_like
        Robot pose ``[x, y, yaw]`` in the map frame at the scan's time.

    Returns
    -------
    ScanPoints
        Only the finite beams, in beam order.

    Raises
    ------
    PerceptionError
        For a malformed scan or pose.
    """
    amin, inc, r = as_scan(scan)
    p = as_pose(pose)
    beam = np.flatnonzero(np.isfinite(r))
    ang = amin + inc * beam.astype(float)
    rr = r[beam]
    robot = np.column_stack([rr * np.cos(ang), rr * np.sin(ang)])
    return ScanPoints(
        robot=robot,
        map=robot_to_map(robot, p),
        beam=beam,
        ranges=rr,
        angles=ang,
        origin=p[:2].copy(),
        pose=p,
    )
