"""Input checks at the public boundary of :mod:`nlosloc.filter`.

One small helper per input kind; each raises a :class:`FilterError` subclass
with a message that says what was expected and what came.
"""

from __future__ import annotations

import numpy as np

from nlosloc.errors import NlosError


class FilterError(NlosError, ValueError):
    """Malformed input to the grid Bayesian filter."""


class GridError(FilterError):
    """A grid definition, or points and fields given on a grid, are invalid."""


class BeliefError(FilterError):
    """A belief (or prior) is not a valid distribution over its grid."""


class LikelihoodError(FilterError):
    """A likelihood has the wrong shape or negative values."""


def as_belief(belief, shape: tuple[int, int] | None = None, name: str = "belief") -> np.ndarray:
    """Validate a belief: a 2-D, finite, non-negative array with positive mass.

    Parameters
    ----------
    belief : array_like
        ``(ny, nx)`` probabilities (or unnormalised weights) per cell.
    shape : tuple of int, optional
        The ``(ny, nx)`` it must have.
    name : str
        Used in the error message.

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)`` float64 (not copied when it already is one).
    """
    b = np.asarray(belief, dtype=float)
    if b.ndim != 2 or b.size == 0:
        raise BeliefError(f"{name}: expected a non-empty 2-D (ny, nx) array, got shape {b.shape}")
    if shape is not None and b.shape != tuple(shape):
        raise BeliefError(f"{name}: expected shape {tuple(shape)}, got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise BeliefError(f"{name}: expected finite values, got NaN or inf")
    if b.min() < 0:
        raise BeliefError(f"{name}: expected values >= 0, got minimum {b.min():g}")
    if not b.max() > 0:
        raise BeliefError(f"{name}: expected some positive mass, got all zeros")
    return b


def as_free(free, shape: tuple[int, int], name: str = "free") -> np.ndarray | None:
    """Validate a free-space mask (``None`` passes through: every cell free).

    Parameters
    ----------
    free : array_like of bool or None
        ``(ny, nx)``; True where the target may be.
    shape : tuple of int
        The grid's ``(ny, nx)``.
    name : str
        Used in the error message.

    Returns
    -------
    numpy.ndarray or None
        ``(ny, nx)`` bool.
    """
    if free is None:
        return None
    f = np.asarray(free)
    if f.shape != tuple(shape):
        raise GridError(f"{name}: expected a ({shape[0]}, {shape[1]}) mask, got shape {f.shape}")
    if f.dtype != bool:
        raise GridError(f"{name}: expected a bool mask, got dtype {f.dtype}")
    if not f.any():
        raise GridError(f"{name}: expected at least one free cell, got none")
    return f


def as_likelihood(likelihood, shape: tuple[int, int], *, log: bool) -> np.ndarray:
    """Validate a likelihood (or log-likelihood) over the grid.

    NaN and +inf are let through: :func:`nlosloc.filter.update` reports
    them and rejects the observation rather than raising.

    Parameters
    ----------
    likelihood : array_like
        ``(ny, nx)``; values >= 0, or any value when ``log``.
    shape : tuple of int
        The belief's ``(ny, nx)``.
    log : bool
        Whether the values are natural-log likelihoods.

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)`` float64.
    """
    what = "log_likelihood" if log else "likelihood"
    try:
        a = np.asarray(likelihood, dtype=float)
    except (TypeError, ValueError):
        raise LikelihoodError(
            f"{what}: expected a numeric ({shape[0]}, {shape[1]}) array, "
            f"got {type(likelihood).__name__}"
        ) from None
    if a.shape != tuple(shape):
        raise LikelihoodError(
            f"{what}: expected shape ({shape[0]}, {shape[1]}) (the belief's), got {a.shape}"
        )
    if not log and np.nanmin(a, initial=0.0) < 0:
        raise LikelihoodError(f"{what}: expected values >= 0, got minimum {np.nanmin(a):g}")
    return a


def as_number(
    value,
    name: str,
    *,
    lo: float = 0.0,
    allow_lo: bool = True,
    hi: float | None = None,
    error: type[FilterError] = FilterError,
) -> float:
    """Validate a finite scalar ``lo <= value < hi`` (``lo < value`` unless ``allow_lo``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name}: expected a number, got {value!r}") from None
    ok = np.isfinite(v) and (v >= lo if allow_lo else v > lo) and (hi is None or v < hi)
    if not ok:
        want = (">= " if allow_lo else "> ") + f"{lo:g}" + ("" if hi is None else f" and < {hi:g}")
        raise error(f"{name}: expected a finite number {want}, got {value!r}")
    return v
