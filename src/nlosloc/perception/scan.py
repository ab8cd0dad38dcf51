"""Depth scans to plan points: frames, poses and their interpolation.

A scan is the depth camera's horizontal slice in the robot frame (x forward,
y left, REP-103), origin at the robot origin; beam i points at
``angle_min + i * angle_increment`` (see ``shared/spec/session-format.md``).
A pose ``[x, y, yaw]`` places the robot frame in the map frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.perception._validate import as_points, as_pose, as_scan
from nlosloc.poses import planar_points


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
    return planar_points(as_pose(pose), as_points(points))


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
