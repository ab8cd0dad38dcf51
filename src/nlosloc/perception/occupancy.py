"""Occupancy grid of the depth scans: log-odds per cell from exact beam traces.

The grid holds log-odds ``l = log(p / (1 - p))`` per cell (Thrun, Burgard &
Fox, *Probabilistic Robotics*, 2005, Table 9.1: ``l_t = l_{t-1} + inverse
sensor model - l_0`` with the prior ``l_0 = 0``). Per scan, every cell a beam
crosses before its return is free and the cell of the return is occupied;
a cell both crossed and hit in one scan counts as hit, each cell is updated
once per scan, and the log-odds are clamped (the discrete update of OctoMap,
Hornung et al. 2013, Sec. III-B/C, whose default hit/miss/clamping
probabilities 0.7/0.4/0.12/0.97 we take). Beams are traced exactly through
the cells they cross (Amanatides & Woo 1987), vectorised over beams. The walls
and edges re-extracted from it are in :mod:`.mapfeatures`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.perception._validate import PerceptionError, as_points, as_pose, as_positive, as_scan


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
