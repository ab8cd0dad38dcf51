"""Cramér–Rao bounds for the benchmarks (formulas in shared/reference/physics-notes.md)."""

from __future__ import annotations

import numpy as np


def crb_azimuth_uca(
    n_mics: int, radius: float, snr: float, duration: float, f1: float, f2: float, c: float
) -> float:
    """Lower bound on the azimuth standard deviation of a uniform circular array, rad.

    Wideband, in-plane source, flat band f1..f2:

        sigma_phi^2 >= 3 / (M rho T (2 pi r / c)^2 (f2^3 - f1^3))

    Parameters
    ----------
    n_mics : int
        M.
    radius : float
        r, metres.
    snr : float
        rho, per-channel SNR as a power ratio (not dB).
    duration : float
        T, observation time, s.
    f1, f2 : float
        Band, Hz.
    c : float
        m/s.
    """
    var = 3.0 / (n_mics * snr * duration * (2 * np.pi * radius / c) ** 2 * (f2**3 - f1**3))
    return float(np.sqrt(var))


def crb_tdoa(snr: float, duration: float, f1: float, f2: float) -> float:
    """Lower bound on a time-difference standard deviation (Knapp & Carter 1976), s.

    var(D) >= 3 (1 + 2 rho) / (8 pi^2 T rho^2 (f2^3 - f1^3))
    """
    return float(np.sqrt(3 * (1 + 2 * snr) / (8 * np.pi**2 * duration * snr**2 * (f2**3 - f1**3))))
