"""Wall segments from an ordered scan: split-and-merge with total-least-squares lines.

The method is the split-and-merge of Nguyen et al. (2005), "A comparison of
line extraction algorithms using 2D laser rangefinder for indoor mobile
robotics" (IROS), Algorithm 1, with three details:

* the scan is first cut at gaps by the adaptive breakpoint detector of Borges &
  Aldon (2004), "Line extraction in 2D range images for mobile robotics"
  (J. Intell. Robot. Syst. 40), eq. (3):
  ``D_max = r_{n-1} sin(dphi) / sin(lambda - dphi) + 3 sigma_r``;
* lines are total-least-squares fits in Hessian form ``n . p = c``
  (Arras & Siegwart 1997, eq. 2; the normal angle
  ``alpha = 1/2 atan2(-2 S_xy, S_yy - S_xx)``);
* a set is split where it is farthest from its end-point chord (the
  "iterative end-point fit" of Douglas & Peucker), but only when its TLS
  residuals, median-filtered over three neighbours so that one outlier cannot
  split a wall, exceed ``split_tol``; neighbours merge when their union would
  not be split, and neighbours that still share their split point (a corner)
  end where their lines cross.

Every threshold is a multiple of the range noise ``sigma_r``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from nlosloc.perception._validate import PerceptionError, as_points, as_positive
from nlosloc.perception.scan import ScanPoints, scan_points


@dataclass(frozen=True)
class Segment:
    """A straight wall segment.

    Attributes
    ----------
    p0, p1 : (2,) arrays
        End points, metres (map frame for scans given in it): the projections
        of the first and last supporting points onto the fitted line.
    normal : (2,) array
        Unit normal, pointing to the side the sensor saw the wall from.
    n_points : int
        Number of supporting points.
    rms : float
        Root-mean-square perpendicular (TLS) residual of the points, metres.
    first, last : int or None
        Indices (inclusive) of the first and last supporting points in the
        ordered points the segment was extracted from; None for map walls.
    """

    p0: np.ndarray
    p1: np.ndarray
    normal: np.ndarray
    n_points: int
    rms: float
    first: int | None = None
    last: int | None = None

    @property
    def length(self) -> float:
        """Distance from ``p0`` to ``p1``, metres."""
        return float(np.hypot(*(self.p1 - self.p0)))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector from ``p0`` to ``p1`` (along the line if they coincide)."""
        d = self.p1 - self.p0
        n = float(np.hypot(*d))
        if n > 0:
            return d / n
        return np.array([-self.normal[1], self.normal[0]])

    @property
    def orientation(self) -> float:
        """Angle of the line from the map x axis, radians in ``[0, pi)``."""
        d = self.direction
        a = float(np.mod(np.arctan2(d[1], d[0]), np.pi))
        return 0.0 if a >= np.pi else a

    @property
    def midpoint(self) -> np.ndarray:
        """Centre of the segment, metres ``(2,)``."""
        return 0.5 * (self.p0 + self.p1)

    @property
    def offset(self) -> float:
        """``c`` of the Hessian form ``normal . p = c`` of the line, metres."""
        return float(self.normal @ self.midpoint)

    def distance(self, points) -> np.ndarray:
        """Signed distance of points from the infinite line, metres.

        Parameters
        ----------
        points : (N, 2) array_like
            Metres.

        Returns
        -------
        numpy.ndarray
            ``(N,)``, ``normal . p - c``: positive on the side the sensor saw.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return p @ self.normal - self.offset

    def ray_range(self, origin, angle) -> float:
        """Distance along a ray to the infinite line (``inf`` when it is behind or parallel).

        Parameters
        ----------
        origin : (2,) array_like
            Ray origin, metres.
        angle : float
            Ray direction, radians, in the segment's frame.

        Returns
        -------
        float
            ``t = (c - n . o) / (n . d)`` for ``t > 0``, else ``inf``; metres.
        """
        o = np.asarray(origin, dtype=float)
        d = np.array([np.cos(angle), np.sin(angle)])
        nd = float(self.normal @ d)
        if abs(nd) < 1e-12:
            return np.inf
        t = (self.offset - float(self.normal @ o)) / nd
        return t if t > 0 else np.inf


def fit_line(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total-least-squares line through points.

    Minimises the sum of squared perpendicular distances; in Hessian form the
    normal angle is ``alpha = 1/2 atan2(-2 S_xy, S_yy - S_xx)`` about the
    centroid (Arras & Siegwart 1997, eq. 2).

    Parameters
    ----------
    points : (N, 2) array
        Metres, N >= 2.

    Returns
    -------
    centroid : (2,) array
        Metres.
    normal : (2,) array
        Unit normal.
    residuals : (N,) array
        Signed perpendicular distances, metres.
    """
    m = points.mean(axis=0)
    q = points - m
    sxx = float(q[:, 0] @ q[:, 0])
    syy = float(q[:, 1] @ q[:, 1])
    sxy = float(q[:, 0] @ q[:, 1])
    alpha = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
    n = np.array([np.cos(alpha), np.sin(alpha)])
    return m, n, q @ n


