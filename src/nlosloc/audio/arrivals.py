"""Separating the arrivals of one sound event: onset, direction, level, spectrum.

Within an event the sound comes first by the shortest path (direct, or the
diffraction over the occluding edge) and then by longer ones (reflections,
other edges). Arrivals may overlap in time but come from different
directions, so we use a short-time direction map: SRP-PHAT over sliding
windows (``frame`` s long, ``hop`` s apart) over the full circle, weighted by
each window's power. A new arrival is a direction whose directional power
rises by ``rise_db`` over what that direction held during the last
``memory`` seconds, above the noise. Each arrival is then timed by an AIC
onset picker on the delay-and-sum beam steered to it (Maeda 1985; Sleeman &
van Eck 1999), its direction refined by SRP-PHAT over the window that starts
at its onset, and its level and magnitude spectrum taken from that beam.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from nlosloc.angles import wrap_angle
from nlosloc.audio.beamform import (
    local_maxima,
    local_peaks,
    refine_azimuth,
    separate_peaks,
    srp_from_steering,
    srp_phat,
    steering,
    unit_vectors,
    whitened_spectra,
)
from nlosloc.configfile import require_finite, require_positive
from nlosloc.timing import stage


@dataclass(frozen=True)
class ArrivalConfig:
    """Arrival extraction settings (times in s, angles in rad).

    Attributes
    ----------
    frame : float
        Direction-map window length.
    hop : float
        Direction-map hop.
    span : float
        How long after the detector's onset arrivals are sought.
    lookback : float
        How long before the detector's onset arrivals are sought.
    rise_db : float
        Rise of a direction's power that makes a new arrival.
    memory : float
        How far back a direction's past power is remembered.
    same_direction : float
        Candidates this close in direction to a recent arrival are its tail.
    same_time : float
        ... if they come within this time after it.
    min_snr_db : float
        Arrivals whose window power is less than this above the noise are dropped.
    max_arrivals : int
        Keep at most this many arrivals, earliest first.
    grid_step : float
        Direction-map grid step.
    direction_window : float
        Length of the window used to refine an arrival's direction.
    spectrum_window : float
        Length of the window whose spectrum is kept.
    max_elevation : float
        With a vertical aperture, arrivals steeper than this are floor/ceiling echoes.
    """

    frame: float = 1.0e-3
    hop: float = 0.25e-3
    span: float = 0.04
    lookback: float = 0.02
    rise_db: float = 6.0
    memory: float = 2.0e-3
    same_direction: float = np.deg2rad(10.0)
    same_time: float = 3.0e-3
    min_snr_db: float = 6.0
    max_arrivals: int = 8
    grid_step: float = np.deg2rad(1.0)
    direction_window: float = 1.0e-3
    spectrum_window: float = 2.0e-3
    max_elevation: float = np.deg2rad(20.0)

    def __post_init__(self):
        require_positive(self, "frame", "hop", "span", "lookback", "memory", "same_direction")
        require_positive(self, "same_time", "max_arrivals", "grid_step", "direction_window")
        require_positive(self, "spectrum_window", "max_elevation")
        require_finite(self, "rise_db", "min_snr_db")


@dataclass(frozen=True)
class Arrival:
    """One arrival of a sound event.

    Attributes
    ----------
    onset : float
        Session time of its onset at the array centre, s (sub-sample).
    azimuth : float
        Direction it comes from in the robot frame, rad in (-pi, pi].
    elevation : float or None
        Elevation, rad (None when the array has no vertical aperture).
    coherence : float
        SRP-PHAT peak of its window, 0..1 (1 = one perfect plane wave).
    peak : float
        Peak absolute amplitude of the beam steered to it, within ``direction_window``.
    snr_db : float
        Power of its window over the noise, dB.
    freqs : (F,) array
        Hz.
    spectrum_db : (F,) array
        Magnitude spectrum of the beam over ``spectrum_window``, dB.
    vertical : bool
        True when it was judged a floor or ceiling echo (rejected).
    azimuth_map : float
        Direction in the map frame, rad; NaN until the arrival is placed in the
        map (:meth:`in_map`).
    """

    onset: float
    azimuth: float
    elevation: float | None
    coherence: float
    peak: float
    snr_db: float
    freqs: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    spectrum_db: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    vertical: bool = False
    azimuth_map: float = math.nan

    def in_map(self, yaw: float) -> Arrival:
        """The arrival with its map-frame direction, from the robot's ``yaw`` (rad) at its onset."""
        return dataclasses.replace(self, azimuth_map=float(wrap_angle(self.azimuth + yaw)))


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


