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

from dataclasses import dataclass, field

import numpy as np

from nlosloc.audio.beamform import (
    local_peaks,
    refine_azimuth,
    srp_from_steering,
    srp_phat,
    steering,
    unit_vectors,
    whitened_spectra,
)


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


@dataclass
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
    azimuth_map : float or None
        Direction in the map frame, rad (set by the caller from the pose).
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
    azimuth_map: float | None = None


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
    from scipy.signal import welch

    nper = int(min(256, len(segment), len(noise)))
    f, pe = welch(segment, fs, nperseg=nper, axis=0)
    _, pn = welch(noise, fs, nperseg=nper, axis=0)
    pe, pn = pe.mean(axis=1), pn.mean(axis=1)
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
    tau = (mics @ unit_vectors(azimuth, elevation)) / c  # (M,) advance of each mic
    f = np.fft.rfftfreq(nfft, 1 / fs)
    X = np.fft.rfft(audio_seg, nfft, axis=0)
    y = np.fft.irfft((X * np.exp(-2j * np.pi * f[:, None] * tau[None, :])).mean(axis=1), nfft)
    return y[:n]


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
    peaks = [
        i for i in range(i0, i1) if a[i] >= a[i - 1] and a[i] >= a[i + 1] and a[i] >= 0.5 * top
    ]
    if not peaks:
        return float(coarse)
    ip = peaks[0]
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


class _Steering:
    """Steering vectors of one direction grid at the bins of one band (cached per event)."""

    def __init__(self, mics, c, freqs, azimuth, elevation=0.0):
        u = unit_vectors(azimuth, elevation).reshape(-1, 3)
        tau = (u @ mics.T) / c  # (D, M)
        # (F, D, M) for a batched matmul over bins
        self.s = np.exp(-2j * np.pi * freqs[:, None, None] * tau[None, :, :])
        self.m = mics.shape[0]

    def power(self, Xw):
        """SRP of whitened spectra ``(K, M, F)`` -> ``(K, D)``."""
        y = np.matmul(self.s[None, :, :, :], np.transpose(Xw, (0, 2, 1))[:, :, :, None])[..., 0]
        return (np.abs(y) ** 2).sum(axis=1) / (self.m**2 * Xw.shape[2])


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
    frames = np.stack([seg[s : s + fl].T for s in starts])  # (K, M, fl)
    X, f, power = _band_spectra(frames, fs, band)
    grid = np.arange(0.0, 2 * np.pi, cfg.grid_step)
    srp = np.zeros((len(starts), len(grid)))
    # steer only the windows that stand above the quietest (the rest cannot hold an arrival)
    loud = power > (min_power if min_power is not None else -np.inf)
    if loud.any():
        Xl = X[loud]
        Xl = Xl / np.maximum(np.abs(Xl), 1e-30)
        if np.ptp(mics[:, 2]) > 0.01:
            # a vertical aperture: the map is the best over a few elevations, so that floor
            # and ceiling echoes show up (to be recognised and rejected) instead of hiding
            els = np.deg2rad(np.array([-60.0, -30.0, 0.0, 30.0, 60.0]))
            az2, el2 = np.meshgrid(grid, els)
            p = _Steering(mics, c, f, az2.ravel(), el2.ravel()).power(Xl)
            srp[loud] = p.reshape(len(Xl), len(els), len(grid)).max(axis=1)
        else:
            srp[loud] = _Steering(mics, c, f, grid).power(Xl)
    return starts / fs, grid, srp, power


