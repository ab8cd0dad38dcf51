"""The full-wave dev set (``shared/fullwave``) as benchmark recordings.

The dev set holds sessions in our format whose audio comes from an
independent 3-D full-wave (FDTD) solver, and a ``scenes.json`` that gives,
per session, the walls, the robot's poses and per click the true first
arrival (its geodesic vertices, length and arrival time at the array centre)
and the first-order speculars (reflection point, face, time).
:func:`read_recording` turns one session folder into a
:class:`~nlosloc.bench.recording.Recording`, so that it is measured like our
own suites.

Time convention (checked against the data): the solver's source is a Ricker
wavelet, and ``truth.csv`` ``t`` (``t_emit`` in ``scenes.json``) is the
wavelet's **peak** at the source, not its onset. :attr:`EventTruth.t` keeps
that time, and every :attr:`TruePath.time` is the arrival of that peak at the
array centre, ``t + length / c`` (``c`` from the session). In the dev set's
clean traces (``runs/*.npz``) a direct pulse peaks within 20 us of that time
at every microphone, a diffracted one 30-60 us after it (140 us over two
corners). A detected onset, which marks the leading edge of the pulse, is
therefore expected some tenths of a millisecond *before* the true path time:
the onset bias of :func:`nlosloc.bench.arrivals.summarize_paths` measures it.

The array centre of a click is the robot position of the click's pose in
``scenes.json`` (where the solver put the ring, fixed during the click; for a
walking robot that is the pose at the emission).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from nlosloc.bench.recording import EventTruth, Recording, TruePath, turn_angle_deg
from nlosloc.errors import NlosError
from nlosloc.io import Session, read_session
from nlosloc.sim.geometry import segment_blocked

#: Largest disagreement allowed between a listed time and ``t + length / c``, s
#: (the file rounds times to 1 us and lengths to 0.1 mm; half an audio sample is 10 us).
TIME_TOL = 1e-5
#: Largest disagreement allowed between ``scenes.json`` and ``truth.csv``: s and m.
EMIT_TOL, TARGET_TOL = 1e-6, 1e-4

_SIDES = ("-x", "+x", "-y", "+y")


class DevSetError(NlosError, ValueError):
    """A dev-set folder or its ``scenes.json`` is invalid (the message names the file)."""


# ---------------------------------------------------------------------------
# finding sessions


def session_dirs(data: Path) -> list[Path]:
    """The session folders under a data folder, sorted by name.

    Parameters
    ----------
    data : Path
        One of: the dev-set root (holding ``sessions/`` and ``scenes.json``),
        a folder of session folders, or one session folder (holding
        ``session.toml``). In the first two cases every non-hidden
        sub-folder counts as a session, so that one missing its manifest is
        reported by :func:`read_recording` rather than skipped.

    Returns
    -------
    list of Path

    Raises
    ------
    DevSetError
        When ``data`` holds no session.
    """
    data = Path(data)
    if (data / "session.toml").is_file():
        return [data]
    root = data / "sessions" if (data / "sessions").is_dir() else data
    subs = sorted(p for p in _subfolders(root) if p.name[0] not in "._")
    if not any((p / "session.toml").is_file() for p in subs):
        raise DevSetError(
            f"{data}: no session folder (expected session.toml in it, "
            "in its sub-folders or in sessions/*)"
        )
    return subs


def _subfolders(folder: Path) -> list[Path]:
    """Sub-folders of ``folder`` (none when it is not a folder)."""
    return [p for p in folder.iterdir() if p.is_dir()] if folder.is_dir() else []


def find_scenes_json(session_dir: Path) -> Path | None:
    """The ``scenes.json`` of a session: beside it or beside its ``sessions/`` folder.

    Parameters
    ----------
    session_dir : Path

    Returns
    -------
    Path or None
        None when neither ``session_dir/../scenes.json`` nor
        ``session_dir/../../scenes.json`` exists.
    """
    here = Path(session_dir).resolve()
    for folder in (here.parent, here.parent.parent):
        if (folder / "scenes.json").is_file():
            return folder / "scenes.json"
    return None


# ---------------------------------------------------------------------------
# reading


def read_recording(session_dir: Path, scenes_json: Path | None = None) -> Recording:
    """Read a dev-set session with its truth.

    Parameters
    ----------
    session_dir : Path
        A session folder (``nlosloc-session/1``); its name is the session's
        name in ``scenes.json``.
    scenes_json : Path, optional
        The dev set's ``scenes.json``; default :func:`find_scenes_json`.

    Returns
    -------
    Recording
        One :class:`EventTruth` per click: ``t`` the emission (the wavelet's
        peak at the source, s), the target, ``los``, the NLOS angle
        (:func:`nlos_angle_deg`) and the paths, earliest first: the first
        arrival (``direct``, ``diffraction`` or ``diffraction-diffraction``,
        order = its number of vertices) and every first-order specular
        (``reflection``). Without a ``scenes.json`` entry for the session the
        truths come from ``truth.csv`` alone: no paths, ``los=False`` and a
        NaN angle as placeholders, said so in ``meta["truth_source"]``.

    Raises
    ------
    NlosError
        When the session (:func:`nlosloc.io.read_session`), ``scenes.json``,
        or their agreement is invalid; the message names the file.
    """
    session_dir = Path(session_dir)
    session = read_session(session_dir)
    path = Path(scenes_json) if scenes_json is not None else find_scenes_json(session_dir)
    if path is None:
        return _truth_csv_recording(session, session_dir, "no scenes.json")
    devset = load_scenes(path)
    entry = _session_entry(devset, session_dir.resolve().name, path)
    if entry is None:
        return _truth_csv_recording(session, session_dir, f"{path} does not list the session")
    _check_against_truth_csv(entry, session, session_dir / "truth.csv", path)
    scene = _scene_of(devset, entry, path)
    truths = session_truths(entry, scene, session.speed_of_sound, f"{path}: {entry['name']}")
    return Recording(session, truths, meta=session_meta(entry, str(path)))


def load_scenes(path: Path) -> dict:
    """Read a dev set's ``scenes.json``.

    Parameters
    ----------
    path : Path

    Returns
    -------
    dict
        The parsed file, with at least ``scenes`` (a dict) and ``sessions`` (a list).

    Raises
    ------
    DevSetError
        When it is unreadable, not JSON, or lacks those keys.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise DevSetError(f"{path}: unreadable: {e.strerror or e}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DevSetError(f"{path}: malformed JSON: {e}") from None
    if not isinstance(data, dict):
        raise DevSetError(f"{path}: expected a JSON object")
    _get(data, "scenes", dict, str(path))
    _get(data, "sessions", list, str(path))
    return data


def _session_entry(devset: dict, name: str, path: Path) -> dict | None:
    """The ``sessions`` entry named ``name`` (None when the file does not list it)."""
    for i, entry in enumerate(devset["sessions"]):
        if _get(entry, "name", str, f"{path}: sessions[{i}]") == name:
            return entry
    return None


def _scene_of(devset: dict, entry: dict, path: Path) -> dict:
    """The scene a session entry names."""
    name = _get(entry, "scene", str, f"{path}: {entry['name']}")
    return _get(devset["scenes"], name, dict, f"{path}: scenes")


def _truth_csv_recording(session: Session, folder: Path, reason: str) -> Recording:
    """A recording judged by ``truth.csv`` positions alone (no paths; LOS and angle unknown)."""
    if session.truth is None:
        raise DevSetError(f"{folder / 'truth.csv'}: missing, and {reason}: no truth to judge by")
    truths = [
        EventTruth(float(t), float(x), float(y), False, math.nan) for t, x, y in session.truth
    ]
    note = (
        f"truth.csv positions only ({reason}): no paths; los=False and a NaN "
        "NLOS angle are placeholders, not truth"
    )
    return Recording(session, truths, meta={"session": folder.resolve().name, "truth_source": note})


def session_meta(entry: dict, source: str) -> dict[str, Any]:
    """What a recording reports beside its case.

    Parameters
    ----------
    entry : dict
        The session's entry in ``scenes.json``.
    source : str
        Where the truth came from (the ``scenes.json`` path).

    Returns
    -------
    dict
        ``session``, ``scene``, ``motion``, ``note``, ``nlos``, the noise
        (``noise_std``, of the 1 m click peak; ``noise_db_re_1m_click``, dB),
        the SNR (``snr_db``, ``snr_db_per_click``, dB), ``truth_source`` and
        ``time_reference`` (the time convention of the truth).
    """
    keys = ("scene", "motion", "note", "nlos", "noise_std", "noise_db_re_1m_click")
    meta: dict[str, Any] = {"session": entry["name"]}
    meta |= {k: entry[k] for k in (*keys, "snr_db", "snr_db_per_click") if k in entry}
    meta["truth_source"] = source
    meta["time_reference"] = (
        "t is the Ricker wavelet's peak at the source; path times are that peak's "
        "arrival at the array centre (t + length / c)"
    )
    return meta


def _check_against_truth_csv(entry: dict, session: Session, csv: Path, src: Path) -> None:
    """Raise unless the entry's clicks are ``truth.csv``'s rows (emission times and target)."""
    if session.truth is None:
        return
    where = f"{src}: {entry['name']}"
    clicks = _get(entry, "clicks", list, where)
    tx, ty = _xy(_get(entry, "target", list, where), f"{where}: target")
    if len(clicks) != len(session.truth):
        raise DevSetError(f"{where}: lists {len(clicks)} clicks, {csv} has {len(session.truth)}")
    for i, (click, (t, x, y)) in enumerate(zip(clicks, session.truth, strict=True)):
        t_emit = _num(_get(click, "t_emit", float, f"{where}: clicks[{i}]"), "t_emit")
        if abs(t_emit - t) > EMIT_TOL or math.hypot(tx - x, ty - y) > TARGET_TOL:
            raise DevSetError(
                f"{where}: click {i} (t_emit {t_emit:.6f} s at {tx:.4f}, {ty:.4f}) "
                f"is not line {i + 2} of {csv} ({t:.6f} s at {x:.4f}, {y:.4f})"
            )


# ---------------------------------------------------------------------------
# the truth of a click


def session_truths(entry: dict, scene: dict, c: float, where: str) -> list[EventTruth]:
    """One :class:`EventTruth` per click of a ``scenes.json`` session entry.

    Parameters
    ----------
    entry, scene : dict
        The session's entry and its scene in ``scenes.json``.
    c : float
        Speed of sound, m/s.
    where : str
        Names the entry in error messages.

    Returns
    -------
    list of EventTruth
    """
    target = _xy(_get(entry, "target", list, where), f"{where}: target")
    edges, (a, b) = scene_edges(scene, where), scene_faces(scene, where)
    clicks = _get(entry, "clicks", list, where)
    out = []
    for i, click in enumerate(clicks):
        at = f"{where}: clicks[{i}]"
        t = _num(_get(click, "t_emit", float, at), f"{at}: t_emit")
        vertices = _vertices(click, _centre(click, at), at)
        first = first_path(click, vertices, t, c, at)
        centre, los = vertices[-1], first.kind == "direct"
        angle = nlos_angle_deg(vertices, los, edges, (a, b))
        paths = sorted([first, *specular_paths(click, centre, t, c, at)], key=lambda p: p.time)
        out.append(EventTruth(t, float(target[0]), float(target[1]), los, angle, paths))
    return out


def first_path(click: dict, vertices: np.ndarray, t: float, c: float, where: str) -> TruePath:
    """The true first arrival of a click.

    Parameters
    ----------
    click : dict
        The click's entry in ``scenes.json``.
    vertices : (V, 2) array
        Its first-arrival path, target first and array centre last, map
        frame, m (V - 2 diffraction vertices).
    t : float
        Emission time (wavelet peak at the source), s.
    c : float
        Speed of sound, m/s.
    where : str
        Names the click in error messages.

    Returns
    -------
    TruePath
        Kind ``direct``, ``diffraction`` or ``diffraction-diffraction`` (one
        ``diffraction`` per vertex), the listed arrival time (s, session clock)
        and length (m), the azimuth from the centre toward the last vertex
        before the receiver (rad, map frame) and order = the vertex count.
    """
    order = len(vertices) - 2
    los = bool(_get(click, "los", bool, where))
    if los != (order == 0):
        raise DevSetError(f"{where}: los is {los} but the first path has {order} vertices")
    kind = "direct" if order == 0 else "-".join(["diffraction"] * order)
    length = _num(_get(click, "first_arrival_path", float, where), f"{where}: first_arrival_path")
    time = _num(_get(click, "first_arrival_time", float, where), f"{where}: first_arrival_time")
    _check_time(time, t, length, c, f"{where}: first_arrival_time")
    return TruePath(kind, time, _azimuth(vertices[-1], vertices[-2]), length, order)


def specular_paths(
    click: dict, centre: np.ndarray, t: float, c: float, where: str
) -> list[TruePath]:
    """The first-order specular paths of a click (kind ``reflection``, order 1).

    Parameters
    ----------
    click : dict
    centre : (2,) array
        Array centre, map frame, m.
    t, c : float
        Emission time (s) and speed of sound (m/s).
    where : str

    Returns
    -------
    list of TruePath
        Listed time (s) and length (m); azimuth from the centre toward the
        reflection point (rad, map frame).
    """
    out = []
    for j, sp in enumerate(_get(click, "specular_paths", list, where)):
        at = f"{where}: specular_paths[{j}]"
        length = _num(_get(sp, "length", float, at), f"{at}: length")
        time = _num(_get(sp, "time", float, at), f"{at}: time")
        _check_time(time, t, length, c, f"{at}: time")
        point = _xy(_get(sp, "point", list, at), f"{at}: point")
        out.append(TruePath("reflection", time, _azimuth(centre, point), length, 1))
    return out


def nlos_angle_deg(vertices: np.ndarray, los: bool, edges: np.ndarray, faces) -> float:
    """How far past the shadow boundary the target lies, degrees.

    Out of view, the turning angle of the first-arrival path summed over its
    vertices (both edges of a two-corner path). In view, as
    :func:`nlosloc.bench.suites.event_truths` does: minus the turning angle
    of the shortest diffraction path (over one edge whose two legs are clear)
    when that is at most 90 degrees, else NaN.

    Parameters
    ----------
    vertices : (V, 2) array
        The first-arrival path, target first and array centre last, m.
    los : bool
    edges : (K, 2) array
        The scene's diffracting edges, m (:func:`scene_edges`).
    faces : tuple of (F, 2) arrays
        The scene's faces as segments ``a_i -> b_i``, m (:func:`scene_faces`).

    Returns
    -------
    float
        Degrees (NaN when no edge applies).
    """
    if not los:
        turns = [turn_angle_deg(*vertices[i - 1 : i + 2]) for i in range(1, len(vertices) - 1)]
        return float(sum(turns)) if turns else math.nan
    target, centre = vertices[0], vertices[-1]
    a, b = faces
    clear = [
        e
        for e in edges
        if not segment_blocked(target, e, a, b) and not segment_blocked(e, centre, a, b)
    ]
    if not clear:
        return math.nan
    e = min(clear, key=lambda e: np.hypot(*(e - target)) + np.hypot(*(centre - e)))
    angle = turn_angle_deg(centre, e, target)
    return -angle if angle <= 90.0 else math.nan


def scene_edges(scene: dict, where: str = "scene") -> np.ndarray:
    """The diffracting edges of a ``scenes.json`` scene: its walls' free corners.

    A wall is a rectangle ``[x0, x1, y0, y1]``; a side listed in
    ``continues_into_absorbing_layer`` has no end, so the corners on it do not
    diffract.

    Parameters
    ----------
    scene : dict
    where : str
        Names the scene in error messages.

    Returns
    -------
    (K, 2) array
        Metres, map frame.
    """
    out = []
    for x0, x1, y0, y1, cont in _walls(scene, where):
        for x, sx in ((x0, "-x"), (x1, "+x")):
            out += [(x, y) for y, sy in ((y0, "-y"), (y1, "+y")) if not {sx, sy} & cont]
    return np.array(out, dtype=float).reshape(-1, 2)


def scene_faces(scene: dict, where: str = "scene") -> tuple[np.ndarray, np.ndarray]:
    """The four faces of every wall of a scene as segments ``a_i -> b_i``.

    Parameters
    ----------
    scene : dict
    where : str

    Returns
    -------
    a, b : (4W, 2) arrays
        Metres, map frame.
    """
    a, b = [], []
    for x0, x1, y0, y1, _ in _walls(scene, where):
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        a += corners
        b += corners[1:] + corners[:1]
    return np.array(a, float).reshape(-1, 2), np.array(b, float).reshape(-1, 2)


def _walls(scene: dict, where: str) -> list[tuple[float, float, float, float, set[str]]]:
    """``(x0, x1, y0, y1, sides that continue)`` of every wall, validated."""
    out = []
    for i, wall in enumerate(_get(scene, "walls", list, where)):
        at = f"{where}: walls[{i}]"
        rect = _get(wall, "rect", list, at)
        if len(rect) != 4:
            raise DevSetError(f"{at}: rect: expected [x0, x1, y0, y1], got {rect!r}")
        x0, x1, y0, y1 = (_num(v, f"{at}: rect") for v in rect)
        if not (x0 < x1 and y0 < y1):
            raise DevSetError(f"{at}: rect: expected x0 < x1 and y0 < y1, got {rect!r}")
        cont = set(wall.get("continues_into_absorbing_layer", []))
        if not cont <= set(_SIDES):
            raise DevSetError(f"{at}: continues_into_absorbing_layer: expected sides of {_SIDES}")
        out.append((x0, x1, y0, y1, cont))
    return out


# ---------------------------------------------------------------------------
# small helpers


def _centre(click: dict, where: str) -> np.ndarray:
    """The array centre of a click: the position of its pose ``[x, y, yaw]``, m."""
    pose = _get(click, "pose", list, where)
    if len(pose) != 3:
        raise DevSetError(f"{where}: pose: expected [x, y, yaw], got {pose!r}")
    return _xy(pose[:2], f"{where}: pose")


def _vertices(click: dict, centre: np.ndarray, where: str) -> np.ndarray:
    """The first-arrival vertices, target first, the last replaced by the exact centre."""
    raw = _get(click, "first_arrival_vertices", list, where)
    if len(raw) < 2:
        raise DevSetError(f"{where}: first_arrival_vertices: expected at least two points")
    pts = np.array([_xy(p, f"{where}: first_arrival_vertices") for p in raw])
    pts[-1] = centre
    return pts


def _check_time(time: float, t: float, length: float, c: float, where: str) -> None:
    """Raise unless ``time`` is ``t + length / c`` (within :data:`TIME_TOL`)."""
    expected = t + length / c
    if abs(time - expected) > TIME_TOL:
        raise DevSetError(
            f"{where}: {time:.6f} s, expected t_emit + length / c = {expected:.6f} s "
            "(not on the session clock?)"
        )


def _azimuth(centre: np.ndarray, point: np.ndarray) -> float:
    """Direction from ``centre`` toward ``point``, rad in (-pi, pi], map frame."""
    d = np.asarray(point, float) - np.asarray(centre, float)
    return float(np.arctan2(d[1], d[0]))


def _get(obj, key: str, kind: type, where: str):
    """``obj[key]``, checked to be a ``kind`` (a float may be written as an int)."""
    if not isinstance(obj, dict):
        raise DevSetError(f"{where}: expected a JSON object, got {type(obj).__name__}")
    if key not in obj:
        raise DevSetError(f"{where}: missing key {key!r}")
    v = obj[key]
    kinds: tuple[type, ...] = (int, float) if kind is float else (kind,)
    if not isinstance(v, kinds) or (kind is not bool and isinstance(v, bool)):
        raise DevSetError(f"{where}: {key}: expected {kind.__name__}, got {v!r}")
    return v


def _num(v, where: str) -> float:
    """A finite number."""
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    if not ok:
        raise DevSetError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _xy(p, where: str) -> np.ndarray:
    """A plan point ``[x, y]``, m."""
    if not isinstance(p, list) or len(p) != 2:
        raise DevSetError(f"{where}: expected [x, y], got {p!r}")
    return np.array([_num(v, where) for v in p])
