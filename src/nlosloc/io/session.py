"""A capture session in memory: :class:`Session` and its camera frames, :class:`Scan`.

The file format (``nlosloc-session/1``) is defined in ``shared/spec/session-format.md``
(mirrored in ``docs/session-format.md``); :mod:`.read` and :mod:`.write` carry it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nlosloc.errors import SessionError
from nlosloc.poses import interpolate_pose as _interpolate

SESSION_FORMAT = "nlosloc-session/1"


@dataclass
class Scan:
    """One camera frame: a horizontal depth scan and the detector's verdict.

    Attributes
    ----------
    t : float
        Session time, s.
    angle_min, angle_increment : float
        Beam i points at ``angle_min + i * angle_increment`` in the robot frame, rad.
    ranges : (B,) array
        Metres; NaN where the beam saw nothing within range (``null`` in the file).
    detections : (D, 2) array or None
        Detected target positions in the robot frame, metres; None when the
        camera gave no verdict for the frame.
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
