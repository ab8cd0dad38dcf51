"""Grid recursive Bayesian estimator of the target's position (the paper's Sec. 2.2, eqs. 1-2).

Pure functions on beliefs - ``(ny, nx)`` arrays, non-negative, summing to 1,
over a :class:`Grid` of the map - and a thin stateful :class:`GridFilter`
that holds the belief and calls them (issue 4, "Grid RBE"):

* :class:`Grid` - cell centres, point to cell, a grid covering the map plus a
  margin (:meth:`Grid.covering`, :meth:`Grid.grown_to`); :func:`regrid` moves
  a belief to a grown grid conserving mass; :func:`resample_nearest` moves
  masks;
* :func:`predict` - Chapman-Kolmogorov prediction (eq. 1), a random walk of
  per-axis sigma ``speed sqrt(time_scale dt)`` confined to free space
  (:class:`FreeSpace`), then a uniform floor ``eps``;
* :func:`update` / :func:`update_log` - Bayes' rule (eq. 2), an observation
  that would annihilate the belief reported in the :class:`UpdateReport` and
  down-weighted;
* :func:`map_estimate`, :func:`mean_cov`, :func:`modes`, :func:`entropy`;
* :func:`credible_region`, :func:`credible_areas`, :func:`credible_level` (HPD
  regions and a point's level in them), :func:`sigma_radius`.
"""

from nlosloc.filter._validate import BeliefError, FilterError, GridError, LikelihoodError
from nlosloc.filter.credible import credible_areas, credible_level, credible_region, sigma_radius
from nlosloc.filter.estimates import Mode, entropy, map_estimate, mean_cov, modes
from nlosloc.filter.grid import Grid, regrid, resample_nearest
from nlosloc.filter.gridfilter import Estimate, FilterConfig, GridFilter, Step
from nlosloc.filter.rbe import (
    FreeSpace,
    UpdateReport,
    box_cascade,
    diffuse,
    extended_box,
    motion_sigma,
    normalize,
    predict,
    uniform,
    update,
    update_log,
)

__all__ = [
    "BeliefError",
    "Estimate",
    "FilterConfig",
    "FilterError",
    "FreeSpace",
    "Grid",
    "GridError",
    "GridFilter",
    "LikelihoodError",
    "Mode",
    "Step",
    "UpdateReport",
    "box_cascade",
    "credible_areas",
    "credible_level",
    "credible_region",
    "diffuse",
    "entropy",
    "extended_box",
    "map_estimate",
    "mean_cov",
    "modes",
    "motion_sigma",
    "normalize",
    "predict",
    "regrid",
    "resample_nearest",
    "sigma_radius",
    "uniform",
    "update",
    "update_log",
]
