"""The source wavelet of an event, windowed from the beam toward one of its arrivals.

An impulsive sound's wavelet is where the beam's Hilbert envelope stands above a
twentieth of its first strong peak; its first lobe is what lies before the
envelope turns up again from below half that peak (another arrival). Pure
functions of one beam ``(n,)``; :mod:`nlosloc.audio.multipath` fits copies of it.
"""

from __future__ import annotations

import numpy as np

from nlosloc.audio.onset import analytic_envelope, envelope_edge


def wavelet_window(
    y, fs: float, noise_sd: float, onset: float, max_len: float, lobe: bool
) -> tuple[int, int] | None:
    """Samples ``(i0, i1)`` of the beam ``y`` that hold the wavelet of the arrival at ``onset``.

    Around the envelope's first strong peak after the onset (the first local
    maximum reaching half the largest within ``max_len`` s), out to where the
    envelope falls to a twentieth of that peak (or to the noise) on either
    side; with ``lobe``, also where it turns up again from below half of it
    (another arrival). None when it does not fall within ``max_len`` s after
    the peak: not an impulsive sound.
    """
    y = np.asarray(y, dtype=float)
    n = len(y)
    a = int(max(np.floor(onset) - round(0.5e-3 * fs), 0))
    b = int(min(a + round(max_len * fs), n))
    env = analytic_envelope(y)
    e = env[a:b]
    if len(e) < 8:
        return None
    pk = np.flatnonzero((e[1:-1] >= e[:-2]) & (e[1:-1] >= e[2:]) & (e[1:-1] >= 0.5 * e.max())) + 1
    ip = a + (int(pk[0]) if len(pk) else int(np.argmax(e)))
    low = max(0.05 * env[ip], 3 * noise_sd)
    i0 = ip
    lo_lim = max(ip - int(round(max_len * fs)), 0)
    while i0 > lo_lim and env[i0] >= low and not (lobe and _turns(env, i0, -1, ip)):
        i0 -= 1
    hi_lim = min(ip + int(round(max_len * fs)), n - 1)
    i1 = ip
    while i1 < hi_lim and env[i1] >= low and not (lobe and _turns(env, i1, 1, ip)):
        i1 += 1
    if env[i1] >= low and not lobe:
        return None
    return i0, i1 + 1


def _turns(env, j: int, step: int, ip: int) -> bool:
    """Whether the envelope at ``j``, below half its peak at ``ip``, rises again going on."""
    return bool(env[j] < 0.5 * env[ip] and env[j + step] > env[j])


def tapered(y, i0: int, i1: int, fs: float) -> np.ndarray:
    """``y[i0:i1]`` with raised-cosine ends of a quarter millisecond."""
    w = np.array(y[i0:i1], dtype=float)
    q = min(max(int(round(0.25e-3 * fs)), 2), len(w) // 4)
    if q > 0:
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(q) / q)
        w[:q] *= ramp
        w[-q:] *= ramp[::-1]
    return w


def envelope_origin(w: np.ndarray, noise_sd: float) -> float:
    """The wavelet's time origin, samples: its envelope edge (:func:`.onset.envelope_edge`)."""
    if len(w) < 8:
        return float("nan")
    # (the window starts before the arrival: the search for the first strong lobe starts there)
    return float(envelope_edge(w, 0.0, noise_sd, len(w)))
