"""The microphones' positions estimated from the recording: ``nlosloc calibrate-array``.

Each event's first arrival is one wavefront crossing the array. Far from the
source its time differences are those of a plane wave,

    tau_ij(e) = (p_j - p_i) . s_e,

with ``p`` the microphones' horizontal positions and ``s_e`` the event's
horizontal slowness. Over events from several directions this is bilinear in
the positions and the slownesses, and alternating least squares solves it from
the declared positions (the slownesses given the positions, then the positions
given the slownesses). The data fix the positions up to an affine map of the
plane only: ``p -> A p + b`` with ``s_e -> A^-T s_e`` leaves every TDOA as it
was. So after each step the fitted positions take the declared array's affine
frame (the least-squares affine map onto it), and what the fit finds is the
part of a position error that no affine map explains: of 8 microphones' 16
coordinates, 10 (an error that is a shift, a turn, a stretch or a shear of the
whole array moves no TDOA against its plane wave, and costs the localizer a
direction bias this cannot see). Only the directions the events span are
observed: from a single direction, only the positions' projections on it are,
so the fit needs the first arrivals to span ``min_spread`` and says so
otherwise.

The TDOAs are GCC-PHAT's (:func:`nlosloc.checks.channels.gcc_tdoas`), of a
window about each first arrival that stands ``min_snr`` dB over the noise.
Near-field curvature (a source 2 m from a 0.1 m ring bends the front by
~2.5 mm) and a reflection close behind the first arrival bias them; hence
the thresholds of :func:`check_array_geometry` are millimetres, not microns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.checks.channels import first_arrival_tdoas, plane_wave_rms
from nlosloc.checks.finding import Finding


@dataclass(frozen=True)
class ArrayFit:
    """The microphones' positions fitted to the first arrivals.

    Attributes
    ----------
    positions : (M, 3) array
        m, robot frame: the fitted x, y, the declared z.
    declared : (M, 3) array
        m.
    misfit_declared, misfit_fitted : float
        RMS of the TDOAs against the best plane waves, s, over the declared
        and the fitted positions.
    n_events : int
        First arrivals used.
    spread : float
        The directions' spread: the smaller singular value of the events' unit
        slownesses over sqrt(events) (0: one direction; 0.71: evenly around).
    order : (M,) int array
        ``order[k]`` is the declared microphone nearest the fitted position of
        channel k, by an optimal assignment; not ``arange(M)`` when the
        channels are wired in another order.
    """

    positions: np.ndarray
    declared: np.ndarray
    misfit_declared: float
    misfit_fitted: float
    n_events: int
    spread: float
    order: np.ndarray

    @property
    def shift(self) -> np.ndarray:
        """Each microphone's fitted position less its declared one, m: ``(M,)``."""
        return np.linalg.norm(self.positions[:, :2] - self.declared[:, :2], axis=1)


def _slownesses(taus: list[np.ndarray], xy: np.ndarray) -> np.ndarray:
    """Each event's best horizontal slowness over positions ``xy`` (M, 2): ``(E, 2)`` s/m."""
    iu, ju = np.triu_indices(len(xy), 1)
    A = xy[ju] - xy[iu]
    return np.array([np.linalg.lstsq(A, t[iu, ju], rcond=None)[0] for t in taus])


def _positions(taus: list[np.ndarray], s: np.ndarray, m: int) -> np.ndarray:
    """Positions ``(M, 2)`` given the slownesses, up to a translation (centroid 0)."""
    iu, ju = np.triu_indices(m, 1)
    rows, y = [], []
    for t, se in zip(taus, s, strict=True):
        for i, j in zip(iu, ju, strict=True):
            r = np.zeros(2 * m)
            r[2 * j : 2 * j + 2] = se
            r[2 * i : 2 * i + 2] = -se
            rows.append(r)
            y.append(t[i, j])
    # the centroid at 0 fixes the translation the TDOAs cannot see
    gauge = np.zeros((2, 2 * m))
    gauge[0, 0::2] = gauge[1, 1::2] = 1.0
    A = np.vstack([np.array(rows), gauge])
    p, *_ = np.linalg.lstsq(A, np.concatenate([y, [0.0, 0.0]]), rcond=None)
    return p.reshape(m, 2)


