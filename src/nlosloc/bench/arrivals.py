"""Scoring the auditory front end against a simulation's ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.angles import wrap_angle


@dataclass(frozen=True)
class ArrivalScore:
    """Errors of one detected arrival against the truth path it was matched to.

    Attributes
    ----------
    event, index : int
        Event number and arrival rank (0 = first).
    kind : str
        Kind of the matched truth path (``missing`` when none was detected).
    onset_error : float
        Samples (detected - true), NaN when missing.
    azimuth_error : float
        Degrees, NaN when missing.
    snr_db : float
        The detected arrival's SNR, dB.
    """

    event: int
    index: int
    kind: str
    onset_error: float
    azimuth_error: float
    snr_db: float


def score_arrivals(sim, analyses, n_first: int = 2) -> list[ArrivalScore]:
    """Match the first ``n_first`` detected arrivals of each event to the true paths.

    The first detected arrival is scored against the earliest true path (the
    direct sound, or the diffraction over the edge); each later one against
    the true path (other than the earliest) nearest to it in time and
    direction. Floor and ceiling paths are not candidates. Detected events are
    paired with the simulation's events in time order.

    Parameters
    ----------
    sim : nlosloc.sim.simulate.Simulation
    analyses : list of nlosloc.audio.frontend.EventAnalysis
    n_first : int

    Returns
    -------
    list of ArrivalScore
    """
    c = sim.scene.speed_of_sound
    fs = sim.session.sample_rate
    out = []
    for k, rec in enumerate(sim.events):
        truth = sorted(
            (p for p in rec.centre_paths if p.vertical == "none"), key=lambda p: p.length
        )
        t_true = np.array([rec.t + p.delay(c) for p in truth])
        az_true = np.array([float(wrap_angle(p.azimuth() - rec.pose[2])) for p in truth])
        an = _matching_event(analyses, t_true[0])
        for j in range(n_first):
            if an is None or j >= len(an.arrivals):
                out.append(ArrivalScore(k, j, "missing", np.nan, np.nan, np.nan))
                continue
            a = an.arrivals[j]
            if j == 0:
                i = 0
            else:
                cost = np.abs(t_true[1:] - a.onset) * c + 0.05 * np.abs(
                    wrap_angle(az_true[1:] - a.azimuth)
                )
                i = 1 + int(np.argmin(cost))
            out.append(
                ArrivalScore(
                    k,
                    j,
                    truth[i].kind,
                    (a.onset - t_true[i]) * fs,
                    float(np.degrees(wrap_angle(a.azimuth - az_true[i]))),
                    a.snr_db,
                )
            )
    return out


def _matching_event(analyses, t_first: float, tol: float = 0.005):
    """The detected event whose first onset is within ``tol`` s of ``t_first``."""
    best = min(analyses, key=lambda a: abs(a.t - t_first), default=None)
    return best if best is not None and abs(best.t - t_first) < tol else None


def summarize(scores: list[ArrivalScore]) -> dict:
    """RMS direction and onset errors, and misses, per arrival rank."""
    out = {}
    for j in sorted({s.index for s in scores}):
        s = [x for x in scores if x.index == j]
        ok = [x for x in s if x.kind != "missing"]
        az = np.array([x.azimuth_error for x in ok])
        on = np.array([x.onset_error for x in ok])
        out[j] = {
            "n": len(s),
            "missing": len(s) - len(ok),
            "azimuth_rms_deg": float(np.sqrt(np.mean(az**2))) if len(ok) else np.nan,
            "azimuth_max_deg": float(np.max(np.abs(az))) if len(ok) else np.nan,
            "onset_rms_samples": float(np.sqrt(np.mean(on**2))) if len(ok) else np.nan,
            "onset_max_samples": float(np.max(np.abs(on))) if len(ok) else np.nan,
            "snr_min_db": float(np.min([x.snr_db for x in ok])) if len(ok) else np.nan,
        }
    return out
