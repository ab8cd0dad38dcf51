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
