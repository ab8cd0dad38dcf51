"""Sound events: impulsive onsets in a continuous multichannel recording.

Detector: the channel-summed power, smoothed over a short window, against an
adaptive noise floor (a low running quantile of that power over the
surrounding second). The threshold is set from the floor's own statistics:
the smoothed noise power is close to a scaled chi-square variable whose
effective degrees of freedom nu = 2 mean^2 / var are measured on the quietest
blocks, and the threshold is its quantile for a chosen false-alarm
probability per window (so coloured or non-Gaussian noise raises it by
itself). Everything is estimated from the data; nothing assumes the pulse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, stats


@dataclass(frozen=True)
class EventConfig:
    """Event detector settings.

    Attributes
    ----------
    window : float
        Power smoothing window, s.
    octaves : tuple of float
        Centre frequencies of octave bands watched besides the whole band (Hz):
        a click whose energy sits in a few kilohertz stands far higher above
        the noise in its own octaves than over the whole band; each band has
        its own floor and threshold, and an event is declared when any band
        crosses (the false-alarm rate grows only with the number of bands).
    highpass : float
        The detector looks at the audio high-passed at this frequency (Hz;
        2nd-order Butterworth; 0 for none): ambient noise is mostly below a few
        hundred hertz (1/f), and its slow power swings would otherwise look
        like events; clicks and voices carry their onsets above it.
    tail_margin_db : float
        The threshold is also at least this far above the typical peak of the
        smoothed power within a quiet block (the median over the quietest half
        of the blocks of each block's largest value over the floor): a
        data-driven tail that heavy-tailed or coloured noise raises by itself,
        and that the few blocks holding events cannot move.
    block : float
        Block length for the noise-floor statistics, s.
    floor_span : float
        Span of the running noise floor, s.
    floor_quantile : float
        Quantile of the block medians taken as the floor (robust to events).
    false_alarm : float
        Probability that one window of noise exceeds the threshold.
    min_rise_db : float
        The threshold is at least this far above the floor, dB.
    holdoff : float
        After an event ends, no new event starts for this long, s.
    max_length : float
        Longest event, s.
    quiet : float
        An event ends when the power stays below threshold this long, s.
    """

    window: float = 0.5e-3
    highpass: float = 300.0
    octaves: tuple = (500.0, 1000.0, 2000.0, 4000.0, 8000.0)
    tail_margin_db: float = 3.0
    block: float = 0.02
    floor_span: float = 1.0
    floor_quantile: float = 0.25
    false_alarm: float = 1e-9
    min_rise_db: float = 3.0
    holdoff: float = 0.05
    max_length: float = 0.1
    quiet: float = 0.02


@dataclass(frozen=True)
class SoundEvent:
    """One impulsive event.

    Attributes
    ----------
    start : int
        Sample index where the smoothed power first crosses the threshold.
    stop : int
        Sample index where the event ends.
    peak_db : float
        Peak smoothed power over the floor, dB.
    floor : float
        Noise floor there: mean power per channel, (units of the audio)^2.
    threshold : float
        Threshold applied, same units as ``floor``.
    """

    start: int
    stop: int
    peak_db: float
    floor: float
    threshold: float


def smoothed_power(audio: np.ndarray, fs: float, window: float, highpass: float = 0.0):
    """Mean power per channel, smoothed with a centred moving average.

    Parameters
    ----------
    audio : (n_samples, n_channels) array
    fs : float
        Hz.
    window : float
        s.
    highpass : float
        Cut-off of a 2nd-order Butterworth high-pass applied first, Hz (0: none).

    Returns
    -------
    numpy.ndarray
        ``(n_samples,)`` power.
    """
    x = np.asarray(audio, dtype=float)
    if highpass > 0:
        from scipy.signal import butter, sosfilt

        x = sosfilt(butter(2, highpass, "highpass", fs=fs, output="sos"), x, axis=0)
    p = np.mean(x**2, axis=1)
    w = max(int(round(window * fs)), 1)
    return ndimage.uniform_filter1d(p, w, mode="nearest")


def noise_floor(power: np.ndarray, fs: float, cfg: EventConfig):
    """Running noise floor and threshold of a smoothed power signal.

    Returns
    -------
    floor, threshold : (n_samples,) arrays
    nu : float
        Effective degrees of freedom of the smoothed noise power.
    """
    b = max(int(round(cfg.block * fs)), 1)
    nb = max(len(power) // b, 1)
    blocks = power[: nb * b].reshape(nb, -1) if len(power) >= b else power[None, :]
    med = np.median(blocks, axis=1)
    span = max(int(round(cfg.floor_span / cfg.block)), 1)
    floor_b = ndimage.percentile_filter(med, 100 * cfg.floor_quantile, size=span, mode="nearest")
    # effective dof from the quietest half of the blocks: nu = 2 mean^2 / var (Gamma fit)
    quiet = blocks[med <= np.median(med)]
    m, v = quiet.mean(axis=1), quiet.var(axis=1)
    ok = v > 0
    nu = float(np.median(2.0 * m[ok] ** 2 / v[ok])) if ok.any() else 1e6
    # for stationary noise the median of the smoothed power sits below its mean by about
    # 2/(3 nu) of it (Gamma median); undo that so the floor estimates the mean
    mean_over_median = 1.0 / max(stats.gamma.median(nu / 2, scale=2 / nu), 1e-12)
    floor_b = floor_b * mean_over_median
    k = max(stats.gamma.isf(cfg.false_alarm, nu / 2, scale=2 / nu), 10 ** (cfg.min_rise_db / 10))
    # the largest excursion of the quiet blocks above their own floor, with a margin
    quiet_floor = np.repeat(floor_b[med <= np.median(med)], quiet.shape[1]).reshape(quiet.shape)
    tail = (
        float(np.median(np.max(quiet / np.maximum(quiet_floor, 1e-300), axis=1)))
        if quiet.size
        else 0.0
    )
    k = max(k, tail * 10 ** (cfg.tail_margin_db / 10))
    centres = (np.arange(nb) + 0.5) * b
    floor = np.interp(np.arange(len(power)), centres, floor_b)
    return floor, k * floor, nu


def detect_events(audio: np.ndarray, fs: float, cfg: EventConfig | None = None) -> list[SoundEvent]:
    """Find impulsive events.

    Parameters
    ----------
    audio : (n_samples, n_channels) array
        The recording (any units).
    fs : float
        Sample rate, Hz.
    cfg : EventConfig, optional

    Returns
    -------
    list of SoundEvent
        In time order.
    """
    cfg = cfg or EventConfig()
    power = smoothed_power(audio, fs, cfg.window, cfg.highpass)
    floor, thr, _ = noise_floor(power, fs, cfg)
    above = power > thr
    # the octave bands: each with its own floor and threshold
    from scipy.signal import butter, sosfilt

    x = np.asarray(audio, dtype=float)
    for fc in cfg.octaves:
        lo, hi = fc / np.sqrt(2), min(fc * np.sqrt(2), 0.45 * fs)
        if lo >= hi:
            continue
        sos = butter(2, (lo, hi), "bandpass", fs=fs, output="sos")
        pb = smoothed_power(sosfilt(sos, x, axis=0), fs, max(cfg.window, 2.0 / fc), 0.0)
        _, thr_b, _ = noise_floor(pb, fs, cfg)
        above |= pb > thr_b
    quiet_n = max(int(cfg.quiet * fs), 1)
    max_n = int(cfg.max_length * fs)
    hold_n = int(cfg.holdoff * fs)
    events = []
    n = 0
    idx = np.flatnonzero(above)
    while True:
        nxt = idx[np.searchsorted(idx, n)] if np.searchsorted(idx, n) < len(idx) else None
        if nxt is None:
            break
        start = int(nxt)
        # the event lasts until the power stays below threshold for `quiet` seconds
        stop = start
        j = np.searchsorted(idx, start)
        while j + 1 < len(idx) and idx[j + 1] - idx[j] <= quiet_n and idx[j + 1] - start < max_n:
            j += 1
        stop = int(min(idx[j] + 1, start + max_n, len(power)))
        seg = slice(start, max(stop, start + 1))
        peak_db = float(10 * np.log10(np.max(power[seg]) / max(floor[start], 1e-300)))
        events.append(SoundEvent(start, stop, peak_db, float(floor[start]), float(thr[start])))
        n = stop + hold_n
    return events
