"""Uniform geometrical theory of diffraction (UTD) for a wedge with rigid faces.

Kouyoumjian & Pathak, "A uniform geometrical theory of diffraction for an
edge in a perfectly conducting surface", Proc. IEEE 62(11), 1974, 1448–1461,
with the acoustic hard (rigid, Neumann) boundary taking the "+" sign between the
incident-image and reflected-image terms. Time convention e^{+j w t}, so a
propagation delay is e^{-j k r}: the same as
:func:`nlosloc.sim.propagation.btm.btm_transfer_function`, whose transfer function is
H(f) = integral of h(t) e^{-j 2 pi f t} dt.

Geometry: the edge is along z; angles are measured from one wedge face
through the open region, whose angle is the open wedge angle n pi (thin screen
n = 2, right-angled corner n = 3/2). Source at (r_S, theta_S, 0), receiver at
(r_R, theta_R, dz). The incident wave is normalised as e^{-j k r} / r, so the
returned diffracted field is directly comparable with BTM.

Also: the empirical barrier attenuations of Maekawa (1968) and Kurze & Anderson
(1971) for a thin screen.

All functions are pure; lengths in metres, angles in radians, frequencies in Hz.
"""

from __future__ import annotations

import numpy as np
from scipy.special import fresnel

__all__ = [
    "kurze_anderson_attenuation",
    "maekawa_attenuation",
    "utd_diffraction_coefficient",
    "utd_transfer_function",
    "utd_transition_function",
]


def utd_transition_function(x):
    """Kouyoumjian–Pathak transition function F(x).

    F(x) = 2 j sqrt(x) e^{j x} integral_{sqrt(x)}^{inf} e^{-j tau^2} d tau.

    Parameters
    ----------
    x : array_like
        Real argument, ``x >= 0`` (dimensionless), any shape.

    Returns
    -------
    numpy.ndarray
        Complex F(x), same shape as ``x``. F(0) = 0 and F(x) -> 1 as x -> inf.
    """
    x = np.asarray(x, dtype=float)
    if np.any(x < 0):
        raise ValueError("the transition function needs x >= 0")
    out = np.empty(x.shape, dtype=complex)
    big = x > 1e3
    xs = x[~big]
    # integral_X^inf e^{-j tau^2} d tau with tau = sqrt(pi/2) t:
    #   sqrt(pi/2) [(1/2 - C(y)) - j (1/2 - S(y))],  y = X sqrt(2/pi),
    # where S, C are scipy's Fresnel integrals of sin / cos(pi t^2 / 2).
    s_y, c_y = fresnel(np.sqrt(2.0 * xs / np.pi))
    tail = np.sqrt(np.pi / 2.0) * ((0.5 - c_y) - 1j * (0.5 - s_y))
    out[~big] = 2j * np.sqrt(xs) * np.exp(1j * xs) * tail
    # Large x: asymptotic series F ~ sum_m (-1)^m (2m-1)!! / (2 j x)^m
    # [KP 1974, large-argument expansion: F ~ 1 + j / (2x) - 3 / (4x^2) ...]
    xb = x[big]
    z = 1.0 / (2j * xb)
    out[big] = 1.0 - z + 3.0 * z**2 - 15.0 * z**3 + 105.0 * z**4
    return out


def _a_pm(beta, n, sign):
    """KP's a^{+-}(beta) = 2 cos^2((2 n pi N^{+-} - beta) / 2), ``N`` the nearest integer.

    N^{+-} is the integer most nearly satisfying 2 pi n N - beta = +-pi  [KP 1974].
    """
    big_n = np.round((beta + sign * np.pi) / (2.0 * np.pi * n))
    return 2.0 * np.cos((2.0 * n * np.pi * big_n - beta) / 2.0) ** 2


def _cot(x):
    return np.cos(x) / np.sin(x)


def utd_diffraction_coefficient(phi, phi_src, wedge_angle, k, L, sin_beta0=1.0):
    """UTD diffraction coefficient of a wedge with rigid (hard) faces.

    D = -e^{-j pi/4} / (2 n sqrt(2 pi k) sin beta0)
        * sum_{beta in {phi - phi', phi + phi'}} sum_{+-} cot((pi +- beta) / (2n))
          * F(k L a^{+-}(beta))

    Parameters
    ----------
    phi : array_like
        Receiver (observation) angle from the reference face, radians.
    phi_src : array_like
        Source (incidence) angle from the reference face, radians.
    wedge_angle : float
        Open wedge angle n pi, radians (thin screen 2 pi, right-angled corner 3 pi / 2).
    k : array_like
        Wavenumber 2 pi f / c, rad/m (> 0).
    L : array_like
        Distance parameter, metres; s s' sin^2(beta0) / (s + s') for a point source.
    sin_beta0 : float
        Sine of the angle between the incident ray and the edge (1 for in-plane rays).

    Returns
    -------
    numpy.ndarray
        Complex D, in sqrt(m), broadcast over the inputs. Near a shadow or
        reflection boundary the diverging cot is cancelled by F -> 0 and the
        product stays finite (it carries the jump of half the geometric wave);
        exactly on a boundary that term is set to its limit for sgn(eps) = 0,
        i.e. zero, the mean of the two one-sided limits (as BTM's principal value).
    """
    phi, phi_src, k, L = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (phi, phi_src, k, L))
    )
    n = wedge_angle / np.pi
    total = np.zeros(phi.shape, dtype=complex)
    # Hard faces: the phi - phi' (incident) and phi + phi' (reflected) terms both with "+"
    # [KP 1974; acoustic rigid = electromagnetic "hard" polarisation].
    for beta in (phi - phi_src, phi + phi_src):
        for sign in (+1.0, -1.0):
            arg = (np.pi + sign * beta) / (2.0 * n)
            x = k * L * _a_pm(beta, n, sign)
            on_boundary = np.sin(arg) == 0.0
            safe = np.where(on_boundary, 0.5 * np.pi, arg)
            # KP 1974, near a boundary (eps = pi +- beta - 2 pi n N):
            #   cot F ~ n [sqrt(2 pi k L) sgn(eps) - 2 k L eps e^{j pi/4}] e^{j pi/4},
            # which is 0 for eps = 0 exactly
            total += np.where(on_boundary, 0.0, _cot(safe) * utd_transition_function(x))
    # D prefactor -e^{-j pi/4} / (2 n sqrt(2 pi k) sin beta0)   [KP 1974; physics-notes.md]
    return -np.exp(-0.25j * np.pi) / (2.0 * n * np.sqrt(2.0 * np.pi * k) * sin_beta0) * total


