"""Interleaved PCM bytes to samples: the encodings of ``audio_common_msgs/AudioInfo``.

``sample_format`` names follow GStreamer's (as ``audio_capture`` publishes them):
``S16LE``, ``S24LE``, ``S32LE``, ``F32LE``, ``F64LE``, ``U8``, ``S8`` and the big-endian
``...BE``; ``S24_32LE`` is 24-bit samples in 32-bit words. Integers are scaled to
full scale 1.0.
"""

from __future__ import annotations

import re

import numpy as np


def sample_width(sample_format: str) -> int:
    """Bytes per sample of ``sample_format``; ValueError naming it if unknown."""
    return _parse(sample_format)[1]


def _parse(fmt: str) -> tuple[str, int, str, int]:
    """``(kind, bytes, byteorder, bits)``: kind ``s``, ``u`` or ``f``."""
    m = re.fullmatch(r"([SUF])(\d+)(?:_(\d+))?(LE|BE)?", fmt.strip().upper())
    if m is None:
        raise ValueError(f"sample format {fmt!r}: expected e.g. S16LE, S24LE, S32LE, F32LE, U8")
    kind, bits, word, order = m.group(1).lower(), int(m.group(2)), m.group(3), m.group(4)
    width = int(word or bits) // 8
    if bits not in (8, 16, 24, 32, 64) or width * 8 < bits or width not in (1, 2, 3, 4, 8):
        raise ValueError(f"sample format {fmt!r}: unsupported width")
    if kind == "f" and bits not in (32, 64):
        raise ValueError(f"sample format {fmt!r}: floats are 32 or 64 bits")
    if width > 1 and order is None:
        raise ValueError(f"sample format {fmt!r}: give the byte order (LE or BE)")
    return kind, width, "<" if order != "BE" else ">", bits


def decode_pcm(data: bytes, channels: int, sample_format: str) -> np.ndarray:
    """Interleaved PCM to ``(frames, channels)`` float32, full scale 1.0.

    Parameters
    ----------
    data : bytes
        A whole number of frames (``channels * width`` bytes each).
    channels : int
    sample_format : str

    Raises
    ------
    ValueError
        On an unknown format or a partial frame.
    """
    kind, width, order, bits = _parse(sample_format)
    frame = channels * width
    if channels < 1 or len(data) % frame:
        raise ValueError(
            f"{len(data)} bytes is not a whole number of {channels}-channel {sample_format} frames"
        )
    raw = np.frombuffer(data, dtype=np.uint8)
    if kind == "f":
        x = raw.view(np.dtype(f"{order}f{width}")).astype(np.float32)
    elif width == 3:
        b = raw.reshape(-1, 3).astype(np.int32)
        lo, hi = (b[:, 0], b[:, 2]) if order == "<" else (b[:, 2], b[:, 0])
        v = lo | (b[:, 1] << 8) | (hi << 16)
        v = np.where(v & 0x800000, v - (1 << 24), v) if kind == "s" else v
        x = v.astype(np.float32) / float(1 << 23)
    else:
        ints = raw.view(np.dtype(f"{order}{'i' if kind == 's' else 'u'}{width}"))
        if kind == "u":  # offset binary: mid-scale is zero
            ints = ints.astype(np.int64) - (1 << (8 * width - 1))
        elif bits < 8 * width:  # e.g. S24_32LE: the value in the low bits, sign-extended
            shift = 8 * width - bits
            ints = (ints.astype(np.int64) << shift) >> shift
        scale = float(1 << (bits - 1))
        x = (np.asarray(ints, dtype=np.float64) / scale).astype(np.float32)
    return x.reshape(-1, channels)


def encode_pcm(x: np.ndarray, sample_format: str) -> bytes:
    """``(frames, channels)`` floats (full scale 1.0) to interleaved PCM (clipped).

    The inverse of :func:`decode_pcm` up to quantization; used to write test bags.
    """
    kind, width, order, bits = _parse(sample_format)
    a = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    if kind == "f":
        return a.astype(np.dtype(f"{order}f{width}")).tobytes()
    full = float(1 << (bits - 1))
    v = np.clip(np.round(a * full), -full, full - 1).astype(np.int64)
    if kind == "u":
        v = v + (1 << (8 * width - 1))
    if width == 3:
        v = v & 0xFFFFFF
        b = np.stack([(v >> 0) & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF], axis=-1)
        if order == ">":
            b = b[..., ::-1]
        return b.astype(np.uint8).tobytes()
    code = "i" if kind == "s" else "u"
    return v.astype(np.dtype(f"{order}{code}{width}")).tobytes()
