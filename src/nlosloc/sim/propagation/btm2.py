"""Second-order (edge-to-edge) BTM diffraction by two parallel infinite rigid wedges.

The secondary-source form of the Biot–Tolstoy–Medwin solution (Svensson, Fred &
Vanderkooy, "An analytic secondary source model of edge diffraction impulse
responses", JASA 106(5), 1999; the edge line-integral form as in Calamia &
Svensson, EURASIP J. Adv. Signal Process. 2007) writes first-order diffraction
as a line integral over the edge,

    h1(t) = -(nu / 4 pi) int delta(t - (m + l)/c) beta(z) / (m l) dz,

and second order, source -> edge 1 -> edge 2 -> receiver, as the double line
integral over the two edges (edge points z1, z2) of the first-order secondary
sources of edge 1 re-diffracted by edge 2:

    h2(t) = f_plane (nu1 nu2 / 16 pi^2)
            int int delta(t - (m + e + l)/c) beta1 beta2 / (m e l) dz1 dz2,        (1)

    m = |S - E1(z1)|,  e = |E1(z1) - E2(z2)|,  l = |E2(z2) - R|,

with beta1 the beta sum of wedge 1 for the source S and the "receiver" E2(z2),
and beta2 that of wedge 2 for the "source" E1(z1) and the receiver R:

    beta_i = sum_{phi in pi +- theta_a +- theta_b}
             sin(nu_i phi) / (cosh(nu_i eta_i) - cos(nu_i phi))
    cosh eta1 = (m e + (z1 - zS)(z1 - z2)) / (r_S r_12)
    cosh eta2 = (e l + (z2 - z1)(z2 - zR)) / (r_12 r_R).

The prefactor is the product of the two first-order ones,
(-nu1/4pi)(-nu2/4pi) = +nu1 nu2 / 16 pi^2, and f_plane = 1/2 when the
edge-to-edge leg runs along a face plane shared by both wedges (the adjacent
corners of a thick wall), else 1: then the secondary sources of each edge lie on
a face of the other wedge, where both beta sums already count the face's image,
once too often. Both checked against Svensson's Edge-diffraction-Matlab-toolbox
(EDwedge2nd.m: ``multfac = 1/(pathalongplane + 1)`` times
``nyveclist(1)*nyveclist(2)/16/pi^2``; EDwedgeN.m: ``(-1/4/pi)^N prod(nu)``),
and in tests/test_btm2.py: with 1/2 the second-order term jumps by exactly the
first-order wave that a zone boundary of either edge switches off (half-field
rule), and for a wall end of thickness d -> 0 the along-face orders 2, 4, 6 (1/2
per leg) sum to one 2 pi wedge. The onset step below equals Keller's GTD double
diffraction D1 D2 / sqrt(r_S r_12 r_R L) at high frequency.

Evaluation. The edges are parallel, so all angles are constants and beta_i
depends on (z1, z2) only through eta_i. The delay tau(z1, z2) = (m + e + l)/c
is a convex function (a sum of norms of affine maps) with its minimum tau0
where the unfolded path is straight. In coordinates y whitened by the Hessian
of c tau at that point, y = rho (cos phi, sin phi), eq. (1) becomes a single
integral over phi along the level curve c (tau - tau0) = c s:

    h2(tau0 + s) = K |det W| int dphi  F(rho, phi) c rho / (d(c tau)/d rho),        (2)

with F = beta1 beta2 / (m e l) and rho(s, phi) the root of the level equation
(Newton's method; c tau increases monotonically along every ray). The integrand of (2) is finite at
s = 0: the second-order response starts with a step of height
h2(tau0+) = 2 pi c K |det W| F(0). Near a zone boundary of either wedge one
beta term is a Lorentzian in eta, i.e. in phi about the straight line
eta_i = 0 of the (z1, z2) plane, whose width shrinks with the distance to the
boundary; the phi rule is refined geometrically toward those lines (and toward
the directions where one of m, e, l stays near its minimum, which carry the
response when the edges are close). The bin integrals of h2 over time are then
integrals of the smooth function 2 u h2(u^2) in u = sqrt(s), done by
piecewise Legendre interpolation on geometric panels in u and exact
integration over each bin.

Two sets of rules. :func:`btm2_bin_integrals` (and :func:`btm2_response`,
:func:`btm2_transfer_function`) refine for full accuracy (~1e-6): one phi
rule, refined for the largest radius, for all times. For rendering,
:func:`btm2_fine_responses` sizes the rules to the fine time grid: u panels
only down to 1e-3 of one bin's sqrt(step) (earlier detail is seen only through
the first bin's integral), and a phi rule per u panel refined for that panel's
radius, since a feature's angular width shrinks like 1/rho (near the onset the
integrand is smooth in phi and a periodic trapezoidal rule of 8–30 nodes is
exact to rounding). With all of a render call's edge pairs evaluated in one
vectorised pass that is ~15x faster per path (~5x for a path alone), and the
rendered responses stay within 3e-5 of their peak of the full-accuracy ones
(tests/test_btm2.py pins 1e-3).

Limitation of both: the phi rules are refined toward straight lines through the
stationary point. When |dz| is many times the plan length L and the legs are
short (|dz| > ~15 L: e.g. a ceiling image with source and receiver within
~20 cm of the edges), the lines where a leg's height change vanishes (a
sharp bend of m, e or l, at a distance from the stationary point) carry
features the rules do not follow; both sets then lose accuracy (a few 1e-3 of
the peak at |dz| ~ 25 L).

All functions are pure; lengths in metres, times in seconds, angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.polynomial import legendre as npleg

from nlosloc.sim.propagation.btm import (
    WedgeGeometryError,
    bins_to_transfer,
    fine_grid_edges,
    transfer_bin_edges,
)


@dataclass(frozen=True)
class EdgePairGeometry:
    """Source, two parallel edges and receiver, in cylindrical coordinates about the edges.

    Attributes
    ----------
    r_s, theta_s : float
        Source about edge 1: distance from the edge line (metres, > 0) and angle
        from wedge 1's reference face through its open region (radians).
    r_12 : float
        Plan distance between the two edges, metres (> 0).
    theta_21 : float
        Angle of edge 2 about edge 1 (radians, in ``[0, wedge_angle_1]``; on a
        face allowed).
    theta_12 : float
        Angle of edge 1 about edge 2 (radians, in ``[0, wedge_angle_2]``).
    r_r, theta_r : float
        Receiver about edge 2: distance (metres, > 0) and angle (radians).
    dz : float
        Height difference z_R - z_S, metres.
    wedge_angle_1, wedge_angle_2 : float
        Open wedge angles, radians, in ``(0, 2 pi]``.
    along_plane : bool
        The edge-to-edge leg runs along a face plane of both wedges (factor 1/2).
    """

    r_s: float
    theta_s: float
    r_12: float
    theta_21: float
    theta_12: float
    r_r: float
    theta_r: float
    dz: float
    wedge_angle_1: float
    wedge_angle_2: float
    along_plane: bool = False

    def __post_init__(self):
        if not (self.r_s > 0 and self.r_12 > 0 and self.r_r > 0):
            raise WedgeGeometryError(
                f"distances must be positive: r_s={self.r_s}, r_12={self.r_12}, r_r={self.r_r}"
            )
        wedges = (("wedge_angle_1", self.wedge_angle_1), ("wedge_angle_2", self.wedge_angle_2))
        for name, w in wedges:
            if not (0.0 < w <= 2.0 * np.pi + 1e-12):
                raise WedgeGeometryError(f"{name} must be in (0, 2 pi], got {w}")
        checks = (
            ("theta_s", self.theta_s, self.wedge_angle_1),
            ("theta_21", self.theta_21, self.wedge_angle_1),
            ("theta_12", self.theta_12, self.wedge_angle_2),
            ("theta_r", self.theta_r, self.wedge_angle_2),
        )
        for name, th, w in checks:
            if not (-1e-12 <= th <= w + 1e-12):
                raise WedgeGeometryError(
                    f"{name}={th:.6f} rad is outside the open wedge [0, {w:.6f}]"
                )

    @property
    def nu1(self) -> float:
        """Wedge index of edge 1, pi / theta_W1."""
        return np.pi / self.wedge_angle_1

    @property
    def nu2(self) -> float:
        """Wedge index of edge 2, pi / theta_W2."""
        return np.pi / self.wedge_angle_2

    @property
    def plan_length(self) -> float:
        """Plan length of the path, r_S + r_12 + r_R, metres."""
        return self.r_s + self.r_12 + self.r_r

    def onset_distance(self) -> float:
        """Shortest 3-D path via both edges, c tau0, metres."""
        return float(np.hypot(self.plan_length, self.dz))

    def prefactor(self) -> float:
        """K = f_plane nu1 nu2 / (16 pi^2) of eq. (1) (dimensionless)."""
        f_plane = 0.5 if self.along_plane else 1.0
        return f_plane * self.nu1 * self.nu2 / (16.0 * np.pi**2)

    def phis1(self) -> np.ndarray:
        """The four angles pi +- theta_S +- theta_21 of beta1, radians ``(4,)``."""
        a, b = self.theta_s, self.theta_21
        return np.pi + np.array([a + b, a - b, -a + b, -a - b])

    def phis2(self) -> np.ndarray:
        """The four angles pi +- theta_12 +- theta_R of beta2, radians ``(4,)``."""
        a, b = self.theta_12, self.theta_r
        return np.pi + np.array([a + b, a - b, -a + b, -a - b])

    def reversed(self) -> EdgePairGeometry:
        """The same path travelled from the receiver to the source (for reciprocity)."""
        return EdgePairGeometry(
            r_s=self.r_r,
            theta_s=self.theta_r,
            r_12=self.r_12,
            theta_21=self.theta_12,
            theta_12=self.theta_21,
            r_r=self.r_s,
            theta_r=self.theta_s,
            dz=-self.dz,
            wedge_angle_1=self.wedge_angle_2,
            wedge_angle_2=self.wedge_angle_1,
            along_plane=self.along_plane,
        )


# --------------------------------------------------------------------------------------------
# beta sums
# --------------------------------------------------------------------------------------------


def _beta_constants(nu: float, phis) -> tuple[np.ndarray, np.ndarray, float]:
    """Numerators sin(nu phi) and denominator constants 2 sin^2(nu phi / 2) of the beta sum.

    Terms with the same denominator (a point on a face pairs them up) are merged by adding
    their numerators. Also returns the smallest nonzero |nu phi| mod 2 pi.
    """
    dens: list[float] = []
    nums: list[float] = []
    eps_min = np.pi
    for p in phis:
        eps = np.pi - (np.pi - nu * float(p)) % (2.0 * np.pi)  # wrapped to (-pi, pi]
        se = math.sin(eps)
        if not abs(se) > 0.0:
            continue
        ts = 2.0 * math.sin(0.5 * eps) ** 2
        eps_min = min(eps_min, abs(eps))
        hit = [i for i, t in enumerate(dens) if abs(t - ts) <= 1e-15 * max(t, ts, 1e-300)]
        if hit:
            nums[hit[0]] += se
        else:
            dens.append(ts)
            nums.append(se)
    return np.array(nums), np.array(dens), float(eps_min)


def _pair_beta_constants(geom: EdgePairGeometry):
    """:func:`_beta_constants` of both edges, ``(beta1's, beta2's)``."""
    out = []
    for nu, a, b in (
        (geom.nu1, geom.theta_s, geom.theta_21),
        (geom.nu2, geom.theta_12, geom.theta_r),
    ):  # the angles of phis1() and phis2(), as floats
        phis = (np.pi + (a + b), np.pi + (a - b), np.pi + (-a + b), np.pi + (-a - b))
        out.append(_beta_constants(nu, phis))
    return tuple(out)


def _beta(x, nu: float, sin_eps, two_sin2):
    """beta(eta) from x = sinh(eta / 2) (any shape).

    cosh(nu eta) - cos(nu phi) = 2 sinh^2(nu eta / 2) + 2 sin^2(nu phi / 2), without
    cancellation near eta = 0 [Svensson et al. 1999, eq. 5].
    """
    sh2 = 2.0 * np.sinh(nu * np.arcsinh(x)) ** 2
    out = np.zeros_like(sh2)
    for se, ts in zip(sin_eps, two_sin2, strict=True):
        if np.ndim(se) or se != 0.0:
            out += se / (sh2 + ts)
    return out


# --------------------------------------------------------------------------------------------
# geometry of the double integral
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Frame:
    """The (z1, z2) plane about the stationary point, whitened.

    ``zeta = (z1 - z1*, z2 - z2*) = W y``. Segment i (m, e, l) has plan length
    ``a_len[i]`` and height change ``delta_star[i] + grad[i] . zeta``.
    """

    a_len: np.ndarray  # (3,) r_S, r_12, r_R
    delta_star: np.ndarray  # (3,) height changes on the straight path
    len_star: np.ndarray  # (3,) segment lengths on the straight path
    grad: np.ndarray  # (3, 2)
    w: np.ndarray  # (2, 2)
    det_w: float
    n1: np.ndarray  # (2,) eta1 = 0 on n1 . zeta = 0
    n2: np.ndarray  # (2,) eta2 = 0 on n2 . zeta = 0


_GRAD = np.array([[1.0, 0.0], [-1.0, 1.0], [0.0, -1.0]])  # m: z1 - zS, e: z2 - z1, l: zR - z2
_GRAD.setflags(write=False)


def _frame(geom: EdgePairGeometry) -> _Frame:
    """Stationary point, segment data, whitening and the eta = 0 lines of a geometry."""
    rs, d, rr = geom.r_s, geom.r_12, geom.r_r
    slope = geom.dz / geom.plan_length  # dz / L, the same on all three legs
    root = math.sqrt(1.0 + slope * slope)
    # Hessian of c tau at the stationary point: sum_i A_i^2 / len_i^3 g_i g_i^T
    c0, c1, c2 = (1.0 / (a * root**3) for a in (rs, d, rr))
    h00, h01, h11 = c0 + c1, -c1, c1 + c2
    det = c0 * c1 + c0 * c2 + c1 * c2  # h00 h11 - h01^2, without cancellation
    lam_big = 0.5 * (h00 + h11) + math.hypot(0.5 * (h00 - h11), h01)
    lam_small = det / lam_big
    th = 0.5 * math.atan2(2.0 * h01, h00 - h11)  # direction of the larger eigenvalue
    ct, st = math.cos(th), math.sin(th)
    # W^T H W = I: columns are the eigenvectors (smaller eigenvalue first) / sqrt(lambda)
    a_small, a_big = 1.0 / math.sqrt(lam_small), 1.0 / math.sqrt(lam_big)
    w = np.array([[-st * a_small, ct * a_big], [ct * a_small, st * a_big]])
    return _Frame(
        a_len=np.array([rs, d, rr]),
        delta_star=np.array([rs * slope, d * slope, rr * slope]),
        len_star=np.array([rs * root, d * root, rr * root]),
        grad=_GRAD,
        w=w,
        det_w=1.0 / math.sqrt(det),
        n1=np.array([-(rs + d), rs]),
        n2=np.array([rr, -(d + rr)]),
    )


@lru_cache(maxsize=16)
def _gauss_legendre(n: int):
    """Gauss–Legendre nodes and weights on [-1, 1] (cached)."""
    return npleg.leggauss(n)


@lru_cache(maxsize=16)
def _legendre_tables(n: int):
    """Tables for Legendre series of degree n - 1 on [-1, 1] known at the n Gauss nodes.

    Returns (cached) the (n, n) map from the weighted values to the Legendre
    coefficients, and the (n, n + 1) map from those to the power-series coefficients
    of the antiderivative from -1.
    """
    x, _ = _gauss_legendre(n)
    to_coef = npleg.legvander(x, n - 1) * ((2 * np.arange(n) + 1) / 2.0)[None, :]
    anti = np.zeros((n, n + 1))
    for k in range(n):
        pw = npleg.leg2poly(npleg.legint(np.eye(n)[k], lbnd=-1))
        anti[k, : len(pw)] = pw
    return to_coef, anti


def _features(
    geom: EdgePairGeometry, fr: _Frame, eps_mins: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Directions of the phi rule's features and their angular widths times rho.

    The four directions of the lines eta1 = 0 and eta2 = 0 (where a beta term near a
    zone boundary is a narrow Lorentzian) and the six directions along which one leg's
    height change is constant (m, e or l stays near its minimum; with close edges the
    e-directions carry the response). A feature's angular half width on the level
    curve of whitened radius rho is ``width_rho / rho``.

    Parameters
    ----------
    eps_mins : (float, float), optional
        The smallest |nu phi| of :func:`_beta_constants` for the two edges.

    Returns
    -------
    dirs, width_rho : (12,) arrays
        Directions in [0, 2 pi), radians, and widths times rho.
    """
    if eps_mins is None:
        b1, b2 = _pair_beta_constants(geom)
        eps_mins = (b1[2], b2[2])
    slope = geom.dz / geom.plan_length
    root = math.sqrt(1.0 + slope * slope)
    (w00, w01), (w10, w11) = fr.w.tolist()
    rs, d, rr = geom.r_s, geom.r_12, geom.r_r
    dirs: list[float] = []
    width_rho: list[float] = []
    for (n0, n1), nu, eps_min, scale in (
        (fr.n1.tolist(), geom.nu1, eps_mins[0], rs * d),
        (fr.n2.tolist(), geom.nu2, eps_mins[1], d * rr),
    ):
        eta_w = 2.0 * abs(math.sin(0.5 * eps_min)) / nu  # half width of the Lorentzian in eta
        wn0, wn1 = w00 * n0 + w10 * n1, w01 * n0 + w11 * n1  # W^T n
        ang = math.atan2(wn0, -wn1)  # direction perpendicular to W^T n
        wid = eta_w * scale * root / math.hypot(wn0, wn1)
        dirs += [ang, ang + np.pi]
        width_rho += [wid, wid]
    for (g0, g1), a_len in zip(fr.grad.tolist(), (rs, d, rr), strict=True):
        wg0, wg1 = w00 * g0 + w10 * g1, w01 * g0 + w11 * g1
        ang = math.atan2(wg0, -wg1)
        wid = a_len / math.hypot(wg0, wg1)
        dirs += [ang, ang + np.pi]
        width_rho += [wid, wid]
    return np.mod(np.array(dirs), 2.0 * np.pi), np.array(width_rho)


