"""Highest-posterior-density (HPD) credible regions of a grid belief, and a point's level.

The ``level`` credible region is the smallest set of cells holding at least
``level`` of the mass: the cells sorted by probability, densest first, taken
until their sum reaches ``level`` (Box & Tiao, *Bayesian Inference in
Statistical Analysis*, 1973, sec. 2.8). On a grid of equal cells it is the HPD
region of the piecewise-uniform density. A point's credible level is the mass
of the cells denser than its own (plus half of those as dense): the point lies
in every region of a higher level, so over many events a calibrated belief
gives levels uniform on ``[0, 1]`` (the probability integral transform).
"""

from __future__ import annotations

import numpy as np

from nlosloc.filter._validate import FilterError, as_number
from nlosloc.filter.estimates import _prepare
from nlosloc.filter.grid import Grid


def credible_region(belief, grid: Grid, level: float) -> np.ndarray:
    """The HPD region holding ``level`` of the belief: ``(ny, nx)`` bool.

    Parameters
    ----------
    belief : (ny, nx) array_like
        On ``grid``; need not be normalised.
    grid : Grid
    level : float
        In ``(0, 1]``.

    Returns
    -------
    numpy.ndarray
        The fewest densest cells whose mass reaches ``level`` (on a tie at the
        threshold, every cell as dense as the last one taken).
    """
    p = _prepare(belief, grid)[0]
    level = as_number(level, "level", lo=0.0, allow_lo=False, hi=1.0 + 1e-12)
    flat = np.sort(p.ravel())[::-1]
    # the threshold density: the k-th densest cell, k the first with cumsum >= level
    k = int(np.searchsorted(np.cumsum(flat), level * (1.0 - 1e-12)))
    return p >= flat[min(k, len(flat) - 1)]


def credible_areas(belief, grid: Grid, levels=(0.5, 0.9)) -> tuple[float, ...]:
    """Areas of the HPD regions of ``levels`` (each in ``(0, 1]``), m^2, from one sort of the cells.

    Each is the number of cells of :func:`credible_region` times ``resolution^2``.
    """
    p = _prepare(belief, grid)[0]
    flat = np.sort(p.ravel())[::-1]
    cum = np.cumsum(flat)
    out = []
    for level in levels:
        level = as_number(level, "level", lo=0.0, allow_lo=False, hi=1.0 + 1e-12)
        k = min(int(np.searchsorted(cum, level * (1.0 - 1e-12))), len(flat) - 1)
        # every cell as dense as the k-th counts (ties at the threshold)
        n = int(np.searchsorted(-flat, -flat[k], side="right"))
        out.append(n * grid.resolution**2)
    return tuple(out)


def credible_level(belief, grid: Grid, point) -> float:
    """The smallest HPD level whose region holds ``point``: in ``[0, 1]``.

    ``sum_{p_j > p_i} p_j + p_i / 2`` over the cells, ``i`` the point's cell
    (half of its own mass: the point is taken anywhere in its cell, so that a
    calibrated belief gives levels uniform on [0, 1] even when one cell holds
    most of the mass). A point off the grid has level 1 (the belief gives it no
    mass).

    Parameters
    ----------
    belief : (ny, nx) array_like
        On ``grid``; need not be normalised.
    grid : Grid
    point : (2,) array_like
        ``[x, y]``, metres.
    """
    p = _prepare(belief, grid)[0]
    xy = np.asarray(point, dtype=float).reshape(1, 2)
    if not np.all(np.isfinite(xy)):
        raise FilterError(f"point: expected finite [x, y] m, got {point!r}")
    if not grid.contains(xy)[0]:
        return 1.0
    iy, ix = grid.index_of(xy)
    v = p[int(iy[0]), int(ix[0])]
    above = float(p[p > v].sum())
    same = float(p[p == v].sum())
    return min(above + 0.5 * same, 1.0)


def sigma_radius(cov) -> float:
    """The 1-sigma radius of a ``(2, 2)`` covariance (m^2): sqrt of its largest eigenvalue, m.

    The semi-major axis of the 1-sigma ellipse; for an isotropic Gaussian of
    per-axis sigma s it is s, and the error exceeds 3 s with probability
    exp(-9/2) = 1.1 %.
    """
    c = np.asarray(cov, dtype=float)
    if c.shape != (2, 2) or not np.all(np.isfinite(c)):
        raise FilterError(f"cov: expected a finite (2, 2) covariance, got shape {c.shape}")
    return float(np.sqrt(max(np.linalg.eigvalsh(0.5 * (c + c.T))[-1], 0.0)))
