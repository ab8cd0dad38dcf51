"""Session files (``nlosloc-session/1``): writer and validating reader.

The format is defined in ``shared/spec/session-format.md`` (mirrored in
``docs/session-format.md``). Every error is a :class:`~nlosloc.errors.SessionError`
whose message names the file and what was expected.
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf

from nlosloc import __version__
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


# ---------------------------------------------------------------------------
# writing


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


def write_session(session: Session, folder: str | Path, extra_files: dict | None = None) -> Path:
    """Write a session folder.

    Parameters
    ----------
    session : Session
    folder : str or Path
        Created if missing; existing session files in it are replaced.
    extra_files : dict, optional
        ``{name: text}`` of further files to write beside the session.

    Returns
    -------
    Path
        The folder.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        f'format = "{SESSION_FORMAT}"',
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
                obj["detections"] = [{"x": float(x), "y": float(y)} for x, y in s.detections]
            fh.write(json.dumps(obj) + "\n")

    truth_file = out / "truth.csv"
    if session.truth is not None:
        with open(truth_file, "w") as fh:
            fh.write("t,x,y\n")
            for row in session.truth:
                fh.write(",".join(_fmt(v) for v in row) + "\n")
    elif truth_file.exists():
        truth_file.unlink()
    for name, text in (extra_files or {}).items():
        (out / name).write_text(text)
    return out


# ---------------------------------------------------------------------------
# reading


def _fail(file, msg):
    raise SessionError(f"{file}: {msg}")


def _req(table: dict, key: str, file, where: str):
    if key not in table:
        _fail(file, f"missing required key {where}{key}")
    return table[key]