def _breakpoints(dirs, widths) -> tuple[list[float], list[float]]:
    """Sorted directions, coincident ones (within 1e-9 rad) merged to the narrowest width."""
    order = np.argsort(dirs)
    keep_d: list[float] = []
    keep_w: list[float] = []
    for dd, ww in zip(np.asarray(dirs)[order], np.asarray(widths)[order], strict=True):
        if keep_d and dd - keep_d[-1] < 1e-9:
            keep_w[-1] = min(keep_w[-1], float(ww))
        else:
            keep_d.append(float(dd))
            keep_w.append(float(ww))
    if len(keep_d) > 1 and keep_d[0] + 2.0 * np.pi - keep_d[-1] < 1e-9:
        keep_w[0] = min(keep_w[0], keep_w.pop())
        keep_d.pop()
    return keep_d, keep_w


def _phi_rule(
    geom: EdgePairGeometry,
    fr: _Frame,
    rho_max: float,
    n_gl: int = 6,
    ratio: float = 4.0,
    resolve: float = 8.0,
):
    """Quadrature nodes and weights in phi over [0, 2 pi), refined toward the features.

    Breakpoints at all the directions of :func:`_features`. Each half arc is split
    into panels shrinking geometrically toward its breakpoint, down to a fraction of
    the feature's angular width at ``rho_max``.

    Returns
    -------
    phi, weight : (P,) arrays
    """
    dirs, width_rho = _features(geom, fr)
    keep_d, keep_w = _breakpoints(dirs, width_rho / rho_max)
    bd = np.array(keep_d)
    bw = np.array(keep_w)
    nxt_d = np.append(bd[1:], bd[0] + 2.0 * np.pi)
    nxt_w = np.append(bw[1:], bw[0])
    x, wq = _gauss_legendre(n_gl)
    nodes: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    for a0, a1, w0, w1 in zip(bd, nxt_d, bw, nxt_w, strict=True):
        half = 0.5 * (a1 - a0)
        for start, sign, wid in ((a0, 1.0, w0), (a1, -1.0, w1)):
            dmin = min(max(wid / resolve, 1e-13), half)
            n_pan = int(np.ceil(np.log(half / dmin) / np.log(ratio))) if half > dmin else 0
            cuts = np.concatenate([[0.0], dmin * ratio ** np.arange(n_pan), [half]])
            cuts = np.unique(np.clip(cuts, 0.0, half))
            lo, hi = cuts[:-1], cuts[1:]
            mid, rad = 0.5 * (lo + hi), 0.5 * (hi - lo)
            off = (mid[:, None] + rad[:, None] * x[None, :]).ravel()
            nodes.append(start + sign * off)
            weights.append((rad[:, None] * wq[None, :]).ravel())
    return np.concatenate(nodes), np.concatenate(weights)


