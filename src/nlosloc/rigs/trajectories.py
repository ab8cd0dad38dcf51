"""SLAM trajectories in the formats SLAM systems write (evo's conventions) as planar poses.

* ``tum``: ``t tx ty tz qx qy qz qw`` per line (``#`` comments), the TUM RGB-D
  benchmark's and most visual SLAM systems' output;
* ``kitti``: 12 numbers per line, the 3 x 4 matrix ``[R | t]`` row by row, with no
  time: the times come from a separate file (one per line, KITTI's ``times.txt``);
* ``csv``: a header ``t,x,y,yaw`` (the session's), or ``t,x,y,z,qx,qy,qz,qw``.

A visual SLAM system's trajectory is usually that of its camera's optical frame
(z forward, y down), in a world frame that is its first optical frame: read as the
robot's pose, it is neither level nor the robot. ``frame_in_base`` (the trajectory's
frame on the robot; ``optical`` for a camera-optical frame at the base's origin)
turns it into the base's trajectory, re-anchored at the first pose so that the map
is level (:func:`base_trajectory`); a trajectory that is then still not level is
refused (the frame given is not the one the trajectory is of).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from nlosloc.errors import SessionError
from nlosloc.poses import rpy_matrix


def _rows(path: Path, width: tuple[int, ...], header: bool = False) -> np.ndarray:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise SessionError(f"{path}: unreadable: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise SessionError(f"{path}: not a UTF-8 text file") from None
    out = []
    for i, line in enumerate(lines, start=1):
        s = line.split("#", 1)[0].strip()
        if header and i == 1:
            continue
        if not s:
            continue
        parts = s.replace(",", " ").split()
        if len(parts) not in width:
            raise SessionError(
                f"{path}: line {i}: expected {' or '.join(map(str, width))} numbers, "
                f"got {len(parts)}"
            )
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise SessionError(f"{path}: line {i}: expected numbers, got {s[:60]!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise SessionError(f"{path}: line {i}: NaN or inf value")
        out.append(vals)
    if not out:
        raise SessionError(f"{path}: no poses")
    return np.array(out)


def read_trajectory(path, fmt: str = "tum", times=None):
    """Read a trajectory: times and full poses.

    Parameters
    ----------
    path : str or Path
    fmt : {"tum", "kitti", "csv"}
    times : str or Path, optional
        KITTI only: the file of one time per pose, s.

    Returns
    -------
    t : (N,) array
        s, increasing.
    R : (N, 3, 3) array
        Orientation of the trajectory's frame in its world frame.
    p : (N, 3) array
        Its position, m.

    Raises
    ------
    SessionError
        Naming the file and line.
    """
    path = Path(path)
    if fmt == "tum":
        a = _rows(path, (8,))
        t, p = a[:, 0], a[:, 1:4]
        q = a[:, 4:8]
        if np.any(np.abs(np.linalg.norm(q, axis=1) - 1) > 1e-3):
            i = int(np.argmax(np.abs(np.linalg.norm(q, axis=1) - 1) > 1e-3))
            raise SessionError(f"{path}: pose {i + 1}: quaternion qx qy qz qw is not of unit norm")
        R = Rotation.from_quat(q).as_matrix()
    elif fmt == "kitti":
        a = _rows(path, (12,))
        if times is None:
            raise SessionError(f"{path}: a KITTI trajectory has no times: give its times file")
        t = _rows(Path(times), (1,))[:, 0]
        if len(t) != len(a):
            raise SessionError(f"{times}: {len(t)} times for {len(a)} poses in {path}")
        M = a.reshape(-1, 3, 4)
        R, p = M[:, :, :3], M[:, :, 3]
    elif fmt == "csv":
        t, R, p = _read_csv(path)
    else:
        raise SessionError(f"{path}: trajectory format {fmt!r}: expected tum, kitti or csv")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 2
        raise SessionError(f"{path}: pose {i}: times must increase")
    return t, R, p


def _read_csv(path: Path):
    try:
        head = path.read_text(encoding="utf-8").splitlines()[:1]
    except (OSError, UnicodeDecodeError) as e:
        raise SessionError(f"{path}: unreadable: {e}") from None
    cols = [c.strip() for c in head[0].split(",")] if head else []
    if cols not in (["t", "x", "y", "yaw"], ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]):
        raise SessionError(f"{path}: expected header t,x,y,yaw or t,x,y,z,qx,qy,qz,qw")
    a = _rows(path, (len(cols),), header=True)
    if len(cols) == 4:
        R = np.array([rpy_matrix(0.0, 0.0, y) for y in a[:, 3]])
        return a[:, 0], R, np.column_stack([a[:, 1:3], np.zeros(len(a))])
    return a[:, 0], Rotation.from_quat(a[:, 4:8]).as_matrix(), a[:, 1:4]


def frame_mount(spec) -> np.ndarray:
    """``[x, y, z, roll, pitch, yaw]`` from ``"optical"``, ``"base"`` or six numbers."""
    if spec is None or (isinstance(spec, str) and spec.strip() == "base"):
        return np.zeros(6)
    if isinstance(spec, str) and spec.strip() == "optical":
        # a camera-optical frame (z forward, x right, y down) in its body frame (REP-103)
        return np.array([0.0, 0.0, 0.0, -math.pi / 2, 0.0, -math.pi / 2])
    vals = [float(v) for v in (spec.replace(",", " ").split() if isinstance(spec, str) else spec)]
    if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
        raise SessionError(
            f"--camera-to-base: expected 'optical', 'base' or six numbers x y z roll pitch yaw, "
            f"got {spec!r}"
        )
    return np.array(vals)


def base_trajectory(
    t, R, p, frame_in_base=None, max_tilt: float = 0.1, max_rise: float = 0.25, where="poses"
):
    """The robot base's planar trajectory ``(N, 4)`` rows ``t, x, y, yaw``.

    ``T_world_base(t) = T_world_frame(t) T_frame_base`` with ``T_frame_base`` the
    inverse of ``frame_in_base``; when the trajectory is of another frame than the
    base, the map is the base's first pose (``T_map = T_world_base(0)^-1``), level.

    Raises
    ------
    SessionError
        When the base is not level in the resulting map (beyond ``max_tilt``, rad) or
        moves up and down by more than ``max_rise`` (m): the wrong ``frame_in_base``,
        e.g. a camera-optical trajectory read as the robot's.
    """
    m = np.asarray(frame_mount(frame_in_base), dtype=float)
    Rb_f = rpy_matrix(*m[3:])  # the frame in the base
    Rf_b, pf_b = Rb_f.T, -Rb_f.T @ m[:3]
    Rwb = R @ Rf_b
    pwb = np.einsum("nij,j->ni", R, pf_b) + p
    if np.any(m):
        R0, p0 = Rwb[0].T, -Rwb[0].T @ pwb[0]
        Rwb = R0 @ Rwb
        pwb = pwb @ R0.T + p0
    tilt = np.arccos(np.clip(Rwb[:, 2, 2], -1.0, 1.0))  # the base's z axis from vertical
    if np.max(tilt) > max_tilt:
        i = int(np.argmax(tilt))
        raise SessionError(
            f"{where}: pose {i + 1}: the robot's base is tilted {math.degrees(tilt[i]):.0f} deg "
            "from level: is it a camera's (optical) trajectory? give the trajectory's frame "
            "on the robot (--camera-to-base optical, or x y z roll pitch yaw)"
        )
    rise = float(np.ptp(pwb[:, 2]))
    if rise > max_rise:
        raise SessionError(
            f"{where}: the robot's base moves {rise:.2f} m up and down: is it a camera's "
            "(optical, z forward) trajectory? give the trajectory's frame on the robot "
            "(--camera-to-base optical, or x y z roll pitch yaw)"
        )
    yaw = np.arctan2(Rwb[:, 1, 0], Rwb[:, 0, 0])
    return np.column_stack([t, pwb[:, 0], pwb[:, 1], yaw])
