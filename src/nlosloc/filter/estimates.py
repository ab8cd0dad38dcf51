"""Point estimates of a grid belief: MAP cell, mean and covariance, modes, entropy.

Moments treat each cell's mass as sitting at the cell's centre (the discrete
distribution the filter holds); a belief uniform within each cell would add
``resolution^2 / 12`` to each variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, special

from nlosloc.filter._validate import FilterError, as_belief, as_number
from nlosloc.filter.grid import Grid


def _prepare(belief, grid) -> tuple[np.ndarray, Grid]:
    if not isinstance(grid, Grid):
        raise FilterError(f"grid: expected a Grid, got {type(grid).__name__}")
    b = as_belief(belief, grid.shape)
    b = b / b.max()
    return b / b.sum(), grid


def map_estimate(belief, grid: Grid) -> np.ndarray:
    """Centre of the most probable cell (the MAP estimate on the grid).

    Parameters
    ----------
    belief : (ny, nx) array_like
        On ``grid``; need not be normalised.
    grid : Grid

    Returns
    -------
    numpy.ndarray
        ``(2,)`` ``[x, y]``, metres (the first such cell in row-major order
        on a tie).
    """
    b, g = _prepare(belief, grid)
    iy, ix = np.unravel_index(int(np.argmax(b)), g.shape)
    return np.array([g.xs[ix], g.ys[iy]])


def _moments(w: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(2,)`` and covariance ``(2, 2)`` of unit mass ``w`` on the centres."""
    px, py = w.sum(axis=0), w.sum(axis=1)
    # mu = sum_x p(x) x
    mx, my = px @ xs, py @ ys
    dx, dy = xs - mx, ys - my
    # Sigma = sum_x p(x) (x - mu)(x - mu)^T
    sxx, syy = px @ dx**2, py @ dy**2
    sxy = dy @ w @ dx
    return np.array([mx, my]), np.array([[sxx, sxy], [sxy, syy]])


def mean_cov(belief, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of the belief.

    Parameters
    ----------
    belief : (ny, nx) array_like
        On ``grid``; need not be normalised.
    grid : Grid

    Returns
    -------
    mean : numpy.ndarray
        ``(2,)`` ``[x, y]``, metres: ``mu = sum_x p(x) x``.
    cov : numpy.ndarray
        ``(2, 2)``, m^2: ``sum_x p(x) (x - mu)(x - mu)^T``, cell centres as
        point masses.
    """
    b, g = _prepare(belief, grid)
    return _moments(b, g.xs, g.ys)


def entropy(belief, *, base: float = math.e) -> float:
    """Shannon entropy of the belief over its cells.

    ``H = -sum_x p(x) log p(x)`` with ``0 log 0 = 0``; nats by default, bits
    with ``base=2``. It is the entropy of the cell index, ``log N`` for the
    uniform belief over ``N`` cells; the differential entropy of the
    piecewise-uniform density is ``H + log(cell area)``.

    Parameters
    ----------
    belief : (ny, nx) array_like
        Need not be normalised.
    base : float
        Of the logarithm, > 1.

    Returns
    -------
    float
        Nats (or units of ``base``), >= 0.
    """
    b = as_belief(belief)
    b = b / b.max()
    p = b / b.sum()
    base = as_number(base, "base", lo=1.0, allow_lo=False)
    # H = -sum p log p (entr(p) = -p log p, 0 at p = 0)
    h = float(special.entr(p).sum())
    return max(h, 0.0) / math.log(base)


@dataclass(frozen=True)
class Mode:
    """One mode of a belief: a basin of attraction of its smoothed density.

    Attributes
    ----------
    position : numpy.ndarray
        ``(2,)`` centre of the basin's peak cell, metres.
    mass : float
        Probability of the basin, in ``(0, 1]``.
    mean : numpy.ndarray
        ``(2,)`` mean of the belief within the basin, metres.
    cov : numpy.ndarray
        ``(2, 2)`` covariance within the basin, m^2.
    index : tuple of int
        ``(iy, ix)`` of the peak cell.
    core : numpy.ndarray
        ``(2,)`` mean of the belief over the mode's core (its cells whose
        smoothed density is at least ``core`` times the peak's, 0.9 by default),
        metres: the mode's point estimate (sub-cell; unlike ``mean``, it does
        not fall between the arms of a fan- or crescent-shaped basin).
    """

    position: np.ndarray
    mass: float
    mean: np.ndarray
    cov: np.ndarray
    index: tuple[int, int]
    core: np.ndarray | None = None

    @property
    def estimate(self) -> np.ndarray:
        """The mode's point estimate ``(2,)``, metres: ``core`` (``position`` if not set)."""
        return self.position if self.core is None else self.core


