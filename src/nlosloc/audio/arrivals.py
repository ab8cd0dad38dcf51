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
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from nlosloc.angles import wrap_angle
from nlosloc.audio.band import band_spectra
from nlosloc.audio.beamform import (
    local_maxima,
    local_peaks,
    refine_azimuth,
    separate_peaks,
    srp_from_steering,
    srp_phat,
    whitened_spectra,
)
from nlosloc.audio.config import ArrivalConfig, coherence_floor
from nlosloc.audio.dirmap import NoiseReference, direction_map, srp_map
from nlosloc.audio.onset import aic_onset, envelope_edge, leading_edge
from nlosloc.audio.spectra import arrival_spectrum
from nlosloc.audio.steering import (
    all_bins_steering,
    beam,
    has_vertical_aperture,
    steering_cached,
)
from nlosloc.timing import stage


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
    coh_floor = coherence_floor(noise.coherence, cfg)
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
    vertical_aperture = has_vertical_aperture(mics)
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
    if cfg.multipath.enabled and any(not x.vertical for x in arrivals):
        with stage(timer, "joint fit"):
            arrivals = joint_arrivals(
                seg,
                fs,
                mics,
                c,
                band,
                noise_power,
                arrivals,
                cfg,
                coh_floor,
                t0 + a / fs,
                (start - a) / fs,
            )
    return arrivals, (times + t0 + a / fs, grid, srp, power)


def joint_arrivals(
    seg, fs, mics, c, band, noise_power, arrivals, cfg, min_coherence, t0, t_detect=np.inf
):
    """The arrivals re-measured, and completed, by the joint fit of the event's early part.

    The detector's arrivals (``onset`` in session time, ``t0`` that of
    ``seg[0]``) seed :func:`~nlosloc.audio.multipath.fit_multipath`; the
    strongest gives the first wavelet. Each fitted path becomes an arrival
    timed by the fit, whose level, spectrum and coherence are measured on the
    beam toward it with every other path taken out. The detector's arrivals
    stand when the event is not impulsive enough to be fitted. Paths are sought
    from a millisecond before the first arrival or the event detector's onset
    (``t_detect``, s from ``seg[0]``), whichever is earlier: the detector may
    have fired on a later, stronger arrival than the first it found.
    """
    from nlosloc.audio.multipath import fit_multipath

    planar = [x for x in arrivals if not x.vertical]
    vert = has_vertical_aperture(mics)
    mp = cfg.multipath
    # the fitted window: from a little before the first arrival to the span's end and a
    # wavelet's length after it (times below are from its start)
    t_first = min(planar[0].onset - t0, t_detect)
    i0 = max(int(np.floor((t_first - 4e-3) * fs)), 0)
    t_last = max(t_first + mp.span, planar[0].onset - t0)  # (the first found is in)
    i1 = min(int(np.ceil((t_last + mp.max_wavelet) * fs)), seg.shape[0])
    t_a = t0 + i0 / fs
    inside = [x for x in arrivals if x.onset - t_a < (i1 - i0) / fs - mp.max_wavelet / 2]
    init = [(x.onset - t_a, x.azimuth, x.elevation or 0.0) for x in inside]
    ref = int(np.argmax([x.peak if not x.vertical else 0.0 for x in inside]))
    fit = fit_multipath(
        seg[i0:i1], fs, mics, c, band, noise_power, init, t_first - i0 / fs, mp, ref, min_coherence
    )
    if fit is None or not fit.paths:
        return arrivals
    out = [_path_arrival(fit, k, seg[i0:i1], noise_power, cfg, vert) for k in range(len(fit.paths))]
    out = [dataclasses.replace(x, onset=x.onset + t_a) for x in out if x is not None]
    # a path the detector did not find must be as coherent on its own beam as it asks
    # (each detector arrival vouches for the fitted path nearest to it, from its direction)
    vouched = set()
    for d in inside:
        near = [
            (abs(x.onset - d.onset), i)
            for i, x in enumerate(out)
            if abs(wrap_angle(x.azimuth - d.azimuth)) < cfg.same_direction
        ]
        if near:
            vouched.add(min(near)[1])
    out = [x for i, x in enumerate(out) if i in vouched or x.coherence >= min_coherence]
    # later arrivals beyond the fitted span stay as the detector found them
    t_end = t_first + t0 + mp.span
    out += [x for x in arrivals if x.onset > t_end and x not in inside]
    out.sort(key=lambda x: x.onset)
    return out[: cfg.max_arrivals]


