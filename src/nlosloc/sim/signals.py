"""Source signals: the built-in impulsive pulses.

Each pulse starts at sample 0 (the emission time) and is normalised to a
peak of 1; the simulator scales it by the source level (Pa at 1 m).
"""

from __future__ import annotations

import numpy as np


def clicker_pulse(fs: float) -> np.ndarray:
    """A mechanical clicker: a sharp attack exciting three damped resonances.

    Resonances at 2.3, 4.1 and 6.4 kHz with decay times of 0.5, 0.35 and
    0.25 ms, a 50 µs raised-cosine attack; 4 ms long. 90 % of its energy lies
    between 0.5 and 9 kHz (half of it below 2.3 kHz).

    Parameters
    ----------
    fs : float
        Sample rate, Hz.

    Returns
    -------
    numpy.ndarray
        ``(N,)`` pulse, peak 1.
    """
    t = np.arange(int(round(0.004 * fs))) / fs
    x = np.zeros_like(t)
    for f, tau, a in ((2300.0, 5e-4, 1.0), (4100.0, 3.5e-4, 0.8), (6400.0, 2.5e-4, 0.6)):
        x += a * np.sin(2 * np.pi * f * t) * np.exp(-t / tau)
    attack = np.clip(t / 5e-5, 0.0, 1.0)
    x *= 0.5 - 0.5 * np.cos(np.pi * attack)
    return x / np.max(np.abs(x))


def ricker_pulse(fs: float, frequency: float) -> np.ndarray:
    """Ricker (Mexican-hat) wavelet of peak frequency ``frequency`` (Hz), causal.

    (1 - 2 pi^2 f^2 t^2) exp(-pi^2 f^2 t^2), delayed by 1.5 / f so that it
    starts at zero; its band is roughly 0.2 f to 2.5 f.
    """
    t0 = 1.5 / frequency
    t = np.arange(int(np.ceil(2 * t0 * fs)) + 1) / fs - t0
    a = (np.pi * frequency * t) ** 2
    x = (1 - 2 * a) * np.exp(-a)
    return x / np.max(np.abs(x))


def gabor_pulse(fs: float, frequency: float, cycles: float) -> np.ndarray:
    """Gaussian-windowed cosine: centre ``frequency`` (Hz), ``cycles`` periods (±2 sigma).

    Its -20 dB bandwidth is about 2.4 f / cycles; for instance 1 kHz and 2
    cycles gives a pulse band-limited to about 2.2 kHz.
    """
    sigma = cycles / (4.0 * frequency)
    t0 = 4.0 * sigma
    t = np.arange(int(np.ceil(2 * t0 * fs)) + 1) / fs - t0
    x = np.cos(2 * np.pi * frequency * t) * np.exp(-0.5 * (t / sigma) ** 2)
    return x / np.max(np.abs(x))
