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
    """

    code: str
    message: str
    sure: bool = False
    t0: float = float("-inf")
    t1: float = float("inf")

    def covers(self, t: float) -> bool:
        """Whether session time ``t`` (s) lies in the finding's span."""
        return self.t0 <= t <= self.t1

    def to_json(self) -> dict:
        """``{"code", "message", "sure", "t0", "t1"}`` (infinite ends as None)."""
        return {
            "code": self.code,
            "message": self.message,
            "sure": self.sure,
            "t0": None if self.t0 == float("-inf") else float(self.t0),
            "t1": None if self.t1 == float("inf") else float(self.t1),
        }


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
    from nlosloc.checks.channels import check_channel_order
    from nlosloc.checks.clocks import check_audio_clock, check_clocks
    from nlosloc.checks.scans import check_scans_against_poses

    out = check_clocks(session) + check_scans_against_poses(session)
    if analyses:
        out += check_channel_order(session, analyses) + check_audio_clock(session, analyses)
    return out
