"""Settings of the arrival extraction and of its short-time direction map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.configfile import require_finite, require_positive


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
