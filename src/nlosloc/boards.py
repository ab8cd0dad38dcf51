"""Commodity microphone boards: true geometries, channel orders, and their exchange formats.

The table (``boards.toml`` beside this module) gives, for each board, its
microphones' positions in the board's frame (metres, in the order of the recorded
channels they sit on), the recorded stream's channel of each (1-based, as ODAS's
``mapping.map``) and how many channels the stream has; each entry cites where its
numbers were read. :func:`array_table` writes a session's ``[array]`` table from a
board; :func:`from_odas` and :func:`to_odas` read and write the ``mics`` and
``mapping`` blocks of an ODAS configuration; :func:`from_pyroomacoustics` and
:func:`to_pyroomacoustics` the ``(dim, M)`` matrix pyroomacoustics' arrays take.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources

import numpy as np

from nlosloc._toml import tomllib


@dataclass(frozen=True)
class Board:
    """One microphone board.

    Attributes
    ----------
    name : str
        Preset name (``respeaker-usb``).
    title : str
    positions : (M, 3) array
        Microphone positions in the board's frame, metres, in ``channels`` order.
    channels : tuple of int
        The stream's channel (1-based) of each microphone.
    file_channels : int
        Channels in the board's recording.
    sample_rate : float
        Its usual rate, Hz.
    source : str
        Where the numbers come from.
    notes : str
    """

    name: str
    title: str
    positions: np.ndarray
    channels: tuple[int, ...]
    file_channels: int
    sample_rate: float
    source: str
    notes: str = ""

    @property
    def aperture(self) -> float:
        """Largest distance between two microphones in plan, m."""
        p = self.positions[:, :2]
        return float(np.max(np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))))


def boards() -> dict[str, Board]:
    """Every board of the table, by name (read from the package's ``boards.toml``)."""
    text = resources.files("nlosloc").joinpath("boards.toml").read_text(encoding="utf-8")
    out = {}
    for name, t in tomllib.loads(text).items():
        pos = np.array(t["positions"], dtype=float).reshape(-1, 3)
        ch = tuple(int(c) for c in t["channels"])
        if len(ch) != len(pos) or max(ch) > int(t["file_channels"]):
            raise ValueError(f"boards.toml: [{name}]: channels and positions disagree")
        out[name] = Board(
            name=name,
            title=str(t["title"]),
            positions=pos,
            channels=ch,
            file_channels=int(t["file_channels"]),
            sample_rate=float(t["sample_rate"]),
            source=str(t["source"]),
            notes=str(t.get("notes", "")),
        )
    return out


def board(name: str) -> Board:
    """The board called ``name``; ValueError naming the known ones otherwise."""
    table = boards()
    if name not in table:
        raise ValueError(f"array preset: expected one of {', '.join(table)}, got {name!r}")
    return table[name]


def array_table(positions, channels=None, pose=None) -> str:
    """A session's ``[array]`` table (format 2) as TOML text.

    Parameters
    ----------
    positions : (M, 3) array_like
        Metres, in the array's frame.
    channels : sequence of int, optional
        The file's channel (1-based) of each microphone.
    pose : (6,) array_like, optional
        ``[x, y, z, roll, pitch, yaw]`` of the array's frame on the robot, m, rad.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    rows = ",\n  ".join("[" + ", ".join(f"{v:.6g}" for v in r) + "]" for r in p)
    lines = ["[array]", f"positions = [\n  {rows},\n]"]
    if channels is not None:
        lines.append(f"channels = [{', '.join(str(int(c)) for c in channels)}]")
    if pose is not None:
        m = [float(v) for v in np.asarray(pose, dtype=float)]
        lines.append(
            f"pose = {{xyz = [{', '.join(f'{v:.6g}' for v in m[:3])}], "
            f"rpy = [{', '.join(f'{v:.6g}' for v in m[3:])}]}}"
        )
    return "\n".join(lines) + "\n"


def _strip_comments(text: str) -> str:
    """Libconfig text without ``#``, ``//`` and ``/* */`` comments (strings left alone)."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r'("(?:[^"\\]|\\.)*")|(#|//)[^\n]*', lambda m: m.group(1) or "", text)


def _block(text: str, key: str, where: str) -> str:
    """The balanced ``( ... )`` list after ``key =`` or ``key:``."""
    m = re.search(rf"\b{key}\s*[:=]\s*\(", text)
    if m is None:
        raise ValueError(f"{where}: no '{key}' list")
    depth, i = 1, m.end()
    while depth and i < len(text):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        i += 1
    if depth:
        raise ValueError(f"{where}: unbalanced parentheses in '{key}'")
    return text[m.end() : i - 1]


def _numbers(s: str, where: str) -> list[float]:
    try:
        return [float(v) for v in s.replace(" ", "").split(",") if v]
    except ValueError:
        raise ValueError(f"{where}: expected numbers, got {s.strip()[:60]!r}") from None


def from_odas(text: str, where: str = "ODAS configuration"):
    """Microphones and channel map from an ODAS configuration (libconfig text).

    Reads the ``mics`` list's ``mu = (x, y, z)`` of each microphone, the
    ``mapping.map`` list (1-based channels of the raw stream, one per microphone)
    and ``raw.nChannels``.

    Returns
    -------
    positions : (M, 3) array
        Metres, the configuration's frame.
    channels : list of int
        1-based, one per microphone (``1..M`` when the file has no map).
    n_channels : int or None
        The raw stream's channel count, if given.

    Raises
    ------
    ValueError
        Naming ``where`` and what is missing or malformed.
    """
    text = _strip_comments(text)
    mics = _block(text, "mics", where)
    mus = re.findall(r"\bmu\s*=\s*\(([^)]*)\)", mics)
    if not mus:
        raise ValueError(f"{where}: the 'mics' list has no 'mu = (x, y, z)'")
    pos = []
    for k, mu in enumerate(mus):
        v = _numbers(mu, f"{where}: microphone {k + 1} mu")
        if len(v) != 3:
            raise ValueError(f"{where}: microphone {k + 1}: mu has {len(v)} values, expected 3")
        pos.append(v)
    try:
        chans = [int(c) for c in _numbers(_block(text, "map", where), f"{where}: map")]
    except ValueError as e:
        if "no 'map' list" not in str(e):
            raise
        chans = list(range(1, len(pos) + 1))
    if len(chans) != len(pos):
        raise ValueError(f"{where}: map has {len(chans)} channels for {len(pos)} microphones")
    n = re.search(r"\bnChannels\s*=\s*(\d+)", text)
    return np.array(pos, dtype=float), chans, (int(n.group(1)) if n else None)


def to_odas(positions, channels=None, n_channels=None) -> str:
    """The ``raw.nChannels``, ``mapping`` and ``general.mics`` blocks of an ODAS configuration.

    Parameters
    ----------
    positions : (M, 3) array_like
        Metres.
    channels : sequence of int, optional
        1-based raw channel of each microphone (default ``1..M``).
    n_channels : int, optional
        The raw stream's channels (default: the largest of ``channels``).

    Returns
    -------
    str
        libconfig text that :func:`from_odas` reads back to the same numbers.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    ch = list(range(1, len(p) + 1)) if channels is None else [int(c) for c in channels]
    n = max(ch) if n_channels is None else int(n_channels)
    mics = ",\n".join(
        "        {\n"
        f"            mu = ( {', '.join(f'{v:+.6f}' for v in r)} );\n"
        "            sigma2 = ( +0.000, +0.000, +0.000, +0.000, +0.000, +0.000, "
        "+0.000, +0.000, +0.000 );\n"
        "            direction = ( +0.000, +0.000, +1.000 );\n"
        "            angle = ( 80.0, 100.0 );\n"
        "        }"
        for r in p
    )
    return (
        f"raw:\n{{\n    nChannels = {n};\n}}\n\n"
        f"mapping:\n{{\n    map: ({', '.join(str(c) for c in ch)});\n}}\n\n"
        f"general:\n{{\n    mics = (\n{mics}\n    );\n}};\n"
    )


def from_pyroomacoustics(R) -> np.ndarray:
    """Positions ``(M, 3)`` from pyroomacoustics' ``(2, M)`` or ``(3, M)`` matrix, m.

    A planar ``(2, M)`` matrix lies at height 0.
    """
    R = np.asarray(R, dtype=float)
    if R.ndim != 2 or R.shape[0] not in (2, 3) or R.shape[1] < 1:
        raise ValueError(f"pyroomacoustics array: want a (2, M) or (3, M) matrix, not {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError("pyroomacoustics array: NaN or inf position")
    return np.vstack([R, np.zeros((1, R.shape[1]))]).T if R.shape[0] == 2 else R.T.copy()


def to_pyroomacoustics(positions) -> np.ndarray:
    """Pyroomacoustics' ``(3, M)`` matrix from positions ``(M, 3)``, m."""
    return np.asarray(positions, dtype=float).reshape(-1, 3).T.copy()