def modes(
    belief,
    grid: Grid,
    min_mass: float = 0.05,
    *,
    smoothing: float | None = None,
    max_modes: int | None = None,
    saddle: float = 0.6,
    core: float = 0.9,
) -> list[Mode]:
    """The modes of a belief with their masses, sorted by mass.

    The belief is smoothed lightly (a Gaussian of ``smoothing`` metres, so
    that cell-scale ripples do not count as modes), and every cell is sent
    up the steepest ascent of the smoothed density among its 8 neighbours to
    a local maximum (a discrete watershed, Vincent & Soille, IEEE PAMI 13(6),
    1991). Two neighbouring basins are one mode when the pass between them is
    at least ``saddle`` times the lower peak (persistence: a ridge that a
    raster breaks into bumps, or a shoulder, is not a mode of its own;
    Edelsbrunner, Letscher & Zomorodian 2002), merged from the highest pass
    down. Each mode's mass, mean and covariance are those of the *unsmoothed*
    belief over its cells. Values below 2^-k of the peak (k ~ 47 for a
    160 x 160 grid) are treated as equal, and ties are broken by cell order,
    so flat regions (the floor) form plateaus, not thousands of spurious peaks.

    Parameters
    ----------
    belief : (ny, nx) array_like
        On ``grid``; need not be normalised.
    grid : Grid
    min_mass : float
        Smallest basin mass reported, in ``[0, 1]``.
    smoothing : float, optional
        Standard deviation of the smoothing, metres (default one cell; 0 for
        none).
    max_modes : int, optional
        Report at most this many.
    saddle : float
        In ``(0, 1]``: basins whose pass is at least this fraction of the lower
        peak are merged (1: only equal heights).
    core : float
        In ``(0, 1]``: a mode's estimate is its belief's mean over its cells
        whose smoothed density is at least this fraction of the peak's.

    Returns
    -------
    list of Mode
        Heaviest first; empty when no basin reaches ``min_mass``.
    """
    b, g = _prepare(belief, grid)
    min_mass = as_number(min_mass, "min_mass", hi=1.0 + 1e-12)
    sm = g.resolution if smoothing is None else as_number(smoothing, "smoothing")
    s = ndimage.gaussian_filter(b, sm / g.resolution, mode="constant") if sm > 0 else b
    ny, nx = g.shape
    n = ny * nx
    # a strict order: quantised height first, then the earlier cell
    bits = 62 - max(int(math.ceil(math.log2(n + 1))), 1)
    key = np.round(s / s.max() * float(2**bits)).astype(np.int64) * (n + 1)
    key += n - np.arange(n, dtype=np.int64).reshape(ny, nx)
    # steepest ascent among the 8 neighbours and the cell itself: the largest key of the
    # 3 x 3 block, whose low part n - index names the cell it belongs to
    # (separably, in integers: ndimage's filters pass through doubles, which drop the low part)
    padded = np.full((ny + 2, nx + 2), -1, dtype=np.int64)
    padded[1:-1, 1:-1] = key
    rows = np.maximum(np.maximum(padded[:, :-2], padded[:, 1:-1]), padded[:, 2:])
    best = np.maximum(np.maximum(rows[:-2], rows[1:-1]), rows[2:])
    ptr = (n - best % (n + 1)).ravel()
    # pointer jumping to the root of every ascent path
    while True:
        nxt = ptr[ptr]
        if np.array_equal(nxt, ptr):
            break
        ptr = nxt
    roots = np.flatnonzero(ptr == np.arange(n))
    lut = np.empty(n, dtype=np.int64)
    lut[roots] = np.arange(len(roots))
    # (a merged mode keeps the label of its highest basin, whose root is its peak)
    label = _merge(lut[ptr].reshape(ny, nx), s, s.ravel()[roots], saddle).ravel()
    # per basin: mass, and the moments of those reported about the root cell (for precision)
    w = b.ravel()
    ry, rx = np.divmod(roots, nx)
    mass = np.bincount(label, weights=w, minlength=len(roots))
    order = [j for j in np.argsort(-mass, kind="stable") if mass[j] >= min_mass and mass[j] > 0]
    if max_modes is not None:
        order = order[: int(max_modes)]
    if not order:
        return []
    out = []
    for j in order:
        m = mass[j]
        cells = np.flatnonzero(label == j)
        wj = w[cells]
        iy, ix = np.divmod(cells, nx)
        dx = (ix - rx[j]) * g.resolution
        dy = (iy - ry[j]) * g.resolution
        # mu = E[d] + root; Sigma = E[d d^T] - E[d] E[d]^T
        # (sums of products by numpy's pairwise summation, not BLAS: the same figures in
        # any process, whatever its BLAS threads)
        ex, ey = _dot(wj, dx) / m, _dot(wj, dy) / m
        sxx = _dot(wj, dx * dx) / m - ex * ex
        sxy = _dot(wj, dx * dy) / m - ex * ey
        syy = _dot(wj, dy * dy) / m - ey * ey
        pos = np.array([g.xs[rx[j]], g.ys[ry[j]]])
        # the core: the mode's cells whose smoothed density is near its peak's
        # (the peak cell is always in it; a core of zero belief weighs its cells alike)
        near = s.ravel()[cells] >= core * s.ravel()[roots[j]]
        wn = wj[near]
        wc = wn / wn.sum() if wn.sum() > 0 else np.full(len(wn), 1.0 / len(wn))
        core_xy = pos + np.array([_dot(wc, dx[near]), _dot(wc, dy[near])])
        out.append(
            Mode(
                position=pos,
                mass=float(m),
                mean=pos + np.array([ex, ey]),
                cov=np.array([[sxx, sxy], [sxy, syy]]),
                index=(int(ry[j]), int(rx[j])),
                core=core_xy,
            )
        )
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """sum_i a_i b_i by pairwise summation (deterministic, unlike a threaded BLAS dot)."""
    return float(np.sum(a * b))


