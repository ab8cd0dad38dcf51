"""Fitting the paper's loss-to-angle map from BTM: theta_d = f(L_d) (eq. 6).

For a wedge and a geometry (:class:`~nlosloc.likelihood.calibration.CalibrationSetup`),
BTM predicts the band-averaged diffraction loss at each NLOS angle
(:func:`predicted_loss`); a polynomial angle = poly(loss) is fitted to it
(:func:`fit_calibration`, :func:`calibrate`). ``nlosloc calibrate`` runs it.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as npoly

from nlosloc.likelihood.calibration import (
    Calibration,
    CalibrationError,
    CalibrationSetup,
    calibration_layout,
    check_geometry,
)
from nlosloc.sim.propagation.btm import btm_bin_integrals


def calibration_points(
    edge, nlos_angle: float, *, r_receiver: float, r_source: float, receiver_angle: float
):
    """Plan positions of the calibration's receiver and source about a world edge.

    Receiver at θ_R = ψ from ``edge.face0``, source at θ_S = ψ + π + α, both
    measured in the edge's open-region sense (``edge.orientation``), so that
    ``nlosloc.sim.world.nlos_angle(edge, receiver, source) == nlos_angle``.

    Parameters
    ----------
    edge : object with ``apex``, ``face0``, ``orientation``, ``wedge_angle``
        The diffracting edge (e.g. :class:`nlosloc.sim.world.Edge`).
    nlos_angle : float
        α, radians, in ``[0, edge.wedge_angle - pi - receiver_angle]``.
    r_receiver, r_source : float
        Distances from the edge, metres.
    receiver_angle : float
        ψ, radians.

    Returns
    -------
    receiver, source : (2,) arrays
        Plan points, metres, in the frame of ``edge``.
    """
    check_geometry(edge.wedge_angle, r_receiver, r_source, receiver_angle)
    geom = calibration_layout(edge.wedge_angle, r_receiver, r_source, receiver_angle, nlos_angle)
    f0 = np.arctan2(edge.face0[1], edge.face0[0])

    def at(r, theta):
        a = f0 + edge.orientation * theta
        return np.asarray(edge.apex, dtype=float) + r * np.array([np.cos(a), np.sin(a)])

    return at(geom.r_r, geom.theta_r), at(geom.r_s, geom.theta_s)


def _band_weights(freqs: np.ndarray, weights) -> np.ndarray:
    """Normalised averaging weights over ``freqs``: trapezoid, or the caller's."""
    if weights is None:
        # trapezoid rule / band width, as np.trapezoid(x, f) / (f[-1] - f[0]):
        #   w_i = (f_{i+1} - f_{i-1}) / 2, half intervals at the ends
        df = np.diff(freqs)
        w = 0.5 * (np.concatenate([df, [0.0]]) + np.concatenate([[0.0], df]))
        return w / (freqs[-1] - freqs[0])
    w = np.asarray(weights, dtype=float)
    if w.shape != freqs.shape or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise CalibrationError(
            f"weights: expected {freqs.shape[0]} finite non-negative numbers with a positive "
            f"sum, got shape {w.shape}"
        )
    return w / w.sum()


def _btm_spectra(setup: CalibrationSetup, nlos_angles: np.ndarray, step: float = 2e-6):
    """|H_btm(f)| (1/m) at ``setup.freqs()`` for each NLOS angle, ``(N, n_freq)``.

    The same bins and Fourier sum as
    :func:`nlosloc.sim.propagation.btm.btm_transfer_function` (``relative_to_onset``,
    whose phase does not change the magnitude), with the Fourier kernel built once
    for all angles; ``tests/test_calibration.py`` checks the two agree.
    """
    f = setup.freqs()
    n = max(int(np.ceil(setup.duration / step)), 1)
    s_edges = np.concatenate(
        [[0.0], step * np.geomspace(1e-8, 1.0, 40), step * np.arange(2, n + 1)]
    )
    t = (0.5 * (np.sqrt(s_edges[:-1]) + np.sqrt(s_edges[1:]))) ** 2
    # H(f) = sum_bins e^{-j 2 pi f t_b} integral_b h(t) dt
    kernel = np.exp(-2j * np.pi * f[:, None] * t[None, :])
    out = np.empty((len(nlos_angles), len(f)))
    for i, a in enumerate(nlos_angles):
        vals = btm_bin_integrals(setup.wedge(float(a)), s_edges, setup.c, n_gauss=6)
        out[i] = np.abs(kernel @ vals)
    return out


