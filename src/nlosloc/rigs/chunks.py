"""Audio chunks on one clock: the first sample's time, and the chunks a driver dropped.

A ROS audio driver publishes the recording in chunks; ``AudioDataStamped``
stamps each with its capture time, ``AudioData`` has no header and only the
bag's receive time tells when it came. Either time is the chunk's true time
plus a delay ``d_k >= d_min`` (the driver's buffering, the transport). With
``e_k`` samples published before chunk ``k`` ends and ``fs`` the rate, the
offset ``o_k = time_k - e_k / fs`` is the recording's start plus ``d_k``
(receive times; capture stamps have ``e_k`` the samples before the chunk's
start). A dropped chunk of ``D`` samples raises every later offset by ``D / fs``.
The least offset from chunk ``k`` on, ``m_k = min_{j >= k} o_j``, is a
non-decreasing staircase: its steps larger than half a chunk are drops (jitter
moves it by no more than the spread of the delays), and ``m_0`` is the start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gap:
    """Samples missing before a chunk.

    Attributes
    ----------
    index : int
        Sample index (in the assembled recording) where the gap starts.
    samples : int
        How many samples are missing (filled with zeros).
    time : float
        Its time on the session clock, s.
    """

    index: int
    samples: int
    time: float


def assemble(chunks, times, fs: float, stamped: bool, max_gap: float = 60.0):
    """Join audio chunks into one recording, with zeros where chunks were dropped.

    Parameters
    ----------
    chunks : list of (n_k, C) arrays
        In publishing order.
    times : (K,) array
        Each chunk's time, s: its capture stamp (``stamped``: the time of its first
        sample) or its receive time (the time of its last sample, plus delay).
    fs : float
        Sample rate, Hz.
    stamped : bool
    max_gap : float
        Largest gap, s, that is filled; a longer one is an error (a recording
        stopped and restarted is two sessions).

    Returns
    -------
    audio : (N, C) float32 array
    start : float
        Time of sample 0, s (receive times: late by the least delay ``d_min``).
    gaps : list of Gap

    Raises
    ------
    ValueError
        Without chunks, or for a gap beyond ``max_gap``.
    """
    if not chunks:
        raise ValueError("no audio chunks")
    n = np.array([len(c) for c in chunks], dtype=np.int64)
    t = np.asarray(times, dtype=float)
    before = np.concatenate([[0], np.cumsum(n)[:-1]])
    e = before if stamped else before + n
    o = t - e / fs
    m = np.minimum.accumulate(o[::-1])[::-1]
    step = np.diff(m)
    chunk = float(np.median(n))
    drops = np.flatnonzero(step > 0.5 * chunk / fs) + 1
    missing = np.zeros(len(chunks), dtype=np.int64)
    for k in (int(i) for i in drops):
        d = float(step[k - 1]) * fs
        if d > max_gap * fs:
            raise ValueError(
                f"audio: a gap of {d / fs:.3g} s before chunk {k} (at most {max_gap:g} s are "
                "filled: a recording stopped and restarted is two sessions)"
            )
        missing[k] = int(round(d / chunk)) * int(chunk) if chunk > 0 else int(round(d))
    start = float(m[0])
    out = np.zeros((int(n.sum() + missing.sum()), chunks[0].shape[1]), dtype=np.float32)
    pos = 0
    gaps = []
    for k, c in enumerate(chunks):
        if missing[k]:
            gaps.append(Gap(pos, int(missing[k]), start + pos / fs))
            pos += int(missing[k])
        out[pos : pos + len(c)] = c
        pos += len(c)
    return out, start, gaps
