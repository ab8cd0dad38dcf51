"""Biot–Tolstoy–Medwin (BTM) edge diffraction of a point source by an infinite rigid wedge.

Svensson, Fred & Vanderkooy, "An analytic secondary source model of edge
diffraction impulse responses", JASA 106(5), 1999, eqs. (4)–(6). With the
direct sound normalised as delta(t - R/c)/R and the edge along z:

    h(t) = -(c nu / 2 pi) beta(t) / (r_S r_R sinh eta(t)),            t > tau0
    cosh eta = (c^2 t^2 - (r_S^2 + r_R^2 + dz^2)) / (2 r_S r_R)
    beta = sum_{phi in pi +- theta_S +- theta_R} sin(nu phi) / (cosh(nu eta) - cos(nu phi))
    tau0 = sqrt((r_S + r_R)^2 + dz^2) / c,   nu = pi / theta_W

``h`` has an integrable 1/sqrt(t - tau0) singularity at tau0. We integrate it
over time bins after the substitution t = tau0 + u^2, which makes the
integrand finite at u = 0, with Gauss–Legendre quadrature in u. Near a shadow
or reflection boundary one beta term tends to a Lorentzian in u whose width
goes to zero (the term that carries the jump of half the geometric wave); that
Lorentzian is subtracted and integrated in closed form (an arctangent), so a
receiver may sit arbitrarily close to a zone boundary.

All functions are pure; lengths in metres, times in seconds, angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


class WedgeGeometryError(ValueError):
    """Raised when a source or receiver is on the edge or outside the open wedge."""


@dataclass(frozen=True)
class WedgeGeometry:
    """Source and receiver in cylindrical coordinates about a wedge's edge.

    Attributes
    ----------
    r_s, r_r : float
        Distances of source and receiver from the edge line, metres (> 0).
    theta_s, theta_r : float
        Angles from the reference face through the open region, radians,
        in ``[0, wedge_angle]``.
    dz : float
        Height difference z_R - z_S along the edge, metres.
    wedge_angle : float
        Open wedge angle theta_W, radians, in ``(pi, 2 pi]`` for a convex edge
        (thin screen: 2 pi; right-angled corner: 3 pi / 2).
    """

    r_s: float
    theta_s: float
    r_r: float
    theta_r: float
    dz: float
    wedge_angle: float

    def __post_init__(self):
        if not (self.r_s > 0 and self.r_r > 0):
            raise WedgeGeometryError(
                f"source and receiver must be off the edge: r_s={self.r_s}, r_r={self.r_r}"
            )
        if not (0.0 < self.wedge_angle <= 2.0 * np.pi + 1e-12):
            raise WedgeGeometryError(f"wedge angle must be in (0, 2 pi], got {self.wedge_angle}")
        for name, th in (("theta_s", self.theta_s), ("theta_r", self.theta_r)):
            if not (-1e-12 <= th <= self.wedge_angle + 1e-12):
                raise WedgeGeometryError(
                    f"{name}={th:.6f} rad is outside the open wedge [0, {self.wedge_angle:.6f}]"
                )

    @property
    def nu(self) -> float:
        """Wedge index nu = pi / theta_W."""
        return np.pi / self.wedge_angle

    def onset_distance(self) -> float:
        """Shortest path length via the edge, c tau0, metres."""
        return float(np.hypot(self.r_s + self.r_r, self.dz))

    def phis(self) -> np.ndarray:
        """The four angles pi +- theta_S +- theta_R of the beta sum, radians ``(4,)``."""
        ts, tr = self.theta_s, self.theta_r
        return np.pi + np.array([ts + tr, ts - tr, -ts + tr, -ts - tr])


@lru_cache(maxsize=16)
def _gauss_legendre(n: int):
    """Gauss–Legendre nodes and weights on [-1, 1] (cached)."""
    return np.polynomial.legendre.leggauss(n)


def _wrap(x):
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def btm_bin_integrals(geom: WedgeGeometry, s_edges, c: float, n_gauss: int = 4) -> np.ndarray:
    """Integral of the BTM impulse response over time bins after its onset.

    Parameters
    ----------
    geom : WedgeGeometry
        Source, receiver and wedge.
    s_edges : (K + 1,) array
        Bin edges as time since the onset tau0, seconds, increasing, >= 0.
    c : float
        Speed of sound, m/s.
    n_gauss : int
        Gauss–Legendre nodes per bin (in u = sqrt(s)).

    Returns
    -------
    numpy.ndarray
        ``(K,)`` values of the integral of h(t) over each bin, in 1/m (the same
        unit as the 1/R amplitude of a direct path).
    """
    s_edges = np.asarray(s_edges, dtype=float)
    if np.any(np.diff(s_edges) < 0) or s_edges[0] < 0:
        raise ValueError("s_edges must be non-negative and increasing")
    nu = geom.nu
    rs, rr = geom.r_s, geom.r_r
    l0 = geom.onset_distance()
    # Prefactor -(c nu / 2 pi) / (r_S r_R)   [Svensson et al. 1999, eq. 4]
    k = -(c * nu) / (2.0 * np.pi * rs * rr)
    # Small-u expansion: eta ~ a u, with a = sqrt(2 l0 c / (r_S r_R))
    a = np.sqrt(2.0 * l0 * c / (rs * rr))
    eps = _wrap(nu * geom.phis())  # nu phi mod 2 pi, in (-pi, pi]
    singular = (np.abs(eps) < 1.0) & (eps != 0.0)

    u_edges = np.sqrt(s_edges)
    x, w = _gauss_legendre(n_gauss)
    lo, hi = u_edges[:-1], u_edges[1:]
    half = 0.5 * (hi - lo)
    u = (0.5 * (hi + lo))[:, None] + half[:, None] * x[None, :]  # (K, n_gauss)

    s = u * u
    # cosh(eta) - 1 = (2 l0 c s + c^2 s^2) / (2 r_S r_R)
    q = (2.0 * l0 * c * s + (c * s) ** 2) / (2.0 * rs * rr)
    sinh_eta = np.sqrt(q * (2.0 + q))
    eta = np.log1p(q + sinh_eta)
    # 2u / sinh(eta): the Jacobian ds = 2u du over the 1/sinh(eta) factor, finite at u -> 0
    jac = 2.0 * u / sinh_eta
    sh2 = 2.0 * np.sinh(0.5 * nu * eta) ** 2  # cosh(nu eta) - 1, without cancellation
    total = np.zeros_like(u)
    for i in range(4):
        # cosh(nu eta) - cos(nu phi) = 2 sinh^2(nu eta / 2) + 2 sin^2(nu phi / 2)
        den = sh2 + 2.0 * np.sin(0.5 * eps[i]) ** 2
        term = np.sin(eps[i]) / den * jac
        if singular[i]:
            b2 = (2.0 * np.sin(0.5 * eps[i]) / (nu * a)) ** 2
            term = term - 4.0 * np.sin(eps[i]) / (nu**2 * a**3) / (b2 + u * u)
        total += term
    out = (total * w[None, :]).sum(axis=1) * half
    for j in np.flatnonzero(singular):
        b = 2.0 * abs(np.sin(0.5 * eps[j])) / (nu * a)
        amp = 4.0 * np.cos(0.5 * eps[j]) * np.sign(eps[j]) / (nu * a * a)
        out = out + amp * (np.arctan(hi / b) - np.arctan(lo / b))
    return k * out


def btm_fine_response(
    geom: WedgeGeometry,
    c: float,
    step: float,
    duration: float,
    t_offset: float = 0.0,
    n_gauss: int = 4,
):
    """BTM response integrated over the bins of a uniform fine time grid.

    Grid point m stands for the bin ``[(m - 1/2) step, (m + 1/2) step)`` of
    absolute time (emission at ``t_offset``); the first bin starts at the onset.

    Parameters
    ----------
    geom : WedgeGeometry
    c : float
        Speed of sound, m/s.
    step : float
        Fine grid step, seconds (e.g. 1 / (8 fs)).
    duration : float
        Length of the response kept after the onset, seconds.
    t_offset : float
        Absolute time of emission, seconds (added to the propagation delay).
    n_gauss : int
        Gauss–Legendre nodes per bin.

    Returns
    -------
    m0 : int
        Fine-grid index of the first bin (the one holding the onset).
    values : (M,) array
        Bin integrals, 1/m.
    """
    m0, s_edges = fine_grid_edges(t_offset + geom.onset_distance() / c, step, duration)
    return m0, btm_bin_integrals(geom, s_edges, c, n_gauss=n_gauss)


def btm_transfer_function(
    geom: WedgeGeometry,
    freqs,
    c: float,
    duration: float = 0.05,
    step: float = 2e-6,
    relative_to_onset: bool = True,
) -> np.ndarray:
    """Transfer function of the BTM response, by an exact-time Fourier sum of its bins.

    Parameters
    ----------
    geom : WedgeGeometry
    freqs : (F,) array
        Frequencies, Hz.
    c : float
        Speed of sound, m/s.
    duration : float
        Length of the response integrated, seconds (the tail beyond it is
        dropped, which matters only well below 1 / duration).
    step : float
        Bin width, seconds; the first bin is split geometrically toward the onset.
    relative_to_onset : bool
        If True, the phase is referred to the onset tau0 (the delay e^{-j w tau0}
        is removed), else to the emission.

    Returns
    -------
    numpy.ndarray
        ``(F,)`` complex transfer function, 1/m, with the convention
        H(f) = integral of h(t) e^{-j 2 pi f t} dt; a direct path is e^{-jkR}/R.
    """
    s_edges = transfer_bin_edges(step, duration)
    vals = btm_bin_integrals(geom, s_edges, c, n_gauss=6)
    delay = 0.0 if relative_to_onset else geom.onset_distance() / c
    return bins_to_transfer(s_edges, vals, freqs, delay)


@lru_cache(maxsize=4)
def _arange(n: int) -> np.ndarray:
    """``np.arange(n)`` as floats (cached, read-only: every path of a render asks for it)."""
    out = np.arange(n, dtype=float)
    out.setflags(write=False)
    return out


def fine_grid_edges(tau0: float, step: float, duration: float):
    """First fine-grid index and bin edges of a response starting at ``tau0``.

    Grid point m stands for the bin ``[(m - 1/2) step, (m + 1/2) step)`` of
    absolute time; the first bin starts at the onset.

    Returns
    -------
    m0 : int
        Fine-grid index of the bin holding the onset.
    s_edges : (K + 1,) array
        Bin edges as time since the onset, seconds (``K = ceil(duration / step)``).
    """
    m0 = int(np.floor(tau0 / step + 0.5))
    n_bins = max(int(np.ceil(duration / step)), 1)
    s_edges = np.empty(n_bins + 1)
    s_edges[0] = 0.0
    np.maximum((m0 + 0.5 + _arange(n_bins)) * step - tau0, 0.0, out=s_edges[1:])
    return m0, s_edges


def transfer_bin_edges(step: float, duration: float) -> np.ndarray:
    """Bin edges (s after the onset) for a transfer function: the first bin split toward 0.

    Near the onset a response may vary on fine scales (a 1/sqrt(s) wave, or half
    of one near a zone boundary), so the first bin is split geometrically.
    """
    n = max(int(np.ceil(duration / step)), 1)
    first = step * np.geomspace(1e-8, 1.0, 40)
    return np.concatenate([[0.0], first, step * np.arange(2, n + 1)])


def bins_to_transfer(s_edges, vals, freqs, delay: float = 0.0) -> np.ndarray:
    """H(f) = sum of bin integrals times e^{-j 2 pi f t}, t each bin's time plus ``delay``.

    A bin's time is the midpoint in u = sqrt(s), squared: close to the centroid
    of a 1/sqrt(s) profile.

    Returns
    -------
    numpy.ndarray
        ``(F,)`` complex, in the unit of ``vals``.
    """
    freqs = np.asarray(freqs, dtype=float)
    t = (0.5 * (np.sqrt(s_edges[:-1]) + np.sqrt(s_edges[1:]))) ** 2 + delay
    return np.exp(-2j * np.pi * freqs[:, None] * t[None, :]) @ vals