def breakpoint_distance(r_prev, dphi, incidence_limit: float, gap: float) -> np.ndarray:
    """Largest distance at which two consecutive scan points still belong to one surface.

    Borges & Aldon (2004), eq. (3): ``D_max = r sin(dphi) / sin(lambda - dphi) + gap``,
    the spacing of points on a surface seen at the shallowest accepted
    incidence ``lambda``, plus an allowance ``gap`` for the range noise
    (3 sigma_r in the paper). Where ``dphi >= lambda`` the points never join.

    Parameters
    ----------
    r_prev : array_like
        Range of the earlier point, metres.
    dphi : array_like
        Angle between the two points seen from the sensor, radians.
    incidence_limit : float
        ``lambda``, radians.
    gap : float
        Metres.

    Returns
    -------
    numpy.ndarray
        Metres (``-inf`` where the points can never join).
    """
    r_prev = np.asarray(r_prev, dtype=float)
    dphi = np.asarray(dphi, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = r_prev * np.sin(dphi) / np.sin(incidence_limit - dphi) + gap
    return np.where(dphi < incidence_limit, d, -np.inf)


@dataclass(frozen=True)
class SplitMergeThresholds:
    """The thresholds of :func:`extract_segments`, all derived from the range noise.

    Attributes
    ----------
    sigma : float
        Effective range noise, metres: ``max(range_noise, noise_floor)``.
    split_tol : float
        A set is split when its median-filtered TLS residual exceeds this, metres.
    gap : float
        Noise allowance of the breakpoint detector, metres.
    """

    sigma: float
    split_tol: float
    gap: float


def split_merge_thresholds(
    range_noise: float = 0.01,
    *,
    split_tol: float | None = None,
    gap: float | None = None,
    noise_floor: float = 1e-3,
) -> SplitMergeThresholds:
    """Thresholds of :func:`extract_segments` from the range noise.

    Parameters
    ----------
    range_noise : float
        Standard deviation of the range, metres.
    split_tol : float, optional
        Metres; default ``4 sigma``.
    gap : float, optional
        Metres; default ``3 sigma`` (Borges & Aldon's allowance).
    noise_floor : float
        Smallest ``sigma`` used, metres, so that noise-free scans still
        tolerate rounding and the discretisation of the scene.

    Returns
    -------
    SplitMergeThresholds
    """
    sigma = max(
        as_positive(range_noise, "range_noise", allow_zero=True),
        as_positive(noise_floor, "noise_floor"),
    )
    st = 4.0 * sigma if split_tol is None else as_positive(split_tol, "split_tol")
    g = 3.0 * sigma if gap is None else as_positive(gap, "gap", allow_zero=True)
    return SplitMergeThresholds(sigma=sigma, split_tol=st, gap=g)


def _median3_abs(d: np.ndarray) -> np.ndarray:
    """``|d|`` median-filtered over three neighbours (interior points only)."""
    a = np.abs(d)
    if len(a) < 3:
        return np.zeros(0)
    return np.median(np.stack([a[:-2], a[1:-1], a[2:]]), axis=0)


def _needs_split(q: np.ndarray, split_tol: float) -> bool:
    if len(q) < 3:
        return False
    _, _, d = fit_line(q)
    return bool(_median3_abs(d).max() > split_tol)


def _chord_farthest(q: np.ndarray) -> int:
    """Index of the interior point farthest from the chord first -> last."""
    a, b = q[0], q[-1]
    e = b - a
    le = float(np.hypot(*e))
    if le < 1e-12:
        dist = np.hypot(*(q - a).T)
    else:
        dist = np.abs(e[0] * (q[:, 1] - a[1]) - e[1] * (q[:, 0] - a[0])) / le
    return 1 + int(np.argmax(dist[1:-1]))


def _split(P: np.ndarray, i0: int, j0: int, split_tol: float) -> list[tuple[int, int]]:
    """Split P[i0..j0] (inclusive) recursively; pieces share their split point."""
    out = []
    stack = [(i0, j0)]
    while stack:
        i, j = stack.pop()
        if j - i + 1 >= 3 and _needs_split(P[i : j + 1], split_tol):
            k = i + _chord_farthest(P[i : j + 1])
            stack.append((k, j))
            stack.append((i, k))
        else:
            out.append((i, j))
    return sorted(out)


def _merge(P: np.ndarray, pieces: list[tuple[int, int]], split_tol: float):
    """Merge neighbouring pieces whose union would not be split, best fit first."""
    pieces = list(pieces)
    while len(pieces) > 1:
        best, best_rms = None, np.inf
        for t in range(len(pieces) - 1):
            q = P[pieces[t][0] : pieces[t + 1][1] + 1]
            if not _needs_split(q, split_tol):
                rms = float(np.sqrt(np.mean(fit_line(q)[2] ** 2)))
                if rms < best_rms:
                    best, best_rms = t, rms
        if best is None:
            break
        pieces[best : best + 2] = [(pieces[best][0], pieces[best + 1][1])]
    return pieces


def _make_segment(P: np.ndarray, i: int, j: int, origin: np.ndarray) -> Segment:
    q = P[i : j + 1]
    m, n, d = fit_line(q)
    if n @ (origin - m) < 0:  # face the sensor
        n = -n
    t = np.array([-n[1], n[0]])
    # end points: projections of the first and last points onto the line
    p0 = m + ((q[0] - m) @ t) * t
    p1 = m + ((q[-1] - m) @ t) * t
    return Segment(
        p0=p0,
        p1=p1,
        normal=n,
        n_points=len(q),
        rms=float(np.sqrt(np.mean(d**2))),
        first=i,
        last=j,
    )


def scan_breaks(points, origin, *, incidence_limit: float, gap: float) -> np.ndarray:
    """Where consecutive scan points are too far apart to be one surface.

    Parameters
    ----------
    points : (N, 2) array
        Ordered along the scan, metres.
    origin : (2,) array
        Sensor position in the same frame, metres.
    incidence_limit, gap : float
        See :func:`breakpoint_distance` (radians, metres).

    Returns
    -------
    numpy.ndarray
        ``(N - 1,)`` bool: True between points k and k + 1 when they are apart.
    """
    if len(points) < 2:
        return np.zeros(0, dtype=bool)
    v = points - origin
    a, b = v[:-1], v[1:]
    dphi = np.arctan2(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b, axis=1))
    dmax = breakpoint_distance(np.hypot(*a.T), dphi, incidence_limit, gap)
    return np.hypot(*(b - a).T) > dmax


