"""Checks of a session that is valid but may be wrong: poses against scans, clocks, channels.

Each check returns :class:`Finding` s, named by a ``code``; a finding is a
warning unless the check is ``sure`` (then the CLI stops with it). The
localizer passes the findings on to every event they touch
(:mod:`nlosloc.verdict`), so that no estimate built on a contradicted input is
called ``ok``.

* :func:`~nlosloc.checks.scans.check_scans_against_poses` - scan matching
  between frames against the relative pose the session gives (codes
  ``poses-contradict-scans``, ``yaw-convention``);
* :func:`~nlosloc.checks.clocks.check_clocks` - the audio's, scans' and poses'
  time spans (``clock-mismatch``);
* :func:`~nlosloc.checks.channels.check_channel_order` - the first arrivals'
  TDOAs against the array geometry (``channel-order``);
* :func:`~nlosloc.checks.finding.input_findings` - what the reader read past
  and the events the front end dropped (``audio-truncated``, ``truth-ignored``,
  ``event-dropped``, ``no-events``): bearing on no event, but never unsaid.
"""

from nlosloc.checks.finding import Finding, check_session, input_findings

__all__ = ["Finding", "check_session", "input_findings"]