def beam(audio_seg: np.ndarray, fs: float, mics, c: float, azimuth: float, elevation=0.0):
    """Delay-and-sum beam of an ``(n, M)`` segment toward a direction, referred to the centre.

    Fractional delays are applied in the frequency domain (circular; pad the
    segment). Returns ``(n,)``.
    """
    n = audio_seg.shape[0]
    nfft = int(2 ** np.ceil(np.log2(2 * n)))
    mics = np.asarray(mics, dtype=float)
    phases = _delay_phases(
        tuple(mics.ravel()), float(c), float(fs), nfft, float(azimuth), float(elevation)
    )
    X = np.fft.rfft(audio_seg, nfft, axis=0)
    y = np.fft.irfft((X * phases).mean(axis=1), nfft)
    return y[:n]


@functools.lru_cache(maxsize=128)
def _delay_phases(mics: tuple, c: float, fs: float, nfft: int, azimuth: float, elevation: float):
    """The delays exp(-j 2 pi f tau_m) of :func:`beam`, ``(nfft // 2 + 1, M)``.

    Cached: candidate arrivals come from the same few grid directions.
    """
    m = np.asarray(mics).reshape(-1, 3)
    tau = (m @ unit_vectors(azimuth, elevation)) / c  # (M,) advance of each mic
    f = np.fft.rfftfreq(nfft, 1 / fs)
    e = np.exp(-2j * np.pi * f[:, None] * tau[None, :])
    e.flags.writeable = False
    return e


def bandpass(y: np.ndarray, fs: float, band, edge: float = 0.15) -> np.ndarray:
    """Zero-phase band-pass by spectral masking with raised-cosine edges.

    Parameters
    ----------
    y : (n,) array
    fs : float
        Hz.
    band : (f_lo, f_hi)
        Hz.
    edge : float
        Width of each raised-cosine edge as a fraction of the band's edge frequency.
    """
    n = len(y)
    nfft = int(2 ** np.ceil(np.log2(2 * n)))
    f = np.fft.rfftfreq(nfft, 1 / fs)
    lo, hi = band
    g = np.ones_like(f)
    wl, wh = edge * lo, edge * hi
    g[f > hi + wh] = 0.0
    if lo > 0:
        g[f < lo - wl] = 0.0
        m = (f >= lo - wl) & (f < lo)
        g[m] = 0.5 - 0.5 * np.cos(np.pi * (f[m] - lo + wl) / wl)
    m = (f > hi) & (f <= hi + wh)
    g[m] = 0.5 + 0.5 * np.cos(np.pi * (f[m] - hi) / wh)
    return np.fft.irfft(np.fft.rfft(y, nfft) * g, nfft)[:n]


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
    j = ip
    while j > 0 and a[j] >= thr:
        j -= 1
    if a[j] >= thr:
        return float(coarse)
    # interpolate the crossing between samples j and j + 1
    return float(j + (thr - a[j]) / max(a[j + 1] - a[j], 1e-300))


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


def _grid_steering(mics, c: float, nfft: int, fs: float, step: float, elevations, sel):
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
    return _steering_fmd(np.asarray(mics, dtype=float), c, freqs, step, elevations)


def _steering_fmd(mics, c, freqs, step, elevations):
    """Steering ``(F, M, D)`` of the grid at ``freqs`` (see :func:`_grid_steering`)."""
    grid = np.arange(0.0, 2 * np.pi, step)
    az2, el2 = np.meshgrid(grid, np.asarray(elevations, dtype=float))
    u = unit_vectors(az2.ravel(), el2.ravel()).reshape(-1, 3)
    tau = (u @ np.asarray(mics, dtype=float).T) / c  # (D, M)
    return np.exp(-2j * np.pi * freqs[:, None, None] * tau.T[None, :, :])


@functools.lru_cache(maxsize=4)
def _all_bins_steering(mics: tuple, c: float, nfft: int, fs: float, step: float, elevations):
    """:func:`_steering_fmd` at every bin of an ``nfft``-point FFT (cached, read-only).

    The grid, the array and the FFT length repeat from event to event; only the
    band (a run of bins, sliced out) changes.
    """
    s = _steering_fmd(
        np.asarray(mics).reshape(-1, 3), c, np.fft.rfftfreq(nfft, 1 / fs), step, elevations
    )
    s.flags.writeable = False
    return s


