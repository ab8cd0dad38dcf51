"""The audio's, the scans' and the poses' time spans: one session clock, or not.

All times of a session are on one clock (the session format). Audio that the
poses do not cover cannot be placed in the map; scans outside the poses' span
are dropped unseen. A clock offset between the recorders shows as spans that
barely overlap.
"""

from __future__ import annotations

from nlosloc.checks.finding import Finding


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
