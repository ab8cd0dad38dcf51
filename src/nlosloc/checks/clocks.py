"""The audio's, the scans' and the poses' clocks: one session clock, or not.

All times of a session are on one clock (the session format). Audio that the
poses do not cover cannot be placed in the map; scans outside the poses' span
are dropped unseen. A clock offset between the recorders shows as spans that
barely overlap (:func:`check_clocks`) or, when they overlap, through the scans:
a target the camera sees moves across the robot's view as the robot moves, and
the first arrivals' directions follow the camera's detections only with the
audio on the scans' clock (:func:`check_audio_clock`).
"""

from __future__ import annotations

import numpy as np

from nlosloc.angles import wrap_angle
from nlosloc.checks.finding import Finding
from nlosloc.poses import planar_points


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    """Share of ``[a0, a1]`` inside ``[b0, b1]`` (0..1)."""
    if a1 <= a0:
        return 1.0 if b0 <= a0 <= b1 else 0.0
    return max(0.0, min(a1, b1) - max(a0, b0)) / (a1 - a0)


def check_clocks(session, share: float = 0.5) -> list[Finding]:
    """Findings ``clock-mismatch`` where the poses cover under ``share`` of the audio or scans.

    Sure when they cover none of it (no sound can be placed, no scan mapped).
    """
    p0, p1 = float(session.poses[0, 0]), float(session.poses[-1, 0])
    name = getattr(session, "source", "session")
    a0 = float(session.start_time)
    a1 = a0 + len(session.audio) / float(session.sample_rate)
    out = []
    cov = _overlap(a0, a1, p0, p1)
    if cov < share:
        out.append(
            Finding(
                "clock-mismatch",
                f"{name}: the poses ({p0:.2f}-{p1:.2f} s) cover {100 * cov:.0f} % of the audio "
                f"({a0:.2f}-{a1:.2f} s): audio and poses on different clocks?",
                cov == 0.0,
            )
        )
    if session.scans:
        ts = [s.t for s in session.scans]
        inside = sum(p0 <= t <= p1 for t in ts) / len(ts)
        if inside < share:
            out.append(
                Finding(
                    "clock-mismatch",
                    f"{name}/scans.jsonl: {100 * inside:.0f} % of the frames "
                    f"({min(ts):.2f}-{max(ts):.2f} s) lie within the poses' span "
                    f"({p0:.2f}-{p1:.2f} s): scans and poses on different clocks?",
                    inside == 0.0,
                )
            )
    return out


def _bearing_gap(az: float, dets: np.ndarray, centre: np.ndarray) -> float:
    """Least |bearing gap| between ``az`` (rad) and detections ``(D, 2)`` seen from ``centre``."""
    v = dets - centre
    return float(np.min(np.abs(wrap_angle(az - np.arctan2(v[:, 1], v[:, 0])))))


def check_audio_clock(
    session,
    analyses,
    *,
    lags=None,
    frame_gap: float = 0.1,
    tolerance: float = np.deg2rad(15.0),
    min_events: int = 3,
) -> list[Finding]:
    """Finding ``clock-mismatch`` when the audio, shifted in time, follows the camera better.

    For each event, the first arrival's robot-frame direction is compared with
    the camera's detections (robot frame, on the scans' clock) in the frame
    nearest the event's time plus a lag (within ``frame_gap`` s, or 0.6 of the
    camera's frame interval if that is longer). The median gap over the events
    is found for every lag (default -1.5..1.5 s by 0.05 s); a lag of 0.1 s or
    more whose gap is under half that at lag 0 (and 1.5 deg less), over
    ``min_events`` events matched within ``tolerance``, says the audio runs off
    the scans' clock by about it. As recorded (lag 0) ``min_events`` events must
    have a frame with a detection to compare with: fewer say nothing against the
    clock. A robot that does not move against the target tells nothing either
    (every lag fits alike).
    """
    lags = np.arange(-1.5, 1.5001, 0.05) if lags is None else np.asarray(lags, dtype=float)
    m = np.asarray(session.scan_mount, dtype=float)[[0, 1, 5]]
    frames = [  # detections in the robot's frame (from the scan's)
        (float(sc.t), planar_points(m, sc.detections))
        for sc in session.scans
        if sc.detections is not None and len(sc.detections)
    ]
    if not frames or not analyses:
        return []
    ft = np.array([f[0] for f in frames])
    centre = np.mean(np.asarray(session.array, dtype=float)[:, :2], axis=0)
    firsts = [an.first for an in analyses if getattr(an, "first", None) is not None]
    # frames come at the camera's rate: a slow camera's nearest frame lies further off
    if len(ft) > 1:
        frame_gap = max(frame_gap, 0.6 * float(np.median(np.diff(ft))))
    raw = np.full((len(lags), len(firsts)), np.nan)
    for i, lag in enumerate(lags):
        for j, a in enumerate(firsts):
            k = int(np.argmin(np.abs(ft - (a.onset + lag))))
            if abs(ft[k] - (a.onset + lag)) <= frame_gap:
                raw[i, j] = _bearing_gap(a.azimuth, frames[k][1], centre)
    gaps = np.where(raw <= tolerance, raw, np.nan)
    used = np.sum(np.isfinite(gaps), axis=1)
    med = np.array(
        [
            np.nanmedian(row) if n >= min_events else np.inf
            for row, n in zip(gaps, used, strict=True)
        ]
    )
    i0 = int(np.argmin(np.abs(lags)))
    best = int(np.argmin(med))
    if not np.isfinite(med[best]) or abs(lags[best]) < 0.1:
        return []
    # as recorded, the events must have frames to be compared with: without them
    # the recording says nothing against its clock
    if np.sum(np.isfinite(raw[i0])) < min_events:
        return []
    at0 = float(np.nanmedian(raw[i0]))
    if med[best] > 0.5 * at0 or at0 - med[best] < np.deg2rad(1.5):
        return []
    name = getattr(session, "source", "session")
    shown = f"{np.rad2deg(at0):.1f} deg"
    return [
        Finding(
            "clock-mismatch",
            f"{name}/audio: the first arrivals follow the camera's detections best with the "
            f"audio's times moved by {lags[best]:+.2f} s ({np.rad2deg(med[best]):.1f} deg apart "
            f"against {shown} as recorded, {int(used[best])} events): audio and scans on "
            "different clocks, or detections not of the sound's source?",
        )
    ]
