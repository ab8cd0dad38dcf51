"""Onsets of an arrival on its beam: the AIC split and the leading edge.

The Akaike criterion finds where noise turns into signal (Maeda 1985; Sleeman
& van Eck 1999), refined by a parabola; the leading edge of the first strong
peak then times the arrival (a fraction of that peak, interpolated).
"""

from __future__ import annotations

import numpy as np


def leading_edge(y: np.ndarray, coarse: float, noise_sd: float, span: int, frac: float = 0.25):
    """Onset as the crossing of a fraction of the first peak on the arrival's leading edge.

    The AIC pick is robust to noise but, on a band-limited signal with a high
    SNR, falls on the first rise of the pre-ringing; the leading edge of the
    first strong peak does not. The first local maximum of |y| after the
    coarse pick that reaches half the largest within ``span`` samples is the
    first peak; the onset is where |y|, going back from it, first falls below
    ``frac`` of it (or below 3 noise standard deviations, whichever is higher),
    linearly interpolated.

    Parameters
    ----------
    y : (n,) array
    coarse : float
        Coarse onset (e.g. from :func:`aic_onset`), samples.
    noise_sd : float
        Noise standard deviation of ``y``.
    span : int
        Samples after the coarse onset searched for the first peak.
    frac : float
        Fraction of the first peak that marks the onset.

    Returns
    -------
    float
        Onset, fractional samples; ``coarse`` when no clear peak is found.
    """
    a = np.abs(np.asarray(y, dtype=float))
    i0 = max(int(np.floor(coarse)) - 4, 1)
    i1 = min(int(np.ceil(coarse)) + span, len(a) - 1)
    if i1 - i0 < 3:
        return float(coarse)
    top = a[i0:i1].max()
    mid = a[i0:i1]
    peaks = np.flatnonzero(
        (mid >= a[i0 - 1 : i1 - 1]) & (mid >= a[i0 + 1 : i1 + 1]) & (mid >= 0.5 * top)
    )
    if not len(peaks):
        return float(coarse)
    ip = i0 + int(peaks[0])
    thr = max(frac * a[ip], 3.0 * noise_sd)
    if a[ip] < thr:
        return float(coarse)  # the peak is within the noise: no edge to time
    j = ip
    while j > 0 and a[j] >= thr:
        j -= 1
    if a[j] >= thr:
        return float(coarse)
    # interpolate the crossing between samples j and j + 1 (within them)
    rise = a[j + 1] - a[j]
    return float(j + (np.clip((thr - a[j]) / rise, 0.0, 1.0) if rise > 0 else 1.0))


def aic_onset(y: np.ndarray) -> float:
    """Akaike-criterion onset of a signal: the split that best separates noise from signal.

    AIC(k) = k log var(y[:k]) + (N - k - 1) log var(y[k:]) (Maeda 1985); the
    minimum is refined by a parabola through its neighbours. Returns a
    fractional sample index.
    """
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n < 8:
        return 0.0
    c1 = np.cumsum(y)
    c2 = np.cumsum(y * y)
    k = np.arange(2, n - 2)
    v1 = c2[k - 1] / k - (c1[k - 1] / k) ** 2
    r = n - k
    v2 = (c2[-1] - c2[k - 1]) / r - ((c1[-1] - c1[k - 1]) / r) ** 2
    tiny = 1e-30 * max(c2[-1] / n, 1e-300)
    aic = k * np.log(np.maximum(v1, tiny)) + (r - 1) * np.log(np.maximum(v2, tiny))
    i = int(np.argmin(aic))
    if 0 < i < len(aic) - 1:
        a, b, cc = aic[i - 1], aic[i], aic[i + 1]
        den = a - 2 * b + cc
        off = 0.5 * (a - cc) / den if den > 0 else 0.0
        return float(k[i] + np.clip(off, -0.5, 0.5))
    return float(k[i])


def envelope_edge(y: np.ndarray, coarse: float, noise_sd: float, span: int, frac: float = 0.5):
    """Onset as the leading edge of the arrival's Hilbert envelope (:func:`leading_edge` on it).

    Edge diffraction turns a pulse's phase by a near-constant angle (-45 degrees
    deep in the shadow: Keller's coefficient goes as e^{-j pi / 4} / sqrt(k)) and
    tilts its spectrum by f^{-1/2}. A constant phase rotation leaves the analytic
    envelope |y + j H{y}| unchanged, where it reshapes the peaks of y itself: a
    diffracted Ricker's pre-lobe grows to 0.5-0.7 of its main lobe, and the
    leading edge of |y| jumps to it, 0.3-0.45 ms early at 1-1.5 kHz. On the
    envelope a direct, a specular and a diffracted copy of one pulse are timed
    alike (within 0.015 ms for a 1-1.5 kHz Ricker and the clicker, 0.07 ms for a
    2-cycle 1 kHz Gabor, 5-100 degrees into the shadow: tests/test_audio_fast.py),
    whatever the pulse's shape, so the delays between arrivals are unbiased.

    Parameters
    ----------
    y : (n,) array
        The beam toward the arrival.
    coarse : float
        Coarse onset (e.g. from :func:`aic_onset`), samples.
    noise_sd : float
        Noise standard deviation of ``y`` (that of its envelope is the same order).
    span : int
        Samples after the coarse onset searched for the envelope's first strong peak.
    frac : float
        Fraction of that peak that marks the onset.

    Returns
    -------
    float
        Onset, fractional samples; ``coarse`` when no clear peak is found.
    """
    return leading_edge(analytic_envelope(y), coarse, noise_sd, span, frac)


def analytic_envelope(y: np.ndarray) -> np.ndarray:
    """|y + j H{y}|, zero-padded so that the transform's wrap-around stays off ``y``."""
    from scipy.signal import hilbert

    y = np.asarray(y, dtype=float)
    n = len(y)
    return np.abs(hilbert(np.concatenate([np.zeros(n), y, np.zeros(n)])))[n : 2 * n]