def _number(v, file, key, lo=None, lo_open=False):
    try:
        finite = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
    except OverflowError:  # an integer too large for a float
        finite = False
    if not finite:
        _fail(file, f"{key}: expected a finite number, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        _fail(file, f"{key}: expected {'>' if lo_open else '>='} {lo:g}, got {v!r}")
    return float(v)


def read_session(folder: str | Path) -> Session:
    """Read and validate a session folder.

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    Session

    Raises
    ------
    SessionError
        Naming the file and what was expected.
    """
    root = Path(folder)
    manifest = root / "session.toml"
    if not root.is_dir():
        _fail(root, "no such session folder")
    if not manifest.is_file():
        _fail(manifest, "missing session manifest")
    try:
        data = tomllib.loads(manifest.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        _fail(manifest, f"malformed TOML: {e}")
    fmt = _req(data, "format", manifest, "")
    if fmt != SESSION_FORMAT:
        _fail(manifest, f"format: expected {SESSION_FORMAT!r}, got {fmt!r}")
    audio_t = _req(data, "audio", manifest, "")
    array_t = _req(data, "array", manifest, "")
    camera_t = _req(data, "camera", manifest, "")
    env_t = data.get("environment", {})
    for name, t in (
        ("audio", audio_t),
        ("array", array_t),
        ("camera", camera_t),
        ("environment", env_t),
    ):
        if not isinstance(t, dict):
            _fail(manifest, f"[{name}]: expected a table")
    audio_name = _req(audio_t, "file", manifest, "audio.")
    if not isinstance(audio_name, str) or not audio_name:
        _fail(manifest, f"audio.file: expected a file name, got {audio_name!r}")
    start = _number(audio_t.get("start_time", 0.0), manifest, "audio.start_time")
    positions = _req(array_t, "positions", manifest, "array.")
    try:
        array = np.asarray(positions, dtype=float)
    except (TypeError, ValueError):
        _fail(manifest, "array.positions: expected a list of [x, y, z] numbers")
    if array.ndim != 2 or array.shape[1] != 3 or len(array) < 2:
        _fail(
            manifest,
            f"array.positions: expected at least two [x, y, z] rows, got shape {array.shape}",
        )
    if not np.all(np.isfinite(array)):
        _fail(manifest, "array.positions: expected finite numbers")
    max_range = _number(
        _req(camera_t, "max_range", manifest, "camera."), manifest, "camera.max_range", 0, True
    )
    p_detect = camera_t.get("p_detect")
    if p_detect is not None:
        p_detect = _number(p_detect, manifest, "camera.p_detect", 0)
        if p_detect > 1:
            _fail(manifest, f"camera.p_detect: expected a probability in [0, 1], got {p_detect}")
    c = _number(env_t.get("speed_of_sound", 343.0), manifest, "environment.speed_of_sound", 0, True)

    audio, fs = _read_audio(root / audio_name, len(array))
    poses = _read_poses(root / "poses.csv")
    scans = _read_scans(root / "scans.jsonl") if (root / "scans.jsonl").exists() else []
    truth = _read_truth(root / "truth.csv") if (root / "truth.csv").exists() else None
    known = {"format", "audio", "array", "camera", "environment"}
    meta = {k: v for k, v in data.items() if k not in known and isinstance(v, dict)}
    return Session(
        source=str(root),
        audio=audio,
        sample_rate=fs,
        start_time=start,
        array=array,
        poses=poses,
        scans=scans,
        max_range=max_range,
        p_detect=p_detect,
        speed_of_sound=c,
        truth=truth,
        meta=meta,
    )


def _read_audio(path: Path, n_mics: int):
    if not path.is_file():
        _fail(path, "missing audio file")
    try:
        audio, fs = sf.read(path, dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError) as e:
        _fail(path, f"unreadable audio: {e}")
    if audio.shape[1] != n_mics:
        _fail(
            path,
            f"expected {n_mics} channels (one per microphone in array.positions), "
            f"got {audio.shape[1]}",
        )
    if fs < 8000:
        _fail(path, f"sample rate {fs} Hz is too low: expected at least 8000 Hz")
    if len(audio) == 0:
        _fail(path, "no samples")
    if not np.all(np.isfinite(audio)):
        bad = int(np.argmax(~np.isfinite(audio).all(axis=1)))
        _fail(path, f"NaN or inf sample (first at sample {bad})")
    return audio, float(fs)


def _read_csv(path: Path, header: list[str]) -> np.ndarray:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as e:
        _fail(path, f"unreadable: {e.strerror or e}")
    except UnicodeDecodeError:
        _fail(path, "not a UTF-8 text file")
    except csv.Error as e:
        _fail(path, f"malformed CSV: {e}")
    if not rows or [h.strip() for h in rows[0]] != header:
        _fail(path, f"expected header {','.join(header)}")
    out = []
    for i, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            _fail(path, f"line {i}: expected {len(header)} values, got {len(row)}")
        try:
            vals = [float(v) for v in row]
        except ValueError:
            _fail(path, f"line {i}: expected numbers, got {','.join(row)!r}")
        if not all(math.isfinite(v) for v in vals):
            _fail(path, f"line {i}: NaN or inf value")
        out.append(vals)
    return np.array(out, dtype=float).reshape(-1, len(header))


def _read_poses(path: Path) -> np.ndarray:
    if not path.is_file():
        _fail(path, "missing poses file")
    poses = _read_csv(path, ["t", "x", "y", "yaw"])
    if len(poses) == 0:
        _fail(path, "no poses")
    d = np.diff(poses[:, 0])
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 3
        _fail(path, f"line {i}: times must increase")
    return poses


def _read_truth(path: Path) -> np.ndarray:
    return _read_csv(path, ["t", "x", "y"])


def _read_scans(path: Path) -> list[Scan]:
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.readlines()
    except OSError as e:
        _fail(path, f"unreadable: {e.strerror or e}")
    except UnicodeDecodeError:
        _fail(path, "not a UTF-8 text file")
    scans: list[Scan] = []
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            _fail(path, f"line {i}: malformed JSON ({e.msg})")
        if not isinstance(obj, dict):
            _fail(path, f"line {i}: expected a JSON object")
        where = f"line {i}"
        for k in ("t", "angle_min", "angle_increment", "ranges"):
            if k not in obj:
                _fail(path, f"{where}: missing required key {k!r}")
        t = _number(obj["t"], path, f"{where}: t")
        amin = _number(obj["angle_min"], path, f"{where}: angle_min")
        ainc = _number(obj["angle_increment"], path, f"{where}: angle_increment", 0, True)
        rr = obj["ranges"]
        if not isinstance(rr, list) or not all(
            r is None or (isinstance(r, int | float) and not isinstance(r, bool)) for r in rr
        ):
            _fail(path, f"{where}: ranges: expected a list of numbers or null")
        ranges = np.array([np.nan if r is None else float(r) for r in rr], dtype=float)
        if np.any(np.isinf(ranges)) or np.any(ranges < 0):
            _fail(path, f"{where}: ranges: expected finite non-negative numbers or null")
        dets = None
        if "detections" in obj:
            dd = obj["detections"]
            if not isinstance(dd, list):
                _fail(path, f"{where}: detections: expected a list")
            if not all(
                isinstance(d, dict)
                and all(
                    isinstance(d.get(a), int | float) and not isinstance(d.get(a), bool)
                    for a in ("x", "y")
                )
                for d in dd
            ):
                _fail(path, f"{where}: detections: expected objects with numeric x and y")
            dets = np.array([[float(d["x"]), float(d["y"])] for d in dd]).reshape(-1, 2)
            if not np.all(np.isfinite(dets)):
                _fail(path, f"{where}: detections: NaN or inf")
        if scans and t <= scans[-1].t:
            _fail(path, f"{where}: t must increase")
        scans.append(Scan(t, amin, ainc, ranges, dets))
    return scans
