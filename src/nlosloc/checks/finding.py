"""A finding of a session check, and all checks run on a session."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Finding:
    """What a check found wrong with a session.

    Attributes
    ----------
    code : str
        Stable name (``poses-contradict-scans``, ``yaw-convention``,
        ``clock-mismatch``, ``channel-order``, ``no-scans``).
    message : str
        One line for a person: what was measured against what.
    sure : bool
        The check leaves no doubt (the CLI stops with it, exit 2); else a warning.
    t0, t1 : float
        Session times the finding concerns, s (the whole session by default).
    events : bool
        Whether it bears on the estimates of the events in its span (a check of
        the data they stand on); False for what concerns the input alone (a
        dropped event, an ignored ``truth.csv``), which no event's verdict takes in.
    """

    code: str
    message: str
    sure: bool = False
    t0: float = float("-inf")
    t1: float = float("inf")
    events: bool = True

    def covers(self, t: float) -> bool:
        """Whether the finding bears on an event at session time ``t`` (s)."""
        return self.events and self.t0 <= t <= self.t1

    def to_json(self) -> dict:
        """``{"code", "message", "sure", "t0", "t1"}`` (infinite ends as None)."""
        return {
            "code": self.code,
            "message": self.message,
            "sure": self.sure,
            "t0": None if self.t0 == float("-inf") else float(self.t0),
            "t1": None if self.t1 == float("inf") else float(self.t1),
            "events": self.events,
        }


def input_findings(session, dropped=(), n_events: int | None = None) -> list[Finding]:
    """What was read past or lost on the way in, as findings that bear on no event.

    Parameters
    ----------
    session : nlosloc.io.Session
        Its reader's :attr:`~nlosloc.io.Session.warnings` (``(code, message)``).
    dropped : sequence of (float, str)
        Each detected event that yielded no arrival: its time (s) and why
        (:func:`~nlosloc.audio.frontend.analyse_audio`).
    n_events : int, optional
        Events kept; 0 with nothing dropped adds ``no-events``.

    Returns
    -------
    list of Finding
        Codes: the reader's (``audio-truncated``, ``truth-ignored``),
        ``event-dropped`` (one per dropped event, at its time) and ``no-events``.
    """
    out = [Finding(code, msg, events=False) for code, msg in session.warnings]
    for t, why in dropped:
        msg = f"event at t = {t:.3f} s dropped: {why}"
        out.append(Finding("event-dropped", msg, False, t, t, events=False))
    if n_events == 0 and not dropped:
        out.append(
            Finding(
                "no-events",
                f"{session.source}: no sound event stood out of the recording's noise floor",
                events=False,
            )
        )
    return out


def check_session(session, analyses=None) -> list[Finding]:
    """Every check on a session: scans against poses, clocks, and (given ``analyses``) channels.

    With ``analyses`` the audio's clock is also checked against the camera's
    detections (:func:`~nlosloc.checks.clocks.check_audio_clock`).

    Parameters
    ----------
    session : nlosloc.io.Session
    analyses : list of EventAnalysis, optional
        The front end's events (the channel-order check needs their first arrivals).
    """
    from nlosloc.checks.channels import check_channel_order, first_arrival_tdoas
    from nlosloc.checks.clocks import check_audio_clock, check_clocks
    from nlosloc.checks.geometry import check_array_geometry
    from nlosloc.checks.scans import check_scans_against_poses

    out = check_clocks(session) + check_scans_against_poses(session)
    if analyses:
        taus = first_arrival_tdoas(session, analyses)  # the two array checks share them
        out += check_channel_order(session, analyses, taus=taus)
        out += check_audio_clock(session, analyses)
        out += check_array_geometry(session, analyses, taus=taus)
    return out
