"""Settings of the arrival extraction and of its short-time direction map."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nlosloc.configfile import require_finite, require_positive


@dataclass(frozen=True)
class MultipathConfig:
    """Settings of the joint multi-path fit (times in s, angles in rad).

    Attributes
    ----------
    enabled : bool
        Fit the event's early part jointly (else the detector's arrivals stand).
    span : float
        Time after the first arrival that is fitted.
    max_paths : int
        Most paths in the model.
    sweeps : int
        SAGE sweeps over the paths after each path is added.
    search_step : float
        Direction grid of the search for a new path.
    refine_width : float
        Half-width of a path's direction re-estimate (around its current one).
    refine_delay : float
        Half-width of a path's delay re-estimate.
    bic_params : int
        Real parameters per path in the information criterion (3): delay,
        azimuth, complex gain and complex tilt.
    overlap_direction : float
        A new path within this of a fitted one's direction, and within the
        wavelet's length of its time, overlaps it ...
    overlap_db : float
        ... and must then be at least this strong relative to it (dB): weaker,
        it is what an imperfect template leaves of the fitted path, not a path.
    alternations : int
        Rounds of paths-then-wavelet re-estimation.
    dynamic_range_db : float
        Paths more than this below the strongest are not kept (what an imperfect
        template leaves at a high SNR; the localizer needs the arrivals within
        10 dB of the first).
    satellite_direction : float
        Before the wavelet is re-estimated, a path this close in direction to a
        stronger one, within the wavelet's length, is taken as a lobe of the
        wavelet that the first window missed (about the directions' error) ...
    satellite_db : float
        ... if it is at least this much weaker (dB).
    max_wavelet : float
        An event whose reference beam does not decay within this is not impulsive
        (a voice, a tone) and is not fitted.
    """

    enabled: bool = True
    span: float = 0.012
    max_paths: int = 8
    sweeps: int = 2
    search_step: float = np.deg2rad(2.0)
    refine_width: float = np.deg2rad(4.0)
    refine_delay: float = 0.4e-3
    bic_params: int = 6
    overlap_direction: float = np.deg2rad(10.0)
    overlap_db: float = -12.0
    alternations: int = 2
    satellite_direction: float = np.deg2rad(1.5)
    satellite_db: float = -3.0
    dynamic_range_db: float = 25.0
    max_wavelet: float = 0.008

    def __post_init__(self):
        require_positive(self, "span", "max_paths", "sweeps", "search_step")
        require_positive(self, "refine_width", "refine_delay", "bic_params", "overlap_direction")
        require_positive(self, "alternations", "max_wavelet", "satellite_direction")
        require_positive(self, "dynamic_range_db")
        require_finite(self, "overlap_db", "satellite_db")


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
    coherence_margin : float
        A candidate's SRP-PHAT peak must exceed the noise's largest by this factor ...
    coherence_headroom : float
        ... or by this fraction of the way from it to 1 (a perfect plane wave), whichever
        asks less: with few microphones (few pairs) noise alone is nearly coherent, and a
        relative margin would ask for more than 1 (:func:`coherence_floor`).
    multipath : MultipathConfig
        The joint fit of the event's early part that refines and completes the arrivals.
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
    coherence_margin: float = 1.2
    coherence_headroom: float = 0.3
    multipath: MultipathConfig = field(default_factory=MultipathConfig)

    def __post_init__(self):
        require_positive(self, "frame", "hop", "span", "lookback", "memory", "same_direction")
        require_positive(self, "same_time", "max_arrivals", "grid_step", "direction_window")
        require_positive(self, "spectrum_window", "max_elevation")
        require_positive(self, "coherence_margin", "coherence_headroom")
        require_finite(self, "rise_db", "min_snr_db")


def coherence_floor(noise_coherence: float, cfg: ArrivalConfig) -> float:
    """The SRP-PHAT peak a candidate arrival must reach, given the noise's largest.

    min(m c, c + h (1 - c)) for noise coherence c, margin m and headroom h: a
    fifth above the noise for an 8-microphone ring (c about 0.35-0.55), where a
    relative margin is what tells an arrival from noise; a third of the way to a
    perfect plane wave for a 4-microphone square, whose 6 pairs leave noise
    alone at c = 0.75-0.95 (there 1.2 c would exceed 1 and pass nothing).
    """
    c = float(noise_coherence)
    return min(cfg.coherence_margin * c, c + cfg.coherence_headroom * (1.0 - c))
