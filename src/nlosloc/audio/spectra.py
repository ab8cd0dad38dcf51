"""Spectra of arrivals and the diffraction loss (the paper's eq. 5).

    L_d = integral over the band of [M_r(f) - M_d(f)] df                 (eq. 5)

with M_d and M_r the magnitude spectra (dB) of the first-arrival diffraction
and of the first-arrival reflection. The paper assumes a lossless specular
reflection; where the geometry gives the two path lengths, the spherical
spreading difference 20 log10(L_r / L_d) is added back so that only the
diffraction's own loss remains.
"""

from __future__ import annotations

import numpy as np


def diffraction_loss(diffracted, reflected, spreading_db: float = 0.0, mean: bool = False) -> float:
    """Diffraction loss between two arrivals (eq. 5).

    Parameters
    ----------
    diffracted, reflected : Arrival
        With ``freqs`` (Hz) and ``spectrum_db`` on the same bins.
    spreading_db : float
        20 log10(L_r / L_d) when the path lengths are known, else 0, dB.
    mean : bool
        Return the band average (dB) instead of the integral (dB·Hz).

    Returns
    -------
    float
        dB·Hz (or dB with ``mean``); positive when the diffraction lost more.
    """
    f = diffracted.freqs
    if len(f) < 2 or not np.array_equal(f, reflected.freqs):
        raise ValueError("arrivals' spectra must share at least two frequency bins")
    diff = (reflected.spectrum_db + spreading_db) - diffracted.spectrum_db
    integral = float(np.trapezoid(diff, f))
    return integral / float(f[-1] - f[0]) if mean else integral


def arrival_spectrum(y: np.ndarray, fs: float, band, length: int, nfft: int = 1024):
    """Magnitude spectrum of an arrival's beam over its first ``length`` samples, in the band.

    The window's last quarter is a half Hann taper (its start is the arrival's
    onset, which must not be faded). Returns ``(freqs, spectrum_db)``: Hz and
    dB of the ``nfft``-point FFT's bins within ``band``.
    """
    sw = min(int(length), len(y))
    taper = np.ones(sw)
    q = max(sw // 4, 1)
    taper[-q:] = np.hanning(2 * q)[q:]
    spec = np.abs(np.fft.rfft(np.asarray(y[:sw], dtype=float) * taper, nfft))
    freqs = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (freqs >= band[0]) & (freqs <= band[1])
    return freqs[sel], 20 * np.log10(np.maximum(spec[sel], 1e-30))
