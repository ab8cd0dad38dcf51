"""Grid recursive Bayesian estimation: prediction (eq. 1), correction (eq. 2), normalisation.

Pure functions on beliefs - ``(ny, nx)`` float arrays, non-negative, summing
to 1, on a :class:`~nlosloc.filter.grid.Grid` - after the paper's Sec. 2.2:

* :func:`predict` - the Chapman-Kolmogorov equation (eq. 1) with a random-walk
  motion model restricted to free space, then a small uniform floor;
* :func:`update` / :func:`update_log` - Bayes' rule (eq. 2) with the likelihood
  taken out of its scale (the log-domain update ``log p + log l - max log l``),
  an observation that would annihilate the belief reported and down-weighted;
* :func:`normalize` and :func:`uniform`.

Motion model
------------
Between updates the target moves at a typical ``speed`` v with a heading that
decorrelates over ``time_scale`` tau. Over times longer than tau that is a
random walk whose displacement per axis has variance
``sigma^2 = v^2 tau dt`` (G. I. Taylor, "Diffusion by continuous movements",
Proc. London Math. Soc. 20, 1922: <x^2> = 2 <u^2> tau t with <u^2> = v^2 / 2
per axis in the plane). The variance grows linearly in ``dt``, so that two
predictions over ``dt/2`` equal one over ``dt`` - the Gaussian kernels form a
semigroup, which eq. 1 needs if the result is not to depend on how often the
filter is stepped (the camera frame rate). For ``dt < tau`` the true motion is
ballistic and narrower, so the model errs on the broad side. It is not
floored at a cell: the kernel below has the exact variance even below one
cell, and ``dt = 0`` is the identity.

Free space
----------
A plain Gaussian convolution (even normalised, ``conv(b) / conv(free)``)
carries mass across any wall thinner than a few sigma in one step. The kernel
here is instead a cascade of box filters per axis - three passes of nearly
equal width, the last an extended box (Gwosdek, Grewenig, Bruhn & Weickert,
"Theoretical foundations of Gaussian convolution by extended box filtering",
SSVM 2011; Wells, IEEE PAMI 8(2), 1986; Kovesi, DICTA 2010) - which in open
space has exactly the variance ``sigma^2`` per axis and a shape within about
7 % of the Gaussian's peak, and costs O(1) per cell whatever sigma is. Each
1-D pass moves mass only within the run of free cells holding it (a row or
a column between two occupied cells or the grid's edge), and each source
cell shares its mass among the free cells of its window in that run,
``K(y | x) = k(y - x) [y in run(x)] / Z(x)``, ``Z(x) = sum_{y in run(x)} k(y - x)``
(normalised by source, so that it is a proper transition kernel): every pass
conserves mass exactly, nothing ever lands on an occupied cell, and no mass
crosses a wall however thin (8-connected walls at least; runs move
4-connected) or however large sigma is. Mass gets round corners through the
alternation of x and y passes, along staircase paths, so behind a corner it
spreads somewhat less far than along a straight line. Grid edges behave as
walls (the grid covers the map plus a margin). Mass that sits on occupied
cells before the prediction (the map changed, or a prior ignored it) is
removed and the rest renormalised, as an observation that the target is not
inside a wall would be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nlosloc.filter._validate import (
    FilterError,
    GridError,
    as_belief,
    as_free,
    as_likelihood,
    as_number,
)
from nlosloc.filter.grid import Grid


def _as_grid(grid) -> Grid:
    if not isinstance(grid, Grid):
        raise FilterError(f"grid: expected a Grid, got {type(grid).__name__}")
    return grid


def _unit(b: np.ndarray) -> np.ndarray:
    """``b / sum(b)`` for a non-negative array with a positive maximum, overflow-safe."""
    b = b / b.max()
    return b / b.sum()


def normalize(belief) -> np.ndarray:
    """Scale a non-negative array to sum to 1.

    Parameters
    ----------
    belief : (ny, nx) array_like
        Finite, non-negative, with some positive value (any scale, even
        values whose sum overflows).

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)`` float64 summing to 1.

    Raises
    ------
    BeliefError
        Not 2-D, NaN or inf, a negative value, or all zeros.
    """
    return _unit(as_belief(belief))


def uniform(grid: Grid, free=None) -> np.ndarray:
    """The uniform belief over the free cells of a grid.

    Parameters
    ----------
    grid : Grid
    free : (ny, nx) bool array_like, optional
        True where the target may be (default: everywhere).

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)``, ``1 / N_free`` on free cells, 0 elsewhere.
    """
    g = _as_grid(grid)
    f = as_free(free, g.shape)
    if f is None:
        return np.full(g.shape, 1.0 / g.size)
    return f / np.count_nonzero(f)


# --------------------------------------------------------------------- prediction


def motion_sigma(dt: float, speed: float, time_scale: float = 1.0) -> float:
    """Per-axis standard deviation of the random-walk motion model.

    Parameters
    ----------
    dt : float
        Time since the last prediction, s, >= 0.
    speed : float
        Typical speed of the target, m/s, >= 0.
    time_scale : float
        Time over which the target's heading decorrelates, s, > 0.

    Returns
    -------
    float
        ``sigma = v sqrt(tau dt)``, metres (Taylor 1922; see the module notes).
    """
    dt = as_number(dt, "dt")
    v = as_number(speed, "speed")
    tau = as_number(time_scale, "time_scale", allow_lo=False)
    # sigma^2 = v^2 tau dt
    return v * math.sqrt(tau * dt)


def extended_box(variance: float) -> tuple[int, float]:
    """Radius and end weight of the extended box filter of a given variance.

    The kernel is 1 on ``|k| <= r`` and ``alpha`` on ``|k| = r + 1``, over
    ``W = 2 r + 1 + 2 alpha``; its variance
    ``(r (r + 1) (2 r + 1) / 3 + 2 alpha (r + 1)^2) / W`` (Gwosdek et al. 2011,
    eq. 9) is solved for ``alpha`` in ``[0, 1)`` at the largest ``r`` with
    ``r (r + 1) / 3 <= variance``.

    Parameters
    ----------
    variance : float
        Cells^2, >= 0.

    Returns
    -------
    r : int
    alpha : float
    """
    v = as_number(variance, "variance")
    r = int(math.floor((math.sqrt(1.0 + 12.0 * v) - 1.0) / 2.0))
    while r > 0 and r * (r + 1) / 3.0 > v:  # guard the float floor
        r -= 1
    while (r + 1) * (r + 2) / 3.0 <= v:
        r += 1
    # alpha = (v (2r+1) - r(r+1)(2r+1)/3) / (2 (r+1)^2 - 2 v)
    alpha = (v * (2 * r + 1) - r * (r + 1) * (2 * r + 1) / 3.0) / (2.0 * (r + 1) ** 2 - 2.0 * v)
    # rounding noise in alpha would only cost the end-cell terms
    return r, (0.0 if alpha < 1e-12 else min(alpha, 1.0))


def _run_limits(free: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """First and last index along ``axis`` of the run of free cells holding each cell.

    ``lo = 1 +`` the last blocked index before the cell, ``hi =`` the first
    blocked index after it ``- 1`` (grid edges count as blocked); for a
    blocked cell ``lo = i + 1 > hi = i - 1``.
    """
    n = free.shape[axis]
    i = np.arange(n, dtype=np.int32).reshape((-1, 1) if axis == 0 else (1, -1))
    zero = np.int32(0)
    lo = np.maximum.accumulate(np.where(free, zero, i + 1), axis=axis)
    rev = np.flip(np.where(free, zero, n - i), axis=axis)
    hi = (n - 1) - np.flip(np.maximum.accumulate(rev, axis=axis), axis=axis)
    return lo, hi


class FreeSpace:
    """The free cells of a grid, prepared for :func:`predict`.

    Holds the mask, the runs of free cells along rows and columns, and the
    prediction passes built for each kernel size asked for (a few are kept),
    so that a filter that predicts many times on one map pays for them once.
    Pass it to :func:`predict` in place of the bool mask.

    Parameters
    ----------
    free : (ny, nx) bool array_like or None
        True where the target may be; None for every cell of ``shape``.
    shape : tuple of int, optional
        ``(ny, nx)``; required when ``free`` is None, checked otherwise.
    keep : int
        How many kernel sizes to keep built.

    Raises
    ------
    GridError
        Wrong shape or dtype, or no free cell.
    """

    def __init__(self, free, shape: tuple[int, int] | None = None, *, keep: int = 8):
        if free is None:
            if shape is None:
                raise GridError("FreeSpace: expected a mask or a shape, got neither")
            f = np.ones(tuple(int(v) for v in shape), dtype=bool)
        else:
            checked = as_free(free, np.shape(free) if shape is None else shape)
            assert checked is not None  # as_free gives None only for a None mask
            f = checked
        self.mask = f.copy()
        self.mask.flags.writeable = False
        self.shape = f.shape
        self.n_free = int(np.count_nonzero(f))
        self.all_free = self.n_free == f.size
        self._keep = int(keep)
        self._runs: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._passes: dict[tuple[int, float], tuple[_RunPass, ...]] = {}

    def runs(self, axis: int):
        """``(lo, hi, dwall)`` flat int arrays of the runs along ``axis``.

        ``dwall`` is the distance along the axis to the nearest occupied
        cell (0 on one, the int32 maximum where the run reaches both grid
        edges).
        """
        if axis not in self._runs:
            n = self.shape[axis]
            lo, hi = _run_limits(self.mask, axis)
            i = np.arange(n, dtype=np.int32).reshape((-1, 1) if axis == 0 else (1, -1))
            # distance to the occupied cell that ends the run on either side
            far = np.int32(np.iinfo(np.int32).max)
            d_lo = np.where(lo > 0, i - lo + 1, far)
            d_hi = np.where(hi < n - 1, hi + 1 - i, far)
            dwall = np.where(self.mask, np.minimum(d_lo, d_hi), np.int32(0))
            self._runs[axis] = (lo.ravel(), hi.ravel(), dwall.ravel())
        return self._runs[axis]

    def passes(self, r: int, alpha: float):
        """The x and y passes of the extended box ``(r, alpha)``, built once."""
        key = (int(r), float(alpha))
        if key not in self._passes:
            if len(self._passes) >= self._keep:
                self._passes.pop(next(iter(self._passes)))
            self._passes[key] = tuple(_RunPass(self, ax, r, alpha) for ax in (1, 0))
        return self._passes[key]


def box_cascade(variance: float, passes: int = 3) -> list[tuple[int, float]]:
    """Radii and end weights of a cascade of box filters of a given total variance.

    Plain boxes of radius ``r0`` or ``r0 + 1`` (variance ``r (r + 1) / 3``
    each), ``r0`` the largest with ``passes r0 (r0 + 1) / 3 <= variance``, as
    many of the wider as fit, and one extended box (:func:`extended_box`)
    carrying the rest, so that the widths are nearly equal (after Kovesi,
    "Fast almost-Gaussian filtering", DICTA 2010) and the variances add up
    exactly. Below half a cell of sigma the cascade is a single 3-tap
    extended box; where ``r0`` would be 0 otherwise, ``passes`` equal ones.

    Parameters
    ----------
    variance : float
        Cells^2, > 0.
    passes : int
        Boxes in the cascade, >= 1.

    Returns
    -------
    list of (int, float)
        ``(r, alpha)`` per pass, the extended box last.
    """
    v = as_number(variance, "variance")
    if v <= 0.25 or passes == 1:
        return [extended_box(v)]

    def var(r):  # variance of the plain box of radius r, cells^2
        return r * (r + 1) / 3.0

    r0 = int(math.floor((math.sqrt(1.0 + 12.0 * v / passes) - 1.0) / 2.0))
    while r0 > 0 and passes * var(r0) > v:  # guard the float floor
        r0 -= 1
    if r0 == 0:
        return [extended_box(v / passes)] * passes
    # m boxes of r0 + 1 and passes - 1 - m of r0, leaving at least var(r0) to the last
    for m in range(passes - 1, -1, -1):
        rest = v - (passes - 1 - m) * var(r0) - m * var(r0 + 1)
        if rest >= var(r0):
            break
    plain = [(r0 + 1, 0.0)] * m + [(r0, 0.0)] * (passes - 1 - m)
    return [*plain, extended_box(rest)]


class _RunPass:
    """One extended-box pass along an axis, confined to runs of free cells.

    ``b'(y) = sum_x K(y | x) b(x)`` with ``K(y | x) = k(y - x) [y in run(x)] / Z(x)``:
    each source's mass ``q = b / Z`` is summed over the window of each
    target, clipped to the run. The extended box is
    ``S_r + alpha (q[y - r - 1] + q[y + r + 1])``, with the window sum ``S_r``
    from a cumulative sum ``C`` zero-padded at both ends. Slices give it
    where the window meets no occupied cell (grid edges are handled by the
    padding); gathers at the clipped limits give it on the cells near an
    occupied one, and on the occupied cells ``C[i] - C[i + 1] = -q_i = 0``.
    """

    def __init__(self, space: FreeSpace, axis: int, r: int, alpha: float):
        shape = space.shape
        ny, nx = shape
        n = shape[axis]
        self.axis, self.shape, self.r, self.alpha = axis, shape, r, alpha
        self.s = s = r + 1  # zero padding of q and C on each side
        rw = r + 1 if alpha > 0 else r  # widest reach of the kernel
        # Z(x) in open space: clipped only by the grid's edges, a 1-D profile
        i = np.arange(n)
        z1 = np.minimum(i + r, n - 1) - np.maximum(i - r, 0) + 1.0
        if alpha > 0:
            z1 += alpha * ((i - r - 1 >= 0).astype(float) + (i + r + 1 <= n - 1))
        z = np.broadcast_to(z1.reshape((-1, 1) if axis == 0 else (1, -1)), shape)
        inv_z = 1.0 / z
        # cells whose window meets an occupied cell: Z and S_r from the run's limits
        if space.all_free:
            fix = np.zeros(0, dtype=np.int64)
        else:
            lo, hi, dwall = space.runs(axis)
            fix = np.flatnonzero(dwall <= rw)
        self.fix = fix
        if len(fix):
            inv_z = inv_z.copy().ravel()
            iy, ix = np.divmod(fix, nx)
            ic, other = (ix, iy) if axis == 1 else (iy, ix)
            flo, fhi = lo[fix], hi[fix]
            free = fhi >= flo
            top = np.minimum(ic + r, fhi) + 1
            bot = np.maximum(ic - r, flo)
            top = np.maximum(top, bot)  # blocked cells: an empty window
            zf = (top - bot).astype(float)
            if alpha > 0:
                left = free & (ic - r - 1 >= flo)
                right = free & (ic + r + 1 <= fhi)
                zf += alpha * (left.astype(float) + right)
                self.ends = (alpha * left, alpha * right)
            inv_z[fix] = np.where(free, 1.0 / np.where(free, zf, 1.0), 0.0)
            inv_z = inv_z.reshape(shape)
            width = n + 2 * s + 1  # padded length of C along the axis; C[k] at k + s

            def pflat(k, w):
                return other * w + (k + s) if axis == 1 else (k + s) * nx + other

            self.c_top, self.c_bot = pflat(top, width), pflat(bot, width)
            if alpha > 0:
                qw = n + 2 * s  # padded q: q[k] at k + s
                self.q_l, self.q_r = pflat(ic - r - 1, qw), pflat(ic + r + 1, qw)
        self.inv_z = np.ascontiguousarray(inv_z)

    def _sl(self, a: int, b: int | None):
        return (slice(None), slice(a, b)) if self.axis == 1 else (slice(a, b), slice(None))

    def __call__(self, b: np.ndarray) -> np.ndarray:
        ax, n, s, r, alpha = self.axis, self.shape[self.axis], self.s, self.r, self.alpha
        ny, nx = self.shape
        # each source shares its mass over its window: q = b / Z(x)
        if alpha > 0:
            qp = np.zeros((ny, n + 2 * s) if ax == 1 else (n + 2 * s, nx))
            q = qp[self._sl(s, s + n)]
            np.multiply(b, self.inv_z, out=q)
        else:
            q = b * self.inv_z
        # C[k] = sum_{m < k} q[m], zero-padded: C[k] at index k + s
        c = np.empty((ny, n + 2 * s + 1) if ax == 1 else (n + 2 * s + 1, nx))
        c[self._sl(0, s + 1)] = 0.0
        np.cumsum(q, axis=ax, out=c[self._sl(s + 1, s + 1 + n)])
        c[self._sl(s + 1 + n, None)] = c[self._sl(s + n, s + n + 1)]
        # S_r(y) = C[y + r + 1] - C[y - r]
        out = c[self._sl(s + r + 1, s + r + 1 + n)] - c[self._sl(s - r, s - r + n)]
        if alpha > 0:
            # + alpha (q[y - r - 1] + q[y + r + 1])
            ends = qp[self._sl(0, n)] + qp[self._sl(2 * s, 2 * s + n)]
            ends *= alpha
            out += ends
        if len(self.fix):
            cf = c.ravel()
            val = cf[self.c_top] - cf[self.c_bot]
            if alpha > 0:
                qf = qp.ravel()
                val += self.ends[0] * qf[self.q_l] + self.ends[1] * qf[self.q_r]
            out.ravel()[self.fix] = val
        return out


def diffuse(belief: np.ndarray, sigma_cells: float, space: FreeSpace, passes: int = 3):
    """Spread a belief by the free-space random-walk kernel (no checks, no floor).

    Parameters
    ----------
    belief : (ny, nx) float array
        Zero on blocked cells.
    sigma_cells : float
        Per-axis standard deviation in open space, cells.
    space : FreeSpace
    passes : int
        Box passes per axis (3 gives a kernel within about 7 % of the
        Gaussian's peak).

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)``, the same mass as ``belief``.
    """
    if sigma_cells <= 0:
        return belief
    b = belief
    for r, alpha in box_cascade(sigma_cells**2, passes):
        for step in space.passes(r, alpha):  # x then y, so that mass finds its way round corners
            b = step(b)
    return b


def _as_space(free, shape) -> FreeSpace:
    if isinstance(free, FreeSpace):
        if free.shape != tuple(shape):
            raise GridError(f"free: expected a FreeSpace of shape {tuple(shape)}, got {free.shape}")
        return free
    return FreeSpace(free, shape)


def predict(
    belief,
    grid: Grid,
    dt: float,
    speed: float,
    free=None,
    *,
    time_scale: float = 1.0,
    eps: float = 1e-6,
    passes: int = 3,
) -> np.ndarray:
    """Predict the belief ``dt`` ahead (Chapman-Kolmogorov, eq. 1) in free space.

    ``p_k(x) = sum_x' K(x | x') p_{k-1}(x')`` with the random-walk kernel of
    per-axis standard deviation :func:`motion_sigma` confined to the free
    cells (module notes), then a floor:
    ``p_k <- (1 - eps) p_k + eps u`` with ``u`` uniform over the free cells,
    so that no free cell is ever exactly 0 and later evidence can bring back
    a region wrongly excluded (the random-sample injection of Thrun, Burgard
    & Fox, *Probabilistic Robotics*, 2005, Sec. 8.3.5). The floor is mixed in
    at every call, ``dt = 0`` included.

    Parameters
    ----------
    belief : (ny, nx) array_like
        The previous posterior on ``grid`` (normalised here if it is not).
    grid : Grid
    dt : float
        Seconds, >= 0.
    speed : float
        Typical target speed, m/s, >= 0.
    free : (ny, nx) bool array_like or FreeSpace, optional
        True where the target may be (default: everywhere); a
        :class:`FreeSpace` of it saves rebuilding the passes on every call.
        Mass on other cells is removed first; if none is left the prediction
        starts from the uniform belief over the free cells.
    time_scale : float
        Heading decorrelation time tau, s (sigma^2 = v^2 tau dt).
    eps : float
        Floor weight in ``[0, 1)``.
    passes : int
        Extended-box passes per axis, >= 1.

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)``, non-negative, 0 on blocked cells, summing to 1.

    Raises
    ------
    BeliefError
        ``belief`` is not a distribution of the grid's shape.
    GridError
        ``free`` has the wrong shape or dtype, or no free cell.
    FilterError
        A negative ``dt`` or ``speed``, or ``eps`` outside ``[0, 1)``.
    """
    g = _as_grid(grid)
    b = as_belief(belief, g.shape)
    space = _as_space(free, g.shape)
    sigma = motion_sigma(dt, speed, time_scale)
    e = as_number(eps, "eps", hi=1.0)
    if not (isinstance(passes, int | np.integer) and passes >= 1):
        raise FilterError(f"passes: expected an int >= 1, got {passes!r}")
    if not space.all_free:
        b = np.where(space.mask, b, 0.0)  # the target is not inside a wall
    b = _unit(b) if b.max() > 0 else space.mask / space.n_free
    # eq. 1: p_k(x) = sum_x' p(x | x') p_{k-1}(x'), random walk within the free cells
    b = diffuse(b, sigma / g.resolution, space, passes)
    b = b / b.sum()
    if e > 0:
        # p_k <- (1 - eps) p_k + eps u_free
        b *= 1.0 - e
        b += (e / space.n_free) * space.mask
    return b


# --------------------------------------------------------------------- correction


@dataclass(frozen=True)
class UpdateReport:
    """What a correction did.

    Attributes
    ----------
    evidence : float
        ``sum_x p(x) l(x)``, the normalising integral of eq. 2 in the
        likelihood's units (may overflow to inf for huge likelihoods; NaN
        when the likelihood was not finite).
    log_evidence : float
        Its natural log (-inf for an all-zero likelihood).
    relative_evidence : float
        ``sum_x p(x) l(x) / max_x l(x)`` in ``[0, 1]``: 1 when the prior sits
        where the likelihood peaks, tiny when they exclude each other.
    weight : float
        ``w`` of the uniform component mixed into the likelihood, 0 for a
        plain Bayes update, 1 when the observation was rejected.
    downweighted : bool
        Whether ``w > 0``.
    reason : str or None
        Why it was down-weighted.
    """

    evidence: float
    log_evidence: float
    relative_evidence: float
    weight: float = 0.0
    downweighted: bool = False
    reason: str | None = None


def _min_evidence(value) -> float:
    m = as_number(value, "min_evidence", allow_lo=False, hi=1.0)
    # never below the smallest normal float, where q / rho would lose precision
    return max(m, float(np.finfo(float).tiny))


def _correct(prior: np.ndarray, lam: np.ndarray, log_scale: float, min_evidence: float):
    """Bayes' rule with a likelihood scaled to ``max = 1``; down-weight a conflict."""
    # q(x) = l(x) p(x), with l / max l in [0, 1] so that q never overflows
    q = prior * lam
    rho = float(q.sum())
    with np.errstate(divide="ignore"):
        log_ev = math.log(rho) + log_scale if rho > 0 else -math.inf
    with np.errstate(over="ignore"):
        ev = float(np.exp(log_ev))
    if rho > 0 and rho >= min_evidence:
        # eq. 2: p(x | z) = q(x) / sum q
        return q / rho, UpdateReport(ev, log_ev, rho)
    # l' = (1 - w) l / max l + w, with w such that sum p l' = min_evidence
    w = (min_evidence - rho) / (1.0 - rho)
    q = (1.0 - w) * q + w * prior
    reason = (
        "all-zero likelihood"
        if rho == 0 and log_scale == -math.inf
        else f"relative evidence {rho:.3g} below min_evidence {min_evidence:.3g}"
    )
    return q / q.sum(), UpdateReport(ev, log_ev, rho, w, True, reason)


