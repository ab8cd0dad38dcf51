"""The event's band and band-limited spectra.

Welch PSDs of an event and of the noise before it, the band where the event
stands ``min_snr_db`` over the noise, and the windowed DFT of frames at the
bins of a band (what the direction map and the levels are computed on).
"""

from __future__ import annotations

import functools

import numpy as np


def mean_psd(x: np.ndarray, fs: float, nperseg: int, dtype=None):
    """Welch power spectral density of ``(n, M)`` audio, mean over the channels.

    The same estimate as ``scipy.signal.welch(x, fs, nperseg=nperseg, axis=0)``
    (periodic Hann window, half overlap, each segment's mean removed, one-sided
    density), without its per-segment overhead.

    Parameters
    ----------
    x : (n, M) array
    fs : float
        Hz.
    nperseg : int
        Segment length, samples (at most n).
    dtype : numpy dtype, optional
        Precision of the computation (default: that of ``x``, at least float32).

    Returns
    -------
    freqs : (nperseg // 2 + 1,) array
        Hz.
    psd : (nperseg // 2 + 1,) array
        (units of x)^2 / Hz.
    """
    import scipy.fft
    from scipy.signal import get_window

    dtype = np.result_type(x.dtype if dtype is None else dtype, np.float32)
    x = np.asarray(x, dtype=dtype)
    if x.ndim == 1:
        x = x[:, None]
    step = nperseg - nperseg // 2
    nseg = (x.shape[0] - nperseg) // step + 1
    win = get_window("hann", nperseg).astype(dtype)
    xt = np.ascontiguousarray(x.T)  # (M, n): each segment contiguous
    seg = np.lib.stride_tricks.sliding_window_view(xt, nperseg, axis=-1)[:, ::step][:, :nseg]
    seg = seg - seg.mean(axis=-1, keepdims=True)  # (M, nseg, nperseg)
    spec = scipy.fft.rfft(seg * win, axis=-1, workers=1)  # in the input's precision, as welch
    p = (spec.real**2 + spec.imag**2) * dtype.type(1.0 / (fs * float((win * win).sum())))
    # one-sided: double all but DC (and Nyquist for an even length)
    p[..., 1 : None if nperseg % 2 else -1] *= 2
    return np.fft.rfftfreq(nperseg, 1 / fs), p.mean(axis=1).mean(axis=0)


def estimate_band(segment: np.ndarray, noise: np.ndarray, fs: float, min_snr_db: float = 6.0):
    """The band where an event stands above the noise.

    Parameters
    ----------
    segment : (n, M) array
        Audio of an event (its whole length: the later, stronger arrivals help).
    noise : (k, M) array
        Audio of noise only (same channels).
    fs : float
        Hz.
    min_snr_db : float
        A frequency belongs to the band when the event's power spectral density,
        smoothed over 500 Hz, exceeds the noise's by this much.

    Returns
    -------
    (f_lo, f_hi) : tuple of float
        Hz; the run of such frequencies (one-bin gaps bridged) that holds the
        most excess energy, clipped to [100 Hz, 0.45 fs]; at least an octave wide.
    """
    f, pe, pn = event_and_noise_psd(segment, noise, fs)
    return band_from_psd(f, pe, pn, fs, min_snr_db)


def event_and_noise_psd(
    segment: np.ndarray, noise: np.ndarray, fs: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Welch PSDs (mean over channels) of an event and of the noise before it, on shared bins.

    ``nperseg = min(256, len(segment), len(noise))``, in the audio's precision.

    Returns
    -------
    freqs, psd_event, psd_noise : arrays
        Hz and (units of the audio)^2 / Hz.
    """
    nper = int(min(256, len(segment), len(noise)))
    f, pe = mean_psd(segment, fs, nper)
    _, pn = mean_psd(noise, fs, nper)
    return f, pe, pn


def band_from_psd(f, pe, pn, fs: float, min_snr_db: float = 6.0):
    """:func:`estimate_band` from the PSDs of :func:`event_and_noise_psd`."""
    # smooth the SNR over ~500 Hz so single noisy bins do not decide
    width = max(int(round(500.0 / (f[1] - f[0]))) | 1, 3)
    kern = np.ones(width) / width
    pe_s, pn_s = np.convolve(pe, kern, "same"), np.convolve(pn, kern, "same")
    ok = (pe_s > pn_s * 10 ** (min_snr_db / 10)) & (f >= 100.0) & (f <= 0.45 * fs)
    if not ok.any():
        return (max(100.0, 0.01 * fs), 0.45 * fs)
    # the run of such bins (gaps of one bin bridged) holding the most excess energy
    bridged = ok | (np.convolve(ok, [1, 0, 1], "same") == 2)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bridged.astype(int), [0]])))
    runs = list(zip(edges[::2], edges[1::2], strict=True))
    excess = np.maximum(pe_s - pn_s, 0.0)
    i0, i1 = max(runs, key=lambda r: excess[r[0] : r[1]].sum())
    lo, hi = float(f[i0]), float(f[i1 - 1])
    lo = max(lo, 100.0)
    hi = min(max(hi, 2 * lo), 0.45 * fs)
    return (lo, hi)


def band_spectra(frames: np.ndarray, fs: float, band, return_bins: bool = False):
    """Hann-windowed spectra of frames ``(..., M, n)`` in the band, and their in-band power.

    The power (per channel, mean over channels, Parseval with the window's
    energy) counts only the band: out-of-band energy, such as the pre-ringing
    of anti-aliasing filters, must not look like an arrival. The spectra are
    those of an ``nfft``-point FFT (the next power of two >= n) at the band's
    bins, computed as one matrix product with those bins' windowed DFT rows. With
    ``return_bins``, the boolean mask of the band's bins among the FFT's comes
    fourth.
    """
    n = frames.shape[-1]
    nfft = int(2 ** np.ceil(np.log2(n)))
    dft, f, sel, energy = band_dft(n, nfft, float(fs), float(band[0]), float(band[1]))
    # real and imaginary parts interleaved: the product is the complex spectrum in place
    r = np.matmul(frames, dft)  # (..., M, 2F)
    X = r.view(np.complex128)
    power = 2.0 * (r * r).sum(axis=-1).mean(axis=-1) / (nfft * energy)
    if return_bins:
        return X, f, power, sel
    return X, f, power


@functools.lru_cache(maxsize=32)
def band_dft(n: int, nfft: int, fs: float, lo: float, hi: float):
    """Windowed DFT rows of the bins in ``[lo, hi]`` (see :func:`band_spectra`), cached.

    Returns ``(dft, freqs, sel, energy)``: ``dft`` is ``(n, 2F)`` with the real and
    imaginary parts of each bin's row interleaved, ``sel`` the bins' mask among the
    ``nfft // 2 + 1``, ``energy`` the window's sum of squares.
    """
    win = np.hanning(n + 2)[1:-1]
    f = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (f >= lo) & (f <= hi)
    k = np.flatnonzero(sel)
    rows = win[:, None] * np.exp(-2j * np.pi * np.outer(np.arange(n), k) / nfft)  # (n, F)
    dft = np.empty((n, 2 * len(k)))
    dft[:, 0::2], dft[:, 1::2] = rows.real, rows.imag
    for x in (dft, f, sel):
        x.flags.writeable = False
    return dft, f[sel], sel, float((win**2).sum())
