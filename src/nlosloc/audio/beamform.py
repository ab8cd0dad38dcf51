"""Direction finding: SRP-PHAT over the full circle, with sub-degree refinement.

Steered response power with phase transform (DiBiase, Silverman & Brandstein
2001), in the frequency domain, with per-channel whitening:

    P(theta) = sum_f w_f | sum_m X_m(f) / |X_m(f)| exp(-j 2 pi f r_m . u(theta) / c) |^2

where u is the unit vector toward the source (azimuth theta, elevation phi)
and r_m the microphone positions (far field, plane wave). Only the bins of the
estimated band are used (w_f = 1 there, 0 elsewhere). Refinement: a bounded
scalar search of P around the best grid direction.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np


class DirectionFinder(Protocol):
    """Interface of a direction finder (ours, or a pyroomacoustics wrapper)."""

    name: str

    def locate(self, frames: np.ndarray, fs: float, band: tuple[float, float]) -> float:
        """Azimuth in the array frame (radians) of the dominant source in ``frames`` (M, n)."""
        ...


def unit_vectors(azimuth, elevation=0.0) -> np.ndarray:
    """Unit vectors toward directions, ``(..., 3)``."""
    az = np.asarray(azimuth, dtype=float)
    el = np.broadcast_to(np.asarray(elevation, dtype=float), az.shape)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def whitened_spectra(frames: np.ndarray, fs: float, band, nfft: int | None = None):
    """Band-limited, per-channel whitened spectra of a windowed frame.

    Parameters
    ----------
    frames : (M, n) array
        One window of every channel.
    fs : float
        Hz.
    band : (f_lo, f_hi)
        Hz.
    nfft : int, optional
        FFT length (default: next power of two >= 2 n).

    Returns
    -------
    Xw : (M, F) complex
        X_m / |X_m| in the band.
    freqs : (F,) array
        Hz.
    """
    m, n = frames.shape
    nfft = nfft or int(2 ** np.ceil(np.log2(max(2 * n, 64))))
    win = np.hanning(n + 2)[1:-1]
    X = np.fft.rfft(frames * win[None, :], nfft, axis=1)
    f = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (f >= band[0]) & (f <= band[1])
    X = X[:, sel]
    mag = np.abs(X)
    floor = 1e-12 * (mag.max() if mag.size else 1.0) + 1e-300
    return X / np.maximum(mag, floor), f[sel]


def srp_phat(Xw, freqs, mics, c, azimuth, elevation=0.0) -> np.ndarray:
    """SRP-PHAT of whitened spectra over directions (see module docstring).

    Parameters
    ----------
    Xw : (M, F) complex
        Whitened spectra.
    freqs : (F,) array
        Hz.
    mics : (M, 3) array
        Microphone positions in the array frame, metres.
    c : float
        m/s.
    azimuth : (D,) array
        Radians.
    elevation : float or (D,) array
        Radians.

    Returns
    -------
    numpy.ndarray
        ``(D,)`` power, normalised so that a perfectly coherent plane wave gives 1.
    """
    return srp_from_steering(steering(mics, c, freqs, azimuth, elevation), Xw)


def plane_wave_advance(mics, c: float, azimuth, elevation=0.0) -> np.ndarray:
    """How early each microphone hears a plane wave from each direction, ``(D, M)``, s.

    tau_m = r_m . u / c, with ``mics`` ``(M, 3)`` m (robot frame), ``c`` m/s and u
    the unit vector toward the source (:func:`unit_vectors`): the one delay model
    every steering vector of the front end is built from.
    """
    u = unit_vectors(azimuth, elevation).reshape(-1, 3)  # (D, 3)
    return (u @ np.asarray(mics, dtype=float).T) / c


def steering(mics, c, freqs, azimuth, elevation=0.0) -> np.ndarray:
    """Steering phases exp(-j 2 pi f tau_m) of directions, ``(D, M, F)``."""
    tau = plane_wave_advance(mics, c, azimuth, elevation)  # (D, M)
    return np.exp(-2j * np.pi * freqs[None, None, :] * tau[:, :, None])


def srp_from_steering(steer: np.ndarray, Xw: np.ndarray) -> np.ndarray:
    """SRP-PHAT of whitened spectra ``(M, F)`` with steering ``(D, M, F)``, normalised to 1."""
    y = np.einsum("dmf,mf->df", steer, Xw)
    m, nf = Xw.shape
    return (np.abs(y) ** 2).sum(axis=1) / max(m * m * nf, 1)


def refine_azimuth(Xw, freqs, mics, c, az0: float, step: float, elevation=0.0):
    """Maximum of the SRP-PHAT within ``az0 +- step`` by a bounded scalar search.

    Returns
    -------
    (azimuth, power) : tuple of float
        Radians (not wrapped) and the SRP there.
    """
    m = np.asarray(mics, dtype=float)
    # srp_phat() on one direction, with the constant parts hoisted (the delay is
    # plane_wave_advance's r_m . u / c, written out: this runs ~50 times per arrival)
    phase = -2j * np.pi * np.asarray(freqs, dtype=float)[None, :]
    el = float(np.asarray(elevation, dtype=float))
    ce, se = math.cos(el), math.sin(el)
    norm = max(Xw.shape[0] ** 2 * Xw.shape[1], 1)

    def neg(a):
        u = np.array([ce * math.cos(a), ce * math.sin(a), se])  # unit_vectors(a, el)
        y = (np.exp(phase * ((m @ u) / c)[:, None]) * Xw).sum(axis=0)  # (F,)
        return -float((y.real**2 + y.imag**2).sum()) / norm

    x, fx = _fminbound(neg, az0 - step, az0 + step, xatol=1e-5)
    return float(x), -float(fx)


def _fminbound(func, x1: float, x2: float, xatol: float = 1e-5, maxfun: int = 500):
    """Minimum of ``func`` on ``[x1, x2]``: Brent's bounded golden-section / parabolic search.

    Step for step the algorithm of ``scipy.optimize.minimize_scalar(method="bounded")``
    (the same iterates and result), on Python floats instead of NumPy scalars, whose
    per-operation overhead dominated the search.

    Returns
    -------
    (x, f(x)) : tuple of float
    """
    sqrt_eps = math.sqrt(2.2e-16)
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = x1, x2
    fulc = a + golden_mean * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    x = xf
    fx = func(x)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # try a parabolic fit
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if (abs(p) < abs(0.5 * q * r)) and (p > q * (a - xf)) and (p < q * (b - xf)):
                rat = (p + 0.0) / q
                x = xf + rat
                if ((x - a) < tol2) or ((b - x) < tol2):
                    rat = tol1 * _sign_or_one(xm - xf)
            else:
                golden = True
        if golden:
            e = (a - xf) if xf >= xm else (b - xf)
            rat = golden_mean * e
        x = xf + _sign_or_one(rat) * max(abs(rat), tol1)
        fu = func(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif (fu <= ffulc) or (fulc == xf) or (fulc == nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxfun:
            break
    return xf, fx


def _sign_or_one(v: float) -> float:
    """``np.sign(v) + (v == 0)``: the sign of ``v``, 1 for zero."""
    return 1.0 if v >= 0 else -1.0


class SrpPhat:
    """SRP-PHAT direction finder over the full circle at a grid step, refined.

    Parameters
    ----------
    mics : (M, 3) array
        Array geometry, robot frame, metres.
    c : float
        Speed of sound, m/s.
    step_deg : float
        Grid step, degrees.
    """

    name = "srp-phat"

    def __init__(self, mics, c: float, step_deg: float = 1.0):
        self.mics = np.asarray(mics, dtype=float)
        self.c = float(c)
        self.grid = np.deg2rad(np.arange(0.0, 360.0, step_deg))
        self.step = np.deg2rad(step_deg)

    def power_map(self, frames, fs, band, elevation=0.0):
        """SRP over the azimuth grid, ``(D,)``, and the whitened spectra used."""
        Xw, f = whitened_spectra(frames, fs, band)
        return srp_phat(Xw, f, self.mics, self.c, self.grid, elevation), (Xw, f)

    def locate(self, frames, fs, band, elevation: float = 0.0) -> float:
        """Refined azimuth of the strongest direction, radians in [0, 2 pi)."""
        p, (Xw, f) = self.power_map(frames, fs, band, elevation)
        az0 = float(self.grid[int(np.argmax(p))])
        az, _ = refine_azimuth(Xw, f, self.mics, self.c, az0, self.step, elevation)
        return float(np.mod(az, 2 * np.pi))


def local_peaks(power: np.ndarray, grid: np.ndarray, min_rel: float = 0.5, min_sep: float = 0.2):
    """Local maxima of a circular power map, strongest first.

    Parameters
    ----------
    power : (D,) array
    grid : (D,) array
        Radians, uniformly spaced round the circle.
    min_rel : float
        Keep peaks at least this fraction of the largest.
    min_sep : float
        Radians; weaker peaks closer than this to a stronger one are dropped.

    Returns
    -------
    list of (azimuth, power)
    """
    idx = np.flatnonzero(local_maxima(power, min_rel))
    return separate_peaks(power, grid, idx, min_sep)


def local_maxima(power: np.ndarray, min_rel: float = 0.5) -> np.ndarray:
    """Mask of the local maxima of circular maps (the last axis) at least ``min_rel`` of their peak.

    Parameters
    ----------
    power : (..., D) array
    min_rel : float

    Returns
    -------
    (..., D) bool array
        ``p[i] >= p[i - 1]``, ``p[i] > p[i + 1]`` (circularly) and ``p[i] >= min_rel * max(p)``.
    """
    left = np.concatenate((power[..., -1:], power[..., :-1]), axis=-1)  # np.roll(power, 1)
    right = np.concatenate((power[..., 1:], power[..., :1]), axis=-1)
    top = min_rel * power.max(axis=-1, keepdims=True)
    return (power >= left) & (power > right) & (power >= top)


def separate_peaks(power: np.ndarray, grid: np.ndarray, idx: np.ndarray, min_sep: float):
    """The maxima ``idx`` of a ``(D,)`` map, strongest first, thinned to ``min_sep`` apart.

    Returns
    -------
    list of (azimuth, power)
        Azimuths in radians, each at least ``min_sep`` from every stronger one kept.
    """
    idx = idx[np.argsort(power[idx])[::-1]]
    a = grid[idx]
    # which maxima lie within min_sep of which (circular distance |wrap(a_i - a_j)|)
    close = np.abs((a[:, None] - a[None, :] + np.pi) % (2 * np.pi) - np.pi) < min_sep
    keep = []
    gone = np.zeros(len(idx), dtype=bool)
    for i in range(len(idx)):
        if not gone[i]:
            # kept: every weaker maximum near it goes
            keep.append(i)
            gone |= close[i]
    return list(zip(a[keep].tolist(), power[idx[keep]].tolist(), strict=True))