def _reject(prior: np.ndarray, reason: str):
    nan = float("nan")
    return prior, UpdateReport(nan, nan, nan, 1.0, True, reason)


def update(belief, likelihood, *, min_evidence: float = 1e-12):
    """Correct a belief with an observation likelihood (Bayes' rule, eq. 2).

    ``p(x | z) = l(x) p(x) / sum_x l(x) p(x)``, computed with ``l / max l``
    (the log-domain update ``log p + log l - max log l``), so that the scale of
    the likelihood - 1e-300 or 1e300 - does not matter.

    When the relative evidence ``rho = sum p l / max l`` falls below
    ``min_evidence`` - the observation puts its weight where the belief has
    (almost) none, and would annihilate it - it is reported and down-weighted:
    the likelihood is mixed with a uniform one, ``l' = (1 - w) l / max l + w``,
    ``w = (min_evidence - rho) / (1 - rho)``, which brings the evidence up to
    exactly ``min_evidence`` (the outlier component of a robust sensor model,
    Thrun et al. 2005, Sec. 6.3). An all-zero likelihood leaves the belief as
    it is; so does a likelihood with NaN or +inf, which is rejected whole.

    Parameters
    ----------
    belief : (ny, nx) array_like
        The predicted belief (normalised here if it is not).
    likelihood : (ny, nx) array_like
        ``l(x)``, >= 0, any scale.
    min_evidence : float
        Threshold in ``(0, 1)`` on the relative evidence.

    Returns
    -------
    posterior : numpy.ndarray
        ``(ny, nx)``, non-negative, summing to 1.
    report : UpdateReport

    Raises
    ------
    BeliefError
        ``belief`` is not a distribution.
    LikelihoodError
        ``likelihood`` has another shape, is not numeric, or has a negative value.
    """
    p = _unit(as_belief(belief))
    lik = as_likelihood(likelihood, p.shape, log=False)
    m_ev = _min_evidence(min_evidence)
    if not np.all(np.isfinite(lik)):
        return _reject(p, "non-finite likelihood (NaN or inf)")
    top = float(lik.max())
    if top == 0:
        return _correct(p, lik, -math.inf, m_ev)
    return _correct(p, lik / top, math.log(top), m_ev)


