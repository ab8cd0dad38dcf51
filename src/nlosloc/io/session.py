"""A capture session in memory: :class:`Session` and its camera frames, :class:`Scan`.

The file format (``nlosloc-session/1``) is defined in ``shared/spec/session-format.md``
(mirrored in ``docs/session-format.md``, with version 2's sensor mounts and channel map);
:mod:`.read` reads both versions and :mod:`.write` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nlosloc.errors import SessionError
from nlosloc.poses import compose_planar
from nlosloc.poses import interpolate_pose as _interpolate

SESSION_FORMAT = "nlosloc-session/1"
#: version 2: sensor mounts (``[array] pose``, ``[camera] pose``, ``[scan] pose``) and a
#: channel map (``[array] channels``); version 1 is version 2 with every mount at the
#: robot's origin and the file's channels in microphone order.
SESSION_FORMAT_2 = "nlosloc-session/2"
SESSION_FORMATS = (SESSION_FORMAT, SESSION_FORMAT_2)


@dataclass
class Scan:
    """One camera frame: a horizontal depth scan and the detector's verdict.

    Attributes
    ----------
    t : float
        Session time, s.
    angle_min, angle_increment : float
        Beam i points at ``angle_min + i * angle_increment`` in the scan's frame, rad
        (the robot frame when the scanner sits at the robot's origin, as in version 1).
    ranges : (B,) array
        Metres; NaN where the beam saw nothing within range (``null`` in the file).
    detections : (D, 2) array or None
        Detected target positions in the scan's frame, metres (the reader moves them
        there from the camera's); None when the camera gave no verdict for the frame.

    A scan is placed in the map at :meth:`Session.sensor_pose`, never at the robot's pose.
    """

    t: float
    angle_min: float
    angle_increment: float
    ranges: np.ndarray
    detections: np.ndarray | None


@dataclass
class Session:
    """A capture session in memory.

    Attributes
    ----------
    audio : (n_samples, n_channels) float32 array
        Channel i is microphone i.
    sample_rate : float
        Hz.
    start_time : float
        Session time of sample 0, s.
    array : (M, 3) array
        Microphone positions in the robot frame, metres.
    poses : (N, 4) array
        Rows ``t, x, y, yaw`` (s, m, m, rad), increasing t.
    scans : list of Scan
    max_range : float
        Camera range, metres.
    p_detect : float or None
        Probability of detection, if the manifest gives it.
    speed_of_sound : float
        m/s.
    truth : (K, 3) array or None
        Rows ``t, x, y`` of each sound event (evaluation only).
    meta : dict
        Any further manifest tables (e.g. ``generator``).
    source : str
        The folder it was read from (named in errors).
    warnings : list of (str, str)
        ``(code, message)`` of what the reader found wrong but could read past:
        ``audio-truncated``, ``truth-ignored`` (a malformed ``truth.csv``); each
        message one line naming the file.
    files : list of Path
        The files it was read from (which no output may overwrite).
    camera_fov : float or None
        The camera's horizontal field of view, rad (format 2's ``[camera] fov``), when
        its view is narrower than the scan's; None: the scan's span.
    scan_mount, camera_mount : (6,) array
        ``[x, y, z, roll, pitch, yaw]`` of the scan's and the camera's (level) frames in
        the robot's base frame, m and rad; zeros: at the robot's origin (version 1).
        ``array`` is already in the base frame (the reader applies ``[array] pose``).
    """

    audio: np.ndarray
    sample_rate: float
    start_time: float
    array: np.ndarray
    poses: np.ndarray
    scans: list[Scan] = field(default_factory=list)
    max_range: float = 6.0
    p_detect: float | None = None
    speed_of_sound: float = 343.0
    truth: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    source: str = "session"
    warnings: list[tuple[str, str]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    scan_mount: np.ndarray = field(default_factory=lambda: np.zeros(6))
    camera_mount: np.ndarray = field(default_factory=lambda: np.zeros(6))
    camera_fov: float | None = None

    def pose_at(self, t) -> np.ndarray:
        """Robot pose ``[x, y, yaw]`` at session time(s) ``t``, interpolated from ``poses``.

        Linear in x and y, shortest arc in yaw (as the format specifies).

        Parameters
        ----------
        t : float or (N,) array
            Session time, s.

        Returns
        -------
        numpy.ndarray
            ``(3,)`` for a scalar ``t``, else ``(N, 3)``.

        Raises
        ------
        SessionError
            When a time lies outside the span that ``poses.csv`` covers.
        """
        return interpolate_pose(self.poses, t, f"{self.source}/poses.csv")

    def sensor_pose(self, scan: Scan) -> np.ndarray:
        """Pose ``[x, y, yaw]`` in the map of the frame ``scan`` is in, at its time.

        The robot's pose at ``scan.t`` composed with :attr:`scan_mount`: where its beams
        start and the axis its angles and detections are measured from.
        """
        m = np.asarray(self.scan_mount, dtype=float)[[0, 1, 5]]
        pose = self.pose_at(scan.t)
        # at the robot's origin (format 1): the robot's pose itself, bit for bit
        return pose if not np.any(m) else compose_planar(pose, m)

    @property
    def duration(self) -> float:
        """Length of the recording, s."""
        return len(self.audio) / self.sample_rate


def interpolate_pose(poses: np.ndarray, t, where: str = "poses") -> np.ndarray:
    """Pose at time(s) ``t`` from rows ``t, x, y, yaw``; see :meth:`Session.pose_at`.

    Errors name ``where`` (the poses file).
    """
    try:
        return _interpolate(poses, t)
    except ValueError as e:
        raise SessionError(f"{where}: {e}") from None