class _Consts(NamedTuple):
    """Constants of the level function and the integrand.

    Floats for one geometry, or arrays broadcast against the quadrature points for a
    batch of geometries.
    """

    legs: tuple  # per leg i (m, e, l): (A_i^2, delta*_i, len*_i)
    a_len: tuple  # (r_S, r_12, r_R)
    nu1: Any
    nu2: Any
    beta1: tuple  # (numerators, denominators) of beta1's terms, as sequences
    beta2: tuple


def _consts(geom: EdgePairGeometry, fr: _Frame, betas=None) -> _Consts:
    """:class:`_Consts` of one geometry (``betas``: its two :func:`_beta_constants`)."""
    if betas is None:
        betas = _pair_beta_constants(geom)
    a_len = tuple(fr.a_len.tolist())
    legs = _consts_legs(fr)
    (se1, ts1, _), (se2, ts2, _) = betas
    return _Consts(
        legs, a_len, geom.nu1, geom.nu2, (se1.tolist(), ts1.tolist()), (se2.tolist(), ts2.tolist())
    )


def _level(legs, k, rho):
    """The level function c (tau - tau0) and its derivative along rays, stable near rho = 0.

    With x_i = delta*_i + rho k_i and len_i = sqrt(A_i^2 + x_i^2), the terms linear in
    rho cancel exactly (sum_i k_i delta*_i / len*_i = 0 since sum_i g_i = 0), leaving

        len_i - len*_i - (lin.) = rho^2 k_i^2 / (len_i + len*_i)
                                  (1 - delta*_i (x_i + delta*_i) / (len*_i (len_i + len*_i)))
        d len_i / d rho - (const.) = k_i (rho k_i / len_i
                                          - delta*_i (len_i - len*_i) / (len_i len*_i))

    Parameters
    ----------
    legs : sequence of three (A_i^2, delta*_i, len*_i)
        Floats, or arrays broadcast against ``rho`` (:class:`_Consts`).
    k : sequence of three arrays
        d(height change of leg i)/d rho along each ray, broadcast against ``rho``.
    rho : array

    Returns
    -------
    f, fp : arrays of the shape of ``rho``, metres and metres per unit rho.
    """
    f = np.zeros_like(rho)
    fp = np.zeros_like(rho)
    for i, (a2, ds, ls) in enumerate(legs):
        ki = k[i]
        rk = rho * ki
        if np.ndim(ds) == 0 and ds == 0.0:  # source and receiver at one height: len* = A
            ln = np.sqrt(a2 + rk * rk)
            f += rk * rk / (ln + ls)
            fp += ki * (rk / ln)  # (rounded as the general case with delta* = 0)
            continue
        x = ds + rk
        ln = np.sqrt(a2 + x * x)
        sm = ln + ls
        xs = x + ds
        f += rk * rk / sm * (1.0 - ds * xs / (ls * sm))
        fp += ki * (rk / ln - (ds / ls) * rk * xs / (sm * ln))
    return f, fp


