"""The auditory front end of a session: events, their band, and their arrivals.

Everything is estimated from the recording itself: the noise floor and the
detection threshold (:mod:`nlosloc.audio.events`), each event's band from
its spectrum against the noise just before it, and its arrivals
(:mod:`nlosloc.audio.arrivals`). Directions are turned into the map frame
through the SLAM pose at each arrival's onset.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from nlosloc.audio.arrivals import Arrival, extract_arrivals
from nlosloc.audio.band import band_from_psd, event_and_noise_psd
from nlosloc.audio.config import ArrivalConfig
from nlosloc.audio.dirmap import noise_reference
from nlosloc.audio.events import EventConfig, SoundEvent, detect_events
from nlosloc.audio.spectra import diffraction_loss
from nlosloc.configfile import require_finite, require_positive
from nlosloc.io.read import dc_offsets
from nlosloc.timing import stage


@dataclass(frozen=True)
class FrontEndConfig:
    """Settings of the whole auditory front end."""

    events: EventConfig = field(default_factory=EventConfig)
    arrivals: ArrivalConfig = field(default_factory=ArrivalConfig)
    band_snr_db: float = 6.0
    noise_span: float = 0.1

    def __post_init__(self):
        require_positive(self, "noise_span")
        require_finite(self, "band_snr_db")


@dataclass
class EventAnalysis:
    """What the front end found in one sound event.

    Attributes
    ----------
    event : SoundEvent
    t : float
        Session time of the first arrival's onset, s.
    band : (f_lo, f_hi)
        Hz, estimated from the event against the noise before it.
    noise_power : float
        Mean noise power per channel there.
    arrivals : list of Arrival
        Accepted arrivals (floor and ceiling echoes removed), earliest first.
    rejected : list of Arrival
        Arrivals judged floor or ceiling echoes.
    direction_map : tuple
        ``(times, grid, srp, power)`` of :func:`~nlosloc.audio.dirmap.direction_map`.
    pose : (3,) array
        SLAM pose at the first onset.
    """

    event: SoundEvent
    t: float
    band: tuple
    noise_power: float
    arrivals: list[Arrival]
    rejected: list[Arrival]
    direction_map: tuple
    pose: np.ndarray

    @property
    def first(self) -> Arrival | None:
        """The first arrival."""
        return self.arrivals[0] if self.arrivals else None

    def strongest_later(self) -> Arrival | None:
        """The later arrival with the highest peak (None if there is no later arrival)."""
        later = self.arrivals[1:]
        return max(later, key=lambda a: a.peak) if later else None

    def published_nlos_test(self) -> bool | None:
        """The paper's test: NLOS when the first arrival is weaker than a later one."""
        later = self.strongest_later()
        if self.first is None or later is None:
            return None
        return self.first.peak < later.peak

    def loss(self) -> float | None:
        """Diffraction loss (eq. 5) between the first and the strongest later arrival, dB·Hz."""
        later = self.strongest_later()
        if self.first is None or later is None:
            return None
        return diffraction_loss(self.first, later)


def centroid_from_psd(f, pe, pn, band) -> float:
    """Centroid of an event's power above the noise within its band, Hz.

    From the PSDs of :func:`.band.event_and_noise_psd` (Hz, and power per Hz).
    """
    ex = np.maximum(np.asarray(pe, dtype=float) - pn, 0.0)
    sel = (f >= band[0]) & (f <= band[1])
    if ex[sel].sum() <= 0:
        return float(np.sqrt(band[0] * band[1]))
    return float((f[sel] * ex[sel]).sum() / ex[sel].sum())


def windows_for_band(cfg: ArrivalConfig, band, centroid: float) -> ArrivalConfig:
    """Direction-map windows long enough for the event's sound.

    A window should hold a few periods of the signal: 2.5 periods at the
    centroid of its spectrum, at most 4 ms, and the hop, direction and
    spectrum windows scale with it; unless that is under 1.5 ``cfg.frame`` (a
    click centred above ~1.7 kHz keeps the short windows, which separate close
    arrivals best). A 1 kHz pulse gets about 2.5 ms.
    """
    fc = max(float(centroid), 1.0)
    frame = float(np.clip(2.5 / fc, cfg.frame, 4e-3))
    if frame < 1.5 * cfg.frame:
        # a click whose band reaches a few kilohertz keeps the short windows, which
        # separate close arrivals best
        return cfg
    k = frame / cfg.frame
    return dataclasses.replace(
        cfg,
        frame=frame,
        hop=cfg.hop * k,
        direction_window=cfg.direction_window * k,
        spectrum_window=max(cfg.spectrum_window, 2 * frame),
        memory=cfg.memory * k,
    )


