"""The regular grid the belief lives on, and moving beliefs and fields between grids.

Cell ``(iy, ix)`` has its centre at ``(x0 + ix res, y0 + iy res)`` with
``(x0, y0) = origin`` and covers ``[x - res/2, x + res/2) x [y - res/2, y + res/2)``
about it. Rows run along y, columns along x, as in
:class:`nlosloc.perception.OccupancyGrid`; :meth:`Grid.from_corner` builds the
grid that shares an occupancy grid's cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nlosloc.filter._validate import GridError, as_belief, as_number


def _as_points(points, name: str = "points") -> np.ndarray:
    """Validate points ``(..., 2)``, metres, finite."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise GridError(f"{name}: expected (..., 2) points [x, y] in metres, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise GridError(f"{name}: expected finite coordinates, got NaN or inf")
    return p


def _as_bounds(points_or_bounds, name: str) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` of points ``(N, 2)`` or of bounds ``(4,)``, metres."""
    a = np.asarray(points_or_bounds, dtype=float)
    if a.shape == (4,):
        if not np.all(np.isfinite(a)) or a[1] < a[0] or a[3] < a[2]:
            raise GridError(
                f"{name}: expected finite bounds (x_min, x_max, y_min, y_max) with "
                f"x_min <= x_max and y_min <= y_max, got {a.tolist()}"
            )
        return float(a[0]), float(a[1]), float(a[2]), float(a[3])
    p = _as_points(a, name).reshape(-1, 2)
    if len(p) == 0:
        raise GridError(f"{name}: expected at least one point, got none")
    return float(p[:, 0].min()), float(p[:, 0].max()), float(p[:, 1].min()), float(p[:, 1].max())


@dataclass(frozen=True)
class Grid:
    """A regular 2-D grid of square cells in the map frame.

    Attributes
    ----------
    origin : tuple of float
        ``(x0, y0)``, the centre of cell ``(0, 0)``, metres.
    shape : tuple of int
        ``(ny, nx)`` cells (rows along y, columns along x).
    resolution : float
        Cell side, metres (default 5 cm, the issue's).
    max_cells : int
        Largest ``ny * nx`` allowed (a guard against a wild map).

    Raises
    ------
    GridError
        On a non-finite origin, a shape with a non-positive side or too many
        cells, or a resolution that is not a finite positive number.
    """

    origin: tuple[float, float]
    shape: tuple[int, int]
    resolution: float = 0.05
    max_cells: int = 50_000_000

    def __post_init__(self):
        o = np.asarray(self.origin, dtype=float)
        if o.shape != (2,) or not np.all(np.isfinite(o)):
            raise GridError(f"Grid.origin: expected finite (x0, y0), got {self.origin!r}")
        try:
            ny, nx = (int(v) for v in self.shape)
        except (TypeError, ValueError):
            raise GridError(f"Grid.shape: expected (ny, nx) ints, got {self.shape!r}") from None
        if (ny, nx) != tuple(self.shape) or ny < 1 or nx < 1:
            raise GridError(f"Grid.shape: expected (ny, nx) ints >= 1, got {self.shape!r}")
        if ny * nx > self.max_cells:
            raise GridError(
                f"Grid.shape: {ny} x {nx} = {ny * nx} cells exceeds max_cells={self.max_cells}"
            )
        r = as_number(self.resolution, "Grid.resolution", allow_lo=False, error=GridError)
        object.__setattr__(self, "origin", (float(o[0]), float(o[1])))
        object.__setattr__(self, "shape", (ny, nx))
        object.__setattr__(self, "resolution", r)

    # ------------------------------------------------------------------ factories

    @classmethod
    def from_corner(cls, corner, shape, resolution: float = 0.05) -> Grid:
        """The grid whose cell ``(0, 0)`` has its lower-left corner at ``corner``.

        Parameters
        ----------
        corner : (2,) array_like
            Metres; e.g. ``OccupancyGrid.origin``.
        shape : tuple of int
            ``(ny, nx)``.
        resolution : float
            Metres.

        Returns
        -------
        Grid
        """
        c = _as_points(corner, "corner").reshape(-1)
        if c.shape != (2,):
            raise GridError(f"corner: expected one point (x, y), got shape {np.shape(corner)}")
        r = float(resolution)
        return cls((c[0] + 0.5 * r, c[1] + 0.5 * r), shape, r)

    @classmethod
    def covering(
        cls,
        points_or_bounds,
        resolution: float = 0.05,
        margin: float = 1.0,
        *,
        anchor=(0.0, 0.0),
    ) -> Grid:
        """The smallest grid on a lattice that covers points (or bounds) plus a margin.

        Cell edges fall on ``anchor + k resolution`` (integer ``k``), so grids
        made as the map grows share their cells and :func:`regrid` between
        them moves whole cells.

        Parameters
        ----------
        points_or_bounds : array_like
            ``(N, 2)`` points, metres (e.g. the map's occupied and free cells
            seen so far), or bounds ``(x_min, x_max, y_min, y_max)``.
        resolution : float
            Cell side, metres.
        margin : float
            Room added on every side, metres.
        anchor : (2,) array_like
            A point on the lattice of cell corners, metres.

        Returns
        -------
        Grid
        """
        x_min, x_max, y_min, y_max = _as_bounds(points_or_bounds, "points_or_bounds")
        r = as_number(resolution, "resolution", allow_lo=False, error=GridError)
        m = as_number(margin, "margin", error=GridError)
        a = _as_points(anchor, "anchor").reshape(-1)
        if a.shape != (2,):
            raise GridError(f"anchor: expected one point (x, y), got shape {np.shape(anchor)}")
        # k_lo = floor((min - margin - a) / r), k_hi = ceil((max + margin - a) / r)
        kx0 = math.floor((x_min - m - a[0]) / r)
        ky0 = math.floor((y_min - m - a[1]) / r)
        nx = max(math.ceil((x_max + m - a[0]) / r) - kx0, 1)
        ny = max(math.ceil((y_max + m - a[1]) / r) - ky0, 1)
        return cls((a[0] + (kx0 + 0.5) * r, a[1] + (ky0 + 0.5) * r), (ny, nx), r)

    def grown_to(self, points_or_bounds, margin: float = 1.0) -> Grid:
        """Grow the grid, on its own lattice, to cover points (or bounds) plus a margin.

        Parameters
        ----------
        points_or_bounds : array_like
            As in :meth:`covering`.
        margin : float
            Metres, added around the new points only.

        Returns
        -------
        Grid
            Covers this grid and the points; ``self`` when it already does.
        """
        x_min, x_max, y_min, y_max = _as_bounds(points_or_bounds, "points_or_bounds")
        m = as_number(margin, "margin", error=GridError)
        e = self.extent
        half = 0.25 * self.resolution  # keep the old edges inside despite rounding
        bounds = (
            min(x_min - m, e[0] + half),
            max(x_max + m, e[1] - half),
            min(y_min - m, e[2] + half),
            max(y_max + m, e[3] - half),
        )
        g = Grid.covering(bounds, self.resolution, 0.0, anchor=self.corner)
        g = Grid(g.origin, g.shape, self.resolution, self.max_cells)
        return self if g == self else g

    # ------------------------------------------------------------------ geometry

    @property
    def ny(self) -> int:
        """Rows (cells along y)."""
        return self.shape[0]

    @property
    def nx(self) -> int:
        """Columns (cells along x)."""
        return self.shape[1]

    @property
    def size(self) -> int:
        """Number of cells, ``ny * nx``."""
        return self.shape[0] * self.shape[1]

    @property
    def cell_area(self) -> float:
        """Area of one cell, m^2."""
        return self.resolution**2

    @property
    def corner(self) -> tuple[float, float]:
        """Lower-left corner of cell ``(0, 0)``, metres."""
        h = 0.5 * self.resolution
        return (self.origin[0] - h, self.origin[1] - h)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the cells' edges, metres (for ``imshow``)."""
        cx, cy = self.corner
        r = self.resolution
        return (cx, cx + self.nx * r, cy, cy + self.ny * r)

    @property
    def xs(self) -> np.ndarray:
        """Cell-centre x of each column ``(nx,)``, metres."""
        return self.origin[0] + self.resolution * np.arange(self.nx)

    @property
    def ys(self) -> np.ndarray:
        """Cell-centre y of each row ``(ny,)``, metres."""
        return self.origin[1] + self.resolution * np.arange(self.ny)

    def centres(self) -> np.ndarray:
        """Cell centres ``(ny, nx, 2)``, metres; ``[..., 0]`` is x, ``[..., 1]`` is y."""
        X, Y = np.meshgrid(self.xs, self.ys)
        return np.stack([X, Y], axis=-1)

    def _fractional(self, points) -> np.ndarray:
        """``(..., 2)`` continuous ``(ix, iy)`` with cell ``k`` covering ``[k, k + 1)``."""
        p = _as_points(points)
        return (p - np.asarray(self.corner)) / self.resolution

    def contains(self, points) -> np.ndarray:
        """Whether points lie on the grid (inside the cells' half-open extent).

        Parameters
        ----------
        points : (..., 2) array_like
            Metres.

        Returns
        -------
        numpy.ndarray
            ``(...)`` bool.
        """
        f = np.floor(self._fractional(points))
        return (f[..., 0] >= 0) & (f[..., 0] < self.nx) & (f[..., 1] >= 0) & (f[..., 1] < self.ny)

    def index_of(self, points, *, clip: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of the cells holding points.

        Parameters
        ----------
        points : (..., 2) array_like
            Metres.
        clip : bool
            Give points off the grid the nearest edge cell instead of raising.

        Returns
        -------
        iy, ix : numpy.ndarray
            ``(...)`` int64 each, so that ``belief[grid.index_of(p)]`` reads
            the cells.

        Raises
        ------
        GridError
            A point lies off the grid and ``clip`` is False.
        """
        f = np.floor(self._fractional(points)).astype(np.int64)
        ix, iy = f[..., 0], f[..., 1]
        if clip:
            return np.clip(iy, 0, self.ny - 1), np.clip(ix, 0, self.nx - 1)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        if not np.all(inside):
            bad = _as_points(points).reshape(-1, 2)[~inside.reshape(-1)][0]
            raise GridError(
                f"points: expected points inside the grid's extent {self.extent}, "
                f"got {np.count_nonzero(~inside)} outside, e.g. {bad.tolist()}"
            )
        return iy, ix


# ---------------------------------------------------------------------- regridding


def _overlap(new_edges0: float, n_new: int, r_new: float, old_edges0: float, n_old: int, r_old):
    """Lengths of overlap of 1-D cells ``(n_new, n_old)``, metres."""
    a0 = new_edges0 + r_new * np.arange(n_new)
    b0 = old_edges0 + r_old * np.arange(n_old)
    lo = np.maximum(a0[:, None], b0[None, :])
    hi = np.minimum(a0[:, None] + r_new, b0[None, :] + r_old)
    ov = hi - lo
    # cells that only touch (edges equal up to rounding) do not overlap
    return np.where(ov > 1e-9 * min(r_new, r_old), ov, 0.0)


def regrid(belief, old_grid: Grid, new_grid: Grid, *, eps: float = 1e-6) -> np.ndarray:
    """Move a belief to another grid, conserving mass by cell overlap.

    Each old cell's mass is shared among the new cells in proportion to the
    area they share with it, ``B_new = W_y B_old W_x^T`` with
    ``W_x[j, i] = |new_j cap old_i| / res_old`` (separable, exact for any two
    axis-aligned grids). Area that no old cell covered (the map grew) gets the
    prior floor ``eps / N_new`` per cell, scaled by the uncovered fraction of
    the cell - the level :func:`nlosloc.filter.predict` mixes in - and the
    result is renormalised. Mass of old cells outside the new grid is dropped.

    Parameters
    ----------
    belief : (ny, nx) array_like
        On ``old_grid``; need not be normalised.
    old_grid, new_grid : Grid
    eps : float
        Total floor mass in ``[0, 1)`` spread over a fully new grid.

    Returns
    -------
    numpy.ndarray
        ``(new_grid.ny, new_grid.nx)``, non-negative, summing to 1.

    Raises
    ------
    GridError
        The grids are not :class:`Grid`, or no mass (nor floor) is left on
        the new grid.
    BeliefError
        ``belief`` is not a valid distribution on ``old_grid``.
    """
    for name, g in (("old_grid", old_grid), ("new_grid", new_grid)):
        if not isinstance(g, Grid):
            raise GridError(f"{name}: expected a Grid, got {type(g).__name__}")
    b = as_belief(belief, old_grid.shape)
    e = as_number(eps, "eps", hi=1.0)
    b = b / b.sum()
    ox, oy = old_grid.corner
    nx_, ny_ = new_grid.corner
    ro, rn = old_grid.resolution, new_grid.resolution
    wx = _overlap(nx_, new_grid.nx, rn, ox, old_grid.nx, ro)
    wy = _overlap(ny_, new_grid.ny, rn, oy, old_grid.ny, ro)
    # B_new = W_y B_old W_x^T, with W normalised by the old cell's side
    out = (wy / ro) @ b @ (wx / ro).T
    # fraction of each new cell that an old cell covered
    covered = np.outer(wy.sum(axis=1) / rn, wx.sum(axis=1) / rn).clip(0.0, 1.0)
    out += (e / new_grid.size) * (1.0 - covered)
    out = np.clip(out, 0.0, None)
    total = out.sum()
    if not total > 0:
        raise GridError(
            "new_grid: expected a grid overlapping the belief's mass (or eps > 0), got none"
        )
    return out / total


def resample_nearest(field, src_grid: Grid, dst_grid: Grid, fill=0):
    """Sample a field on another grid at the cell centres (nearest cell).

    For masks and maps rather than beliefs (which :func:`regrid` moves
    conserving mass): e.g. the free cells of an occupancy grid onto the
    filter's grid.

    Parameters
    ----------
    field : (ny, nx) array_like
        On ``src_grid``, any dtype.
    src_grid, dst_grid : Grid
    fill : scalar
        Value where a ``dst_grid`` centre lies off ``src_grid``.

    Returns
    -------
    numpy.ndarray
        ``(dst_grid.ny, dst_grid.nx)``, the dtype of ``field``.
    """
    for name, g in (("src_grid", src_grid), ("dst_grid", dst_grid)):
        if not isinstance(g, Grid):
            raise GridError(f"{name}: expected a Grid, got {type(g).__name__}")
    f = np.asarray(field)
    if f.shape != src_grid.shape:
        raise GridError(f"field: expected shape {src_grid.shape} (src_grid's), got {f.shape}")
    c = dst_grid.centres()
    inside = src_grid.contains(c)
    iy, ix = src_grid.index_of(c, clip=True)
    out = np.full(dst_grid.shape, fill, dtype=f.dtype)
    out[inside] = f[iy[inside], ix[inside]]
    return out
