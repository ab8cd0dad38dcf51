"""The short-time direction map: SRP-PHAT over sliding windows, and the noise's.

SRP-PHAT over the full circle (and elevations, with a vertical aperture) of
windows ``frame`` s long, ``hop`` s apart, each with its in-band power; the
same over noise alone gives the coherence and power that arrivals must exceed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.audio.band import band_spectra
from nlosloc.audio.config import ArrivalConfig
from nlosloc.audio.steering import all_bins_steering_real, grid_steering, has_vertical_aperture


def srp_map_single(Xw: np.ndarray, steer: np.ndarray) -> np.ndarray:
    """:func:`srp_map` in single precision, ``steer`` from :func:`all_bins_steering_real`.

    For the short-time maps, whose values only rank directions and windows
    (their peaks, rises and the noise's largest): a relative error of ~1e-7 for
    half the cost.
    """
    k, m, nf = Xw.shape
    d = steer.shape[2] // 2
    xr = np.concatenate([Xw.real, Xw.imag], axis=1).astype(np.float32)  # (K, 2M, F)
    xt = np.ascontiguousarray(np.transpose(xr, (2, 0, 1)))  # (F, K, 2M)
    acc = np.zeros((k, 2 * d), dtype=np.float32)
    buf = np.empty((k, 2 * d), dtype=np.float32)
    for i in range(nf):
        np.matmul(xt[i], steer[i], out=buf)  # [Re y, Im y]
        np.square(buf, out=buf)
        acc += buf
    return (acc[:, :d].astype(float) + acc[:, d:]) / (m**2 * nf)


def srp_map(Xw: np.ndarray, steer: np.ndarray) -> np.ndarray:
    """Normalised SRP of whitened spectra ``(K, M, F)`` with steering ``(F, M, D)`` -> ``(K, D)``.

    P_k(d) = sum_f |sum_m s_fmd X_kmf|^2 / (M^2 F), one matrix product per bin.
    """
    k, m, nf = Xw.shape
    xt = np.ascontiguousarray(np.transpose(Xw, (2, 0, 1)))  # (F, K, M)
    if k <= 8:
        # few windows: one batched product over the bins
        y = xt @ steer
        return (y.real**2 + y.imag**2).sum(axis=0) / (m**2 * nf)
    out = np.zeros((k, steer.shape[2]))
    for i in range(nf):
        y = xt[i] @ steer[i]
        out += y.real**2 + y.imag**2
    return out / (m**2 * nf)


def direction_map(
    seg: np.ndarray,
    fs: float,
    mics,
    c: float,
    band,
    cfg: ArrivalConfig,
    min_power: float | None = None,
):
    """Short-time SRP-PHAT map of an event segment.

    Windows whose in-band power is at most ``min_power`` are not steered (their
    SRP is left at 0).

    Returns
    -------
    times : (K,) array
        Start of each window, s from the segment start.
    grid : (D,) array
        Azimuths, rad.
    srp : (K, D) array
        Normalised SRP-PHAT of each window (0..1).
    power : (K,) array
        Mean power per channel of each window.
    """
    fl = max(int(round(cfg.frame * fs)), 8)
    hop = max(int(round(cfg.hop * fs)), 1)
    starts = np.arange(0, max(seg.shape[0] - fl, 1), hop)
    if seg.shape[0] >= fl:
        frames = np.lib.stride_tricks.sliding_window_view(seg, fl, axis=0)[starts]  # (K, M, fl)
    else:
        frames = np.stack([seg[s : s + fl].T for s in starts])
    X, f, power, sel = band_spectra(frames, fs, band, return_bins=True)
    grid = np.arange(0.0, 2 * np.pi, cfg.grid_step)
    srp = np.zeros((len(starts), len(grid)))
    # steer only the windows that stand above the quietest (the rest cannot hold an arrival)
    loud = power > (min_power if min_power is not None else -np.inf)
    if loud.any() and len(f):
        Xl = X[loud]
        Xl = Xl / np.maximum(np.abs(Xl), 1e-30)
        nfft = int(2 ** np.ceil(np.log2(frames.shape[-1])))  # that of band_spectra
        if has_vertical_aperture(mics):
            # a vertical aperture: the map is the best over a few elevations, so that floor
            # and ceiling echoes show up (to be recognised and rejected) instead of hiding
            els = np.deg2rad(np.array([-60.0, -30.0, 0.0, 30.0, 60.0]))
            p = srp_map(Xl, grid_steering(mics, c, nfft, fs, cfg.grid_step, els, sel))
            srp[loud] = p.reshape(len(Xl), len(els), len(grid)).max(axis=1)
        else:
            steer = all_bins_steering_real(
                tuple(mics.ravel()), float(c), nfft, float(fs), cfg.grid_step, (0.0,)
            )
            i = np.flatnonzero(sel)
            srp[loud] = srp_map_single(Xl, steer[i[0] : i[-1] + 1])
    return starts / fs, grid, srp, power


@dataclass(frozen=True)
class NoiseReference:
    """What noise alone looks like to the direction map.

    Attributes
    ----------
    power : float
        Median in-band power per channel of a noise window.
    coherence : float
        Largest SRP-PHAT peak a noise window reached.
    """

    power: float
    coherence: float


def noise_reference(noise: np.ndarray, fs: float, mics, c: float, band, cfg=None):
    """Measure the in-band power and SRP peaks of noise-only audio ``(n, M)``."""
    cfg = cfg or ArrivalConfig()
    _, _, srp, power = direction_map(np.asarray(noise, dtype=float), fs, mics, c, band, cfg)
    return NoiseReference(float(np.median(power)), float(np.max(srp.max(axis=1))))