def update_log(belief, log_likelihood, *, min_evidence: float = 1e-12):
    """Correct a belief with a log-likelihood (eq. 2 in the log domain).

    ``log p(x | z) = log p(x) + log l(x) - log sum exp(log p + log l)``,
    evaluated as ``p exp(log l - max log l)`` normalised; down-weighting as
    in :func:`update`. ``-inf`` is a zero likelihood; NaN or ``+inf``
    rejects the observation.

    Parameters
    ----------
    belief : (ny, nx) array_like
    log_likelihood : (ny, nx) array_like
        Natural log of ``l(x)``, any offset.
    min_evidence : float
        As in :func:`update`.

    Returns
    -------
    posterior : numpy.ndarray
        ``(ny, nx)``, non-negative, summing to 1.
    report : UpdateReport

    Raises
    ------
    BeliefError, LikelihoodError
        As in :func:`update`.
    """
    p = _unit(as_belief(belief))
    ll = as_likelihood(log_likelihood, p.shape, log=True)
    m_ev = _min_evidence(min_evidence)
    if np.isnan(ll).any() or (ll == np.inf).any():
        return _reject(p, "non-finite log-likelihood (NaN or +inf)")
    top = float(ll.max())
    if top == -math.inf:
        return _correct(p, np.zeros_like(p), -math.inf, m_ev)
    return _correct(p, np.exp(ll - top), top, m_ev)


__all__ = [
    "FreeSpace",
    "box_cascade",
    "UpdateReport",
    "diffuse",
    "extended_box",
    "motion_sigma",
    "normalize",
    "predict",
    "uniform",
    "update",
    "update_log",
]