def _merge(label: np.ndarray, s: np.ndarray, peak: np.ndarray, saddle: float) -> np.ndarray:
    """Basin labels ``(ny, nx)`` with neighbours merged where their pass is high (persistence).

    The pass between basins a and b is the highest min(s_i, s_j) over 8-neighbour
    cell pairs i in a, j in b. Passes are taken from the highest down; the two
    modes they join become one (the higher peak's) when the pass is at least
    ``saddle`` times the lower of the two modes' peaks ``peak`` (per label).
    """
    n_lab = len(peak)
    if n_lab < 2:
        return label
    pairs = []
    for sl_a, sl_b in (
        ((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
        ((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
        ((slice(None, -1), slice(None, -1)), (slice(1, None), slice(1, None))),
        ((slice(None, -1), slice(1, None)), (slice(1, None), slice(None, -1))),
    ):
        a, b = label[sl_a].ravel(), label[sl_b].ravel()
        v = np.minimum(s[sl_a].ravel(), s[sl_b].ravel())
        diff = a != b
        lo, hi = np.minimum(a[diff], b[diff]), np.maximum(a[diff], b[diff])
        pairs.append((lo * n_lab + hi, v[diff]))
    keys = np.concatenate([k for k, _ in pairs])
    vals = np.concatenate([v for _, v in pairs])
    if len(keys) == 0:
        return label
    uniq, inv = np.unique(keys, return_inverse=True)
    best = np.full(len(uniq), -np.inf)
    np.maximum.at(best, inv, vals)
    height = np.asarray(peak, dtype=float)
    a_lab, b_lab = uniq // n_lab, uniq % n_lab
    # a pass below saddle x the lower of the two basins' own peaks never merges them (a
    # mode's peak only grows as it merges): only the others are walked, highest first
    cand = np.flatnonzero(best >= saddle * np.minimum(height[a_lab], height[b_lab]))
    cand = cand[np.argsort(-best[cand], kind="stable")]
    parent = list(range(n_lab))
    h = height.tolist()

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for ia, ib, v in zip(
        a_lab[cand].tolist(), b_lab[cand].tolist(), best[cand].tolist(), strict=True
    ):
        ra, rb = find(ia), find(ib)
        if ra == rb or v < saddle * min(h[ra], h[rb]):
            continue
        hi_r, lo_r = (ra, rb) if h[ra] >= h[rb] else (rb, ra)
        parent[lo_r] = hi_r
    roots = np.array(parent)
    while True:  # pointer jumping to each label's root
        nxt = roots[roots]
        if np.array_equal(nxt, roots):
            break
        roots = nxt
    return roots[label]
