"""Sound events: impulsive onsets in a continuous multichannel recording.

Detector: the channel-summed power, smoothed over a short window, against an
adaptive noise floor (a low running quantile of that power over the
surrounding second). The threshold is set from the floor's own statistics:
the smoothed noise power is close to a scaled chi-square variable whose
effective degrees of freedom nu = 2 mean^2 / var are measured on the quietest
blocks, and the threshold is its quantile for a chosen false-alarm
probability per window (so coloured or non-Gaussian noise raises it by
itself). Everything is estimated from the data; nothing assumes the pulse.

The same test runs on the whole band and on a few octave bands. The lowest
octave, whose long centred window makes it lead a broadband onset and so fix
the event's start sample, is filtered in the time domain at the full rate; the
whole band and the other octaves are measured on a short-time spectrum (64-sample
Hann frames, half overlapping), one FFT per frame and channel for all of them
instead of one IIR filter per band and channel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, special

from nlosloc.configfile import ConfigError, require_finite, require_positive


@dataclass(frozen=True)
class EventConfig:
    """Event detector settings.

    Attributes
    ----------
    window : float
        Shortest power smoothing window, s: the lowest octave, filtered in the time
        domain, is smoothed over ``max(window, 2 / fc)``; the whole band and the
        other octaves are measured over the short-time spectrum's frames (1.3 ms
        at 48 kHz).
    octaves : tuple of float
        Centre frequencies of octave bands watched besides the whole band (Hz):
        a click whose energy sits in a few kilohertz stands far higher above
        the noise in its own octaves than over the whole band; each band has
        its own floor and threshold, and an event is declared when any band
        crosses (the false-alarm rate grows only with the number of bands).
    highpass : float
        The whole band is the audio high-passed at this frequency (Hz; the
        response of a 2nd-order Butterworth; 0 for none): ambient noise is mostly
        below a few hundred hertz (1/f), and its slow power swings would otherwise
        look like events; clicks and voices carry their onsets above it.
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

    def __post_init__(self):
        require_positive(self, "window", "highpass", "block", "floor_span", "false_alarm")
        require_positive(self, "holdoff", "max_length", "quiet")
        require_finite(self, "tail_margin_db", "floor_quantile", "min_rise_db")
        if not 0 < self.floor_quantile < 1 or not self.false_alarm < 1:
            raise ConfigError("floor_quantile and false_alarm: expected values in (0, 1)")
        if not self.octaves or any(not 0 < float(f) < math.inf for f in self.octaves):
            raise ConfigError(f"octaves: expected positive frequencies, got {self.octaves!r}")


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

    Parameters
    ----------
    power : (n,) array
        Smoothed power, sampled at ``fs``.
    fs : float
        Rate of ``power``, Hz (the audio's, or a short-time spectrum's frame rate).
    cfg : EventConfig

    Returns
    -------
    floor, threshold : (n,) arrays
    nu : float
        Effective degrees of freedom of the smoothed noise power.
    """
    model = _FloorModel.fit(power, fs, cfg)
    floor = model.floor(np.arange(len(power)))
    return floor, model.k * floor, model.nu


@dataclass(frozen=True)
class _FloorModel:
    """Noise floor at block centres and the threshold factor over it (see :func:`noise_floor`)."""

    centres: np.ndarray
    floor_b: np.ndarray
    k: float
    nu: float

    @classmethod
    def fit(cls, power: np.ndarray, fs: float, cfg: EventConfig) -> _FloorModel:
        b = max(int(round(cfg.block * fs)), 1)
        nb = max(len(power) // b, 1)
        blocks = power[: nb * b].reshape(nb, -1) if len(power) >= b else power[None, :]
        med = np.median(blocks, axis=1)
        span = max(int(round(cfg.floor_span / cfg.block)), 1)
        floor_b = ndimage.percentile_filter(
            med, 100 * cfg.floor_quantile, size=span, mode="nearest"
        )
        # effective dof from the quietest half of the blocks: nu = 2 mean^2 / var (Gamma fit)
        is_quiet = med <= np.median(med)
        quiet = blocks[is_quiet]
        m, v = quiet.mean(axis=1), quiet.var(axis=1)
        ok = v > 0
        nu = float(np.median(2.0 * m[ok] ** 2 / v[ok])) if ok.any() else 1e6
        # for stationary noise the median of the smoothed power sits below its mean by about
        # 2/(3 nu) of it (Gamma median); undo that so the floor estimates the mean
        # (Gamma(nu / 2, scale 2 / nu) quantiles through scipy.special, as scipy.stats.gamma
        # computes them, without its per-call overhead)
        mean_over_median = 1.0 / max(special.gammaincinv(nu / 2, 0.5) * (2 / nu), 1e-12)
        floor_b = floor_b * mean_over_median
        k = max(
            special.gammainccinv(nu / 2, cfg.false_alarm) * (2 / nu), 10 ** (cfg.min_rise_db / 10)
        )
        # the largest excursion of the quiet blocks above their own floor, with a margin
        # (max(q / f) = max(q) / f: the floor is one number per block)
        tail = (
            float(np.median(quiet.max(axis=1) / np.maximum(floor_b[is_quiet], 1e-300)))
            if quiet.size
            else 0.0
        )
        k = max(k, tail * 10 ** (cfg.tail_margin_db / 10))
        return cls((np.arange(nb) + 0.5) * b, floor_b, float(k), nu)

    def floor(self, i) -> np.ndarray:
        """Floor at sample (or frame) indices ``i``, interpolated between block centres."""
        return np.interp(i, self.centres, self.floor_b)

    def above(self, power: np.ndarray) -> np.ndarray:
        """Indices where ``power`` exceeds the threshold ``k * floor``."""
        # the floor never dips below its lowest block value: test only those samples exactly
        cand = np.flatnonzero(power > self.k * self.floor_b.min() * (1 - 1e-9))
        return cand[power[cand] > self.k * self.floor(cand)]


def _octave_edges(fc: float, fs: float):
    """Band edges of the octave centred on ``fc`` (Hz), the upper one at most 0.45 fs."""
    return fc / np.sqrt(2), min(fc * np.sqrt(2), 0.45 * fs)


@functools.lru_cache(maxsize=64)
def _butter_sos(fs: float, edges, btype: str) -> np.ndarray:
    """2nd-order Butterworth sections (cached: the same few bands serve every session)."""
    from scipy.signal import butter

    sos = butter(2, edges, btype, fs=fs, output="sos")
    sos.flags.writeable = False
    return sos


@functools.lru_cache(maxsize=16)
def _band_weights(fs: float, highpass: float, octaves: tuple) -> np.ndarray:
    """Weights ``(_FRAME // 2 + 1, 1 + len(octaves))`` from a frame's power spectrum to band powers.

    See :func:`_spectral_band_powers`.
    """
    from scipy.signal import sosfreqz

    f = np.fft.rfftfreq(_FRAME, 1 / fs)
    win = np.hanning(_FRAME + 2)[1:-1]
    resp = [np.ones_like(f)]
    if highpass > 0:
        resp[0] = np.abs(sosfreqz(_butter_sos(fs, highpass, "highpass"), f, fs=fs)[1]) ** 2
    for fc in octaves:
        sos = _butter_sos(fs, _octave_edges(fc, fs), "bandpass")
        resp.append(np.abs(sosfreqz(sos, f, fs=fs)[1]) ** 2)
    # one-sided Parseval with the window's energy; pre-emphasis undone
    # (|1 - e^{-j w}|^2 = 4 sin^2(w / 2); DC carries no power after differencing)
    weights = np.array(resp).T * np.where((f > 0) & (f < fs / 2), 2.0, 1.0)[:, None]
    emph = 4 * np.sin(np.pi * f / fs) ** 2
    weights[1:] /= emph[1:, None]
    weights[0] = 0.0
    weights /= _FRAME * (win**2).sum()
    weights = weights.astype(np.float32)
    weights.flags.writeable = False
    return weights


def _lead_octave_power(audio: np.ndarray, fs: float, fc: float, cfg: EventConfig) -> np.ndarray:
    """Smoothed power of the octave at ``fc`` at the full rate (2nd-order Butterworth, 2/fc window).

    The same as ``smoothed_power(sosfilt(sos, audio, axis=0), ...)``, computed block by block
    (the filter's state carried over: the same recursion) with the channels as rows, so that
    the working arrays stay in cache.
    """
    from scipy.signal import sosfilt

    sos = _butter_sos(float(fs), _octave_edges(fc, fs), "bandpass").copy()  # sosfilt writes it
    n, m = audio.shape
    p = np.empty(n)
    zi = np.zeros((sos.shape[0], m, 2))
    for a in range(0, n, _BLOCK):
        y, zi = sosfilt(sos, audio[a : a + _BLOCK].T, axis=-1, zi=zi)  # (M, block) float64
        p[a : a + _BLOCK] = np.einsum("mn,mn->n", y, y) / m
    w = max(int(round(max(cfg.window, 2.0 / fc) * fs)), 1)
    return ndimage.uniform_filter1d(p, w, mode="nearest")


# samples per block of the time-domain filter (small enough to stay in cache)
_BLOCK = 8192
# short-time spectrum of the other bands: 64-sample Hann frames, half overlapping, computed
# 256 frames at a time
_FRAME = 64
_HOP = 32
_FRAMES_PER_BLOCK = 256


def _spectral_band_powers(audio: np.ndarray, fs: float, cfg: EventConfig, octaves):
    """Smoothed power of the whole band and of ``octaves`` from a short-time spectrum.

    Each frame's power spectrum (mean over channels) is weighted by the squared
    magnitude response of the band's filter (the detector's high-pass for the
    whole band, a 2nd-order Butterworth octave for the others): the frame's
    power in that band. The audio is first differenced (pre-emphasis, undone
    in the weights) so that strong low-frequency noise does not leak into the
    low bins through the window's main lobe.

    Returns
    -------
    power : (J, 1 + len(octaves)) array
        Whole band first, (units of the audio)^2, one row per frame; frame j
        covers samples ``[j * _HOP, j * _HOP + _FRAME)``.
    """
    import scipy.fft

    n, m = audio.shape
    nfr = (n - _FRAME) // _HOP + 1 if n >= _FRAME else 0
    weights = _band_weights(float(fs), float(cfg.highpass), tuple(float(f) for f in octaves)) / m
    win = np.hanning(_FRAME + 2)[1:-1].astype(np.float32)
    half = _FRAME // _HOP  # a frame is `half` consecutive hops (2)
    out = np.zeros((nfr, weights.shape[1]))
    for j0 in range(0, nfr, _FRAMES_PER_BLOCK):
        j1 = min(j0 + _FRAMES_PER_BLOCK, nfr)
        a, b = j0 * _HOP, (j1 - 1) * _HOP + _FRAME
        x = np.asarray(audio[max(a - 1, 0) : b], dtype=np.float32).T
        d = np.diff(x, axis=1) if a > 0 else np.diff(x, axis=1, prepend=np.float32(0))
        # frame j = hops j and j + 1: window each half from the hops, without overlapping views
        hops = d.reshape(m, -1, _HOP)
        frames = np.empty((m, j1 - j0, _FRAME), dtype=np.float32)
        for h in range(half):
            sl = slice(h * _HOP, (h + 1) * _HOP)
            np.multiply(hops[:, h : h + j1 - j0], win[sl], out=frames[:, :, sl])
        spec = scipy.fft.rfft(frames, axis=-1, workers=1)
        ps = (spec.real**2 + spec.imag**2).sum(axis=0)  # (frames, bins), summed over channels
        out[j0:j1] = ps @ weights
    return out


def detect_events(audio: np.ndarray, fs: float, cfg: EventConfig | None = None) -> list[SoundEvent]:
    """Find impulsive events.

    Each band (the whole band and every octave) has its own floor and
    threshold; an event starts where any band first crosses. The lowest octave,
    whose long centred window makes it lead a broadband onset, is filtered in
    the time domain at the full rate, so that it times the onset to the sample;
    the whole band and the other octaves are measured on a short-time spectrum
    (1.3 ms frames at 48 kHz, half overlapping), which is much cheaper than a
    filter per band and channel and times them to half a frame.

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
        In time order. ``peak_db``, ``floor`` and ``threshold`` are those of the
        whole band (its frame power).
    """
    cfg = cfg or EventConfig()
    audio = np.asarray(audio)
    n = audio.shape[0]
    octaves = [fc for fc in cfg.octaves if _octave_edges(fc, fs)[0] < _octave_edges(fc, fs)[1]]
    above = np.zeros(n, dtype=bool)
    # the lowest octave, at the full rate
    if octaves:
        lead = min(octaves)
        above[_FloorModel.fit(p := _lead_octave_power(audio, fs, lead, cfg), fs, cfg).above(p)] = (
            True
        )
        octaves.remove(lead)
    # the whole band and the other octaves, frame by frame; a frame above its threshold
    # marks the hop around its centre
    frames = _spectral_band_powers(audio, fs, cfg, octaves)
    models = [_FloorModel.fit(frames[:, i], fs / _HOP, cfg) for i in range(frames.shape[1])]
    lo = _FRAME // 2 - _HOP // 2
    hop = np.arange(_HOP)
    for i, model in enumerate(models):
        hits = model.above(frames[:, i])
        above[np.minimum(lo + hits[:, None] * _HOP + hop, n - 1).ravel()] = True
    whole = frames[:, 0] if len(frames) else None
    quiet_n = max(int(cfg.quiet * fs), 1)
    max_n = int(cfg.max_length * fs)
    hold_n = int(cfg.holdoff * fs)
    events = []
    n = 0
    idx = np.flatnonzero(above)
    gap_ok = np.diff(idx) <= quiet_n  # gap_ok[j]: idx[j + 1] follows idx[j] closely enough
    while True:
        j = int(np.searchsorted(idx, n))
        if j >= len(idx):
            break
        start = int(idx[j])
        # the event lasts until the power stays below threshold for `quiet` seconds (and at
        # most max_length): the last crossing reached through short gaps
        end = int(np.searchsorted(idx, start + max_n))  # idx[j + 1 :end] lie within max_length
        broken = np.flatnonzero(~gap_ok[j : max(end - 1, j)])
        j = j + int(broken[0]) if len(broken) else max(end - 1, j)
        stop = int(min(idx[j] + 1, start + max_n, len(above)))
        events.append(_event(start, stop, whole, models[0] if whole is not None else None))
        n = stop + hold_n
    return events


def _event(start: int, stop: int, whole, model) -> SoundEvent:
    """A SoundEvent with the whole band's peak, floor and threshold (frame powers)."""
    if whole is None:
        return SoundEvent(start, stop, float("nan"), float("nan"), float("nan"))
    # frames whose centres fall within the event (at least the one nearest its start)
    j0 = min(max(int(np.ceil((start - _FRAME / 2) / _HOP)), 0), len(whole) - 1)
    j1 = max(int(np.floor((stop - _FRAME / 2) / _HOP)), j0)
    floor = float(model.floor((start - _FRAME / 2) / _HOP))
    peak_db = float(10 * np.log10(np.max(whole[j0 : j1 + 1]) / max(floor, 1e-300)))
    return SoundEvent(start, stop, peak_db, floor, float(model.k * floor))
