"""The map's walls and diffraction edges, re-extracted from the occupancy grid.

Walls come back out of the occupied cells by a sequential Hough transform
(Duda & Hart 1972) with total-least-squares refinement, split at gaps along
the line; wall ends that stand free (the continuation is seen to be free) and
convex corners where two walls meet are the map's diffraction edges
(:class:`MapEdge`, each a :class:`~nlosloc.perception.wedge.Wedge` seen from
the array). The grid itself is :mod:`.occupancy`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from nlosloc.perception._validate import as_positive
from nlosloc.perception.occupancy import OccupancyGrid, SensorModel
from nlosloc.perception.segments import Segment, fit_line
from nlosloc.perception.wedge import Wedge, side_of_solid

# ---------------------------------------------------------------------------
# walls and edges of the map


@dataclass(frozen=True)
class MapEdge:
    """A diffraction edge of the map.

    Attributes
    ----------
    point : (2,) array
        Metres, map frame.
    kind : str
        ``"end"``: a wall end standing free (the wall's continuation is seen
        to be free space); ``"corner"``: a convex corner where two walls meet.
    walls : tuple of int
        Indices into the map's walls (one for an end, two for a corner).
    solid_direction : (2,) array
        Unit vector from the point into the solid: along the wall for an end,
        the bisector between the walls for a corner.
    """

    kind: str
    point: np.ndarray
    walls: tuple[int, ...]
    solid_direction: np.ndarray

    @property
    def is_corner(self) -> bool:
        """True for a convex corner, False for a free-standing end."""
        return self.kind == "corner"

    def wedge(self, origin, walls=None) -> Wedge:
        """The edge seen from ``origin``: a 3 pi / 2 wedge at a corner, a thin end otherwise.

        The hidden region lies on the side of the line of sight where the solid
        is. ``walls`` is not needed (a map edge carries its solid direction).
        """
        side = side_of_solid(self.point, self.solid_direction, origin)
        angle = 1.5 * np.pi if self.is_corner else 2 * np.pi
        return Wedge(self.point, side, self.solid_direction, angle)


@dataclass(frozen=True)
class PerceivedMap:
    """What the depth camera has made of the scene so far.

    Attributes
    ----------
    grid : OccupancyGrid
        The accumulated grid the walls and edges were extracted from (a grid
        of its own: later updates of the caller's grid do not change it).
    walls : list of Segment
        Wall segments, map frame; normals face the observed free side.
    edges : list of MapEdge
        Free-standing wall ends and convex corners.
    """

    grid: OccupancyGrid
    walls: list[Segment] = field(default_factory=list)
    edges: list[MapEdge] = field(default_factory=list)


def _hough_votes(p: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray, rho_step, n_rho):
    """Flat accumulator indices of every (point, angle) vote, ``(K * T,)``."""
    rho = p[:, :1] * cos_t[None, :] + p[:, 1:] * sin_t[None, :]
    ir = np.floor(rho / rho_step).astype(np.int64) + n_rho // 2
    return (np.arange(len(cos_t))[None, :] * n_rho + ir).ravel()


def map_walls(
    grid: OccupancyGrid,
    *,
    threshold: float = 0.7,
    range_noise: float = 0.01,
    inlier_tol: float | None = None,
    gap: float | None = None,
    min_points: int = 5,
    min_length: float = 0.2,
    angle_step: float = np.deg2rad(0.5),
    free_threshold: float = 0.35,
    max_walls: int = 100,
) -> list[Segment]:
    """Wall segments of the occupied cells: sequential Hough transform and TLS.

    Each occupied cell stands for the mean of the returns that fell in it
    (:meth:`OccupancyGrid.return_means`). Repeatedly: take the strongest
    line of the Hough accumulator ``rho = x cos(theta) + y sin(theta)``
    (Duda & Hart 1972) over the cells not yet explained, gather the cells
    within ``inlier_tol`` of it, refit them by total least squares (twice,
    re-gathering), cut them into runs where they are more than ``gap`` apart
    along the line, keep each run as a wall, and remove the cells within
    ``2 inlier_tol`` of the run (a wall smeared by pose noise is one wall)
    and their votes.

    Parameters
    ----------
    grid : OccupancyGrid
    threshold : float
        Occupancy probability of the cells used.
    range_noise : float
        Metres; widens the inlier band.
    inlier_tol : float, optional
        Metres; default ``0.75 res + 3 range_noise`` (a cell's returns lie
        within ``res / sqrt(2)`` of its centre).
    gap : float, optional
        Metres; default ``4 res``.
    min_points : int
        Fewest cells of a wall.
    min_length : float
        Shortest wall, metres.
    angle_step : float
        Hough angle resolution, radians (the TLS fit refines it).
    free_threshold : float
        Probability below which a cell counts as free (to orient normals).
    max_walls : int
        Upper bound on the number of lines tried.

    Returns
    -------
    list of Segment
        End points are the extreme cells' return means projected on the line
        and pushed out by a quarter cell (the returns of the last cell cover,
        on average, half of it, so their mean lies a quarter cell inside).
    """
    res = grid.resolution
    tol = 0.75 * res + 3.0 * as_positive(range_noise, "range_noise", allow_zero=True)
    tol = tol if inlier_tol is None else as_positive(inlier_tol, "inlier_tol")
    gap = 4.0 * res if gap is None else as_positive(gap, "gap")
    P, _ = grid.return_means(threshold)
    if len(P) < min_points:
        return []
    centre = P.mean(axis=0)
    Q = P - centre
    theta = np.arange(0.0, np.pi, as_positive(angle_step, "angle_step"))
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    rho_step = res
    n_rho = 2 * int(np.ceil(np.hypot(*Q.T).max() / rho_step)) + 4
    acc = np.bincount(_hough_votes(Q, cos_t, sin_t, rho_step, n_rho), minlength=len(theta) * n_rho)
    left = np.ones(len(Q), dtype=bool)
    free = grid.free_mask(free_threshold)
    walls = []
    for _ in range(max_walls):
        peak = int(np.argmax(acc))
        if acc[peak] < min_points:
            break
        ti, ri = divmod(peak, n_rho)
        n = np.array([cos_t[ti], sin_t[ti]])
        m = (ri - n_rho // 2 + 0.5) * rho_step * n
        inl = left & (np.abs((Q - m) @ n) <= tol)
        for _refine in range(2):  # TLS refit, re-gather
            if inl.sum() < 2:
                break
            m, n, _ = fit_line(Q[inl])
            inl = left & (np.abs((Q - m) @ n) <= tol)
        if inl.sum() < min_points:
            acc[peak] = 0  # a peak of cells already explained
            continue
        t_dir = np.array([-n[1], n[0]])
        idx = np.flatnonzero(inl)
        s = (Q[idx] - m) @ t_dir
        order = np.argsort(s)
        idx, s = idx[order], s[order]
        runs = _runs(s, m + centre, t_dir, gap, res, free, grid)
        gone = np.zeros(len(Q), dtype=bool)
        for a, b in runs:
            if b - a >= min_points and s[b - 1] - s[a] + 0.5 * res >= min_length:
                # the run's extent on the line of all the inliers
                p0 = m + centre + (s[a] - 0.25 * res) * t_dir
                p1 = m + centre + (s[b - 1] + 0.25 * res) * t_dir
                wall = _map_segment(p0, p1, n, Q[idx[a:b]] + centre, res, free, grid, tol)
                walls.append(wall)
                # everything within 2 tol of the wall, along its length, is explained by it
                d = wall.distance(Q + centre)
                u = (Q + centre - wall.p0) @ wall.direction
                gone |= (np.abs(d) <= 2.0 * tol) & (u >= -tol) & (u <= wall.length + tol)
        gone[idx] = True
        gone &= left
        left &= ~gone
        np.subtract.at(acc, _hough_votes(Q[gone], cos_t, sin_t, rho_step, n_rho), 1)
    return walls


def _runs(s, m, t_dir, gap, res, free, grid) -> list[tuple[int, int]]:
    """Cut sorted positions ``s`` along a line into runs at gaps that are seen to be open.

    A gap longer than ``gap`` splits the wall only when most of the line
    across it is free space; a gap of unknown (or occupied) cells is a part
    of the wall that was not seen well, not an opening.
    """
    bounds = [0]
    for k in np.flatnonzero(np.diff(s) > gap):
        q = np.arange(s[k] + res, s[k + 1] - 0.5 * res, res)
        iy, ix, inside = grid.cells_of(m[None, :] + q[:, None] * t_dir[None, :])
        if 2 * np.count_nonzero(free[iy[inside], ix[inside]]) >= len(q):
            bounds.append(int(k) + 1)
    bounds.append(len(s))
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _map_segment(p0, p1, n, pts, res, free, grid, tol) -> Segment:
    """A wall from ``p0`` to ``p1`` on the line of normal ``n``, facing the free side."""
    d = (pts - p0) @ n
    # which side is free space: probe both sides along the wall
    along = p0[None, :] + np.linspace(0.1, 0.9, 9)[:, None] * (p1 - p0)[None, :]
    votes = []
    for sign in (1.0, -1.0):
        iy, ix, inside = grid.cells_of(along + sign * (tol + res) * n)
        votes.append(int(np.count_nonzero(free[iy[inside], ix[inside]])))
    if votes[1] > votes[0]:
        n = -n
    return Segment(p0=p0, p1=p1, normal=n, n_points=len(pts), rms=float(np.sqrt(np.mean(d**2))))


def _line_intersection(a: Segment, b: Segment) -> np.ndarray | None:
    """Intersection of two walls' lines ``n . p = c`` (None when near parallel)."""
    A = np.array([a.normal, b.normal])
    if abs(np.linalg.det(A)) < np.sin(np.deg2rad(20.0)):
        return None
    return np.linalg.solve(A, np.array([a.offset, b.offset]))


def map_edges(
    grid: OccupancyGrid,
    walls: list[Segment],
    *,
    join_tol: float | None = None,
    free_threshold: float = 0.35,
    probes: int = 4,
    range_noise: float = 0.01,
    wall_band: float | None = None,
    min_free: int = 2,
) -> list[MapEdge]:
    """Free-standing wall ends and convex corners of the map's walls.

    Two walls meet when their lines cross within ``join_tol`` of an end of
    each; the corner is convex (a diffracting wedge) when each wall runs
    away from the other's free side, ``n_a . u_b < 0`` and ``n_b . u_a < 0``
    with ``u`` pointing from the corner along a wall. An end that meets no
    wall is free-standing when the surface is seen to stop: at least half of
    the ``probes`` cells on its line beyond the end are free, and at least
    ``min_free`` cells behind the line (outside the wall's band), within
    ``2 probes`` cells beyond the end, are free. A wall that only left the
    field of view, ran out of range or went into a shadow has no free space
    behind its end, and is not an edge.

    Parameters
    ----------
    grid : OccupancyGrid
    walls : list of Segment
        From :func:`map_walls`.
    join_tol : float, optional
        Metres; default 4 cells.
    free_threshold : float
        Probability below which a cell is free.
    probes : int
        Cells probed beyond each end.
    range_noise : float
        Metres.
    wall_band : float, optional
        Half width of the band of a wall's cells, metres; default
        ``0.75 res + 3 range_noise`` (the inlier band of :func:`map_walls`).
    min_free : int
        Fewest free cells behind the line beyond an end.

    Returns
    -------
    list of MapEdge
    """
    res = grid.resolution
    jt = 4.0 * res if join_tol is None else as_positive(join_tol, "join_tol")
    band = 0.75 * res + 3.0 * as_positive(range_noise, "range_noise", allow_zero=True)
    band = band if wall_band is None else as_positive(wall_band, "wall_band")
    reach = 2.0 * probes * res
    free = grid.free_mask(free_threshold)
    xs, ys = grid.cell_centres()
    cx, cy = np.meshgrid(xs, ys)
    cells = np.column_stack([cx.ravel(), cy.ravel()])
    free_flat = free.ravel()
    ends = [(i, e) for i in range(len(walls)) for e in (0, 1)]

    def end_of(i, e):
        w = walls[i]
        return (w.p0, -w.direction) if e == 0 else (w.p1, w.direction)

    joined = set()
    edges = []
    for a in range(len(walls)):
        for b in range(a + 1, len(walls)):
            c = _line_intersection(walls[a], walls[b])
            if c is None:
                continue
            ea = [e for e in (0, 1) if np.hypot(*(end_of(a, e)[0] - c)) <= jt]
            eb = [e for e in (0, 1) if np.hypot(*(end_of(b, e)[0] - c)) <= jt]
            # a T: an end on the other wall's interior
            on_b = -jt <= (c - walls[b].p0) @ walls[b].direction <= walls[b].length + jt
            on_a = -jt <= (c - walls[a].p0) @ walls[a].direction <= walls[a].length + jt
            for e in ea:
                if on_b:
                    joined.add((a, e))
            for e in eb:
                if on_a:
                    joined.add((b, e))
            if ea and eb:
                u_a = -end_of(a, ea[0])[1]  # from the corner along wall a
                u_b = -end_of(b, eb[0])[1]
                if walls[a].normal @ u_b < 0 and walls[b].normal @ u_a < 0:
                    bis = u_a + u_b
                    edges.append(MapEdge("corner", c, (a, b), bis / np.hypot(*bis)))
    for i, e in ends:
        if (i, e) in joined:
            continue
        p, u = end_of(i, e)
        n = walls[i].normal
        # on the line beyond the end: free
        ahead = p[None, :] + (np.arange(1, probes + 1) * res)[:, None] * u[None, :]
        iy, ix, inside = grid.cells_of(ahead)
        line_free = int(np.count_nonzero(free[iy[inside], ix[inside]]))
        # behind the line beyond the end: some free space (the surface is seen to stop)
        c = cells - p
        along, across = c @ u, c @ n
        behind = (along > 0) & (along <= reach) & (across < -band) & (across >= -reach)
        n_behind = int(np.count_nonzero(behind & free_flat))
        if 2 * line_free >= probes and n_behind >= min_free:
            edges.append(MapEdge("end", p.copy(), (i,), -u))
    return edges


def perceive(grid: OccupancyGrid, *, range_noise: float = 0.01, **kwargs) -> PerceivedMap:
    """Walls and edges of a grid (a copy of it goes into the result).

    Parameters
    ----------
    grid : OccupancyGrid
    range_noise : float
        Metres.
    **kwargs
        Options of :func:`map_walls`.

    Returns
    -------
    PerceivedMap
    """
    g = grid.copy()
    walls = map_walls(g, range_noise=range_noise, **kwargs)
    ft = kwargs.get("free_threshold", 0.35)
    edges = map_edges(g, walls, free_threshold=ft, range_noise=range_noise)
    return PerceivedMap(grid=g, walls=walls, edges=edges)


def build_map(
    scans: Iterable,
    poses_at: Callable[[float], np.ndarray],
    max_range: float,
    *,
    resolution: float = 0.05,
    model: SensorModel | None = None,
    range_noise: float = 0.01,
    anchor=(0.0, 0.0),
    **kwargs,
) -> PerceivedMap:
    """Accumulate scans into an occupancy grid and extract its walls and edges.

    Parameters
    ----------
    scans : iterable of nlosloc.io.Scan
    poses_at : callable
        ``poses_at(t) -> [x, y, yaw]``: the (SLAM) pose at session time ``t``.
    max_range : float
        The camera's range, metres.
    resolution : float
        Cell size, metres.
    model : SensorModel, optional
    range_noise : float
        Metres.
    anchor : (2,) array_like
        A point of the cell lattice, metres.
    **kwargs
        Options of :func:`map_walls`.

    Returns
    -------
    PerceivedMap
    """
    grid = OccupancyGrid(resolution, model, anchor=anchor)
    for scan in scans:
        grid.update(scan, poses_at(scan.t), max_range)
    return perceive(grid, range_noise=range_noise, **kwargs)