def _noise_segment(audio, fs, start, prev_stop, span, lookback):
    """Audio of ``span`` s before an event's search window (after the previous event)."""
    guard = int((lookback + 0.005) * fs)
    b = max(start - guard, 1)
    a = max(b - int(span * fs), prev_stop, 0)
    if b - a < int(0.01 * fs):
        a, b = 0, max(min(int(span * fs), start - guard), int(0.01 * fs))
    return audio[a:b]


def remove_dc(audio: np.ndarray) -> np.ndarray:
    """The recording less each channel's DC offset, where one matters.

    See :func:`nlosloc.io.read.dc_offsets`.

    Parameters
    ----------
    audio : (n_samples, n_channels) array

    Returns
    -------
    numpy.ndarray
        Same shape; ``audio`` itself when no channel has a significant offset
        (the reader has removed it already from a session read from files).
    """
    offset = dc_offsets(audio)
    return audio if offset is None else audio - offset.astype(audio.dtype)


def analyse_audio(
    session, cfg: FrontEndConfig | None = None, progress=None, timer=None, dropped=None
) -> list[EventAnalysis]:
    """Run the auditory front end over a session.

    Parameters
    ----------
    session : nlosloc.io.Session
    cfg : FrontEndConfig, optional
    progress : callable, optional
        ``progress(done, total)`` after each event.
    timer : nlosloc.timing.StageTimer, optional
        Adds the time of event detection, of beamforming (the short-time
        direction maps), of the joint multi-path fit and of the rest of arrival
        extraction (band, noise, onsets, direction refinement, spectra).
    dropped : list, optional
        Gets ``(t, reason)`` for each detected event that yielded no arrival
        (session time of its detection, s; one line of why), so that none is
        lost unsaid.

    Returns
    -------
    list of EventAnalysis
        In time order.
    """
    cfg = cfg or FrontEndConfig()
    fs = session.sample_rate
    with stage(timer, "event detection"):
        audio = remove_dc(session.audio)
        events = detect_events(audio, fs, cfg.events)
    out = []
    prev_stop = 0
    seen = ("beamforming", "joint fit")
    before = {k: timer.seconds.get(k, 0.0) for k in seen} if timer is not None else {}
    t_arrivals = time.perf_counter()
    for k, ev in enumerate(events):
        noise = _noise_segment(
            audio, fs, ev.start, prev_stop, cfg.noise_span, cfg.arrivals.lookback
        )
        seg = audio[ev.start : ev.start + int(cfg.arrivals.span * fs)]
        # the event's band and the centroid of its spectrum, from one pair of PSDs
        psd = event_and_noise_psd(seg, noise, fs)
        band = band_from_psd(*psd, fs, cfg.band_snr_db)
        acfg = windows_for_band(cfg.arrivals, band, centroid_from_psd(*psd, band))
        ref = noise_reference(
            noise,
            fs,
            session.array,
            session.speed_of_sound,
            band,
            dataclasses.replace(acfg, hop=acfg.frame),
        )
        arrivals, dmap = extract_arrivals(
            audio,
            fs,
            ev.start,
            session.array,
            session.speed_of_sound,
            band,
            ref,
            acfg,
            t0=session.start_time,
            earliest=prev_stop,
            timer=timer,
        )
        noise_power = ref.power
        prev_stop = ev.stop
        if not arrivals:
            if dropped is not None:
                dropped.append(
                    (
                        session.start_time + ev.start / fs,
                        f"no arrival stood out of the noise in {band[0]:.0f}-{band[1]:.0f} Hz "
                        + (
                            f"(event peak {ev.peak_db:.1f} dB above the floor)"
                            if ev.peak_db < 200
                            else "(on a silent floor)"
                        ),
                    )
                )
            continue
        t = next((a.onset for a in arrivals if not a.vertical), arrivals[0].onset)
        # the SLAM pose at every onset and at the event's time, in one interpolation
        poses = session.pose_at(np.array([a.onset for a in arrivals] + [t]))
        arrivals = [a.in_map(yaw) for a, yaw in zip(arrivals, poses[:-1, 2], strict=True)]
        kept = [a for a in arrivals if not a.vertical]
        rejected = [a for a in arrivals if a.vertical]
        out.append(EventAnalysis(ev, t, band, noise_power, kept, rejected, dmap, poses[-1].copy()))
        if progress:
            progress(k + 1, len(events))
    if timer is not None:
        # arrival extraction, less the beamforming and the joint fit already counted
        spent = time.perf_counter() - t_arrivals
        counted = sum(timer.seconds.get(k, 0.0) - before[k] for k in seen)
        timer.seconds["arrival extraction"] += spent - counted
        timer.calls["arrival extraction"] += 1
    return out
