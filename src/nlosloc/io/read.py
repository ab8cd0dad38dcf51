"""The validating session reader (``nlosloc-session/1`` and ``/2``).

Every number is checked at the reader against the range :class:`ReadLimits`
allows, and every error is a :class:`~nlosloc.errors.SessionError` whose one
line names the file, the key (or line) and what was expected. Files are read
only from inside the session folder and only when regular
(:func:`~nlosloc.io.files.input_file`). What the reader can read past is a
warning in :attr:`Session.warnings`: a truncated audio file, a malformed
``truth.csv`` (truth is for evaluation only and never stops a localization).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from nlosloc._toml import tomllib
from nlosloc.configfile import as_finite, shown
from nlosloc.errors import SessionError
from nlosloc.io.files import input_file
from nlosloc.io.session import SESSION_FORMAT_2, SESSION_FORMATS, Scan, Session
from nlosloc.poses import compose_planar, invert_planar, mount_points, planar_points


@dataclass(frozen=True)
class ReadLimits:
    """The ranges the reader accepts; a value outside is an error naming file and key.

    Attributes
    ----------
    time : float
        Largest ``|t|`` of any session time, s (1e10: a Unix time in 2286).
    extent : float
        Largest ``|x|``, ``|y|`` of a pose or a truth position in the map, m.
    array_extent : float
        Largest ``|coordinate|`` of a microphone in the robot frame, m.
    min_mic_spacing : float
        Smallest distance between two microphones, m.
    max_range : float
        Largest camera range, m; also the largest scan range and detection distance.
    speed_of_sound : (float, float)
        Accepted span, m/s (air from -50 to +120 degC); ``nlosloc localize
        --force`` widens it.
    sample_rate : (float, float)
        Accepted span, Hz.
    max_sample : float
        Largest ``|sample|`` (Pa or full scale); beyond it the power sums overflow.
    min_duration : float
        Shortest recording, s: room for a noise estimate and one event.
    max_beams : int
        Most beams in one scan.
    max_nesting : int
        Deepest nesting of a JSON line (a scan line needs 3).
    max_tilt : float
        Largest roll or pitch of the scan's and the camera's frames, rad: their
        beams and detections are a level slice (a camera-optical frame is not).
    """

    time: float = 1e10
    extent: float = 1e5
    array_extent: float = 10.0
    min_mic_spacing: float = 1e-3
    max_range: float = 100.0
    speed_of_sound: tuple[float, float] = (300.0, 400.0)
    sample_rate: tuple[float, float] = (8000.0, 1e6)
    max_sample: float = 1e6
    min_duration: float = 0.1
    max_beams: int = 100_000
    max_nesting: int = 8
    max_tilt: float = 0.1


def _fail(file, msg):
    raise SessionError(f"{file}: {msg}")


def _req(table: dict, key: str, file, where: str):
    if key not in table:
        _fail(file, f"missing required key {where}{key}")
    return table[key]


def _number(v, file, key, lo=None, hi=None, lo_open=False):
    """``v`` as a float, checked finite and within ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``)."""
    f = as_finite(v)
    if f is None:
        _fail(file, f"{key}: expected a finite number, got {shown(v)}")
        raise AssertionError  # unreachable: _fail raises
    if lo is not None and (f < lo or (lo_open and f == lo)) or (hi is not None and f > hi):
        left = "(" if lo_open else "["
        want = f"{left}{-math.inf if lo is None else lo:g}, {math.inf if hi is None else hi:g}]"
        _fail(file, f"{key}: expected a number in {want}, got {f!r}")
    return f


def read_session(
    folder: str | Path, limits: ReadLimits | None = None, remove_dc: bool = True
) -> Session:
    """Read and validate a session folder.

    Parameters
    ----------
    folder : str or Path
    limits : ReadLimits, optional
    remove_dc : bool
        Subtract each channel's DC offset where it matters (:func:`dc_offsets`:
        real ADCs and MEMS microphones have one), in place as the audio is read;
        False: the samples exactly as the file holds them.

    Returns
    -------
    Session
        With :attr:`~Session.warnings` for what could be read past.

    Raises
    ------
    SessionError
        Naming the file and what was expected.
    """
    lim = limits or ReadLimits()
    root = Path(folder)
    if not root.is_dir():
        _fail(root, "no such session folder")
    manifest = input_file(root, "session.toml", "session manifest")
    assert manifest is not None
    data = _read_toml(manifest)
    fmt = _req(data, "format", manifest, "")
    if fmt not in SESSION_FORMATS:
        want = " or ".join(repr(f) for f in SESSION_FORMATS)
        _fail(manifest, f"format: expected {want}, got {fmt!r}")
    v2 = fmt == SESSION_FORMAT_2
    audio_t = _req(data, "audio", manifest, "")
    array_t = _req(data, "array", manifest, "")
    camera_t = _req(data, "camera", manifest, "")
    env_t = data.get("environment", {})
    scan_t = data.get("scan", {})
    for name, t in (
        ("audio", audio_t),
        ("array", array_t),
        ("camera", camera_t),
        ("environment", env_t),
        ("scan", scan_t),
    ):
        if not isinstance(t, dict):
            _fail(manifest, f"[{name}]: expected a table")
    audio_name = _req(audio_t, "file", manifest, "audio.")
    if not isinstance(audio_name, str) or not audio_name:
        _fail(manifest, f"audio.file: expected a file name, got {audio_name!r}")
    t_lim = lim.time
    start = _number(audio_t.get("start_time", 0.0), manifest, "audio.start_time", -t_lim, t_lim)
    array_mount = _mount(array_t, "array", manifest, v2, lim, level=False)
    array = _read_array(_req(array_t, "positions", manifest, "array."), manifest, lim, array_mount)
    channels = _channels(array_t, len(array), manifest, v2)
    camera_mount = _mount(camera_t, "camera", manifest, v2, lim, level=True)
    scan_mount = _mount(scan_t, "scan", manifest, v2, lim, level=True)
    if scan_mount is None:  # the scan is the depth camera's slice unless said otherwise
        scan_mount = camera_mount
    max_range = _number(
        _req(camera_t, "max_range", manifest, "camera."),
        manifest,
        "camera.max_range",
        0,
        lim.max_range,
        True,
    )
    fov = camera_t.get("fov")
    if fov is not None:
        if not v2:
            _fail(manifest, f"camera.fov: needs format = {SESSION_FORMAT_2!r}")
        fov = _number(fov, manifest, "camera.fov", 0, 2 * math.pi, True)
    p_detect = camera_t.get("p_detect")
    if p_detect is not None:
        p_detect = _number(p_detect, manifest, "camera.p_detect", 0, 1)
    c_lo, c_hi = lim.speed_of_sound
    c = _number(
        env_t.get("speed_of_sound", 343.0),
        manifest,
        "environment.speed_of_sound",
        c_lo,
        c_hi,
    )
    warnings: list[tuple[str, str]] = []
    audio_file = input_file(root, audio_name, "audio file")
    assert audio_file is not None
    audio, fs = _read_audio(audio_file, len(array), lim, warnings, remove_dc, channels)
    poses_file = input_file(root, "poses.csv", "poses file")
    assert poses_file is not None
    poses = _read_poses(poses_file, lim)
    scans_file = input_file(root, "scans.jsonl", "scans file", required=False)
    scans = [] if scans_file is None else _read_scans(scans_file, lim)
    zero = np.zeros(6)
    camera_mount = zero if camera_mount is None else camera_mount
    scan_mount = zero if scan_mount is None else scan_mount
    _detections_to_scan_frame(scans, camera_mount, scan_mount)
    truth = None
    truth_file = input_file(root, "truth.csv", "truth file", required=False)
    if truth_file is not None:
        try:
            truth = read_truth(truth_file, lim)
        except SessionError as e:
            warnings.append(("truth-ignored", f"{e} (ignored: truth is for evaluation only)"))
    files = [p for p in (manifest, audio_file, poses_file, scans_file, truth_file) if p]
    known = {"format", "audio", "array", "camera", "environment", "scan"}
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
        warnings=warnings,
        files=files,
        scan_mount=scan_mount,
        camera_mount=camera_mount,
        camera_fov=fov,
    )


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        _fail(path, f"malformed TOML: {e}")
    except UnicodeDecodeError:
        _fail(path, "not a UTF-8 text file")
    except RecursionError:
        _fail(path, "malformed TOML: nested too deeply")
    except ValueError as e:  # an integer of more digits than Python converts
        _fail(path, f"malformed TOML: {e}")
    raise AssertionError  # unreachable: _fail raises


def _mount(table: dict, name: str, manifest: Path, v2: bool, lim: ReadLimits, level: bool):
    """``[name] pose = {xyz = [x, y, z], rpy = [roll, pitch, yaw]}`` as ``(6,)``, or None.

    Version 2 only (in a version-1 file it would be silently ignored). ``level``: the
    frame's roll and pitch must be within ``lim.max_tilt`` (a level slice).
    """
    if "pose" not in table:
        return None
    key = f"{name}.pose"
    if not v2:
        _fail(manifest, f"{key}: sensor mounts need format = {SESSION_FORMAT_2!r}")
    pose = table["pose"]
    if not isinstance(pose, dict) or set(pose) - {"xyz", "rpy"}:
        _fail(manifest, f"{key}: expected a table {{xyz = [x, y, z], rpy = [roll, pitch, yaw]}}")
    out = []
    for part, bound in (("xyz", lim.array_extent), ("rpy", 2 * math.pi)):
        v = pose.get(part, [0.0, 0.0, 0.0])
        if not isinstance(v, list) or len(v) != 3:
            _fail(manifest, f"{key}.{part}: expected 3 numbers, got {shown(v)}")
        out += [_number(x, manifest, f"{key}.{part}[{i}]", -bound, bound) for i, x in enumerate(v)]
    m = np.array(out)
    if level and max(abs(m[3]), abs(m[4])) > lim.max_tilt:
        _fail(
            manifest,
            f"{key}.rpy: roll {m[3]:.3g}, pitch {m[4]:.3g} rad: the {name}'s frame must be "
            f"level (within {lim.max_tilt:g} rad): its beams and detections are a horizontal "
            "slice; a camera-optical frame (z forward) is not, give the camera's body frame "
            "(x forward, z up, REP-103)",
        )
    return m


def _channels(table: dict, n_mics: int, manifest: Path, v2: bool):
    """``[array] channels``: the file's channel (1-based) of each microphone, or None."""
    if "channels" not in table:
        return None
    key = "array.channels"
    if not v2:
        _fail(manifest, f"{key}: a channel map needs format = {SESSION_FORMAT_2!r}")
    ch = table["channels"]
    if (
        not isinstance(ch, list)
        or not all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= 1024 for c in ch)
        or len(set(ch)) != len(ch)
    ):
        _fail(manifest, f"{key}: expected distinct channel numbers from 1, got {shown(ch)}")
    if len(ch) != n_mics:
        _fail(
            manifest,
            f"{key}: {len(ch)} channels for {n_mics} microphones in array.positions "
            "(one channel per microphone, in the same order)",
        )
    return [c - 1 for c in ch]