def _band_spectra(frames: np.ndarray, fs: float, band):
    """Hann-windowed spectra of frames ``(..., M, n)`` in the band, and their in-band power.

    The power (per channel, mean over channels, Parseval with the window's
    energy) counts only the band: out-of-band energy, such as the pre-ringing
    of anti-aliasing filters, must not look like an arrival.
    """
    n = frames.shape[-1]
    nfft = int(2 ** np.ceil(np.log2(n)))
    win = np.hanning(n + 2)[1:-1]
    X = np.fft.rfft(frames * win, nfft, axis=-1)
    f = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (f >= band[0]) & (f <= band[1])
    X = X[..., sel]
    power = 2.0 * (np.abs(X) ** 2).sum(axis=-1).mean(axis=-1) / (nfft * (win**2).sum())
    return X, f[sel], power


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
    times, grid, srp, power = direction_map(seg, fs, mics, c, band, cfg, min_power=thr)
    coh_floor = 1.2 * noise.coherence
    noise = max(noise.power, 1e-300)
    # directional power: the window's power shared out by the SRP map
    dpow = srp * power[:, None]
    mem = max(int(round(cfg.memory / cfg.hop)), 1)
    persist = max(int(round(cfg.frame / cfg.hop)), 1)
    tol = max(int(round(np.deg2rad(3.0) / cfg.grid_step)), 1)
    candidates = []
    for k in range(len(times)):
        if power[k] < noise * 10 ** (cfg.min_snr_db / 10):
            continue
        past = dpow[max(k - mem, 0) : k].max(axis=0) if k > 0 else np.zeros_like(dpow[0])
        past = np.maximum(past, noise * srp[k].mean())
        for az, _ in local_peaks(srp[k], grid, min_rel=0.6, min_sep=cfg.same_direction):
            i = int(round(az / cfg.grid_step)) % len(grid)
            if dpow[k, i] <= past[i] * 10 ** (cfg.rise_db / 10):
                continue
            # a real arrival holds its direction while the window slides over it
            nxt = srp[k + 1 : k + 1 + persist]
            if len(nxt) == 0:
                continue
            near = np.take(nxt, np.arange(i - tol, i + tol + 1) % len(grid), axis=1).max(axis=1)
            held = np.mean(near >= 0.7 * nxt.max(axis=1))
            if held >= 0.75 and nxt.max() > coh_floor:
                candidates.append((times[k], az))
    arrivals: list[Arrival] = []
    cache: dict = {}
    fl = int(round(cfg.frame * fs))
    vertical_aperture = np.ptp(mics[:, 2]) > 0.01
    for tc, az in candidates:
        # the tail of an arrival already found (with a vertical aperture, measure it anyway:
        # it may be a floor or ceiling echo, to be recognised and rejected)
        tail = any(
            abs(np.angle(np.exp(1j * (az - x.azimuth)))) < cfg.same_direction
            and 0 <= tc - (x.onset - t0 - a / fs) < cfg.same_time + cfg.frame
            for x in arrivals
            if not x.vertical
        )
        if tail and not vertical_aperture:
            continue
        arr = _measure(seg, fs, mics, c, band, noise, az, tc, fl, cfg, cache)
        if arr is None:
            continue
        arr.onset += t0 + a / fs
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


def _measure(seg, fs, mics, c, band, noise, az, tc, fl, cfg: ArrivalConfig, cache=None):
    """Onset, refined direction, level and spectrum of one candidate arrival."""
    cache = {} if cache is None else cache
    n = seg.shape[0]
    # onset: AIC on the beam toward the candidate over [window start - 1.5 frames, + 1 frame]
    lo = max(int(round(tc * fs)) - int(1.5 * fl), 0)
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
        p = srp_from_steering(_steering_cached(cache, mics, c, f, grid, 0.0), Xw)
    peaks = local_peaks(p, grid, min_rel=0.5, min_sep=cfg.same_direction)
    az1 = min(peaks, key=lambda q: abs(np.angle(np.exp(1j * (q[0] - az)))))[0]
    el = None
    vertical = False
    if has_elevation:
        # the elevation at that azimuth (1 degree), then the azimuth at that elevation
        i = int(round(az1 / cfg.grid_step)) % len(grid)
        e0 = float(els[int(np.argmax(pm[:, i]))])
        fine = e0 + np.deg2rad(np.arange(-5.0, 5.5, 1.0))
        pe = srp_phat(Xw, f, mics, c, np.full(fine.shape, az1), fine)
        el = float(fine[int(np.argmax(pe))])
    az1, coh = refine_azimuth(Xw, f, mics, c, az1, cfg.grid_step, 0.0 if el is None else el)
    if has_elevation:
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
