"""A thin stateful wrapper: the belief, its time and its history, stepped by the pure functions.

:class:`GridFilter` holds state only; every number it produces comes from
:func:`~nlosloc.filter.rbe.predict`, :func:`~nlosloc.filter.rbe.update`,
:func:`~nlosloc.filter.rbe.update_log`, :func:`~nlosloc.filter.grid.regrid`
and the estimates, called in the order of the paper's RBE loop (Sec. 2.2):
predict to the observation's time (eq. 1), correct with its likelihood
(eq. 2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from nlosloc.filter._validate import FilterError, as_belief, as_number
from nlosloc.filter.estimates import Mode, entropy, map_estimate, mean_cov, modes
from nlosloc.filter.grid import Grid, regrid
from nlosloc.filter.rbe import (
    FreeSpace,
    UpdateReport,
    normalize,
    predict,
    uniform,
    update,
    update_log,
)


@dataclass(frozen=True)
class FilterConfig:
    """Parameters of the grid filter.

    Attributes
    ----------
    speed : float
        Typical target speed, m/s, >= 0 (0 for a source that does not move); 0.05
        by default: a person who calls out and waits shifts by centimetres between
        calls. The localizer's default is this one (:class:`nlosloc.LocalizeConfig`).
    time_scale : float
        Heading decorrelation time tau, s, > 0; per-axis motion variance
        ``speed^2 tau dt``.
    eps : float
        Uniform floor mixed in at every prediction, in ``[0, 1)``.
    min_evidence : float
        Relative evidence below which an observation is down-weighted, in
        ``(0, 1)``.
    passes : int
        Box passes per axis of the motion kernel, >= 1.
    min_mass : float
        Smallest mode mass :meth:`GridFilter.estimate` reports.

    Raises
    ------
    FilterError
        A value out of its range.
    """

    speed: float = 0.05
    time_scale: float = 1.0
    eps: float = 1e-6
    min_evidence: float = 1e-12
    passes: int = 3
    min_mass: float = 0.05

    def __post_init__(self):
        as_number(self.speed, "FilterConfig.speed")
        as_number(self.time_scale, "FilterConfig.time_scale", allow_lo=False)
        as_number(self.eps, "FilterConfig.eps", hi=1.0)
        as_number(self.min_evidence, "FilterConfig.min_evidence", allow_lo=False, hi=1.0)
        as_number(self.min_mass, "FilterConfig.min_mass", hi=1.0 + 1e-12)
        if not (isinstance(self.passes, int) and self.passes >= 1):
            raise FilterError(f"FilterConfig.passes: expected an int >= 1, got {self.passes!r}")


@dataclass(frozen=True)
class Estimate:
    """Point estimates of the belief at one time.

    Attributes
    ----------
    t : float or None
        Seconds (the filter's time).
    map : numpy.ndarray
        ``(2,)`` MAP cell centre, metres.
    mean : numpy.ndarray
        ``(2,)`` mean, metres.
    cov : numpy.ndarray
        ``(2, 2)`` covariance, m^2.
    modes : tuple of Mode
        Heaviest first.
    entropy : float
        Nats, over the cells.
    point : numpy.ndarray
        ``(2,)`` the point estimate, metres: the heaviest mode's
        (:attr:`Mode.estimate`, its core's mean), which the mean of a
        multimodal belief is not (it falls between the modes).
    point_cov : numpy.ndarray
        ``(2, 2)`` the belief's second moment about ``point``, m^2:
        ``cov + (mean - point)(mean - point)^T`` (the covariance when the
        point is the mean; the other modes' spread counts in it).
    """

    t: float | None
    map: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    modes: tuple[Mode, ...]
    entropy: float
    point: np.ndarray
    point_cov: np.ndarray


@dataclass(frozen=True)
class Step:
    """One entry of :attr:`GridFilter.history`.

    Attributes
    ----------
    t : float or None
        Seconds.
    kind : str
        ``"init"``, ``"predict"``, ``"update"`` or ``"regrid"``.
    entropy : float
        Nats, after the step.
    report : UpdateReport or None
        For updates.
    """

    t: float | None
    kind: str
    entropy: float
    report: UpdateReport | None = None


class GridFilter:
    """Recursive Bayesian estimator on a grid: holds the belief, its time and history.

    Parameters
    ----------
    grid : Grid
    prior : (ny, nx) array_like, optional
        Initial belief (normalised here); default uniform over the free cells.
    speed, eps : float
        As in :class:`FilterConfig` (shortcuts for the two most often set).
    free : (ny, nx) bool array_like, optional
        Cells the target may occupy (default: all).
    t0 : float, optional
        Time of the prior, s; without it the first :meth:`predict` only sets
        the time.
    config : FilterConfig, optional
        The remaining parameters; ``speed`` and ``eps`` override it when given.

    Examples
    --------
    >>> g = Grid((0.0, 0.0), (40, 40), 0.05)
    >>> f = GridFilter(g, speed=0.2, t0=0.0)
    >>> f.predict(0.5)
    >>> report = f.update(np.ones(g.shape))
    >>> f.estimate().entropy > 0
    True
    """

    def __init__(
        self,
        grid: Grid,
        prior=None,
        speed: float | None = None,
        eps: float | None = None,
        *,
        free=None,
        t0: float | None = None,
        config: FilterConfig | None = None,
    ):
        if not isinstance(grid, Grid):
            raise FilterError(f"grid: expected a Grid, got {type(grid).__name__}")
        cfg = FilterConfig() if config is None else config
        if not isinstance(cfg, FilterConfig):
            raise FilterError(f"config: expected a FilterConfig, got {type(config).__name__}")
        changes: dict[str, Any] = {
            k: v for k, v in (("speed", speed), ("eps", eps)) if v is not None
        }
        self.config = dataclasses.replace(cfg, **changes)
        self.grid = grid
        self.space = FreeSpace(free, grid.shape)
        if prior is None:
            self._belief = uniform(grid, None if self.space.all_free else self.space.mask)
        else:
            self._belief = normalize(as_belief(prior, grid.shape, "prior"))
        self.t = None if t0 is None else as_number(t0, "t0", lo=-math.inf)
        self.last_report: UpdateReport | None = None
        self.history: list[Step] = []
        self._record("init")

    # ------------------------------------------------------------------ state

    @property
    def belief(self) -> np.ndarray:
        """The current belief ``(ny, nx)`` (a read-only view)."""
        v = self._belief.view()
        v.flags.writeable = False
        return v

    @property
    def free(self) -> np.ndarray:
        """The free-cell mask ``(ny, nx)`` bool (read-only)."""
        return self.space.mask

    def _record(self, kind: str, report: UpdateReport | None = None) -> None:
        self.history.append(Step(self.t, kind, entropy(self._belief), report))

    def entropy_history(self) -> tuple[np.ndarray, np.ndarray]:
        """Times (s, NaN before the first) and entropies (nats) of the history, ``(K,)`` each."""
        t = np.array([np.nan if s.t is None else s.t for s in self.history])
        return t, np.array([s.entropy for s in self.history])

    # ------------------------------------------------------------------ steps

    def predict(self, t: float, *, free=None) -> None:
        """Predict the belief to time ``t`` (eq. 1).

        Parameters
        ----------
        t : float
            Seconds, not before the filter's time.
        free : (ny, nx) bool array_like, optional
            A new free-cell mask (the map changed); kept for later steps.

        Raises
        ------
        FilterError
            ``t`` is before the filter's time.
        """
        t = as_number(t, "t", lo=-math.inf)
        if free is not None:
            self.space = FreeSpace(free, self.grid.shape)
        dt = 0.0 if self.t is None else t - self.t
        if dt < 0:
            raise FilterError(f"t: expected a time >= the filter's {self.t:g} s, got {t:g}")
        c = self.config
        self._belief = predict(
            self._belief,
            self.grid,
            dt,
            c.speed,
            self.space,
            time_scale=c.time_scale,
            eps=c.eps,
            passes=c.passes,
        )
        self.t = t
        self._record("predict")

    def update(self, likelihood) -> UpdateReport:
        """Correct the belief with a likelihood ``(ny, nx)`` (eq. 2); returns the report."""
        self._belief, rep = update(self._belief, likelihood, min_evidence=self.config.min_evidence)
        return self._reported(rep)

    def update_log(self, log_likelihood) -> UpdateReport:
        """Correct the belief with a log-likelihood ``(ny, nx)`` (eq. 2); returns the report."""
        self._belief, rep = update_log(
            self._belief, log_likelihood, min_evidence=self.config.min_evidence
        )
        return self._reported(rep)

    def _reported(self, rep: UpdateReport) -> UpdateReport:
        self.last_report = rep
        self._record("update", rep)
        return rep

    def regrid(self, grid: Grid, *, free=None, new_cells: str = "floor") -> None:
        """Move the belief onto a new grid (the map grew), conserving mass.

        Parameters
        ----------
        grid : Grid
        free : (ny, nx) bool array_like, optional
            The free cells of the new grid (default: all).
        new_cells : str
            What the cells the old grid did not cover hold: ``floor``, the prior
            floor (as :func:`~nlosloc.filter.predict` mixes in), or ``typical``,
            the median of the old free cells' belief (ground just brought into the
            grid is as likely as a cell that no observation has told apart).
        """
        if new_cells not in ("floor", "typical"):
            raise FilterError(f"new_cells: expected 'floor' or 'typical', got {new_cells!r}")
        space = FreeSpace(free, grid.shape)
        if new_cells == "floor":
            b = regrid(self._belief, self.grid, grid, eps=self.config.eps)
        else:
            b = regrid(self._belief, self.grid, grid, eps=0.0)
            X, Y = np.meshgrid(grid.xs, grid.ys)
            inside = self.grid.contains(np.column_stack([X.ravel(), Y.ravel()]))
            old_free = self._belief[self.space.mask]
            typical = float(np.median(old_free)) if old_free.size else 1.0 / grid.size
            b = np.where(inside.reshape(grid.shape), b, typical)
            if not space.all_free:
                b = np.where(space.mask, b, 0.0)
            b = normalize(b)
        self._belief = b
        self.grid = grid
        self.space = space
        self._record("regrid")

    # ------------------------------------------------------------------ output

    def estimate(self) -> Estimate:
        """MAP, mean, covariance, modes and entropy of the current belief."""
        b, g = self._belief, self.grid
        mean, cov = mean_cov(b, g)
        found = tuple(modes(b, g, self.config.min_mass))
        # the heaviest basin, whatever its mass, gives the point estimate
        heaviest = found[0] if found else modes(b, g, 0.0, max_modes=1)[0]
        point = np.asarray(heaviest.estimate, dtype=float)
        d = mean - point
        return Estimate(
            t=self.t,
            map=map_estimate(b, g),
            mean=mean,
            cov=cov,
            modes=found,
            entropy=entropy(b),
            point=point,
            point_cov=cov + np.outer(d, d),
        )