def _detections_to_scan_frame(scans: list[Scan], camera_mount, scan_mount) -> None:
    """Move every detection from the camera's level frame into the scan's, in place."""
    cam = np.asarray(camera_mount, dtype=float)[[0, 1, 5]]
    sca = np.asarray(scan_mount, dtype=float)[[0, 1, 5]]
    if np.array_equal(cam, sca):
        return
    rel = compose_planar(invert_planar(sca), cam)  # the camera's frame in the scan's
    for sc in scans:
        if sc.detections is not None and len(sc.detections):
            sc.detections = planar_points(rel, sc.detections)


def _read_array(positions, manifest: Path, lim: ReadLimits, mount=None) -> np.ndarray:
    """Microphone positions ``(M, 3)`` in the base frame (``mount`` applied).

    Finite, bounded, apart, not collinear in the horizontal plane.
    """
    key = "array.positions"
    if not isinstance(positions, list) or not all(
        isinstance(p, list) and len(p) == 3 for p in positions
    ):
        _fail(manifest, f"{key}: expected a list of [x, y, z] numbers")
    ext = lim.array_extent
    rows = [
        [_number(v, manifest, f"{key}[{i}][{j}]", -ext, ext) for j, v in enumerate(p)]
        for i, p in enumerate(positions)
    ]
    array = np.array(rows, dtype=float).reshape(-1, 3)
    if mount is not None:
        array = mount_points(array, mount)
    if len(array) < 3:
        _fail(manifest, f"{key}: expected at least 3 microphones, got {len(array)}")
    d = np.linalg.norm(array[:, None] - array[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    if d[i, j] < lim.min_mic_spacing:
        _fail(
            manifest,
            f"{key}: microphones {min(i, j)} and {max(i, j)} are {d[i, j] * 1e3:.2g} mm apart "
            f"(expected at least {lim.min_mic_spacing * 1e3:g} mm)",
        )
    xy = array[:, :2] - array[:, :2].mean(axis=0)
    sv = np.linalg.svd(xy, compute_uv=False)
    if sv[1] / np.sqrt(len(xy)) < lim.min_mic_spacing:
        _fail(
            manifest,
            f"{key}: the microphones are collinear in the horizontal plane "
            "(a direction in the plane needs 3 that are not)",
        )
    return array


def dc_offsets(audio: np.ndarray, sample: int = 20_000, significant: float = 0.1):
    """Each channel's DC offset, or None when no channel's matters: ``(M,)`` or None.

    The offset is the channel's median, the noise's spread its median absolute
    deviation over 0.6745 (the Gaussian's), both on every k-th sample (at most
    ``sample`` of them, so that a long recording costs no copy). Offsets under
    ``significant`` times the spread on every channel change nothing the front
    end measures: None.

    Parameters
    ----------
    audio : (n_samples, n_channels) array
    sample : int
    significant : float
    """
    # channels as rows: a median along contiguous memory
    sub = np.array(audio[:: max(len(audio) // sample, 1)].T, dtype=float, order="C")
    offset = np.median(sub, axis=1)
    spread = np.median(np.abs(sub - offset[:, None]), axis=1) / 0.6745
    return offset if np.any(np.abs(offset) > significant * spread) else None


def _read_audio(
    path: Path, n_mics: int, lim: ReadLimits, warnings: list, remove_dc: bool, channels=None
):
    try:
        audio, fs = sf.read(path, dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, TypeError, ValueError) as e:
        _fail(path, f"unreadable audio: {e}")
    if channels is not None:
        if max(channels) >= audio.shape[1]:
            _fail(
                path,
                f"array.channels names channel {max(channels) + 1}, the file has {audio.shape[1]}",
            )
        audio = np.ascontiguousarray(audio[:, channels])
    elif audio.shape[1] != n_mics:
        _fail(
            path,
            f"expected {n_mics} channels (one per microphone in array.positions), "
            f"got {audio.shape[1]} (format 2's array.channels picks the microphones' "
            "channels out of a file with more)",
        )
    lo, hi = lim.sample_rate
    if not lo <= fs <= hi:
        _fail(path, f"sample rate {fs} Hz: expected {lo:g} to {hi:g} Hz")
    if len(audio) < lim.min_duration * fs:
        _fail(
            path,
            f"{len(audio)} samples ({len(audio) / fs:.3g} s): too short to hold a sound event "
            f"(expected at least {lim.min_duration:g} s)",
        )
    # block by block: no temporary the size of the recording
    block = 1 << 18
    peak = 0.0
    for a in range(0, len(audio), block):
        x = audio[a : a + block]
        if not np.all(np.isfinite(x)):
            bad = a + int(np.argmax(~np.isfinite(x).all(axis=1)))
            _fail(path, f"NaN or inf sample (first at sample {bad})")
        peak = max(peak, float(np.max(np.abs(x))))
    if peak > lim.max_sample:
        _fail(path, f"sample magnitude {peak:.3g}: expected at most {lim.max_sample:g}")
    offset = dc_offsets(audio) if remove_dc else None
    if offset is not None:
        off = offset.astype(audio.dtype)
        for a in range(0, len(audio), block):
            audio[a : a + block] -= off
    short = _wav_shortfall(path, audio.shape, fs)
    if short is not None:
        warnings.append(("audio-truncated", short))
    return audio, float(fs)


def _wav_shortfall(path: Path, shape: tuple, fs: float) -> str | None:
    """A warning when a RIFF/WAV file's data chunk declares more bytes than the file has.

    libsndfile reads a truncated WAV without complaint, up to its last whole
    frame; the header's data-chunk size tells what was meant to be there.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
            size = fh.seek(0, 2)
    except OSError:
        return None
    if head[:4] != b"RIFF" or head[8:12] != b"WAVE":
        return None
    pos = 12
    while pos + 8 <= len(head):
        cid, n = head[pos : pos + 4], int.from_bytes(head[pos + 4 : pos + 8], "little")
        if cid == b"data":
            have = size - (pos + 8)
            if n != 0xFFFFFFFF and n > have:
                frame = max(have // max(shape[0], 1), 1)
                missing = (n - have) / frame / fs
                return (
                    f"{path}: truncated: the header declares {n} bytes of samples, the file "
                    f"holds {have}; the last {missing:.3g} s are missing"
                )
            return None
        pos += 8 + n + (n & 1)
    return None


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
            _fail(path, f"line {i}: expected numbers, got {','.join(row)[:60]!r}")
        if not all(math.isfinite(v) for v in vals):
            _fail(path, f"line {i}: NaN or inf value")
        out.append(vals)
    return np.array(out, dtype=float).reshape(-1, len(header))


def _bounded(path: Path, table: np.ndarray, names: list[str], bounds: list[float]) -> None:
    """Raise naming the line and column of the first value with ``|v| > bound``."""
    over = np.abs(table) > np.asarray(bounds)
    if np.any(over):
        i, j = np.argwhere(over)[0]
        _fail(
            path,
            f"line {i + 2}: {names[j]}: expected a number in [-{bounds[j]:g}, {bounds[j]:g}], "
            f"got {float(table[i, j])!r}",
        )


def _read_poses(path: Path, lim: ReadLimits) -> np.ndarray:
    names = ["t", "x", "y", "yaw"]
    poses = _read_csv(path, names)
    if len(poses) == 0:
        _fail(path, "no poses")
    _bounded(path, poses, names, [lim.time, lim.extent, lim.extent, 1e3 * math.pi])
    d = np.diff(poses[:, 0])
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 3
        _fail(path, f"line {i}: times must increase")
    return poses


def read_truth(path: str | Path, limits: ReadLimits | None = None) -> np.ndarray:
    """Rows ``t, x, y`` of ``truth.csv``, validated; :class:`SessionError` if malformed."""
    lim = limits or ReadLimits()
    names = ["t", "x", "y"]
    truth = _read_csv(Path(path), names)
    _bounded(Path(path), truth, names, [lim.time, lim.extent, lim.extent])
    return truth


def read_scans(path: str | Path, limits: ReadLimits | None = None) -> list[Scan]:
    """Frames of a ``scans.jsonl`` (the session format), validated; one-line errors."""
    return _read_scans(Path(path), limits or ReadLimits())


def _read_scans(path: Path, lim: ReadLimits) -> list[Scan]:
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
        where = f"line {i}"
        obj = _json_line(line, path, where, lim)
        scans.append(_scan(obj, path, where, lim))
        if len(scans) > 1 and scans[-1].t <= scans[-2].t:
            _fail(path, f"{where}: t must increase")
    return scans


def _json_line(line: str, path: Path, where: str, lim: ReadLimits) -> dict:
    # refuse deep nesting before the recursive decoder meets it
    if _depth_text(line) > lim.max_nesting:
        _fail(path, f"{where}: JSON nested more than {lim.max_nesting} deep")
    try:
        obj = json.loads(line)  # NaN and Infinity decode, and are refused as numbers below
    except json.JSONDecodeError as e:
        _fail(path, f"{where}: malformed JSON ({e.msg})")
    except RecursionError:
        _fail(path, f"{where}: JSON nested too deeply")
    except ValueError as e:  # an integer of more digits than Python converts
        _fail(path, f"{where}: malformed JSON ({e})")
    if not isinstance(obj, dict):
        _fail(path, f"{where}: expected a JSON object")
    return obj


def _depth_text(line: str) -> int:
    """Largest bracket depth of a JSON text (an upper bound: brackets in strings count too)."""
    depth = best = 0
    for ch in line:
        if ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth -= 1
    return best


def _scan(obj: dict, path: Path, where: str, lim: ReadLimits) -> Scan:
    for k in ("t", "angle_min", "angle_increment", "ranges"):
        if k not in obj:
            _fail(path, f"{where}: missing required key {k!r}")
    t = _number(obj["t"], path, f"{where}: t", -lim.time, lim.time)
    amin = _number(obj["angle_min"], path, f"{where}: angle_min", -2 * math.pi, 2 * math.pi)
    ainc = _number(obj["angle_increment"], path, f"{where}: angle_increment", 0, 2 * math.pi, True)
    rr = obj["ranges"]
    if not isinstance(rr, list) or not all(
        r is None or (isinstance(r, int | float) and not isinstance(r, bool)) for r in rr
    ):
        _fail(path, f"{where}: ranges: expected a list of numbers or null")
    if len(rr) > lim.max_beams:
        _fail(path, f"{where}: ranges: {len(rr)} beams, expected at most {lim.max_beams}")
    ranges = np.array(
        [
            np.nan if r is None else _number(r, path, f"{where}: ranges[{j}]", 0, lim.max_range)
            for j, r in enumerate(rr)
        ],
        dtype=float,
    )
    dets = None
    if "detections" in obj:
        dd = obj["detections"]
        if not isinstance(dd, list) or not all(isinstance(d, dict) for d in dd):
            _fail(path, f"{where}: detections: expected a list of objects with x and y")
        r = lim.max_range
        dets = np.array(
            [
                [_number(d.get(a), path, f"{where}: detections[{j}].{a}", -r, r) for a in "xy"]
                for j, d in enumerate(dd)
            ],
            dtype=float,
        ).reshape(-1, 2)
    return Scan(t, amin, ainc, ranges, dets)