def _affine_onto(xy: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``xy`` (M, 2) mapped onto ``ref`` (M, 2) by the least-squares affine map of the plane."""
    h = np.column_stack([xy, np.ones(len(xy))])
    a, *_ = np.linalg.lstsq(h, ref, rcond=None)
    return h @ a


def _event_misfits(taus: list[np.ndarray], xy: np.ndarray) -> np.ndarray:
    """Each event's RMS TDOA residual against its best plane wave over ``xy``, s: ``(E,)``."""
    return np.array([plane_wave_rms(t, xy) for t in taus])


def _misfit(taus: list[np.ndarray], xy: np.ndarray) -> float:
    return float(np.sqrt(np.mean(_event_misfits(taus, xy) ** 2)))


def fit_array(taus: list[np.ndarray], declared: np.ndarray, iterations: int = 50) -> ArrayFit:
    """Alternating least squares of the positions and slownesses; see the module docstring.

    Events whose plane-wave misfit exceeds 4 times the median (as the positions
    stand at each step) are left out of that step.

    Parameters
    ----------
    taus : list of (M, M) arrays
        Each event's TDOAs, s, ``tau[i, j] = t_j - t_i``.
    declared : (M, 3) array
        The declared positions, m.
    iterations : int

    Returns
    -------
    ArrayFit
    """
    from scipy.optimize import linear_sum_assignment

    ref = np.asarray(declared, dtype=float)[:, :2]
    m = len(ref)
    xy = ref.copy()
    every = list(taus)
    for _ in range(iterations):
        # an event that fits no plane wave (a reflection in the window, a second sound)
        # is left out: 4 times the median misfit, as the positions stand
        e = _event_misfits(every, xy)
        taus = [t for t, r in zip(every, e, strict=True) if r <= 4.0 * np.median(e)]
        s = _slownesses(taus, xy)
        new = _affine_onto(_positions(taus, s, m), ref)
        if np.max(np.abs(new - xy)) < 1e-7:
            xy = new
            break
        xy = new
    s = _slownesses(taus, xy)
    unit = s / np.maximum(np.linalg.norm(s, axis=1, keepdims=True), 1e-30)
    spread = float(np.linalg.svd(unit, compute_uv=False)[-1] / np.sqrt(len(unit)))
    cost = np.linalg.norm(xy[:, None] - ref[None], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    order = cols[np.argsort(rows)]
    pos = np.asarray(declared, dtype=float).copy()
    pos[:, :2] = xy
    return ArrayFit(pos, np.asarray(declared, float), _misfit(taus, ref), _misfit(taus, xy),
                    len(taus), spread, order)  # fmt: skip


def calibrate_array(session, analyses, min_snr: float = 15.0, taus=None) -> ArrayFit | None:
    """The array fitted to a session's first arrivals, or None with fewer than 3 of them.

    Parameters
    ----------
    session : nlosloc.io.Session
    analyses : list of EventAnalysis
        The front end's events.
    min_snr : float
        dB over the noise a first arrival needs to count.
    taus : list of (M, M) arrays, optional
        The events' TDOAs (:func:`~nlosloc.checks.channels.first_arrival_tdoas`), if at hand.
    """
    if taus is None:
        taus = first_arrival_tdoas(session, analyses, min_snr=min_snr)
    if len(taus) < 3:
        return None
    return fit_array(taus, session.array)


def check_array_geometry(
    session,
    analyses,
    *,
    min_spread: float = 0.3,
    min_events: int = 8,
    min_shift: float = 0.002,
    p_value: float = 1e-3,
    taus=None,
) -> list[Finding]:
    """Finding ``array-geometry`` when the first arrivals say the microphones are elsewhere.

    Only where ``min_events`` first arrivals span ``min_spread`` of directions
    (the fit sees every direction of the positions). Then a microphone
    ``min_shift`` m or more from its declared place in the fit, and a misfit
    that the fit lowers by more than fitting noise would: an F test of the
    ``2M - 6`` fitted coordinates against the ``E (M - 3)`` TDOAs the plane
    waves leave free, at ``p_value``. A warning (the positions are there to be
    fixed with ``nlosloc calibrate-array``), never sure. ``taus`` as
    :func:`calibrate_array`.
    """
    from scipy.stats import f as f_dist

    if taus is None:
        taus = first_arrival_tdoas(session, analyses)
    if len(taus) < min_events:
        return []
    fit = calibrate_array(session, analyses, taus=taus)
    if fit is None or fit.n_events < min_events or fit.spread < min_spread:
        return []
    m = len(fit.positions)
    k, n = 2 * m - 6, fit.n_events * (m - 3)
    if k < 1 or n <= k:
        return []
    md, mf = fit.misfit_declared**2, max(fit.misfit_fitted**2, 1e-30)
    stat = ((md - mf) / k) / (mf / (n - k))
    worst = int(np.argmax(fit.shift))
    if fit.shift[worst] < min_shift or f_dist.sf(stat, k, n - k) > p_value:
        return []
    k = worst
    name = getattr(session, "source", "session")
    return [
        Finding(
            "array-geometry",
            f"{name}/session.toml: the first arrivals put microphone {k} {fit.shift[k] * 1e3:.1f} "
            f"mm from its declared position (TDOA misfit {fit.misfit_declared * 1e6:.1f} against "
            f"{fit.misfit_fitted * 1e6:.1f} us, {fit.n_events} events): run nlosloc "
            "calibrate-array",
        )
    ]
