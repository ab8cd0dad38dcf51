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


def _bandpass(x: np.ndarray, fs: float, f_lo: float, f_hi: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth band-pass (``order`` per pass), clipped below Nyquist."""
    from scipy.signal import butter, sosfiltfilt

    f_hi = min(f_hi, 0.45 * fs)
    sos = butter(order, [f_lo, f_hi], btype="bandpass", fs=fs, output="sos")
    return sosfiltfilt(sos, x)


def voice_pulse(fs: float, f0: float = 180.0, duration: float = 0.25, seed: int = 0) -> np.ndarray:
    """A voiced call ("here!") in the telephone band, 300–3400 Hz.

    A glottal pulse train at ``f0`` Hz (with 2 % jitter) through three vowel
    formants (700, 1200 and 2600 Hz, bandwidths 110, 120 and 160 Hz, an /a/ as
    in Peterson & Barney 1952), a 10 ms attack and a 40 ms release, band-passed
    to 300–3400 Hz. Not impulsive: its onset is the attack of the vowel.

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    f0 : float
        Fundamental, Hz.
    duration : float
        s.
    seed : int
        Seed of the jitter.

    Returns
    -------
    numpy.ndarray
        ``(N,)`` signal, peak 1, starting at sample 0 (silence before the attack
        is nil: the first sample is the emission).
    """
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    n = int(round(duration * fs))
    x = np.zeros(n)
    t = 0.0
    while t < duration:
        x[int(t * fs)] = 1.0
        t += (1.0 + 0.02 * rng.standard_normal()) / f0
    for f, bw in ((700.0, 110.0), (1200.0, 120.0), (2600.0, 160.0)):
        r = np.exp(-np.pi * bw / fs)  # two-pole resonator, Klatt 1980, eq. (1)
        x = lfilter([1.0 - r], [1.0, -2.0 * r * np.cos(2 * np.pi * f / fs), r * r], x)
    tt = np.arange(n) / fs
    env = np.clip(tt / 0.01, 0, 1) * np.clip((duration - tt) / 0.04, 0, 1)
    y = _bandpass(x, fs, 300.0, 3400.0) * env  # the envelope after: no sound before emission
    return y / np.max(np.abs(y))


def clap_pulse(fs: float, seed: int = 0) -> np.ndarray:
    """A hand clap: a noise burst with a sub-millisecond attack and a 6 ms decay.

    Band-passed to 0.4–6 kHz with its energy peaked near 1.5 kHz, as measured
    for claps by Repp (JASA 81(4), 1987): a resonance of the cupped hands at
    1.5 kHz (Q about 2) on a broadband burst; 25 ms long.

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    seed : int
        Seed of the noise.

    Returns
    -------
    numpy.ndarray
        ``(N,)`` pulse, peak 1, starting at sample 0.
    """
    from scipy.signal import iirpeak, lfilter

    rng = np.random.default_rng(seed)
    t = np.arange(int(round(0.025 * fs))) / fs
    env = np.clip(t / 3e-4, 0, 1) * np.exp(-t / 6e-3)
    x = rng.standard_normal(len(t)) * env
    b, a = iirpeak(1500.0, 2.0, fs=fs)
    x = 0.5 * x + lfilter(b, a, x)
    y = _bandpass(x, fs, 400.0, 6000.0, order=2)
    y *= np.clip(t / 3e-4, 0, 1)  # keep it causal after the zero-phase filter
    return y / np.max(np.abs(y))