def _solve_rho(legs, k, cs, tol: float = 1e-11, freeze: bool = False):
    """Radius rho on each ray where c (tau - tau0) = cs, by Newton's method.

    c tau is convex along every ray from its minimum, so Newton's iterates
    converge monotonically after the first step.

    Parameters
    ----------
    legs : see :func:`_level`
    k : sequence of three arrays
        d(height change of leg i)/d rho along each ray.
    cs : array
        c s, metres (>= 0), broadcast against ``k[0]``.
    tol : float
        Relative size of the last Newton step.
    freeze : bool
        Stop each point at its own convergence (its result then does not depend on the
        other points solved with it), instead of iterating all until all converged.

    Returns
    -------
    rho, fp : arrays of the broadcast shape
        The root and d(m + e + l)/d rho there.
    """
    kabs = np.abs(k[0]) + np.abs(k[1]) + np.abs(k[2])  # asymptotic slope
    a = kabs**2
    # Newton on H(f) = sqrt(f (f + 2a)), a = K^2: for the model level function
    # sqrt(a^2 + K^2 rho^2) - a (curvature 1 at the minimum, slope K far out) H = K rho,
    # so H is close to linear in rho both near the onset and in the tail.
    h_target = np.sqrt(cs * (cs + 2.0 * a))
    rho = h_target / kabs
    active = np.ones(rho.shape, dtype=bool)
    fp_out = np.zeros_like(rho)
    for _ in range(40):
        f, fp = _level(legs, k, rho)
        h = np.sqrt(f * (f + 2.0 * a))
        hp = (f + a) * fp / np.maximum(h, 1e-300)
        step = (h - h_target) / np.where(hp > 0, hp, np.inf)
        new = np.clip(rho - step, 0.5 * rho, 2.0 * rho)
        done = np.abs(step) <= tol * new
        if not freeze:
            rho, fp_out = new, fp
            if np.all(done):
                break
            continue
        rho = np.where(active, new, rho)
        fp_out = np.where(active, fp, fp_out)
        active &= ~done
        if not active.any():
            break
    return rho, fp_out