def extract_segments(
    points,
    *,
    origin=None,
    range_noise: float = 0.01,
    split_tol: float | None = None,
    min_points: int = 5,
    gap: float | None = None,
    incidence_limit: float = np.deg2rad(10.0),
    noise_floor: float = 1e-3,
    beams=None,
    max_missing: int = 0,
) -> list[Segment]:
    """Line segments of an ordered scan by split-and-merge (Nguyen et al. 2005).

    Parameters
    ----------
    points : (N, 2) array_like
        Scan points ordered along the scan (increasing beam angle), metres.
    origin : (2,) array_like, optional
        Sensor position in the points' frame, metres (default the frame's
        origin, right for robot-frame points). Sets the range-scaled gap and
        which way the normals face.
    range_noise : float
        Standard deviation of the range, metres.
    split_tol : float, optional
        Metres; default 4 sigma (see :func:`split_merge_thresholds`).
    min_points : int
        Smallest number of points of a segment (>= 2).
    gap : float, optional
        Noise allowance in the breakpoint test, metres; default 3 sigma. Points
        farther apart than ``r sin(dphi) / sin(incidence_limit - dphi) + gap``
        (a distance that grows with the range ``r``) start a new segment.
    incidence_limit : float
        Shallowest incidence (beam to surface) at which a surface is still
        followed across beams, radians (Borges & Aldon's lambda).
    noise_floor : float
        Smallest sigma used, metres.
    beams : (N,) int array_like, optional
        Beam index of each point (increasing). Points with more than
        ``max_missing`` null beams between them are never joined: a straight
        surface between two points in range is in range on every beam between
        them (the range disc is convex), so a null beam proves an opening.
    max_missing : int
        Null beams tolerated inside a surface (sensor dropouts), >= 0.

    Returns
    -------
    list of Segment
        In scan order; ``first``/``last`` index ``points``.

    Raises
    ------
    PerceptionError
        For malformed points or parameters.
    """
    P = as_points(points)
    o = np.zeros(2) if origin is None else as_points(np.atleast_2d(origin), "origin")[0]
    th = split_merge_thresholds(range_noise, split_tol=split_tol, gap=gap, noise_floor=noise_floor)
    if isinstance(min_points, bool) or not isinstance(min_points, int | np.integer):
        raise PerceptionError(f"min_points: expected an integer >= 2, got {min_points!r}")
    if min_points < 2:
        raise PerceptionError(f"min_points: expected an integer >= 2, got {min_points}")
    lam = as_positive(incidence_limit, "incidence_limit")
    if len(P) < min_points:
        return []
    # 1. cut at gaps (adaptive breakpoint detector) and across null beams
    apart = scan_breaks(P, o, incidence_limit=lam, gap=th.gap)
    if beams is not None:
        b = np.asarray(beams)
        if b.shape != (len(P),) or not np.issubdtype(b.dtype, np.integer):
            raise PerceptionError(
                f"beams: expected ({len(P)},) integer beam indices, "
                f"got {b.dtype} of shape {b.shape}"
            )
        if np.any(np.diff(b) <= 0):
            raise PerceptionError("beams: expected increasing beam indices")
        if isinstance(max_missing, bool) or not isinstance(max_missing, int | np.integer):
            raise PerceptionError(f"max_missing: expected an integer >= 0, got {max_missing!r}")
        if max_missing < 0:
            raise PerceptionError(f"max_missing: expected an integer >= 0, got {max_missing}")
        apart |= np.diff(b) > max_missing + 1
    cuts = np.flatnonzero(apart) + 1
    bounds = np.concatenate([[0], cuts, [len(P)]])
    segments = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b - a < min_points:
            continue
        # 2. split at the point farthest from the chord while the residuals say so
        pieces = _split(P, int(a), int(b) - 1, th.split_tol)
        # 3. merge collinear neighbours
        pieces = _resolve_shared(P, _merge(P, pieces, th.split_tol))
        segs = [_make_segment(P, i, j, o) for i, j in pieces if j - i + 1 >= min_points]
        # 4. neighbours that met at a split point end where their lines cross
        for k in range(len(segs) - 1):
            sa, sb = segs[k], segs[k + 1]
            assert sa.last is not None  # _make_segment always sets first/last
            if sa.last + 1 == sb.first:
                c = _corner(sa, sb, P, sa.last, th.gap + th.split_tol)
                if c is not None:
                    segs[k] = replace(sa, p1=c)
                    segs[k + 1] = replace(sb, p0=c)
        segments += segs
    return segments