@functools.lru_cache(maxsize=4)
def _all_bins_steering_real(mics: tuple, c: float, nfft: int, fs: float, step: float, elevations):
    """:func:`_all_bins_steering` as real ``(F, 2M, 2D)`` float32 blocks ``[[Re, Im], [-Im, Re]]``.

    ``[Re x, Im x] @ block = [Re (x s), Im (x s)]``: a complex product as one real one.
    """
    s = _all_bins_steering(mics, c, nfft, fs, step, elevations)
    top = np.concatenate([s.real, s.imag], axis=2)
    bottom = np.concatenate([-s.imag, s.real], axis=2)
    r = np.concatenate([top, bottom], axis=1).astype(np.float32)
    r.flags.writeable = False
    return r


def _srp_map_single(Xw: np.ndarray, steer: np.ndarray) -> np.ndarray:
    """:func:`_srp_map` in single precision, ``steer`` from :func:`_all_bins_steering_real`.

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


def _srp_map(Xw: np.ndarray, steer: np.ndarray) -> np.ndarray:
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
    X, f, power, sel = _band_spectra(frames, fs, band, return_bins=True)
    grid = np.arange(0.0, 2 * np.pi, cfg.grid_step)
    srp = np.zeros((len(starts), len(grid)))
    # steer only the windows that stand above the quietest (the rest cannot hold an arrival)
    loud = power > (min_power if min_power is not None else -np.inf)
    if loud.any() and len(f):
        Xl = X[loud]
        Xl = Xl / np.maximum(np.abs(Xl), 1e-30)
        nfft = int(2 ** np.ceil(np.log2(frames.shape[-1])))  # that of _band_spectra
        if np.ptp(mics[:, 2]) > 0.01:
            # a vertical aperture: the map is the best over a few elevations, so that floor
            # and ceiling echoes show up (to be recognised and rejected) instead of hiding
            els = np.deg2rad(np.array([-60.0, -30.0, 0.0, 30.0, 60.0]))
            p = _srp_map(Xl, _grid_steering(mics, c, nfft, fs, cfg.grid_step, els, sel))
            srp[loud] = p.reshape(len(Xl), len(els), len(grid)).max(axis=1)
        else:
            steer = _all_bins_steering_real(
                tuple(mics.ravel()), float(c), nfft, float(fs), cfg.grid_step, (0.0,)
            )
            i = np.flatnonzero(sel)
            srp[loud] = _srp_map_single(Xl, steer[i[0] : i[-1] + 1])
    return starts / fs, grid, srp, power


def _band_spectra(frames: np.ndarray, fs: float, band, return_bins: bool = False):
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
    dft, f, sel, energy = _band_dft(n, nfft, float(fs), float(band[0]), float(band[1]))
    # real and imaginary parts interleaved: the product is the complex spectrum in place
    r = np.matmul(frames, dft)  # (..., M, 2F)
    X = r.view(np.complex128)
    power = 2.0 * (r * r).sum(axis=-1).mean(axis=-1) / (nfft * energy)
    if return_bins:
        return X, f, power, sel
    return X, f, power


@functools.lru_cache(maxsize=32)
def _band_dft(n: int, nfft: int, fs: float, lo: float, hi: float):
    """Windowed DFT rows of the bins in ``[lo, hi]`` (see :func:`_band_spectra`), cached.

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