def _integrand(cn: _Consts, k, n1d, n2d, cs, c: float, tol: float = 1e-11, freeze: bool = False):
    """F c rho / (d(c tau)/d rho) of eq. (2) on the level curves c s, at given directions.

    Parameters
    ----------
    cn : _Consts
    k : sequence of three arrays
        W (cos phi, sin phi) mapped to the legs' height changes (``grad @ W @ dir``).
    n1d, n2d : arrays
        ``n1 . W dir`` and ``n2 . W dir``, broadcast like ``k[0]``.
    cs : array
        c s, metres, broadcast against ``k[0]``.
    tol, freeze
        Newton's tolerance and mode (:func:`_solve_rho`).

    Returns
    -------
    numpy.ndarray
        The integrand, of the broadcast shape, 1/(m s) per unit phi (without K |det W|).
    """
    rho, dlen = _solve_rho(cn.legs, k, cs, tol, freeze)
    rs, d, rr = cn.a_len
    a = cn.legs[0][1] + rho * k[0]  # z1 - zS
    b = cn.legs[1][1] + rho * k[1]  # z2 - z1
    cc = cn.legs[2][1] + rho * k[2]  # zR - z2
    m = np.sqrt(cn.legs[0][0] + a * a)
    e = np.sqrt(cn.legs[1][0] + b * b)
    l_ = np.sqrt(cn.legs[2][0] + cc * cc)
    # sinh(eta/2) from the exact identities
    #   cosh(eta1) - 1 = (r_S b - a r_12)^2 / (r_S r_12 (m e + a b + r_S r_12))
    #   cosh(eta2) - 1 = (r_12 c - r_R b)^2 / (r_12 r_R (e l + b c + r_12 r_R))
    # with a = z1 - zS, b = z2 - z1, c = zR - z2; the numerators are n_i . zeta.
    x1 = n1d * rho / np.sqrt(2.0 * rs * d * (m * e + a * b + rs * d))
    x2 = n2d * rho / np.sqrt(2.0 * d * rr * (e * l_ + b * cc + d * rr))
    f = _beta(x1, cn.nu1, *cn.beta1) * _beta(x2, cn.nu2, *cn.beta2) / (m * e * l_)
    # at s = 0 the ratio rho / dlen -> 1 (whitened curvature 1)
    return np.where(rho > 0, f * (c * rho / np.maximum(dlen, 1e-300)), f * c)


def _consts_legs(fr: _Frame) -> tuple:
    """The ``legs`` of :class:`_Consts` of a frame."""
    return tuple(
        (a * a, ds, ls)
        for a, ds, ls in zip(
            fr.a_len.tolist(), fr.delta_star.tolist(), fr.len_star.tolist(), strict=True
        )
    )


def _directions(fr: _Frame, phi):
    """``k``, ``n1 . W dir`` and ``n2 . W dir`` of the rays at angles ``phi`` ``(P,)``."""
    dirs = fr.w @ np.stack([np.cos(phi), np.sin(phi)])  # (2, P): zeta per unit rho
    return (fr.grad @ dirs).T, fr.n1 @ dirs, fr.n2 @ dirs


