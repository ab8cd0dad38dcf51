"""Scoring the auditory front end against a simulation's ground truth."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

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


@dataclass(frozen=True)
class PathScore:
    """One true path of a click against the arrivals the front end found.

    Attributes
    ----------
    click : int
        Index of the click among the recording's truths.
    path : int
        Rank of the true path by arrival time (0 = the first arrival).
    kind, family : str
        The true path's kind and family (``direct``, ``diffracted``, ``specular``).
    found : bool
        Whether a detected arrival was matched to it.
    rank : int
        Rank of that detected arrival (-1 when not found).
    onset_error_ms : float
        Detected onset minus the true arrival time, ms (its mean over paths is
        the onset bias, which depends on where a pulse is said to arrive).
    dt_error_ms : float
        Error of the delay after the first arrival, detected minus true, ms
        (NaN for the first path).
    direction_error_deg : float
        Detected minus true azimuth, map frame, degrees.
    snr_db : float
    true_level_db : float
        For a later path: its true level over the first path's, band mean, dB
        (NaN without true spectra); the front end should find those within 10 dB.
    level_error_db : float
        For a later path: the error of its level difference to the first arrival,
        the diffraction loss of eq. 5 as a band mean (measured on the two arrivals'
        spectra, true from the paths' transfer functions at the same bins), dB;
        NaN for the first path or without true spectra.
    """

    click: int
    path: int
    kind: str
    family: str
    found: bool
    rank: int
    onset_error_ms: float
    dt_error_ms: float
    direction_error_deg: float
    snr_db: float
    level_error_db: float = np.nan
    true_level_db: float = np.nan


def score_paths(
    truths,
    analyses,
    max_order: int = 1,
    time_tol: float = 1.5e-3,
    angle_tol: float = np.deg2rad(25.0),
    window: float = 0.1,
) -> list[PathScore]:
    """Score detected arrivals against the true paths of every click.

    A click is paired with the detected event whose first onset is nearest to
    its first true arrival (within ``window`` s after the emission). The first
    detected arrival is matched to the first true path when within the
    tolerances of it (an onset bias of a few tenths of a millisecond, as the
    full-wave set's time convention gives, is within them); every later one to the
    unmatched true path of order <= ``max_order`` nearest in delay after the
    first (within ``time_tol`` s) and direction (within ``angle_tol`` rad), so a
    path counts as found only when an arrival of its own was resolved.

    Parameters
    ----------
    truths : list of nlosloc.bench.recording.EventTruth
    analyses : list of nlosloc.audio.frontend.EventAnalysis
    max_order : int
        Highest order of the true paths a later arrival may be matched to (and
        that count as missed otherwise); the first path counts at any order.
    time_tol, angle_tol : float
        Matching tolerances, s and rad.
    window : float
        s.

    Returns
    -------
    list of PathScore
        One per scored true path (the first path, and those of order <= ``max_order``).
    """
    out = []
    used: set[int] = set()
    for k, tr in enumerate(truths):
        paths = sorted(tr.paths, key=lambda p: p.time)
        if not paths:
            continue
        cand = [
            (i, a) for i, a in enumerate(analyses) if i not in used and tr.t <= a.t <= tr.t + window
        ]
        scored = [0] + [i for i, p in enumerate(paths[1:], 1) if p.order <= max_order]
        match: dict[int, tuple[int, Any]] = {}
        yaw, band = 0.0, None
        if cand:
            i_an, an = min(cand, key=lambda x: abs(x[1].t - paths[0].time))
            used.add(i_an)
            yaw, band = float(an.pose[2]), getattr(an, "band", None)
            match = _match_arrivals(paths, scored, an.arrivals, yaw, time_tol, angle_tol)
        for i in scored:
            row = _path_score(k, i, paths, match, yaw)
            out.append(dataclasses.replace(row, true_level_db=_relative_level(paths, i, band)))
    return out


def _relative_level(paths, i: int, band) -> float:
    """True level of path ``i`` over the first path's, band mean, dB (NaN when unknown)."""
    if band is None or i == 0:
        return np.nan
    f = np.linspace(band[0], band[1], 64)
    return float(np.mean(paths[i].level_db(f) - paths[0].level_db(f)))


def _match_arrivals(
    paths, scored, arrivals, yaw, time_tol, angle_tol
) -> dict[int, tuple[int, Any]]:
    """True path index -> (detected rank, arrival): the first to the first, later ones by delay.

    The first detected arrival is the first true path's only when it is within
    the tolerances of it (onset and direction); otherwise the first path is
    missed, and later ones are matched by their onsets against the true times.
    """
    if not arrivals:
        return {}
    match: dict[int, tuple[int, Any]] = {}
    a0 = arrivals[0]
    if (
        abs(a0.onset - paths[0].time) <= time_tol
        and abs(wrap_angle(a0.azimuth + yaw - paths[0].azimuth)) <= angle_tol
    ):
        match[0] = (0, a0)
    t0, p0 = (a0.onset, paths[0].time) if 0 in match else (0.0, 0.0)
    for j, a in enumerate(arrivals[1:] if 0 in match else arrivals, 1 if 0 in match else 0):
        best, cost = None, np.inf
        for i in scored[1:]:
            if i in match:
                continue
            dt = abs((a.onset - t0) - (paths[i].time - p0))
            da = abs(wrap_angle(a.azimuth + yaw - paths[i].azimuth))
            c = dt / time_tol + da / angle_tol
            if dt <= time_tol and da <= angle_tol and c < cost:
                best, cost = i, c
        if best is not None:
            match[best] = (j, a)
    return match


def _path_score(k: int, i: int, paths, match, yaw: float) -> PathScore:
    """The score of true path ``i`` of click ``k`` from the matches."""
    p = paths[i]
    if i not in match:
        return PathScore(k, i, p.kind, p.family, False, -1, *(np.nan,) * 4)
    j, a = match[i]
    a0 = match[0][1] if 0 in match else None
    dt = np.nan
    if i > 0 and a0 is not None:
        dt = 1e3 * ((a.onset - a0.onset) - (p.time - paths[0].time))
    level = np.nan
    if i > 0 and a0 is not None and len(a.freqs) > 1 and np.array_equal(a.freqs, a0.freqs):
        measured = float(np.mean(a.spectrum_db - a0.spectrum_db))
        true = float(np.mean(p.level_db(a.freqs) - paths[0].level_db(a.freqs)))
        level = measured - true
    return PathScore(
        k,
        i,
        p.kind,
        p.family,
        True,
        j,
        1e3 * (a.onset - p.time),
        float(dt),
        float(np.degrees(wrap_angle(a.azimuth + yaw - p.azimuth))),
        float(a.snr_db),
        level,
    )


def summarize_paths(rows) -> dict:
    """Per path family and rank (first arrival or later): found, onset bias/spread, errors.

    ``rows`` are :class:`PathScore` or their dicts. Onset bias is the median
    onset error, spread its robust standard deviation (1.4826 MAD), both ms;
    Δt, direction and level (eq. 5) errors are medians of the absolute values
    (ms, degrees, dB), with the RMS of Δt and direction and the 90th percentile
    of the level error beside them.
    """
    rows = [r if isinstance(r, dict) else r.__dict__ for r in rows]
    out = {}
    for first in (True, False):
        for fam in ("direct", "diffracted", "specular"):
            g = [r for r in rows if r["family"] == fam and (r["path"] == 0) == first]
            if not g:
                continue
            ok = [r for r in g if r["found"]]
            # the paths within 10 dB of the first (all, where the levels are not known)
            strong = [r for r in g if not r.get("true_level_db", np.nan) < -10.0]
            on = np.array([r["onset_error_ms"] for r in ok])
            dt = np.array([r["dt_error_ms"] for r in ok if np.isfinite(r["dt_error_ms"])])
            da = np.array([r["direction_error_deg"] for r in ok])
            lv = np.array([r.get("level_error_db", np.nan) for r in ok])
            lv = lv[np.isfinite(lv)]
            med = float(np.median(on)) if len(on) else np.nan
            spread = float(1.4826 * np.median(np.abs(on - med))) if len(on) else np.nan
            out[("first " if first else "later ") + fam] = {
                "n": len(g),
                "found": len(ok),
                "n_within_10db": len(strong),
                "found_within_10db": sum(r["found"] for r in strong),
                "onset_bias_ms": med,
                "onset_spread_ms": spread,
                "dt_error_ms": float(np.median(np.abs(dt))) if len(dt) else np.nan,
                "direction_error_deg": float(np.median(np.abs(da))) if len(da) else np.nan,
                "direction_rms_deg": float(np.sqrt(np.mean(da**2))) if len(da) else np.nan,
                "dt_rms_ms": float(np.sqrt(np.mean(dt**2))) if len(dt) else np.nan,
                "level_error_db": float(np.median(np.abs(lv))) if len(lv) else np.nan,
                "level_p90_db": float(np.percentile(np.abs(lv), 90)) if len(lv) else np.nan,
            }
    return out