def _path_arrival(fit, k: int, seg, noise_power: float, cfg: ArrivalConfig, vertical: bool):
    """Arrival of fitted path ``k``: its direction; its onset, level and spectrum on its own beam.

    The own beam is that of ``seg`` (the fitted window, full band) less every
    other path's fitted copy.
    """
    from nlosloc.audio.multipath import others_signals

    p = fit.paths[k]
    fs = fit.fs
    x = seg - others_signals(fit, k)[: len(seg)]  # (n, M)
    y = beam(x, fs, fit.mics, fit.c, p.azimuth, p.elevation)
    i = int(np.floor(p.time * fs))
    noise_sd = float(np.sqrt(noise_power))
    # timed as the detector times an arrival, on its own beam: the same feature for every
    # path whatever its shape (the fitted delay aligns a diffraction's centroid instead)
    fl = int(round(cfg.frame * fs))
    ms = int(round(1e-3 * fs))
    lo, hi = max(i - ms, 0), min(i + fl + ms, len(y))
    if hi - lo < 16:
        return None
    yw = y[lo:hi]
    # the fitted delay is near the edge already: the search starts a quarter ms before it
    coarse = float(max(p.time * fs - 0.25 * ms - lo, 0.0))
    onset = lo + envelope_edge(yw, coarse, noise_sd, fl)
    if abs(onset - p.time * fs) > 0.5 * ms:
        onset = p.time * fs  # (no edge of its own near the fitted delay: the delay)
    s0 = max(int(np.floor(lo + leading_edge(yw, coarse, noise_sd, fl))) - 4, 0)
    dw = max(int(round(cfg.direction_window * fs)), 16)
    win = x[s0 : s0 + dw]
    if len(win) < 16:
        return None
    Xw, f = whitened_spectra(win.T, fs, (fit.freqs[0], fit.freqs[-1]))
    coh = float(srp_phat(Xw, f, fit.mics, fit.c, np.array([p.azimuth]), p.elevation)[0])
    yb = y[s0 : s0 + max(dw, int(cfg.spectrum_window * fs)) + 32]
    peak = float(np.max(np.abs(yb[:dw])))
    snr = 10 * np.log10(
        max(float(band_spectra(win.T, fs, (fit.freqs[0], fit.freqs[-1]))[2]), 1e-300)
        / max(noise_power, 1e-300)
    )
    freqs, spectrum_db = arrival_spectrum(
        yb, fs, (fit.freqs[0], fit.freqs[-1]), int(round(cfg.spectrum_window * fs))
    )
    return Arrival(
        onset=float(onset / fs),
        azimuth=float(np.angle(np.exp(1j * p.azimuth))),
        elevation=float(p.elevation) if vertical else None,
        coherence=coh,
        peak=peak,
        snr_db=float(snr),
        freqs=freqs,
        spectrum_db=spectrum_db,
        vertical=bool(vertical and abs(p.elevation) > cfg.max_elevation),
    )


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
    coarse = aic_onset(y)
    onset = lo + envelope_edge(y, coarse, noise_sd, int(round(cfg.frame * fs)))
    # direction: SRP-PHAT over the window starting just before the pulse's first strong rise
    dw = max(int(round(cfg.direction_window * fs)), 16)
    s0 = max(
        int(np.floor(lo + leading_edge(y, coarse, noise_sd, int(round(cfg.frame * fs))))) - 4, 0
    )
    win = seg[s0 : s0 + dw]
    if len(win) < 16:
        return None
    Xw, f = whitened_spectra(win.T, fs, band)
    # the full circle on this window; of its peaks, the one nearest the candidate
    grid = np.arange(0.0, 2 * np.pi, cfg.grid_step)
    has_elevation = has_vertical_aperture(mics)
    if has_elevation:
        # azimuth x elevation; the azimuth profile is the best over elevation
        els = np.deg2rad(np.arange(-70.0, 71.0, 5.0))
        az2, el2 = np.meshgrid(grid, els)
        steer = steering_cached(cache, mics, c, f, az2.ravel(), el2.ravel())
        pm = srp_from_steering(steer, Xw).reshape(len(els), len(grid))
        p = pm.max(axis=0)
    else:
        nfft = int(2 ** np.ceil(np.log2(max(2 * len(win), 64))))  # that of whitened_spectra
        fb = np.fft.rfftfreq(nfft, 1 / fs)
        i = np.flatnonzero((fb >= band[0]) & (fb <= band[1]))
        steer = all_bins_steering(
            tuple(mics.ravel()), float(c), nfft, float(fs), cfg.grid_step, (0.0,)
        )
        p = srp_map(Xw[None], steer[i[0] : i[-1] + 1])[0]
    peaks = local_peaks(p, grid, min_rel=0.5, min_sep=cfg.same_direction)
    if not peaks:  # a flat (or undefined) response: no direction in this window
        return None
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
        onset = lo + envelope_edge(y, aic_onset(y), noise_sd, int(round(cfg.frame * fs)))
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
    snr = 10 * np.log10(max(float(band_spectra(win.T, fs, band)[2]), 1e-300) / noise)
    freqs, spectrum_db = arrival_spectrum(yb, fs, band, int(round(cfg.spectrum_window * fs)))
    return Arrival(
        onset=onset / fs,
        azimuth=float(np.angle(np.exp(1j * az1))),
        elevation=el,
        coherence=coh,
        peak=peak,
        snr_db=float(snr),
        freqs=freqs,
        spectrum_db=spectrum_db,
        vertical=vertical,
    )
