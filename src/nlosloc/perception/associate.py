"""Arrivals to scene points: the edge a diffraction came by, the wall a reflection came off.

An arrival's direction (map frame, from the array centre) is matched against
the depth perception (issue 3, "Association"):

* a diffraction arrival -> the edge (per-scan :class:`OccludingEdge` or map
  :class:`MapEdge`) whose bearing is nearest, within a tolerance -> the
  diffraction point;
* a reflection arrival -> the first wall its ray meets from the front -> the
  reflection point, and the wall's orientation.

When nothing matches, the result says so and why, and has no point: a point
is never invented.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.perception._validate import PerceptionError, as_points, as_positive
from nlosloc.perception.segments import Segment


@dataclass(frozen=True)
class Association:
    """The scene point an arrival came by, or why there is none.

    Attributes
    ----------
    kind : str
        ``"diffraction"`` or ``"reflection"``.
    point : (2,) array or None
        Diffraction or reflection point, metres, map frame; None when unmatched.
    index : int or None
        Index of the matched edge or wall in the list given.
    bearing_error : float
        Arrival direction minus the matched point's bearing, radians (0 for a
        reflection, whose point lies on the ray); NaN when unmatched.
    wall_orientation : float or None
        Orientation of the reflecting wall, radians in ``[0, pi)``.
    reason : str
        Empty when matched; otherwise what was missing.
    """

    kind: str
    point: np.ndarray | None
    index: int | None
    bearing_error: float
    wall_orientation: float | None = None
    reason: str = ""

    @property
    def matched(self) -> bool:
        """Whether a point was found."""
        return self.point is not None


def _origin_bearing(origin, bearing):
    o = as_points(np.atleast_2d(origin), "origin")[0]
    b = float(bearing)
    if not np.isfinite(b):
        raise PerceptionError(f"bearing: expected a finite angle, got {bearing!r}")
    return o, b


def associate_diffraction(
    origin, bearing: float, edges, *, tolerance: float = np.deg2rad(5.0)
) -> Association:
    """The edge whose bearing matches a diffraction arrival.

    Parameters
    ----------
    origin : (2,) array_like
        Array centre, metres, map frame.
    bearing : float
        Arrival direction (toward where the sound came from), map frame, radians.
    edges : list of OccludingEdge or MapEdge
        Candidates (anything with a ``point``).
    tolerance : float
        Largest accepted bearing difference, radians (default 5 deg, about
        3 sigma of a 1.5 deg direction error).

    Returns
    -------
    Association
    """
    o, b = _origin_bearing(origin, bearing)
    tol = as_positive(tolerance, "tolerance")
    if len(edges) == 0:
        return Association("diffraction", None, None, np.nan, reason="no edges in view")
    pts = np.array([e.point for e in edges], dtype=float).reshape(-1, 2)
    v = pts - o
    # bearing difference wrapped to (-pi, pi]
    diff = np.angle(np.exp(1j * (b - np.arctan2(v[:, 1], v[:, 0]))))
    k = int(np.argmin(np.abs(diff)))
    if abs(diff[k]) > tol:
        return Association(
            "diffraction",
            None,
            None,
            np.nan,
            reason=(
                f"no edge within {np.rad2deg(tol):.1f} deg of {np.rad2deg(b):.1f} deg "
                f"(nearest {np.rad2deg(abs(diff[k])):.1f} deg away)"
            ),
        )
    return Association("diffraction", pts[k].copy(), k, float(diff[k]))


def associate_reflection(
    origin, bearing: float, walls: list[Segment], *, margin: float = 0.0
) -> Association:
    """Where a reflection arrival's ray first meets a wall from its front.

    The ray ``o + t (cos b, sin b)``, ``t > 0``, is cut with each wall's line
    ``n . p = c`` at ``t = (c - n . o) / (n . d)``; a hit counts when it lies
    on the wall (within ``margin`` of its ends) and the ray comes from the
    side the wall was seen from (``n . d < 0``).

    Parameters
    ----------
    origin : (2,) array_like
        Array centre, metres, map frame.
    bearing : float
        Arrival direction, map frame, radians.
    walls : list of Segment
        Map (or scan) walls.
    margin : float
        Metres beyond a wall's ends still accepted.

    Returns
    -------
    Association
    """
    o, b = _origin_bearing(origin, bearing)
    m = as_positive(margin, "margin", allow_zero=True)
    d = np.array([np.cos(b), np.sin(b)])
    best, best_t = None, np.inf
    for k, w in enumerate(walls):
        nd = float(w.normal @ d)
        if nd >= -1e-12:
            continue  # parallel, or would meet the wall from behind
        t = (w.offset - float(w.normal @ o)) / nd
        if not 0 < t < best_t:
            continue
        u = float((o + t * d - w.p0) @ w.direction)
        if -m <= u <= w.length + m:
            best, best_t = k, t
    if best is None:
        return Association(
            "reflection",
            None,
            None,
            np.nan,
            reason=f"the ray at {np.rad2deg(b):.1f} deg meets no wall from its front",
        )
    return Association(
        "reflection", o + best_t * d, best, 0.0, wall_orientation=walls[best].orientation
    )
