"""A WAV, a SLAM trajectory and optional scans as a session (``nlosloc import files``).

The WAV (``arecord``'s, or any soundfile reads) has no clock: ``audio_start`` puts its
first sample on the trajectory's clock. The array's channel map picks the
microphones out of it. The trajectory (:mod:`.trajectories`) becomes the base's
planar poses; scans, if given, are a session's ``scans.jsonl`` (in the robot frame).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import soundfile as sf

from nlosloc.errors import SessionError
from nlosloc.io import Session, read_scans
from nlosloc.poses import mount_points
from nlosloc.rigs.arrayspec import ArraySpec
from nlosloc.rigs.trajectories import base_trajectory, read_trajectory


def import_files(
    audio: str | Path,
    audio_start,
    poses: str | Path,
    array: ArraySpec,
    pose_format: str = "tum",
    pose_times=None,
    camera_to_base=None,
    scans=None,
    max_range: float = 6.0,
) -> Session:
    """A session from a recording's files (not yet written).

    Parameters
    ----------
    audio : path
        Multichannel audio file.
    audio_start : float or "poses"
        Time of its first sample on the trajectory's clock, s; ``"poses"``: the
        trajectory's first time.
    poses : path
        The trajectory (``pose_format``: tum, kitti, csv; ``pose_times`` for KITTI).
    array : ArraySpec
    camera_to_base : str or (6,) array, optional
        The trajectory's frame on the robot (``"optical"``; default the base).
    scans : path, optional
        ``scans.jsonl`` in the session format.
    max_range : float
        Camera range, m.

    Raises
    ------
    SessionError
        Naming the file.
    """
    t, R, p = read_trajectory(poses, pose_format, pose_times)
    table = base_trajectory(t, R, p, camera_to_base, where=str(poses))
    try:
        x, fs = sf.read(str(audio), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, TypeError, ValueError, OSError) as e:
        raise SessionError(f"{audio}: unreadable audio: {e}") from None
    positions, channels = array.resolve(x.shape[1], str(audio))
    x = np.ascontiguousarray(x[:, [c - 1 for c in channels]])
    if isinstance(audio_start, str) and audio_start.strip() == "poses":
        start = float(table[0, 0])
    else:
        try:
            start = float(audio_start)
        except (TypeError, ValueError):
            raise SessionError(
                f"--audio-start: expected a time in seconds or 'poses', got {audio_start!r}"
            ) from None
    span = (table[0, 0], table[-1, 0])
    end = start + len(x) / fs
    if end < span[0] or start > span[1]:
        raise SessionError(
            f"{audio}: the audio ({start:.3f}-{end:.3f} s) and the trajectory "
            f"({span[0]:.3f}-{span[1]:.3f} s) do not overlap: another clock? (--audio-start)"
        )
    sc = [] if scans is None else read_scans(scans)
    return Session(
        audio=x,
        sample_rate=float(fs),
        start_time=start,
        array=mount_points(positions, array.mount),
        poses=table,
        scans=sc,
        max_range=float(max_range),
        meta={"import": {"audio": str(audio), "poses": str(poses), "pose_format": pose_format}},
        source=str(audio),
    )
