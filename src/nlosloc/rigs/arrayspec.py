"""The microphone array an importer is told of: a board preset or a file.

``--array`` takes a board's name (:mod:`nlosloc.boards`), a session-style TOML file
with an ``[array]`` table (``positions``, optional ``channels`` and ``pose``), an
ODAS configuration (``.cfg``) or a pyroomacoustics matrix (``.npy``, ``(2|3, M)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nlosloc._toml import tomllib
from nlosloc.boards import boards, from_odas, from_pyroomacoustics
from nlosloc.errors import SessionError


@dataclass(frozen=True)
class ArraySpec:
    """Microphones in the array's frame, their stream channels and the array's mount.

    Attributes
    ----------
    positions : (M, 3) array
        m, the array's frame.
    channels : tuple of int or None
        The stream's channel (1-based) of each microphone; None: ``1..M``.
    file_channels : int or None
        The stream's channel count the map is for (a board's), if known.
    mount : (6,) array
        ``[x, y, z, roll, pitch, yaw]`` of the array's frame on the base.
    name : str
    """

    positions: np.ndarray
    channels: tuple[int, ...] | None = None
    file_channels: int | None = None
    mount: np.ndarray = field(default_factory=lambda: np.zeros(6))
    name: str = "array"

    def resolve(self, n_stream: int, where: str) -> tuple[np.ndarray, list[int]]:
        """Positions and the stream channels (1-based) of a stream of ``n_stream`` channels.

        A board's map applies to its full stream; a stream of exactly one channel per
        microphone (a driver that publishes the raw microphones alone, as
        respeaker_ros's ``audio_raw``) is in microphone order.
        """
        m = len(self.positions)
        if self.channels is not None and (
            self.file_channels in (None, n_stream) and max(self.channels) <= n_stream
        ):
            return self.positions, list(self.channels)
        if n_stream == m:
            return self.positions, list(range(1, m + 1))
        raise SessionError(
            f"{where}: the audio has {n_stream} channels; {self.name} has {m} microphones"
            + (
                f" on channels {list(self.channels)} of a {self.file_channels}-channel stream"
                if self.channels
                else ""
            )
            + ": give --channels"
        )


def array_spec(spec: str, channels=None, mount=None) -> ArraySpec:
    """An :class:`ArraySpec` from ``--array`` (a board's name or a file) and ``--channels``."""
    table = boards()
    if spec in table:
        b = table[spec]
        out = ArraySpec(b.positions, b.channels, b.file_channels, name=spec)
    else:
        p = Path(spec)
        if not p.is_file():
            raise SessionError(f"--array {spec!r}: neither a board ({', '.join(table)}) nor a file")
        out = _from_file(p)
    if channels is not None:
        ch = tuple(int(c) for c in channels)
        if len(ch) != len(out.positions) or min(ch) < 1 or len(set(ch)) != len(ch):
            raise SessionError(
                f"--channels: expected {len(out.positions)} distinct channels from 1, "
                f"got {list(ch)}"
            )
        out = ArraySpec(out.positions, ch, None, out.mount, out.name)
    if mount is not None:
        out = ArraySpec(out.positions, out.channels, out.file_channels, np.asarray(mount), out.name)
    return out


def _from_file(p: Path) -> ArraySpec:
    try:
        if p.suffix == ".npy":
            pos = from_pyroomacoustics(np.load(p, allow_pickle=False))
            return ArraySpec(pos, name=p.name)
        text = p.read_text(encoding="utf-8")
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise SessionError(f"{p}: {e}") from None
    if p.suffix == ".cfg":
        try:
            pos, ch, n = from_odas(text, str(p))
        except ValueError as e:
            raise SessionError(str(e)) from None
        return ArraySpec(pos, tuple(ch), n, name=p.name)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SessionError(f"{p}: malformed TOML: {e}") from None
    arr = data.get("array")
    if not isinstance(arr, dict) or "positions" not in arr:
        raise SessionError(f"{p}: expected an [array] table with positions")
    try:
        pos = np.array(arr["positions"], dtype=float).reshape(-1, 3)
    except (TypeError, ValueError):
        raise SessionError(f"{p}: array.positions: expected a list of [x, y, z]") from None
    ch = arr.get("channels")
    mount = np.zeros(6)
    if "pose" in arr:
        pose = arr["pose"]
        mount = np.array([*pose.get("xyz", [0, 0, 0]), *pose.get("rpy", [0, 0, 0])], dtype=float)
    return ArraySpec(pos, None if ch is None else tuple(int(c) for c in ch), None, mount, p.name)
