"""The session writer: the simulator's output, a converter's target.

It writes ``nlosloc-session/1`` when every sensor sits at the robot's origin, else
``nlosloc-session/2`` with the scan's and the camera's mounts (the array's positions are
written in the base frame, with no mount of their own, and its channels in order).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import soundfile as sf

from nlosloc import __version__
from nlosloc.io.files import check_replaceable, replace_folder
from nlosloc.io.session import SESSION_FORMAT, SESSION_FORMAT_2, Session
from nlosloc.poses import compose_planar, invert_planar, planar_points


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(x) for x in np.asarray(v, dtype=object).tolist()) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_string(s: str) -> str:
    """A TOML basic string, ASCII only (JSON's surrogate-pair escapes are not valid TOML)."""
    out = []
    for ch in s:
        o = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 0x20 <= o < 0x7F:
            out.append(ch)
        elif o <= 0xFFFF:
            out.append(f"\\u{o:04X}")
        else:
            out.append(f"\\U{o:08X}")
    return '"' + "".join(out) + '"'


def _fmt(x: float) -> str:
    """Shortest text that reads back to the same float."""
    return repr(float(x))


def _pose_value(m: np.ndarray) -> str:
    """A mount ``(6,)`` as the TOML inline table ``{xyz = [...], rpy = [...]}``."""
    xyz, rpy = (_toml_value([float(v) for v in part]) for part in (m[:3], m[3:]))
    return f"{{xyz = {xyz}, rpy = {rpy}}}"


def _scan_to_camera(d: np.ndarray, scan_m: np.ndarray, cam_m: np.ndarray) -> np.ndarray:
    """Detections ``(D, 2)`` from the scan's level frame into the camera's (the file's)."""
    if len(d) == 0 or np.array_equal(scan_m[[0, 1, 5]], cam_m[[0, 1, 5]]):
        return d
    return planar_points(compose_planar(invert_planar(cam_m[[0, 1, 5]]), scan_m[[0, 1, 5]]), d)


def write_session(
    session: Session, folder: str | Path, extra_files: dict | None = None, force: bool = False
) -> Path:
    """Write a session folder, whole or not at all.

    The files are written into a hidden folder beside ``folder`` and renamed
    onto it at the end (:func:`~nlosloc.io.files.replace_folder`), so that an
    interrupted write leaves no partial session that a reader would accept.

    Parameters
    ----------
    session : Session
    folder : str or Path
        Missing or empty; or, with ``force``, a session folder (one holding a
        ``session.toml``), which is replaced as a whole: no file of the old
        session (a stale ``truth.csv``, results) survives.
    extra_files : dict, optional
        ``{name: text}`` of further files to write beside the session.
    force : bool

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    OutputError
        ``folder`` is not empty and ``force`` is off, or it is not a session folder.
    """
    out = Path(folder)
    check_replaceable(out, is_session_folder, force)  # fail before the work
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        _write_files(session, tmp, extra_files or {})
        replace_folder(tmp, out, is_session_folder, force)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def is_session_folder(folder: Path) -> bool:
    """Whether ``folder`` holds a session (its manifest): one a forced write may replace."""
    return (folder / "session.toml").is_file()


def _write_files(session: Session, out: Path, extra_files: dict) -> None:
    """The session's files in the (new, empty) folder ``out``."""
    scan_m = np.asarray(session.scan_mount, dtype=float)
    cam_m = np.asarray(session.camera_mount, dtype=float)
    mounted = bool(np.any(scan_m) or np.any(cam_m) or session.camera_fov is not None)
    lines = [
        f'format = "{SESSION_FORMAT_2 if mounted else SESSION_FORMAT}"',
        "",
        "[audio]",
        'file = "audio.wav"',
        f"start_time = {_fmt(session.start_time)}",
        "",
        "[array]",
        "positions = ["
        + ", ".join(_toml_value([float(v) for v in p]) for p in session.array)
        + "]",
        "",
        "[camera]",
        f"max_range = {_fmt(session.max_range)}",
    ]
    if session.p_detect is not None:
        lines.append(f"p_detect = {_fmt(session.p_detect)}")
    if session.camera_fov is not None:
        lines.append(f"fov = {_fmt(session.camera_fov)}")
    if mounted:
        lines.append(f"pose = {_pose_value(cam_m)}")
        lines += ["", "[scan]", f"pose = {_pose_value(scan_m)}"]
    lines += ["", "[environment]", f"speed_of_sound = {_fmt(session.speed_of_sound)}"]
    meta = dict(session.meta)
    meta.setdefault("generator", {})
    meta["generator"] = {"name": "nlosloc", "version": __version__, **meta["generator"]}
    for table, values in meta.items():
        lines += ["", f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    (out / "session.toml").write_text("\n".join(lines) + "\n")

    audio = np.asarray(session.audio, dtype=np.float32)
    sf.write(out / "audio.wav", audio, int(round(session.sample_rate)), subtype="FLOAT")

    with open(out / "poses.csv", "w", newline="") as fh:
        fh.write("t,x,y,yaw\n")
        for row in session.poses:
            fh.write(",".join(_fmt(v) for v in row) + "\n")

    with open(out / "scans.jsonl", "w") as fh:
        for s in session.scans:
            obj = {
                "t": float(s.t),
                "angle_min": float(s.angle_min),
                "angle_increment": float(s.angle_increment),
                "ranges": [None if not math.isfinite(r) else float(r) for r in s.ranges],
            }
            if s.detections is not None:
                d = _scan_to_camera(np.asarray(s.detections, dtype=float), scan_m, cam_m)
                obj["detections"] = [{"x": float(x), "y": float(y)} for x, y in d]
            fh.write(json.dumps(obj) + "\n")

    if session.truth is not None:
        with open(out / "truth.csv", "w") as fh:
            fh.write("t,x,y\n")
            for row in session.truth:
                fh.write(",".join(_fmt(v) for v in row) + "\n")
    for name, text in extra_files.items():
        (out / name).write_text(text)