def _loss_curve(setup: CalibrationSetup, nlos_angles, weights=None) -> np.ndarray:
    """Band-averaged BTM loss (dB) at each of ``nlos_angles`` (radians), any shape."""
    alphas = np.asarray(nlos_angles, dtype=float)
    w = _band_weights(setup.freqs(), weights)
    mag = _btm_spectra(setup, alphas.ravel())
    # loss(f) = -20 log10(|H(f)| (r_S + r_R)): level below free field at the same path
    loss_f = -20.0 * np.log10(np.maximum(mag, 1e-300) * (setup.r_source + setup.r_receiver))
    # L = integral_band loss df / (f_hi - f_lo)   (eq. 5, band average)
    return (loss_f @ w).reshape(alphas.shape)


def predicted_loss(
    nlos_angle,
    *,
    wedge_angle: float,
    r_receiver: float,
    r_source: float,
    band,
    c: float,
    n_freq: int = 32,
    weights=None,
    receiver_angle: float = np.pi / 4,
    duration: float = 0.05,
):
    """Band-averaged diffraction loss that BTM predicts at an NLOS angle.

    L(α) = sum_i w_i [-20 log10(|H_btm(f_i; α)| (r_S + r_R))],  sum_i w_i = 1

    the diffracted level below free field over the same path length, averaged
    over ``n_freq`` linearly spaced frequencies of ``band`` (trapezoid weights
    unless ``weights`` are given): the model's counterpart of the front end's
    ``diffraction_loss(..., mean=True)`` (eq. 5 as a band average). The geometry
    is described in the module docstring.

    Parameters
    ----------
    nlos_angle : float or array_like
        α, radians, any shape, in ``[0, wedge_angle - pi - receiver_angle]``.
    wedge_angle : float
        Open wedge angle θ_W, radians (thin screen 2π, corner 3π/2).
    r_receiver, r_source : float
        Distances of the receiver and the source from the edge, metres.
    band : (2,) sequence of float
        ``(f_lo, f_hi)``, Hz.
    c : float
        Speed of sound, m/s.
    n_freq : int
        Number of frequencies in the band.
    weights : (n_freq,) array_like, optional
        Non-negative averaging weights over the frequencies (normalised here),
        e.g. the measured spectrum's SNR; default the trapezoid rule.
    receiver_angle : float
        ψ, the receiver's angle from the face on its side, radians (45° default:
        the geometry of the physics notes' thin-screen table).
    duration : float
        BTM response length transformed, seconds.

    Returns
    -------
    float or numpy.ndarray
        Loss, dB, the shape of ``nlos_angle`` (a float for a scalar).

    Raises
    ------
    CalibrationError
        On invalid settings or an NLOS angle outside the geometry's range.
    """
    setup = CalibrationSetup(
        wedge_angle=wedge_angle,
        r_receiver=r_receiver,
        r_source=r_source,
        receiver_angle=receiver_angle,
        band=tuple(band),
        c=c,
        n_freq=n_freq,
        duration=duration,
    )
    out = _loss_curve(setup, nlos_angle, weights)
    return float(out) if out.ndim == 0 else out


