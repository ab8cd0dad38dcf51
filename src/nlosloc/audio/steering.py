"""Steering: plane-wave delays of the array toward directions, and the beam.

Phase factors exp(-2 pi i f tau_m(az, el)) of each microphone for a grid of
directions (cached per array, band and grid), and the delay-and-sum beam
steered to one direction.
"""

from __future__ import annotations

import functools

import numpy as np

from nlosloc.audio.beamform import plane_wave_advance, steering


def beam(audio_seg: np.ndarray, fs: float, mics, c: float, azimuth: float, elevation=0.0):
    """Delay-and-sum beam of an ``(n, M)`` segment toward a direction, referred to the centre.

    Fractional delays are applied in the frequency domain (circular; pad the
    segment). Returns ``(n,)``.
    """
    n = audio_seg.shape[0]
    nfft = int(2 ** np.ceil(np.log2(2 * n)))
    mics = np.asarray(mics, dtype=float)
    phases = delay_phases(
        tuple(mics.ravel()), float(c), float(fs), nfft, float(azimuth), float(elevation)
    )
    X = np.fft.rfft(audio_seg, nfft, axis=0)
    y = np.fft.irfft((X * phases).mean(axis=1), nfft)
    return y[:n]


@functools.lru_cache(maxsize=128)
def delay_phases(mics: tuple, c: float, fs: float, nfft: int, azimuth: float, elevation: float):
    """The delays exp(-j 2 pi f tau_m) of :func:`beam`, ``(nfft // 2 + 1, M)``.

    Cached: candidate arrivals come from the same few grid directions.
    """
    tau = plane_wave_advance(np.asarray(mics).reshape(-1, 3), c, azimuth, elevation)[0]  # (M,)
    f = np.fft.rfftfreq(nfft, 1 / fs)
    e = np.exp(-2j * np.pi * f[:, None] * tau[None, :])
    e.flags.writeable = False
    return e


def grid_steering(mics, c: float, nfft: int, fs: float, step: float, elevations, sel):
    """Steering phases exp(-j 2 pi f r_m . u / c) of a direction grid at the band's bins.

    Parameters
    ----------
    mics : (M, 3) array
        Metres.
    c : float
        m/s.
    nfft : int
        FFT length whose bins ``sel`` selects.
    fs : float
        Hz.
    step : float
        Azimuth step of the grid, rad.
    elevations : sequence of float
        Elevations of the grid, rad.
    sel : (nfft // 2 + 1,) bool array
        The band's bins.

    Returns
    -------
    (F, M, D) complex array
        Directions azimuth-major within each elevation (``D = len(elevations) *
        n_azimuths``).
    """
    freqs = np.fft.rfftfreq(nfft, 1 / fs)[sel]
    return steering_fmd(np.asarray(mics, dtype=float), c, freqs, step, elevations)


def steering_fmd(mics, c, freqs, step, elevations):
    """Steering ``(F, M, D)`` of the grid at ``freqs`` (see :func:`grid_steering`)."""
    grid = np.arange(0.0, 2 * np.pi, step)
    az2, el2 = np.meshgrid(grid, np.asarray(elevations, dtype=float))
    tau = plane_wave_advance(mics, c, az2.ravel(), el2.ravel())  # (D, M)
    return np.exp(-2j * np.pi * freqs[:, None, None] * tau.T[None, :, :])


@functools.lru_cache(maxsize=4)
def all_bins_steering(mics: tuple, c: float, nfft: int, fs: float, step: float, elevations):
    """:func:`steering_fmd` at every bin of an ``nfft``-point FFT (cached, read-only).

    The grid, the array and the FFT length repeat from event to event; only the
    band (a run of bins, sliced out) changes.
    """
    s = steering_fmd(
        np.asarray(mics).reshape(-1, 3), c, np.fft.rfftfreq(nfft, 1 / fs), step, elevations
    )
    s.flags.writeable = False
    return s


@functools.lru_cache(maxsize=4)
def all_bins_steering_real(mics: tuple, c: float, nfft: int, fs: float, step: float, elevations):
    """:func:`all_bins_steering` as real ``(F, 2M, 2D)`` float32 blocks ``[[Re, Im], [-Im, Re]]``.

    ``[Re x, Im x] @ block = [Re (x s), Im (x s)]``: a complex product as one real one.
    """
    s = all_bins_steering(mics, c, nfft, fs, step, elevations)
    top = np.concatenate([s.real, s.imag], axis=2)
    bottom = np.concatenate([-s.imag, s.real], axis=2)
    r = np.concatenate([top, bottom], axis=1).astype(np.float32)
    r.flags.writeable = False
    return r


def steering_cached(cache: dict, mics, c, freqs, azimuth, elevation):
    """Steering matrix (D, M, F) of a direction set at a set of bins, computed once per event."""
    key = (len(freqs), float(freqs[0]), float(freqs[-1]), np.size(azimuth), np.size(elevation))
    if key not in cache:
        cache[key] = steering(mics, c, freqs, azimuth, elevation)
    return cache[key]


def has_vertical_aperture(mics, min_height: float = 0.01) -> bool:
    """Whether the array spans more than ``min_height`` m in z (and so resolves elevation).

    ``mics`` is ``(M, 3)``, robot frame, m. A planar array cannot tell an
    arrival from its floor or ceiling echo; one with a vertical aperture can,
    and its direction maps and measurements then search elevation too.
    """
    return bool(np.ptp(np.asarray(mics, dtype=float)[:, 2]) > min_height)
