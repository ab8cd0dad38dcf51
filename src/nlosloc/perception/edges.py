"""Occluding edges of a scan: where the nearer surface ends (the end of line of sight).

A segment end is an occluding edge when the beam just beyond it saw a surface
much farther away, or nothing at all, although the segment's line, had it
gone on, would have been seen on that beam. These are the candidate
diffraction points. The true end of the surface lies between the last beam
that hit it and the first that did not, so the edge is placed where the
segment's line meets the ray half way between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.perception._validate import PerceptionError, as_positive
from nlosloc.perception.scan import scan_points
from nlosloc.perception.segments import Segment, breakpoint_distance, split_merge_thresholds
from nlosloc.perception.wedge import Wedge


@dataclass(frozen=True)
class OccludingEdge:
    """The end of a nearer surface beside a depth discontinuity.

    Attributes
    ----------
    point : (2,) array
        Edge position, metres, map frame.
    segment : int or None
        Index of the segment it ends, in the list it was found from.
    side : int
        Which way, seen from the sensor, the occluded region lies: +1 toward
        increasing beam angle (counter-clockwise), -1 toward decreasing.
    depth_jump : float
        Range of the first beam beyond the edge minus that of the last beam
        on the surface, metres; ``inf`` when the beam beyond saw nothing.
    beam : int
        Index of the last beam that hit the surface.
    bearing : float
        Direction of the edge from the sensor in the map frame, radians.
    """

    point: np.ndarray
    segment: int | None
    side: int
    depth_jump: float
    beam: int
    bearing: float

    def wedge(self, origin, walls) -> Wedge | None:
        """The edge seen from ``origin`` as a thin end, or None when it ends no segment.

        The hidden region lies opposite ``side`` (behind the surface); the solid
        runs from the edge to the far end of the segment it ends (``walls`` are
        the segments ``segment`` indexes).
        """
        if self.segment is None:
            return None
        seg = walls[self.segment]
        near0 = np.hypot(*(seg.p0 - self.point)) < np.hypot(*(seg.p1 - self.point))
        far = seg.p1 if near0 else seg.p0
        u = far - self.point
        if not np.hypot(*u) > 0:
            return None
        return Wedge(self.point, -int(self.side), u, 2 * np.pi)


def occluding_edges(
    scan,
    pose,
    segments: list[Segment],
    *,
    max_range: float | None = None,
    range_noise: float = 0.01,
    incidence_limit: float = np.deg2rad(10.0),
    noise_floor: float = 1e-3,
) -> list[OccludingEdge]:
    """Segment ends beside a depth discontinuity where the nearer surface ends.

    For each end of each segment, with ``b`` the end's beam and ``b'`` the
    next beam outward:

    * ``b`` is the first or last beam of the scan: not an edge (the field of
      view ends there, not the surface);
    * ``b'`` is null: an edge if the segment's line meets ray ``b'`` within
      ``max_range - 3 sigma`` (else the surface merely ran out of range);
    * ``b'`` is finite: an edge if its point is apart from the end's by the
      adaptive breakpoint test (Borges & Aldon 2004, eq. 3) and farther than
      the line by more than ``4 sigma`` on that ray (else the same surface
      goes on, or a nearer one hides it).

    The edge point is the line's intersection with the ray at
    ``phi_b + side * angle_increment / 2``.

    Parameters
    ----------
    scan : nlosloc.io.Scan
    pose : (3,) array_like
        ``[x, y, yaw]`` at the scan's time, map frame.
    segments : list of Segment
        From :func:`~nlosloc.perception.segments.extract_segments` on
        ``scan_points(scan, pose).map`` (their ``first``/``last`` index those
        points), e.g. from :func:`~nlosloc.perception.segments.scan_segments`.
    max_range : float, optional
        The camera's range, metres; None takes every null beam as "nothing
        there", so that surfaces running out of range count as ending.
    range_noise : float
        Standard deviation of the range, metres.
    incidence_limit : float
        Radians; as in :func:`~nlosloc.perception.segments.extract_segments`.
    noise_floor : float
        Smallest sigma used, metres.

    Returns
    -------
    list of OccludingEdge
        Ordered by beam.

    Raises
    ------
    PerceptionError
        For malformed input, or segments that do not index this scan's points.
    """
    pts = scan_points(scan, pose)
    th = split_merge_thresholds(range_noise, noise_floor=noise_floor)
    rmax = np.inf if max_range is None else as_positive(max_range, "max_range")
    lam = as_positive(incidence_limit, "incidence_limit")
    ranges = np.asarray(scan.ranges, dtype=float)
    ranges = np.where(np.isfinite(ranges), ranges, np.nan)
    n_beams = len(ranges)
    yaw0 = float(pts.pose[2]) + float(scan.angle_min)
    inc = float(scan.angle_increment)
    out = []
    for k, seg in enumerate(segments):
        if seg.first is None or seg.last is None:
            raise PerceptionError(
                f"segments[{k}]: expected a segment from this scan's points (first/last set)"
            )
        if not 0 <= seg.first <= seg.last < len(pts):
            raise PerceptionError(
                f"segments[{k}]: points {seg.first}..{seg.last} are not in this scan "
                f"({len(pts)} finite beams)"
            )
        for idx, side in ((seg.first, -1), (seg.last, +1)):
            b = int(pts.beam[idx])
            nb = b + side
            if nb < 0 or nb >= n_beams:
                continue  # the field of view ends here
            phi_b = yaw0 + inc * b
            phi_n = yaw0 + inc * nb
            r_line = seg.ray_range(pts.origin, phi_n)  # where the surface would have been
            r_b = float(pts.ranges[idx])
            r_n = float(ranges[nb])
            if np.isnan(r_n):
                if r_line < rmax - 3.0 * th.sigma:
                    jump = np.inf
                else:
                    continue
            else:
                d_apart = np.hypot(
                    r_n * np.cos(phi_n) - r_b * np.cos(phi_b),
                    r_n * np.sin(phi_n) - r_b * np.sin(phi_b),
                )
                joined = d_apart <= breakpoint_distance(r_b, inc, lam, th.gap)
                if joined or r_n <= r_line + 4.0 * th.sigma or r_n <= r_b:
                    continue
                jump = r_n - r_b
            # refine: the end lies between beams b and b'; take the ray half way
            phi_mid = phi_b + 0.5 * side * inc
            t = seg.ray_range(pts.origin, phi_mid)
            end = seg.p0 if side < 0 else seg.p1
            point = end.copy()
            if np.isfinite(t):
                mid = pts.origin + t * np.array([np.cos(phi_mid), np.sin(phi_mid)])
                # beside the end by at most the spacing of beams on a surface at incidence lambda
                if np.hypot(*(mid - end)) <= breakpoint_distance(r_b, inc, lam, th.gap):
                    point = mid
            v = point - pts.origin
            out.append(
                OccludingEdge(
                    point=point,
                    segment=k,
                    side=side,
                    depth_jump=float(jump),
                    beam=b,
                    bearing=float(np.arctan2(v[1], v[0])),
                )
            )
    return sorted(out, key=lambda e: e.beam)