def fit_calibration(setup: CalibrationSetup, nlos_angles, losses, degree: int) -> Calibration:
    """Fit θ̂_d = f(L_d) by least squares to losses predicted at known angles.

    Parameters
    ----------
    setup : CalibrationSetup
        What the losses were computed for (recorded in the result).
    nlos_angles : (N,) array_like
        NLOS angles, radians, strictly increasing.
    losses : (N,) array_like
        Band-averaged losses at those angles, dB.
    degree : int
        Polynomial degree (>= 1, < N).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        When the loss is not strictly increasing with the angle (no inverse),
        or the fitted polynomial is not increasing over the loss range.
    """
    a = np.asarray(nlos_angles, dtype=float)
    loss = np.asarray(losses, dtype=float)
    if a.ndim != 1 or a.shape != loss.shape:
        raise CalibrationError(
            f"expected angles and losses of the same (N,) shape, got {a.shape} and {loss.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(loss))):
        raise CalibrationError("angles and losses must be finite")
    if isinstance(degree, bool) or not isinstance(degree, int | np.integer) or degree < 1:
        raise CalibrationError(f"degree: expected an integer >= 1, got {degree!r}")
    if len(a) < degree + 2:
        raise CalibrationError(
            f"degree {degree} needs at least {degree + 2} angles to leave a residual, got {len(a)}"
        )
    if np.any(np.diff(a) <= 0):
        raise CalibrationError("angles must be strictly increasing")
    bad = np.flatnonzero(np.diff(loss) <= 0)
    if len(bad):
        i = int(bad[0])
        raise CalibrationError(
            f"the predicted loss is not increasing with the NLOS angle: "
            f"{loss[i]:.3f} dB at {np.rad2deg(a[i]):.2f} deg, {loss[i + 1]:.3f} dB at "
            f"{np.rad2deg(a[i + 1]):.2f} deg (wedge {np.rad2deg(setup.wedge_angle):.1f} deg, "
            f"band {setup.band[0]:g}-{setup.band[1]:g} Hz); it cannot be inverted"
        )
    # least squares: min_c sum_i (sum_k c_k L_i^k - α_i)^2
    coef = npoly.polyfit(loss, a, int(degree))
    dense = np.linspace(loss[0], loss[-1], 2001)
    if np.any(npoly.polyval(dense, npoly.polyder(coef)) <= 0):
        raise CalibrationError(
            f"the degree-{degree} fit is not increasing over {loss[0]:.2f}-{loss[-1]:.2f} dB "
            f"(its inverse would be ambiguous); try another degree"
        )
    resid = npoly.polyval(loss, coef) - a
    return Calibration(
        coefficients=tuple(float(x) for x in coef),
        loss_range=(float(loss[0]), float(loss[-1])),
        angle_range=(float(a[0]), float(a[-1])),
        residual_rms_deg=float(np.rad2deg(np.sqrt(np.mean(resid**2)))),
        setup=setup,
        samples_angle=tuple(float(x) for x in a),
        samples_loss=tuple(float(x) for x in loss),
    )


def calibrate(
    *,
    wedge_angle: float = 2.0 * np.pi,
    r_receiver: float = 2.0,
    r_source: float = 1.5,
    band=(500.0, 8000.0),
    c: float = 343.0,
    angles_deg=range(1, 90),
    degree: int = 5,
    receiver_angle: float = np.pi / 4,
    n_freq: int = 32,
    duration: float = 0.05,
) -> Calibration:
    """Fit the loss-to-angle polynomial to BTM's predicted loss (``nlosloc calibrate``).

    Computes :func:`predicted_loss` at ``angles_deg``, checks that it increases
    with the angle, and fits θ̂_d = f(L_d) by least squares (eq. 6's input).

    Parameters
    ----------
    wedge_angle : float
        Open wedge angle, radians (2π thin screen, 3π/2 corner).
    r_receiver, r_source : float
        Distances from the edge, metres.
    band : (2,) sequence of float
        Band of the loss average, Hz; use the band the front end measures on.
    c : float
        Speed of sound, m/s.
    angles_deg : iterable of float
        NLOS angles sampled, degrees, increasing, within
        ``[0, wedge_angle - 180 deg - receiver_angle]``.
    degree : int
        Polynomial degree. 5 fits the default geometry to 0.22° RMS; 3 leaves
        1.1° RMS (3° at the ends of 1°..89°), and 2 and 4 are not monotonic there.
    receiver_angle : float
        ψ, the receiver's angle from the face on its side, radians.
    n_freq : int
        Frequencies in the band.
    duration : float
        BTM response length, seconds.

    Returns
    -------
    Calibration
    """
    setup = CalibrationSetup(
        wedge_angle=wedge_angle,
        r_receiver=r_receiver,
        r_source=r_source,
        receiver_angle=receiver_angle,
        band=tuple(band),
        c=c,
        n_freq=n_freq,
        duration=duration,
    )
    alphas = np.deg2rad(np.asarray(list(angles_deg), dtype=float))
    if alphas.ndim != 1 or len(alphas) == 0:
        raise CalibrationError(f"angles_deg: expected a list of angles, got {angles_deg!r}")
    if np.any(alphas < 0) or np.any(alphas > setup.max_nlos_angle + 1e-12):
        raise CalibrationError(
            f"angles_deg: expected angles in [0, {np.rad2deg(setup.max_nlos_angle):.3f}] deg "
            f"for a {np.rad2deg(wedge_angle):.1f} deg wedge with the receiver "
            f"{np.rad2deg(receiver_angle):.3f} deg from its face (beyond, the source is "
            f"inside the wall), got {np.rad2deg(alphas.min()):.3f}..{np.rad2deg(alphas.max()):.3f}"
        )
    losses = _loss_curve(setup, alphas)
    return fit_calibration(setup, alphas, losses, degree)
