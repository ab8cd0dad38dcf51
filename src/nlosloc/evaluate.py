"""A localization result against the truth: the error of each event's estimate.

Reads ``nlosloc-result/1`` (the localizer's output, or another program's in the
same format) and a session's ``truth.csv``; the localizer itself never reads
truth.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nlosloc.configfile import as_finite, shown
from nlosloc.errors import NlosError

RESULT_FORMAT = "nlosloc-result/1"


class ResultError(NlosError, ValueError):
    """A result file is invalid."""


@dataclass(frozen=True)
class ResultEvent:
    """One event's point estimate as a result file gives it: time s, position m, verdict.

    ``status`` is ``ok``, ``uncertain`` or ``abstain`` where the file says (None
    for a result without verdicts, such as another program's).
    """

    t: float
    kind: str
    x: float
    y: float
    status: str | None = None


def read_result(path) -> list[ResultEvent]:
    """The events of a ``nlosloc-result/1`` file, validated.

    Raises
    ------
    ResultError
        One line naming the file, the event and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise ResultError(f"{p}: no such result file")
    try:
        data = json.loads(p.read_text())
    except (ValueError, RecursionError) as e:  # JSON, UTF-8, a too long integer, deep nesting
        raise ResultError(f"{p}: not JSON: {str(e)[:80]}") from None
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ResultError(f"{p}: format: expected {RESULT_FORMAT!r}, got {got!r}")
    events = data.get("events")
    if not isinstance(events, list):
        raise ResultError(f"{p}: events: expected a list")
    out = []
    for k, entry in enumerate(events):
        if not isinstance(entry, dict):
            raise ResultError(f"{p}: events[{k}]: expected an object")
        vals = {}
        for key in ("t", "x", "y"):
            v = as_finite(entry.get(key))
            if v is None or abs(v) > 1e10:
                want = "a finite number" if v is None else "a number in [-1e10, 1e10]"
                raise ResultError(
                    f"{p}: events[{k}].{key}: expected {want}, got {shown(entry.get(key))}"
                )
            vals[key] = v
        status = entry.get("status")
        if status is not None and status not in ("ok", "uncertain", "abstain"):
            raise ResultError(
                f"{p}: events[{k}].status: expected ok, uncertain or abstain, got {status!r}"
            )
        out.append(ResultEvent(vals["t"], str(entry.get("kind", "")), vals["x"], vals["y"], status))
    return out


def errors_against_truth(estimates, truth: np.ndarray, window: float = 0.1) -> list[float]:
    """Distance of each estimate from the truth it belongs to, m.

    Parameters
    ----------
    estimates : sequence with ``t``, ``x``, ``y``
        Event estimates (:class:`ResultEvent`, or the localizer's ``EventResult``).
    truth : (N, 3) array
        Rows ``t, x, y`` of ``truth.csv`` (emission time s, position m).
    window : float
        An event (timed at its first arrival) belongs to the last truth row
        emitted at most ``window`` s before it; one with none gets NaN.

    Returns
    -------
    list of float
    """
    out = []
    for e in estimates:
        i = np.flatnonzero((truth[:, 0] <= e.t) & (truth[:, 0] >= e.t - window))
        out.append(
            float(np.hypot(e.x - truth[i[-1], 1], e.y - truth[i[-1], 2]))
            if len(i)
            else float("nan")
        )
    return out


def summary(errors) -> dict:
    """Median, mean, 90th percentile and count of the finite errors, and how many had no truth."""
    e = np.asarray(errors, dtype=float)
    ok = e[np.isfinite(e)]
    if not len(ok):
        return {"n": 0, "unmatched": int(len(e)), "median": None, "mean": None, "p90": None}
    return {
        "n": int(len(ok)),
        "unmatched": int(len(e) - len(ok)),
        "median": float(np.median(ok)),
        "mean": float(np.mean(ok)),
        "p90": float(np.percentile(ok, 90)),
    }
