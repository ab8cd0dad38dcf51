"""Occupancy grid of the depth scans, and the walls and edges re-extracted from it.

The grid holds log-odds ``l = log(p / (1 - p))`` per cell (Thrun, Burgard &
Fox, *Probabilistic Robotics*, 2005, Table 9.1: ``l_t = l_{t-1} + inverse
sensor model - l_0`` with the prior ``l_0 = 0``). Per scan, every cell a beam
crosses before its return is free and the cell of the return is occupied;
a cell both crossed and hit in one scan counts as hit, each cell is updated
once per scan, and the log-odds are clamped (the discrete update of OctoMap,
Hornung et al. 2013, Sec. III-B/C, whose default hit/miss/clamping
probabilities 0.7/0.4/0.12/0.97 we take). Beams are traced exactly through
the cells they cross (Amanatides & Woo 1987), vectorised over beams.

Walls come back out of the occupied cells by a sequential Hough transform
(Duda & Hart 1972) with total-least-squares refinement, split at gaps along
the line; wall ends that stand free (the continuation is seen to be free) and
convex corners where two walls meet are the map's diffraction edges.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from nlosloc.perception._validate import PerceptionError, as_points, as_pose, as_positive, as_scan
from nlosloc.perception.segments import Segment, fit_line
from nlosloc.perception.wedge import Wedge, side_of_solid


def logit(p) -> np.ndarray:
    """Log-odds ``log(p / (1 - p))`` of probabilities."""
    p = np.asarray(p, dtype=float)
    return np.log(p / (1.0 - p))


@dataclass(frozen=True)
class SensorModel:
    """Inverse sensor model of the grid, as probabilities.

    Attributes
    ----------
    p_hit : float
        Occupancy of the cell holding a return, in (0.5, 1).
    p_miss : float
        Occupancy of a cell a beam crossed, in (0, 0.5).
    p_min, p_max : float
        Clamping bounds of a cell's probability, ``0 < p_min < 0.5 < p_max < 1``.
    """

    p_hit: float = 0.7
    p_miss: float = 0.4
    p_min: float = 0.12
    p_max: float = 0.97

    def __post_init__(self):
        for name, lo, hi in (
            ("p_hit", 0.5, 1.0),
            ("p_miss", 0.0, 0.5),
            ("p_min", 0.0, 0.5),
            ("p_max", 0.5, 1.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and lo < v < hi):
                raise PerceptionError(
                    f"SensorModel.{name}: expected a number in ({lo}, {hi}), got {v!r}"
                )

    @property
    def l_hit(self) -> float:
        """Log-odds added to a hit cell."""
        return float(logit(self.p_hit))

    @property
    def l_miss(self) -> float:
        """Log-odds added to a crossed cell (negative)."""
        return float(logit(self.p_miss))

    @property
    def l_min(self) -> float:
        """Lower clamp of the log-odds."""
        return float(logit(self.p_min))

    @property
    def l_max(self) -> float:
        """Upper clamp of the log-odds."""
        return float(logit(self.p_max))


def trace_beams(start, directions, lengths, hit) -> tuple[np.ndarray, np.ndarray]:
    """Cells that beams cross and the cells of their returns, on a unit grid.

    Exact traversal (Amanatides & Woo 1987), vectorised: a beam
    ``g(t) = start + t d`` enters a new cell at each crossing of a grid line,
    ``t = (k - start) / d`` for integer ``k``; the cell it enters is the one
    beyond that line. Cell ``(i, j)`` covers ``[i, i + 1) x [j, j + 1)``.

    Parameters
    ----------
    start : (2,) array
        Beam origin in grid units.
    directions : (B, 2) array
        Unit directions.
    lengths : (B,) array
        Beam lengths in grid units.
    hit : (B,) bool array
        Whether each beam ended on a return.

    Returns
    -------
    crossed : (C, 2) int array
        ``(i, j)`` of every cell a beam went through (the start cell included,
        repeats possible).
    hits : (H, 2) int array
        ``(i, j)`` of the cell of each return.
    """
    start = np.asarray(start, dtype=float)
    d = np.asarray(directions, dtype=float)
    L = np.asarray(lengths, dtype=float)
    n = int(np.ceil(L.max())) + 2 if len(L) else 0
    k = np.arange(n, dtype=float)[None, :]
    parts = [np.floor(start).astype(np.int64)[None, :]]
    for axis in (0, 1):
        other = 1 - axis
        da = d[:, axis : axis + 1]
        s = start[axis]
        pos = da > 0
        # grid lines crossed: floor(s)+1+k going up, floor(s)-k going down
        line = np.where(pos, np.floor(s) + 1.0 + k, np.floor(s) - k)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (line - s) / da
        ok = np.isfinite(t) & (t >= 0) & (t < L[:, None])
        entered = np.where(pos, line, line - 1.0)[ok]
        across = np.floor(
            start[other] + t[ok] * np.broadcast_to(d[:, other : other + 1], t.shape)[ok]
        )
        cell = np.empty((len(entered), 2), dtype=np.int64)
        cell[:, axis] = entered.astype(np.int64)
        cell[:, other] = across.astype(np.int64)
        parts.append(cell)
    crossed = np.concatenate(parts)
    ends = start[None, :] + L[hit, None] * d[hit]
    return crossed, np.floor(ends).astype(np.int64)


class OccupancyGrid:
    """Log-odds occupancy grid that grows to cover what it has seen.

    Cell ``(iy, ix)`` of the arrays covers
    ``[x0 + ix res, x0 + (ix + 1) res) x [y0 + iy res, y0 + (iy + 1) res)``
    with ``(x0, y0) = origin``; cell edges fall on ``anchor + k res``.

    Parameters
    ----------
    resolution : float
        Cell size, metres.
    model : SensorModel, optional
        Inverse sensor model (default :class:`SensorModel`).
    anchor : (2,) array_like
        A point on the cell lattice, metres (map frame).
    margin : float
        Room added on each side when the grid grows, metres.
    max_cells : int
        Largest number of cells the grid may grow to (a guard against a
        wild pose).
    """

    def __init__(
        self,
        resolution: float = 0.05,
        model: SensorModel | None = None,
        *,
        anchor=(0.0, 0.0),
        margin: float = 1.0,
        max_cells: int = 50_000_000,
    ):
        self.resolution = as_positive(resolution, "resolution")
        self.model = SensorModel() if model is None else model
        if not isinstance(self.model, SensorModel):
            raise PerceptionError(f"model: expected a SensorModel, got {type(model).__name__}")
        self.anchor = as_points(np.atleast_2d(anchor), "anchor")[0]
        self.margin = as_positive(margin, "margin", allow_zero=True)
        self.max_cells = int(as_positive(max_cells, "max_cells"))
        self._l = np.zeros((0, 0))
        self._hits = np.zeros((0, 0, 3))  # per cell: sum of return x, y (metres) and count
        self._off = np.zeros(2, dtype=np.int64)  # lattice index (ix, iy) of array cell [0, 0]
        self.n_updates = 0

    # ------------------------------------------------------------------ geometry

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)`` cells."""
        return self._l.shape

    @property
    def origin(self) -> np.ndarray:
        """Map position of the corner of cell ``[0, 0]``, metres ``(2,)``."""
        return self.anchor + self.resolution * self._off

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the grid, metres (for ``imshow``)."""
        x0, y0 = self.origin
        ny, nx = self.shape
        r = self.resolution
        return (float(x0), float(x0 + nx * r), float(y0), float(y0 + ny * r))

    @property
    def logodds(self) -> np.ndarray:
        """Log-odds per cell ``(ny, nx)`` (a read-only view)."""
        v = self._l.view()
        v.flags.writeable = False
        return v

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres of the columns ``xs (nx,)`` and rows ``ys (ny,)``, metres."""
        x0, y0 = self.origin
        ny, nx = self.shape
        r = self.resolution
        return x0 + r * (np.arange(nx) + 0.5), y0 + r * (np.arange(ny) + 0.5)

    def cells_of(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Array indices of the cells holding points.

        Parameters
        ----------
        points : (N, 2) array_like
            Metres, map frame.

        Returns
        -------
        iy, ix : (N,) int arrays
            Row and column (meaningful where ``inside``).
        inside : (N,) bool array
            Whether the point lies on the grid.
        """
        p = as_points(points)
        g = np.floor((p - self.anchor) / self.resolution).astype(np.int64) - self._off
        ny, nx = self.shape
        inside = (g[:, 0] >= 0) & (g[:, 0] < nx) & (g[:, 1] >= 0) & (g[:, 1] < ny)
        return g[:, 1], g[:, 0], inside

    def logodds_at(self, points) -> np.ndarray:
        """Log-odds of the cells holding points, 0 (unknown) off the grid, ``(N,)``."""
        iy, ix, inside = self.cells_of(points)
        out = np.zeros(len(iy))
        out[inside] = self._l[iy[inside], ix[inside]]
        return out

    # ------------------------------------------------------------------ queries

    def probability(self) -> np.ndarray:
        """Occupancy probability per cell ``(ny, nx)``: ``1 - 1 / (1 + exp(l))``."""
        return 1.0 / (1.0 + np.exp(-self._l))

    def occupied_mask(self, threshold: float = 0.7) -> np.ndarray:
        """Cells whose probability is at least ``threshold``, bool ``(ny, nx)``."""
        return self._l >= float(logit(_prob(threshold, "threshold"))) - 1e-9

    def free_mask(self, threshold: float = 0.35) -> np.ndarray:
        """Cells whose probability is below ``threshold``, bool ``(ny, nx)``."""
        return self._l < float(logit(_prob(threshold, "threshold")))

    def known_mask(self) -> np.ndarray:
        """Cells that some beam has reached, bool ``(ny, nx)``."""
        return self._l != 0.0

    def occupied_points(self, threshold: float = 0.7) -> np.ndarray:
        """Centres of the occupied cells, metres ``(K, 2)``."""
        iy, ix = np.nonzero(self.occupied_mask(threshold))
        return self.origin + self.resolution * (np.column_stack([ix, iy]) + 0.5)

    def return_means(self, threshold: float = 0.7) -> tuple[np.ndarray, np.ndarray]:
        """Mean position of the returns in each occupied cell.

        The grid keeps, beside the log-odds, the sum and number of the returns
        that fell in each cell (the first moment of an NDT cell, Biber &
        Strasser 2003), so that walls can be fitted below the cell size.

        Parameters
        ----------
        threshold : float
            Occupancy probability of the cells returned.

        Returns
        -------
        points : (K, 2) array
            Metres, map frame (the cell centre where a cell has no return).
        counts : (K,) int array
            Returns per cell.
        """
        iy, ix = np.nonzero(self.occupied_mask(threshold))
        h = self._hits[iy, ix]
        centres = self.origin + self.resolution * (np.column_stack([ix, iy]) + 0.5)
        n = h[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            means = np.where(n[:, None] > 0, h[:, :2] / n[:, None], centres)
        return means, n.astype(np.int64)

    def copy(self) -> OccupancyGrid:
        """An independent copy."""
        g = OccupancyGrid(
            self.resolution,
            self.model,
            anchor=self.anchor,
            margin=self.margin,
            max_cells=self.max_cells,
        )
        g._l = self._l.copy()
        g._hits = self._hits.copy()
        g._off = self._off.copy()
        g.n_updates = self.n_updates
        return g

    # ------------------------------------------------------------------ update

    def update(self, scan, pose, max_range: float) -> None:
        """Take one scan in.

        Parameters
        ----------
        scan : nlosloc.io.Scan
            Ranges in metres; NaN (null) beams free their cells up to
            ``max_range``; a return beyond ``max_range`` is treated likewise.
        pose : (3,) array_like
            ``[x, y, yaw]`` of the robot at the scan's time, map frame.
        max_range : float
            The camera's range, metres.

        Raises
        ------
        PerceptionError
            For a malformed scan, pose or range.
        """
        amin, inc, r = as_scan(scan)
        x, y, yaw = as_pose(pose)
        rmax = as_positive(max_range, "max_range")
        ang = yaw + amin + inc * np.arange(len(r))
        hit = np.isfinite(r) & (r <= rmax)
        length = np.where(hit, r, rmax) / self.resolution
        start = (np.array([x, y]) - self.anchor) / self.resolution
        crossed, hits = trace_beams(start, np.column_stack([np.cos(ang), np.sin(ang)]), length, hit)
        cells = np.concatenate([crossed, hits])
        lo, hi = cells.min(axis=0), cells.max(axis=0)
        self._ensure(lo, hi)
        # one update per cell and scan: hit wins over crossed (OctoMap)
        w = hi - lo + 1
        code = np.zeros((w[1], w[0]), dtype=np.int8)
        code[crossed[:, 1] - lo[1], crossed[:, 0] - lo[0]] = 1
        code[hits[:, 1] - lo[1], hits[:, 0] - lo[0]] = 2
        a = lo - self._off
        view = self._l[a[1] : a[1] + w[1], a[0] : a[0] + w[0]]
        m = self.model
        # l_t = l_{t-1} + l_inv (prior l_0 = 0), clamped
        view += np.where(code == 2, m.l_hit, np.where(code == 1, m.l_miss, 0.0))
        np.clip(view, m.l_min, m.l_max, out=view)
        # first moment of the returns per cell
        ends = np.array([x, y]) + r[hit, None] * np.column_stack([np.cos(ang), np.sin(ang)])[hit]
        hy, hx = hits[:, 1] - self._off[1], hits[:, 0] - self._off[0]
        np.add.at(self._hits, (hy, hx, 0), ends[:, 0])
        np.add.at(self._hits, (hy, hx, 1), ends[:, 1])
        np.add.at(self._hits, (hy, hx, 2), 1.0)
        self.n_updates += 1

    def _ensure(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Grow the arrays to hold lattice cells ``lo..hi`` (inclusive ``(ix, iy)``)."""
        ny, nx = self.shape
        cur_lo = self._off
        cur_hi = self._off + np.array([nx, ny]) - 1
        if nx > 0 and np.all(lo >= cur_lo) and np.all(hi <= cur_hi):
            return
        pad = int(np.ceil(self.margin / self.resolution))
        if nx == 0:
            new_lo, new_hi = lo - pad, hi + pad
        else:
            new_lo = np.where(lo < cur_lo, lo - pad, cur_lo)
            new_hi = np.where(hi > cur_hi, hi + pad, cur_hi)
        size = new_hi - new_lo + 1
        if int(size[0]) * int(size[1]) > self.max_cells:
            raise PerceptionError(
                f"pose: the grid would grow to {size[0]} x {size[1]} cells of "
                f"{self.resolution:g} m, more than max_cells = {self.max_cells}"
            )
        grown = np.zeros((size[1], size[0]))
        hits = np.zeros((size[1], size[0], 3))
        if nx > 0:
            a = cur_lo - new_lo
            grown[a[1] : a[1] + ny, a[0] : a[0] + nx] = self._l
            hits[a[1] : a[1] + ny, a[0] : a[0] + nx] = self._hits
        self._l = grown
        self._hits = hits
        self._off = new_lo


def _prob(p, name) -> float:
    v = float(p)
    if not 0.0 < v < 1.0:
        raise PerceptionError(f"{name}: expected a probability in (0, 1), got {p!r}")
    return v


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