def utd_transfer_function(
    r_s,
    theta_s,
    r_r,
    theta_r,
    wedge_angle,
    freqs,
    c,
    dz=0.0,
    relative_to_onset=False,
):
    """UTD diffracted field of a rigid wedge for a point source, per unit incident amplitude.

    u_d = D * sqrt(s' / (s (s + s'))) * e^{-j k (s + s')} / s'     [KP 1974, point source]

    with the incident field normalised to e^{-j k r} / r, s' the source-to-edge and
    s the edge-to-receiver distance along the diffracted ray (the path through the
    stationary point on the edge), L = s s' sin^2(beta0) / (s + s'). Comparable with
    :func:`nlosloc.sim.propagation.btm.btm_transfer_function` (same time convention
    and normalisation).

    Parameters
    ----------
    r_s, r_r : float
        Distances of source and receiver from the edge line, metres (> 0).
    theta_s, theta_r : float
        Angles from the reference face through the open region, radians.
    wedge_angle : float
        Open wedge angle, radians (thin screen 2 pi, corner 3 pi / 2).
    freqs : (F,) array_like
        Frequencies, Hz (> 0).
    c : float
        Speed of sound, m/s.
    dz : float
        Height difference z_R - z_S along the edge, metres (oblique incidence:
        beta0 with sin(beta0) = (r_s + r_r) / L0 enters D and L).
    relative_to_onset : bool
        If True the phase is referred to the arrival over the edge, i.e. the
        factor e^{-j k L0} with L0 = s + s' = sqrt((r_s + r_r)^2 + dz^2) is removed.

    Returns
    -------
    numpy.ndarray
        ``(F,)`` complex diffracted field, 1/m (same units as a direct path's 1/R).
    """
    freqs = np.atleast_1d(np.asarray(freqs, dtype=float))
    k = 2.0 * np.pi * freqs / c
    l0 = float(np.hypot(r_s + r_r, dz))
    # Stationary point on the edge: s' = r_s L0 / (r_s + r_r), s = r_r L0 / (r_s + r_r)
    s_src = r_s * l0 / (r_s + r_r)
    s_rec = r_r * l0 / (r_s + r_r)
    sin_b0 = (r_s + r_r) / l0
    L = s_src * s_rec * sin_b0**2 / (s_src + s_rec)
    d = utd_diffraction_coefficient(theta_r, theta_s, wedge_angle, k, L, sin_beta0=sin_b0)
    amp = d * np.sqrt(s_src / (s_rec * (s_src + s_rec))) / s_src
    if relative_to_onset:
        return amp
    return amp * np.exp(-1j * k * l0)


def maekawa_attenuation(N):
    """Maekawa's thin-barrier attenuation, A = 10 log10(3 + 20 N) dB.

    Parameters
    ----------
    N : array_like
        Fresnel number 2 delta / lambda (dimensionless, >= 0), delta the path
        over the edge minus the direct distance.

    Returns
    -------
    numpy.ndarray
        Attenuation below free field, dB, same shape as ``N``.
    """
    # Maekawa 1968, Appl. Acoust. 1(3), chart fit: A = 10 log10(3 + 20 N)
    return 10.0 * np.log10(3.0 + 20.0 * np.asarray(N, dtype=float))


def kurze_anderson_attenuation(N):
    """Kurze & Anderson's thin-barrier attenuation.

    A = 5 + 20 log10(sqrt(2 pi N) / tanh sqrt(2 pi N)) dB.

    Parameters
    ----------
    N : array_like
        Fresnel number 2 delta / lambda (dimensionless, >= 0).

    Returns
    -------
    numpy.ndarray
        Attenuation below free field, dB, same shape as ``N`` (5 dB at N = 0).
    """
    x = np.sqrt(2.0 * np.pi * np.asarray(N, dtype=float))
    # x / tanh(x) -> 1 as x -> 0
    ratio = np.where(x > 1e-8, x / np.tanh(np.where(x > 1e-8, x, 1.0)), 1.0)
    # Kurze & Anderson 1971, Appl. Acoust. 4(1): A = 5 + 20 log10(sqrt(2 pi N) / tanh sqrt(2 pi N))
    return 5.0 + 20.0 * np.log10(ratio)