def _resolve_shared(P: np.ndarray, pieces: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Give each split point shared by two pieces to the one whose line it fits better."""
    pieces = list(pieces)
    for t in range(len(pieces) - 1):
        (i0, k), (k1, j1) = pieces[t], pieces[t + 1]
        if k != k1 or k - i0 < 2 or j1 - k < 2:
            continue
        ma, na, _ = fit_line(P[i0:k])
        mb, nb, _ = fit_line(P[k + 1 : j1 + 1])
        if abs((P[k] - ma) @ na) <= abs((P[k] - mb) @ nb):
            pieces[t + 1] = (k + 1, j1)
        else:
            pieces[t] = (i0, k - 1)
    return pieces


def _corner(a: Segment, b: Segment, P: np.ndarray, k: int, tol: float) -> np.ndarray | None:
    """Where the lines of neighbours ending at ``P[k]`` and ``P[k + 1]`` cross, if beside them.

    Within the spacing of those two points plus ``tol`` of either; None for
    near-parallel lines, whose crossing is ill-defined.
    """
    A = np.array([a.normal, b.normal])
    if abs(float(np.linalg.det(A))) < np.sin(np.deg2rad(10.0)):
        return None
    c = np.linalg.solve(A, np.array([a.offset, b.offset]))
    spacing = float(np.hypot(*(P[k + 1] - P[k])))
    near = min(np.hypot(*(c - P[k])), np.hypot(*(c - P[k + 1])))
    return c if near <= spacing + tol else None


def scan_segments(
    scan, pose, *, range_noise: float = 0.01, **kwargs
) -> tuple[ScanPoints, list[Segment]]:
    """Points and wall segments of one scan in the map frame.

    Parameters
    ----------
    scan : nlosloc.io.Scan
    pose : (3,) array_like
        ``[x, y, yaw]`` of the robot at the scan's time (map frame).
    range_noise : float
        Metres.
    **kwargs
        Further options of :func:`extract_segments` (the beam indices are passed).

    Returns
    -------
    points : ScanPoints
    segments : list of Segment
        Map frame; ``first``/``last`` index ``points``.
    """
    pts = scan_points(scan, pose)
    segs = extract_segments(
        pts.map, origin=pts.origin, range_noise=range_noise, beams=pts.beam, **kwargs
    )
    return pts, segs