def btm2_response(geom: EdgePairGeometry, s, c: float, rho_max: float | None = None, n_gl: int = 6):
    """The second-order impulse response h2(tau0 + s), eq. (2), at full accuracy.

    Parameters
    ----------
    geom : EdgePairGeometry
    s : (N,) array
        Times after the onset tau0, seconds (>= 0).
    c : float
        Speed of sound, m/s.
    rho_max : float, optional
        Largest whitened radius the phi rule is refined for (default: that of max(s)).
    n_gl : int
        Gauss–Legendre nodes per phi panel.

    Returns
    -------
    numpy.ndarray
        ``(N,)`` values of h2, 1/(m s) (its integral over time is in 1/m, the unit
        of the 1/R amplitude of a direct path).
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    if np.any(s < 0):
        raise ValueError("s must be non-negative")
    fr = _frame(geom)
    cs = c * s
    if rho_max is None:
        rho_max = _rho_scale(fr, float(cs.max()))
    phi, wphi = _phi_rule(geom, fr, rho_max, n_gl)
    k, n1d, n2d = _directions(fr, phi)
    ks = tuple(ki[:, None] for ki in k.T)
    integrand = _integrand(_consts(geom, fr), ks, n1d[:, None], n2d[:, None], cs[None, :], c)
    return geom.prefactor() * fr.det_w * (wphi @ integrand)


def _rho_scale(fr: _Frame, cs_max: float) -> float:
    """Largest whitened radius of the level curve c (tau - tau0) = cs_max, metres^(1/2)."""
    phi = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    k = _directions(fr, phi)[0]
    ks = tuple(ki[:, None] for ki in k.T)
    rho, _ = _solve_rho(_consts_legs(fr), ks, np.array([max(cs_max, 1e-300)]))
    return float(rho.max())


def _u_panels(u_max: float, u_min_rel: float = 1e-5, ratio: float = 2.5) -> np.ndarray:
    """Panel edges in u = sqrt(s): [0, u_min], then geometric up to u_max."""
    u_min = u_max * u_min_rel
    n = int(np.ceil(np.log(u_max / u_min) / np.log(ratio)))
    return np.concatenate([[0.0], u_min * ratio ** np.arange(n), [u_max]])


def _bins_from_nodes(g, cuts, u_edges, n_u: int) -> np.ndarray:
    """Bin integrals of g(u) = 2 u h2(u^2) given at the Gauss nodes of the u panels.

    On each panel g is interpolated by a Legendre series of degree ``n_u - 1`` (exact
    discrete transform) and integrated exactly over each bin.
    """
    _, wq = _gauss_legendre(n_u)
    to_coef, anti_map = _legendre_tables(n_u)
    lo, hi = cuts[:-1], cuts[1:]
    mid, rad = 0.5 * (lo + hi), 0.5 * (hi - lo)
    # power series in x of the antiderivative from -1 on each panel, times the half width
    anti = ((g * wq[None, :]) @ to_coef @ anti_map) * rad[:, None]  # (Q, n_u + 1)
    panel_total = anti.sum(axis=1)  # its value at x = 1
    before = np.concatenate([[0.0], np.cumsum(panel_total)])
    idx = np.clip(np.searchsorted(cuts, u_edges, side="right") - 1, 0, len(lo) - 1)
    xe = np.clip((u_edges - mid[idx]) / rad[idx], -1.0, 1.0)
    coef = anti[idx]
    cum = coef[:, n_u].copy()
    for j in range(n_u - 1, -1, -1):  # Horner
        cum *= xe
        cum += coef[:, j]
    return np.diff(cum + before[idx])


def btm2_bin_integrals(
    geom: EdgePairGeometry,
    s_edges,
    c: float,
    n_u: int = 8,
    n_gl: int = 6,
    resolution: float | None = None,
) -> np.ndarray:
    """Integral of the second-order response over time bins after its onset.

    ``int h2 ds = int 2 u h2(u^2) du`` is interpolated on geometric panels in
    u = sqrt(s) by a Legendre series of degree ``n_u - 1`` (from ``n_u`` Gauss
    nodes) and integrated exactly over each bin.

    Parameters
    ----------
    geom : EdgePairGeometry
    s_edges : (K + 1,) array
        Bin edges as time since the onset tau0, seconds, increasing, >= 0.
    c : float
        Speed of sound, m/s.
    n_u : int
        Gauss–Legendre nodes per u panel (full accuracy only).
    n_gl : int
        Gauss–Legendre nodes per phi panel (full accuracy only).
    resolution : float, optional
        The time resolution the bins are needed at, seconds (the bin width of a
        uniform grid). Given, the rules are sized for it (:func:`_fast_batch`, as
        :func:`btm2_fine_responses`): a response rendered from such bins is accurate to
        ~3e-5 of its peak. None (default): full accuracy, ~1e-6.

    Returns
    -------
    numpy.ndarray
        ``(K,)`` bin integrals, 1/m.
    """
    s_edges = np.asarray(s_edges, dtype=float)
    if np.any(np.diff(s_edges) < 0) or s_edges[0] < 0:
        raise ValueError("s_edges must be non-negative and increasing")
    if s_edges[-1] <= 0:
        return np.zeros(len(s_edges) - 1)
    if resolution is not None:
        return _fast_batch([geom], [s_edges], c, resolution)[0]
    u_edges = np.sqrt(s_edges)
    cuts = _u_panels(float(u_edges[-1]))
    x, _ = _gauss_legendre(n_u)
    lo, hi = cuts[:-1], cuts[1:]
    u = 0.5 * (lo + hi)[:, None] + 0.5 * (hi - lo)[:, None] * x[None, :]  # (Q, n_u)
    fr = _frame(geom)
    rho_max = _rho_scale(fr, c * float(s_edges[-1]))
    g = 2.0 * u * btm2_response(geom, (u * u).ravel(), c, rho_max, n_gl).reshape(u.shape)
    return _bins_from_nodes(g, cuts, u_edges, n_u)


# --------------------------------------------------------------------------------------------
# the fast rules, for rendering
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _FastRule:
    """Parameters of the fast evaluation of the bin integrals (:func:`_fast_batch`).

    Chosen on the geometries of tests/test_btm2.py and of the built-in scenes: the
    rendered responses stay within 3e-5 of their peak of the full-accuracy ones
    (within 2e-4 for random geometries down to 2 cm from the edges with |dz| < 12 L).
    """

    u_floor: float = 1e-3  # first u panel [0, u_floor sqrt(resolution)]
    u_ratio_lo: float = 8.0  # geometric ratio of the u panels up to sqrt(resolution)
    u_ratio: float = 3.0  # and beyond
    n_u: int = 8  # Gauss nodes per u panel
    n_gl: int = 6  # Gauss nodes per phi panel
    phi_ratio: float = 3.0  # geometric ratio of the phi panels toward a narrow feature
    resolve: float = 2.0  # the first phi panel is the feature's width / resolve
    narrow: float = 0.5  # features narrower than this (radians) get breakpoints
    max_panel: float = 1.0  # longest phi panel, radians
    n_smooth: int = 8  # fewest nodes of the periodic trapezoidal rule
    smooth_terms: float = 14.0  # trapezoid nodes * asinh(narrowest width) at least
    tol: float = 1e-9  # Newton's relative step at convergence


FAST = _FastRule()
_BATCH = 64  # most geometries evaluated in one pass


def _fast_phi_rule(dirs, width_rho, rho: float, prm: _FastRule):
    """Phi rule for the level curve of whitened radius ``rho``.

    Gauss–Legendre panels graded geometrically toward the directions of the features
    narrower than ``prm.narrow`` at that radius; without any, the periodic trapezoidal
    rule (which :func:`_fast_batch` builds vectorised for all such panels at once).

    Returns
    -------
    phi, weight : (P,) arrays
    """
    widths = width_rho / rho
    narrow = widths < prm.narrow
    if not narrow.any():
        n = int(np.ceil(prm.smooth_terms / np.arcsinh(float(widths.min()))))
        n = max(prm.n_smooth, n + n % 2)
        return 2.0 * np.pi / n * np.arange(n), np.full(n, 2.0 * np.pi / n)
    bd, bw = _breakpoints(dirs[narrow], widths[narrow])
    nb = len(bd)
    # a feature just across a breakpoint limits the smoothness there as its own width does
    gaps = [(bd[(j + 1) % nb] - bd[j]) % (2.0 * np.pi) or 2.0 * np.pi for j in range(nb)]
    bw = [min(bw[j], gaps[j], gaps[j - 1]) for j in range(nb)]
    los: list[float] = []
    his: list[float] = []
    starts: list[float] = []
    signs: list[float] = []
    for j in range(nb):
        a0, w0 = bd[j], bw[j]
        a1 = bd[j + 1] if j + 1 < nb else bd[0] + 2.0 * np.pi
        w1 = bw[j + 1] if j + 1 < nb else bw[0]
        half = 0.5 * (a1 - a0)
        for start, sign, wid in ((a0, 1.0, w0), (a1, -1.0, w1)):
            cut = min(max(wid / prm.resolve, 1e-13), half)
            prev = 0.0
            while True:
                los.append(prev)
                his.append(cut)
                starts.append(start)
                signs.append(sign)
                if cut >= half:
                    break
                prev, cut = cut, min(cut * prm.phi_ratio, cut + prm.max_panel)
                if cut > half / (1.0 + 0.25 * (prm.phi_ratio - 1.0)):
                    cut = half  # no sliver at the end
    x, wq = _gauss_legendre(prm.n_gl)
    lo, hi = np.array(los), np.array(his)
    mid, rad = 0.5 * (lo + hi), 0.5 * (hi - lo)
    off = mid[:, None] + rad[:, None] * x[None, :]
    phi = np.array(starts)[:, None] + np.array(signs)[:, None] * off
    return phi.ravel(), (rad[:, None] * wq[None, :]).ravel()


def _fast_u_panels(u_max: float, u_res: float, prm: _FastRule) -> np.ndarray:
    """Panel edges in u: [0, u_floor u_res], then geometric up to u_max.

    The ratio is about ``u_ratio_lo`` up to u_res (inside the first bins: only their
    integrals are seen) and ``u_ratio`` beyond.
    """

    def geometric(a: float, b: float, ratio: float) -> list[float]:
        n = max(math.ceil(math.log(b / a) / math.log(ratio) - 0.1), 1)
        return [a * (b / a) ** (i / n) for i in range(1, n + 1)]

    u_min = prm.u_floor * u_res
    if u_max <= u_min * prm.u_ratio_lo:
        return np.array([0.0, u_max])
    if u_max <= u_res * prm.u_ratio:
        return np.array([0.0, u_min] + geometric(u_min, u_max, prm.u_ratio_lo))
    inner = geometric(u_min, u_res, prm.u_ratio_lo)
    return np.array([0.0, u_min] + inner + geometric(u_res, u_max, prm.u_ratio))


def _fast_batch(geoms, s_edges_list, c: float, resolution: float, prm: _FastRule | None = None):
    """Bin integrals as :func:`btm2_bin_integrals`, rules sized for the time resolution.

    Several geometries at once. The u panels start at ``u_floor sqrt(resolution)``
    (what happens before is seen only through the first bin's integral) and grow
    geometrically, faster inside the first bin than after it. Each panel has its own
    phi rule for the largest radius on it, since a feature's angular width shrinks
    like 1/rho: near the onset the integrand is smooth in phi and a short periodic
    trapezoidal rule is exact to rounding; later the features narrower than
    ``prm.narrow`` get graded Gauss–Legendre panels (:func:`_fast_phi_rule`). All the
    (phi, s) nodes of all the geometries are evaluated in one vectorised pass, and each
    point's Newton iteration stops on its own, so a geometry's result does not depend
    on the others in the batch (bit for bit).

    Parameters
    ----------
    geoms : sequence of EdgePairGeometry
    s_edges_list : sequence of arrays
        Bin edges of each geometry, seconds after its onset (non-negative, increasing,
        last one > 0).
    c : float
        Speed of sound, m/s.
    resolution : float
        The time resolution the bins are needed at, seconds.

    Returns
    -------
    list of numpy.ndarray
        Bin integrals of each geometry, 1/m.
    """
    prm = FAST if prm is None else prm
    n_u = prm.n_u
    x_u, wq = _gauss_legendre(n_u)
    u_res = math.sqrt(resolution)
    n_geo = len(geoms)
    # per geometry: frame, constants, features, u panels
    table = []  # one row per geometry: legs (9), a_len (3), W (4), n1, n2, nu1, nu2, K |det W|
    betas, wr_l, dirs_l, cuts_l = [], [], [], []
    n_terms = 1
    for geom, s_edges in zip(geoms, s_edges_list, strict=True):
        fr = _frame(geom)
        b = _pair_beta_constants(geom)
        betas.append(b)
        n_terms = max(n_terms, len(b[0][0]), len(b[1][0]))
        dirs, width_rho = _features(geom, fr, (b[0][2], b[1][2]))
        dirs_l.append(dirs)
        wr_l.append(width_rho)
        cuts_l.append(_fast_u_panels(math.sqrt(float(s_edges[-1])), u_res, prm))
        row = [v for leg in _consts_legs(fr) for v in leg] + fr.a_len.tolist()
        row += fr.w.ravel().tolist() + fr.n1.tolist() + fr.n2.tolist()
        row += [geom.nu1, geom.nu2, geom.prefactor() * fr.det_w]
        table.append(row)
    tab = np.array(table).T  # (columns, geometries)
    n_pan = np.array([len(cu) - 1 for cu in cuts_l])
    hi = np.concatenate([cu[1:] for cu in cuts_l])
    lo = np.concatenate([cu[:-1] for cu in cuts_l])
    mid, rad = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = mid[:, None] + rad[:, None] * x_u[None, :]  # (panels, n_u)
    geo_pan = np.repeat(np.arange(n_geo), n_pan)
    zero_dz = [bool(np.all(tab[3 * i + 1] == 0.0)) for i in range(3)]

    def legs(cols):
        return tuple(
            (cols[3 * i], 0.0 if zero_dz[i] else cols[3 * i + 1], cols[3 * i + 2]) for i in range(3)
        )

    def directions(cols, cos, sin):
        w00, w01, w10, w11 = cols[12:16]
        z1 = w00 * cos + w01 * sin
        z2 = w10 * cos + w11 * sin
        return (z1, z2 - z1, -z2), cols[16] * z1 + cols[17] * z2, cols[18] * z1 + cols[19] * z2

    # the scale of rho on each panel: Newton on 16 rays per panel, loosely
    ray = 2.0 * np.pi / 16 * np.arange(16)
    cols = tab[:, geo_pan][:, :, None]  # (columns, panels, 1)
    k_r = directions(cols, np.cos(ray)[None, :], np.sin(ray)[None, :])[0]
    rho_r = _solve_rho(legs(cols), k_r, c * (hi * hi)[:, None], 1e-3, freeze=True)[0]
    rho_pan = rho_r.max(axis=1)
    # phi rules: periodic trapezoidal where no feature is narrow (vectorised), else graded
    widths = np.array(wr_l)[geo_pan] / rho_pan[:, None]  # (panels, 12)
    graded = (widths < prm.narrow).any(axis=1)
    smooth = np.flatnonzero(~graded)
    n_tr = np.ceil(prm.smooth_terms / np.arcsinh(widths[smooth].min(axis=1))).astype(int)
    n_tr = np.maximum(prm.n_smooth, n_tr + n_tr % 2)
    first = np.cumsum(n_tr) - n_tr
    n_rep = np.repeat(n_tr, n_tr)
    phis = [2.0 * np.pi * (np.arange(int(n_tr.sum())) - np.repeat(first, n_tr)) / n_rep]
    wts = [2.0 * np.pi / n_rep]
    pans = [np.repeat(smooth, n_tr)]
    for q in np.flatnonzero(graded).tolist():
        j = int(geo_pan[q])
        ph, wt = _fast_phi_rule(dirs_l[j], wr_l[j], float(rho_pan[q]), prm)
        phis.append(ph)
        wts.append(wt)
        pans.append(np.full(len(ph), q))
    pan_node = np.concatenate(pans)
    phi = np.concatenate(phis)
    wphi = np.concatenate(wts)
    # every phi node of a panel (rows) with each of the panel's n_u s nodes (columns); the
    # constants broadcast along the rows
    geo_node = geo_pan[pan_node]
    cols = tab[:, geo_node][:, :, None]  # (columns, nodes, 1)
    k, n1d, n2d = directions(cols, np.cos(phi)[:, None], np.sin(phi)[:, None])
    # beta terms, padded with zeros to the same count
    bt = np.zeros((4, n_terms, n_geo))
    bt[1:4:2] = 1.0
    for j, ((se1, ts1, _), (se2, ts2, _)) in enumerate(betas):
        bt[0, : len(se1), j], bt[1, : len(ts1), j] = se1, ts1
        bt[2, : len(se2), j], bt[3, : len(ts2), j] = se2, ts2
    bt = bt[:, :, geo_node, None]
    cn = _Consts(
        legs=legs(cols),
        a_len=(cols[9], cols[10], cols[11]),
        nu1=cols[20],
        nu2=cols[21],
        beta1=(list(bt[0]), list(bt[1])),
        beta2=(list(bt[2]), list(bt[3])),
    )
    vals = _integrand(cn, k, n1d, n2d, c * (u * u)[pan_node], c, prm.tol, freeze=True)
    snode = (pan_node[:, None] * n_u + np.arange(n_u)[None, :]).ravel()
    h = np.bincount(snode, weights=(wphi[:, None] * vals).ravel(), minlength=u.size)
    g = 2.0 * u * tab[22, geo_pan][:, None] * h.reshape(u.shape)
    # Legendre interpolants of g on each panel, integrated exactly over each bin (row by
    # row, so that a geometry's result does not depend on the batch)
    to_coef, anti_map = _legendre_tables(n_u)
    gw = g * wq[None, :]
    tr = to_coef @ anti_map
    anti = np.zeros((n_u + 1, len(rad)))  # power series of the antiderivative from -1
    for i in range(n_u):
        anti += tr[i][:, None] * gw[:, i][None, :]
    anti *= rad[None, :]
    n_max = int(n_pan.max())
    first_pan = np.cumsum(n_pan) - n_pan
    totals = np.zeros((n_geo, n_max))  # P_k(1) = 1: the panels' integrals
    totals[geo_pan, np.arange(len(rad)) - first_pan[geo_pan]] = anti.sum(axis=0)
    before = (np.cumsum(totals, axis=1) - totals)[geo_pan, np.arange(len(rad)) - first_pan[geo_pan]]
    out = []
    for j, se in enumerate(s_edges_list):  # (rows of a 2-D array, or a list)
        ue = np.sqrt(se)
        f = int(first_pan[j])
        idx = f + np.clip(np.searchsorted(cuts_l[j], ue, side="right") - 1, 0, n_pan[j] - 1)
        xe = np.clip((ue - mid[idx]) / rad[idx], -1.0, 1.0)
        cum = anti[n_u][idx]
        for i in range(n_u - 1, -1, -1):  # Horner
            cum *= xe
            cum += anti[i][idx]
        cum += before[idx]
        out.append(np.diff(cum))
    return out


def _fine_edges(geom: EdgePairGeometry, c: float, step: float, duration: float, t_offset: float):
    """First fine-grid index and bin edges (seconds after the onset) of a geometry."""
    return fine_grid_edges(t_offset + geom.onset_distance() / c, step, duration)


def btm2_fine_response(
    geom: EdgePairGeometry,
    c: float,
    step: float,
    duration: float,
    t_offset: float = 0.0,
    fast: bool = True,
):
    """Second-order response integrated over the bins of a uniform fine time grid.

    Same grid convention as :func:`nlosloc.sim.propagation.btm.btm_fine_response`:
    grid point m stands for the bin ``[(m - 1/2) step, (m + 1/2) step)`` of
    absolute time (emission at ``t_offset``); the first bin starts at the onset.

    Parameters
    ----------
    fast : bool
        Rules sized for the grid step (default; :func:`btm2_fine_responses`), else
        full accuracy (:func:`btm2_bin_integrals`).

    Returns
    -------
    m0 : int
        Fine-grid index of the first bin (the one holding the onset).
    values : (M,) array
        Bin integrals, 1/m.
    """
    if fast:
        return btm2_fine_responses([geom], c, step, duration, [t_offset])[0]
    m0, s_edges = _fine_edges(geom, c, step, duration, t_offset)
    return m0, btm2_bin_integrals(geom, s_edges, c)


def btm2_fine_responses(geoms, c: float, step: float, duration: float, t_offsets=None):
    """:func:`btm2_fine_response` of several geometries, evaluated together.

    The rules are sized for the grid step (see the module docstring): the rendered
    (band-limited) response stays within ~3e-5 of its peak of the full-accuracy one
    (tests/test_btm2.py pins 1e-3). All the geometries are evaluated in one
    vectorised pass, which is where most of the speed comes from; each one's result
    is independent of the others in the batch, bit for bit.

    Parameters
    ----------
    geoms : sequence of EdgePairGeometry
    c, step, duration
        As :func:`btm2_fine_response`.
    t_offsets : sequence of float, optional
        Emission time of each geometry's path, seconds (default 0).

    Returns
    -------
    list of (m0, values)
    """
    geoms = list(geoms)
    if not geoms:
        return []
    if t_offsets is None:
        t_offsets = [0.0] * len(geoms)
    # (arrays per path rather than one 2-D array: small blocks are cheaper to allocate)
    firsts, edges = zip(
        *(_fine_edges(g, c, step, duration, t) for g, t in zip(geoms, t_offsets, strict=True)),
        strict=True,
    )
    live = [i for i, e in enumerate(edges) if e[-1] > 0]
    vals = [np.zeros(len(e) - 1) for e in edges]
    for start in range(0, len(live), _BATCH):  # bounded memory for any number of paths
        chunk = live[start : start + _BATCH]
        batch = _fast_batch([geoms[i] for i in chunk], [edges[i] for i in chunk], c, step)
        for i, v in zip(chunk, batch, strict=True):
            vals[i] = v
    return list(zip(firsts, vals, strict=True))


def btm2_transfer_function(
    geom: EdgePairGeometry,
    freqs,
    c: float,
    duration: float = 0.05,
    step: float = 2e-6,
    relative_to_onset: bool = True,
) -> np.ndarray:
    """Transfer function of the second-order response, by a Fourier sum of its bins.

    Parameters
    ----------
    geom : EdgePairGeometry
    freqs : (F,) array
        Frequencies, Hz.
    c : float
        Speed of sound, m/s.
    duration : float
        Length of the response integrated, seconds.
    step : float
        Bin width, seconds.
    relative_to_onset : bool
        If True the onset delay e^{-j w tau0} is removed.

    Returns
    -------
    numpy.ndarray
        ``(F,)`` complex, 1/m, H(f) = int h2(t) e^{-j 2 pi f t} dt.
    """
    s_edges = transfer_bin_edges(step, duration)
    vals = btm2_bin_integrals(geom, s_edges, c)
    delay = 0.0 if relative_to_onset else geom.onset_distance() / c
    return bins_to_transfer(s_edges, vals, freqs, delay)