def extract_arrivals(
    audio: np.ndarray,
    fs: float,
    start: int,
    mics,
    c: float,
    band,
    noise: NoiseReference,
    cfg: ArrivalConfig | None = None,
    t0: float = 0.0,
    earliest: int = 0,
    timer=None,
):
    """Arrivals of the event whose first crossing of the detector is at sample ``start``.

    The search starts ``cfg.lookback`` before the detector's onset (not before
    ``earliest``): at a low SNR the detector may only fire on a stronger, later
    arrival, and the weaker first arrival is then found in the direction map.

    Parameters
    ----------
    audio : (n_samples, M) array
        The whole recording.
    fs : float
        Hz.
    start : int
        Detector onset, samples.
    mics : (M, 3) array
        Robot frame, metres.
    c : float
        m/s.
    band : (f_lo, f_hi)
        Hz.
    noise : NoiseReference
        In-band noise power and SRP peak of noise alone.
    cfg : ArrivalConfig, optional
    t0 : float
        Session time of sample 0, s.
    earliest : int
        First sample that may belong to this event (e.g. the previous event's end).
    timer : nlosloc.timing.StageTimer, optional
        Adds the direction map's time as ``beamforming``.

    Returns
    -------
    arrivals : list of Arrival
        Earliest first; floor/ceiling echoes are included with ``vertical=True``.
    dmap : tuple
        The direction map ``(times, grid, srp, power)`` (times in session time).
    """
    cfg = cfg or ArrivalConfig()
    mics = np.asarray(mics, dtype=float)
    a = max(start - int(round(cfg.lookback * fs)), earliest, 0)
    b = min(start + int(round(cfg.span * fs)), audio.shape[0])
    seg = np.asarray(audio[a:b], dtype=float)
    thr = max(noise.power, 1e-300) * 10 ** (cfg.min_snr_db / 10)
    with stage(timer, "beamforming"):
        times, grid, srp, power = direction_map(seg, fs, mics, c, band, cfg, min_power=thr)
    coh_floor = 1.2 * noise.coherence
    noise_power = max(noise.power, 1e-300)
    # directional power: the window's power shared out by the SRP map
    dpow = srp * power[:, None]
    mem = max(int(round(cfg.memory / cfg.hop)), 1)
    persist = max(int(round(cfg.frame / cfg.hop)), 1)
    tol = max(int(round(np.deg2rad(3.0) / cfg.grid_step)), 1)
    candidates = []
    loud = np.flatnonzero(power >= noise_power * 10 ** (cfg.min_snr_db / 10))
    # the most each direction held over the last `mem` windows (0 before the first)
    past_all = np.zeros_like(dpow)
    for j in range(1, mem + 1):
        np.maximum(past_all[j:], dpow[:-j], out=past_all[j:])
    floor_k = noise_power * srp.mean(axis=1)
    rise = 10 ** (cfg.rise_db / 10)
    sl = srp[loud]
    # the directions whose power rose over what they held (and over the noise's share)
    rising = dpow[loud] > np.maximum(past_all[loud], floor_k[loud, None]) * rise
    # ... or rose again, by as much, over the valley since an earlier arrival from there: a
    # later path through the same edge or off the same wall arrives from the direction of
    # one already found, while that one's energy is still within memory
    span = 3 * mem
    valley = np.full_like(dpow, np.inf)
    if len(dpow) > 1:
        run = minimum_filter1d(dpow, span, axis=0, origin=(span - 1) // 2, mode="nearest")
        valley[1:] = run[:-1]
    prev = np.vstack([dpow[:1], dpow[:-1]])
    # (in the plane only: with a vertical aperture a renewed rise from an arrival's azimuth
    # is mostly its floor or ceiling echo, measured as a tail and judged by its elevation)
    vertical_aperture = np.ptp(mics[:, 2]) > 0.01
    again = (
        (not vertical_aperture)
        & ~rising
        & (dpow[loud] > np.maximum(valley[loud], floor_k[loud, None]) * rise)
        & (dpow[loud] >= prev[loud])
        & (dpow[loud] > 0.25 * past_all[loud])
    )
    # the map's local maxima of each window (as local_peaks); only windows where one of
    # them rises can hold a candidate, so only those are sorted and thinned
    peak = local_maxima(sl, min_rel=0.6)
    # a real arrival holds its direction while the window slides over it: the windows
    # whose map, within +-tol of a direction, reaches 0.7 of its own peak (counted by a
    # running sum over the windows, for any run of them)
    top = srp.max(axis=1)
    holds = maximum_filter1d(srp, 2 * tol + 1, axis=1, mode="wrap") >= 0.7 * top[:, None]
    held_run = np.vstack([np.zeros((1, srp.shape[1]), int), np.cumsum(holds, axis=0)])
    n_win = srp.shape[0]
    for r in np.flatnonzero((peak & (rising | again)).any(axis=1)).tolist():
        k = int(loud[r])
        k1 = min(k + 1 + persist, n_win)
        if k1 <= k + 1:
            continue
        for az, _ in separate_peaks(sl[r], grid, np.flatnonzero(peak[r]), cfg.same_direction):
            i = int(round(az / cfg.grid_step)) % len(grid)
            if not (rising[r, i] or again[r, i]):
                continue
            held = (held_run[k1, i] - held_run[k + 1, i]) / (k1 - k - 1)
            if held >= 0.75 and top[k + 1 : k1].max() > coh_floor:
                candidates.append((times[k], az, bool(again[r, i])))
    arrivals: list[Arrival] = []
    cache: dict = {}
    fl = int(round(cfg.frame * fs))
    for tc, az, anew in candidates:
        # the tail of an arrival already found, or a window from its direction that holds
        # its onset (with a vertical aperture, measure it anyway: it may be a floor or
        # ceiling echo, to be recognised and rejected) -- unless its power rose anew over
        # the valley after that arrival
        lag = [
            (tc - (x.onset - t0 - a / fs), x.onset - t0 - a / fs)
            for x in arrivals
            if not x.vertical and abs(np.angle(np.exp(1j * (az - x.azimuth)))) < cfg.same_direction
        ]
        before = [o for d, o in lag if 0 <= d < cfg.same_time + cfg.frame]
        holds = any(-cfg.frame <= d < 0 for d, _ in lag)
        tail = (bool(before) or holds) and not anew
        if tail and not vertical_aperture:
            continue
        if anew and not before:
            # a renewed rise counts only in the direction of an arrival already found
            continue
        # a new arrival from an earlier one's direction is timed after that one's pulse
        not_before = int(round((max(before) + 0.75 * cfg.frame) * fs)) if before and anew else 0
        # (in the plane, a candidate whose onset and grid direction already make it the same
        # as an arrival found is dropped before its direction is refined)
        known = [] if vertical_aperture else [(x.onset, x.azimuth) for x in arrivals]
        arr = _measure(
            seg,
            fs,
            mics,
            c,
            band,
            noise_power,
            az,
            tc,
            fl,
            cfg,
            cache,
            known,
            t0 + a / fs,
            not_before,
        )
        if arr is None or not 0.0 <= arr.onset <= seg.shape[0] / fs:
            continue
        arr = dataclasses.replace(arr, onset=arr.onset + (t0 + a / fs))  # session time
        same = any(
            abs(np.angle(np.exp(1j * (arr.azimuth - x.azimuth)))) < cfg.same_direction
            and abs(arr.onset - x.onset) < cfg.same_time
            and x.vertical == arr.vertical
            for x in arrivals
        )
        if same or (tail and not arr.vertical):
            continue
        arrivals.append(arr)
        if len(arrivals) >= cfg.max_arrivals:
            break
    arrivals.sort(key=lambda x: x.onset)
    return arrivals, (times + t0 + a / fs, grid, srp, power)


def _steering_cached(cache: dict, mics, c, freqs, azimuth, elevation):
    """Steering matrix (D, M, F) of a direction set at a set of bins, computed once per event."""
    key = (len(freqs), float(freqs[0]), float(freqs[-1]), np.size(azimuth), np.size(elevation))
    if key not in cache:
        cache[key] = steering(mics, c, freqs, azimuth, elevation)
    return cache[key]


def _measure(
    seg,
    fs,
    mics,
    c,
    band,
    noise,
    az,
    tc,
    fl,
    cfg: ArrivalConfig,
    cache=None,
    known=(),
    t0=0.0,
    not_before: int = 0,
):
    """Onset, refined direction, level and spectrum of one candidate arrival.

    None when there is no measurable window, or when the candidate is certainly the
    same as one of ``known`` (``(onset, azimuth)`` pairs, session time): its onset
    (``t0`` is the session time of ``seg[0]``) within ``cfg.same_time`` of one and
    its direction, whatever the refinement within a grid step does, within
    ``cfg.same_direction``. The onset is sought from sample ``not_before`` of
    ``seg`` on (after an earlier arrival from the same direction).
    """
    cache = {} if cache is None else cache
    n = seg.shape[0]
    # onset: AIC on the beam toward the candidate over [window start - 1.5 frames, + 1 frame]
    lo = max(int(round(tc * fs)) - int(1.5 * fl), 0, int(not_before))
    hi = min(int(round(tc * fs)) + fl + fl // 2, n)
    if hi - lo < 16:
        return None
    y = beam(seg[lo:hi], fs, mics, c, az)
    noise_sd = float(np.sqrt(noise))
    onset = lo + leading_edge(y, aic_onset(y), noise_sd, int(round(cfg.frame * fs)))
    # direction: SRP-PHAT over the window starting just before the onset
    dw = max(int(round(cfg.direction_window * fs)), 16)
    s0 = max(int(np.floor(onset)) - 4, 0)
    win = seg[s0 : s0 + dw]
    if len(win) < 16:
        return None
    Xw, f = whitened_spectra(win.T, fs, band)
    # the full circle on this window; of its peaks, the one nearest the candidate
    grid = np.arange(0.0, 2 * np.pi, cfg.grid_step)
    has_elevation = np.ptp(mics[:, 2]) > 0.01
    if has_elevation:
        # azimuth x elevation; the azimuth profile is the best over elevation
        els = np.deg2rad(np.arange(-70.0, 71.0, 5.0))
        az2, el2 = np.meshgrid(grid, els)
        steer = _steering_cached(cache, mics, c, f, az2.ravel(), el2.ravel())
        pm = srp_from_steering(steer, Xw).reshape(len(els), len(grid))
        p = pm.max(axis=0)
    else:
        nfft = int(2 ** np.ceil(np.log2(max(2 * len(win), 64))))  # that of whitened_spectra
        fb = np.fft.rfftfreq(nfft, 1 / fs)
        i = np.flatnonzero((fb >= band[0]) & (fb <= band[1]))
        steer = _all_bins_steering(
            tuple(mics.ravel()), float(c), nfft, float(fs), cfg.grid_step, (0.0,)
        )
        p = _srp_map(Xw[None], steer[i[0] : i[-1] + 1])[0]
    peaks = local_peaks(p, grid, min_rel=0.5, min_sep=cfg.same_direction)
    az1 = min(peaks, key=lambda q: abs((q[0] - az + math.pi) % (2 * math.pi) - math.pi))[0]
    if not has_elevation and known:
        t = onset / fs + t0  # the onset the arrival would have (as extract_arrivals sets it)
        for xo, xa in known:
            # refine_azimuth moves az1 by at most a grid step
            apart = abs(np.angle(np.exp(1j * (az1 - xa)))) + cfg.grid_step
            if abs(t - xo) < cfg.same_time and apart < cfg.same_direction - 1e-9:
                return None
    el = None
    vertical = False
    if has_elevation:
        # the elevation at that azimuth (1 degree), then the azimuth at that elevation
        col = int(round(az1 / cfg.grid_step)) % len(grid)
        e0 = float(els[int(np.argmax(pm[:, col]))])
        fine = e0 + np.deg2rad(np.arange(-5.0, 5.5, 1.0))
        pe = srp_phat(Xw, f, mics, c, np.full(fine.shape, az1), fine)
        el = float(fine[int(np.argmax(pe))])
    az1, coh = refine_azimuth(Xw, f, mics, c, az1, cfg.grid_step, 0.0 if el is None else el)
    if el is not None:
        vertical = bool(abs(el) > cfg.max_elevation)
        # re-time it on the beam toward its full direction
        y = beam(seg[lo:hi], fs, mics, c, az1, el)
        onset = lo + leading_edge(y, aic_onset(y), noise_sd, int(round(cfg.frame * fs)))
    # level and spectrum from the beam toward the refined direction
    yb = beam(
        seg[s0 : min(s0 + max(dw, int(cfg.spectrum_window * fs)) + 32, n)],
        fs,
        mics,
        c,
        az1,
        0.0 if el is None else el,
    )
    peak = float(np.max(np.abs(yb[:dw]))) if len(yb) else 0.0
    snr = 10 * np.log10(max(float(_band_spectra(win.T, fs, band)[2]), 1e-300) / noise)
    sw = min(int(round(cfg.spectrum_window * fs)), len(yb))
    taper = np.ones(sw)
    q = max(sw // 4, 1)
    taper[-q:] = np.hanning(2 * q)[q:]
    nfft = 1024
    spec = np.abs(np.fft.rfft(yb[:sw] * taper, nfft))
    freqs = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (freqs >= band[0]) & (freqs <= band[1])
    return Arrival(
        onset=onset / fs,
        azimuth=float(np.angle(np.exp(1j * az1))),
        elevation=el,
        coherence=coh,
        peak=peak,
        snr_db=float(snr),
        freqs=freqs[sel],
        spectrum_db=20 * np.log10(np.maximum(spec[sel], 1e-30)),
        vertical=vertical,
    )
