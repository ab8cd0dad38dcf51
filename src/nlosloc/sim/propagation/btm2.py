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

All functions are pure; lengths in metres, times in seconds, angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import legendre as npleg

from nlosloc.sim.propagation.btm import WedgeGeometryError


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


def _wrap(x):
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def _beta_constants(nu: float, phis) -> tuple[np.ndarray, np.ndarray, float]:
    """Numerators sin(nu phi) and denominator constants 2 sin^2(nu phi / 2) of the beta sum.

    Terms with the same denominator (a point on a face pairs them up) are merged by adding
    their numerators. Also returns the smallest nonzero |nu phi| mod 2 pi.
    """
    eps = _wrap(nu * np.asarray(phis, dtype=float))
    sin_eps = np.sin(eps)
    two_sin2 = 2.0 * np.sin(0.5 * eps) ** 2
    live = np.abs(sin_eps) > 0.0
    eps_min = float(np.min(np.abs(eps[live]))) if live.any() else np.pi
    dens: list[float] = []
    nums: list[float] = []
    for se, ts in zip(sin_eps[live], two_sin2[live], strict=True):
        hit = [i for i, t in enumerate(dens) if abs(t - ts) <= 1e-15 * max(t, ts, 1e-300)]
        if hit:
            nums[hit[0]] += float(se)
        else:
            dens.append(float(ts))
            nums.append(float(se))
    return np.array(nums), np.array(dens), eps_min


def _beta(x, nu: float, sin_eps, two_sin2):
    """beta(eta) from x = sinh(eta / 2) (any shape).

    cosh(nu eta) - cos(nu phi) = 2 sinh^2(nu eta / 2) + 2 sin^2(nu phi / 2), without
    cancellation near eta = 0 [Svensson et al. 1999, eq. 5].
    """
    sh2 = 2.0 * np.sinh(nu * np.arcsinh(x)) ** 2
    out = np.zeros_like(sh2)
    for se, ts in zip(sin_eps, two_sin2, strict=True):
        if se != 0.0:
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


def _frame(geom: EdgePairGeometry) -> _Frame:
    """Stationary point, segment data, whitening and the eta = 0 lines of a geometry."""
    rs, d, rr = geom.r_s, geom.r_12, geom.r_r
    a_len = np.array([rs, d, rr])
    slope = geom.dz / geom.plan_length  # dz / L, the same on all three legs
    delta_star = a_len * slope
    len_star = a_len * np.sqrt(1.0 + slope * slope)
    # m: z1 - zS, e: z2 - z1, l: zR - z2
    grad = np.array([[1.0, 0.0], [-1.0, 1.0], [0.0, -1.0]])
    # Hessian of c tau at the stationary point: sum_i A_i^2 / len_i^3 g_i g_i^T
    curv = a_len**2 / len_star**3
    hess = (grad.T * curv) @ grad
    lam, vec = np.linalg.eigh(hess)
    w = vec / np.sqrt(lam)[None, :]  # W^T H W = I
    return _Frame(
        a_len=a_len,
        delta_star=delta_star,
        len_star=len_star,
        grad=grad,
        w=w,
        det_w=float(abs(np.linalg.det(w))),
        n1=np.array([-(rs + d), rs]),
        n2=np.array([rr, -(d + rr)]),
    )


@lru_cache(maxsize=16)
def _gauss_legendre(n: int):
    """Gauss–Legendre nodes and weights on [-1, 1] (cached)."""
    return npleg.leggauss(n)


def _phi_rule(
    geom: EdgePairGeometry,
    fr: _Frame,
    rho_max: float,
    n_gl: int = 6,
    ratio: float = 4.0,
    resolve: float = 8.0,
):
    """Quadrature nodes and weights in phi over [0, 2 pi), refined toward the features.

    Breakpoints: the four directions of the lines eta1 = 0 and eta2 = 0 (where a
    beta term near a zone boundary is a narrow Lorentzian) and the six directions
    along which one leg's height change is constant (m, e or l stays near its
    minimum; with close edges the e-directions carry the response). Each half
    arc is split into panels shrinking geometrically toward its breakpoint,
    down to a fraction of the feature's angular width at ``rho_max``.

    Returns
    -------
    phi, weight : (P,) arrays
    """
    slope = geom.dz / geom.plan_length
    root = np.sqrt(1.0 + slope * slope)
    feats: list[tuple[float, float]] = []  # (direction, angular width at rho_max)
    for nvec, nu, phis, scale in (
        (fr.n1, geom.nu1, geom.phis1(), geom.r_s * geom.r_12),
        (fr.n2, geom.nu2, geom.phis2(), geom.r_12 * geom.r_r),
    ):
        _, _, eps_min = _beta_constants(nu, phis)
        eta_w = 2.0 * abs(np.sin(0.5 * eps_min)) / nu  # half width of the Lorentzian in eta
        wn = fr.w.T @ nvec
        wnorm = float(np.hypot(*wn))
        ang = float(np.arctan2(wn[0], -wn[1]))  # direction perpendicular to W^T n
        width = eta_w * scale * root / (wnorm * rho_max)
        feats += [(ang, width), (ang + np.pi, width)]
    for i in range(3):
        wg = fr.w.T @ fr.grad[i]
        wnorm = float(np.hypot(*wg))
        ang = float(np.arctan2(wg[0], -wg[1]))
        width = fr.a_len[i] / (wnorm * rho_max)
        feats += [(ang, width), (ang + np.pi, width)]
    dirs = np.mod(np.array([f[0] for f in feats]), 2.0 * np.pi)
    widths = np.array([f[1] for f in feats])
    order = np.argsort(dirs)
    dirs, widths = dirs[order], widths[order]
    # merge coincident breakpoints, keeping the narrowest feature
    keep_d: list[float] = []
    keep_w: list[float] = []
    for dd, ww in zip(dirs, widths, strict=True):
        if keep_d and dd - keep_d[-1] < 1e-9:
            keep_w[-1] = min(keep_w[-1], ww)
        else:
            keep_d.append(float(dd))
            keep_w.append(float(ww))
    if len(keep_d) > 1 and keep_d[0] + 2.0 * np.pi - keep_d[-1] < 1e-9:
        keep_w[0] = min(keep_w[0], keep_w.pop())
        keep_d.pop()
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


def _level(fr: _Frame, k, rho):
    """The level function c (tau - tau0) and its derivative along rays, stable near rho = 0.

    With x_i = delta*_i + rho k_i and len_i = sqrt(A_i^2 + x_i^2), the terms linear in
    rho cancel exactly (sum_i k_i delta*_i / len*_i = 0 since sum_i g_i = 0), leaving

        len_i - len*_i - (lin.) = rho^2 k_i^2 / (len_i + len*_i)
                                  (1 - delta*_i (x_i + delta*_i) / (len*_i (len_i + len*_i)))
        d len_i / d rho - (const.) = k_i (rho k_i / len_i
                                          - delta*_i (len_i - len*_i) / (len_i len*_i))

    Parameters
    ----------
    k : (P, 3) array
    rho : (P, N) array

    Returns
    -------
    f, fp : (P, N) arrays, metres and metres per unit rho.
    """
    f = np.zeros_like(rho)
    fp = np.zeros_like(rho)
    for i in range(3):
        a2, ds, ls = fr.a_len[i] ** 2, fr.delta_star[i], fr.len_star[i]
        ki = k[:, i : i + 1]
        rk = rho * ki
        if ds == 0.0:  # source and receiver at one height: len* = A, x = rho k
            ln = np.sqrt(a2 + rk * rk)
            f += rk * rk / (ln + ls)
            fp += ki * rk / ln
            continue
        x = ds + rk
        ln = np.sqrt(a2 + x * x)
        sm = ln + ls
        xs = x + ds
        f += rk * rk / sm * (1.0 - ds * xs / (ls * sm))
        fp += ki * (rk / ln - (ds / ls) * rk * xs / (sm * ln))
    return f, fp


def _solve_rho(fr: _Frame, k, cs):
    """Radius rho on each ray where c (tau - tau0) = cs, by Newton's method.

    c tau is convex along every ray from its minimum, so Newton's iterates
    converge monotonically after the first step.

    Parameters
    ----------
    k : (P, 3) array
        d(height change of leg i)/d rho along each ray.
    cs : (N,) array
        c s, metres (>= 0).

    Returns
    -------
    rho, fp : (P, N) arrays
        The root and d(m + e + l)/d rho there.
    """
    kabs = np.abs(k).sum(axis=1)[:, None]  # asymptotic slope
    a = kabs**2
    target = cs[None, :]
    # Newton on H(f) = sqrt(f (f + 2a)), a = K^2: for the model level function
    # sqrt(a^2 + K^2 rho^2) - a (curvature 1 at the minimum, slope K far out) H = K rho,
    # so H is close to linear in rho both near the onset and in the tail.
    h_target = np.sqrt(target * (target + 2.0 * a))
    rho = h_target / kabs
    for _ in range(40):
        f, fp = _level(fr, k, rho)
        h = np.sqrt(f * (f + 2.0 * a))
        hp = (f + a) * fp / np.maximum(h, 1e-300)
        step = (h - h_target) / np.where(hp > 0, hp, np.inf)
        rho = np.clip(rho - step, 0.5 * rho, 2.0 * rho)
        if np.all(np.abs(step) <= 1e-11 * rho):
            break
    return rho, fp


def btm2_response(geom: EdgePairGeometry, s, c: float, rho_max: float | None = None, n_gl: int = 6):
    """The second-order impulse response h2(tau0 + s), eq. (2).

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
    dirs = fr.w @ np.stack([np.cos(phi), np.sin(phi)])  # (2, P): zeta per unit rho
    k = (fr.grad @ dirs).T  # (P, 3)
    rho, dlen = _solve_rho(fr, k, cs)
    x = fr.delta_star[None, :, None] + rho[:, None, :] * k[:, :, None]  # (P, 3, N) heights
    ln = np.sqrt((fr.a_len**2)[None, :, None] + x * x)
    m, e, l_ = ln[:, 0], ln[:, 1], ln[:, 2]
    a, b, cc = x[:, 0], x[:, 1], x[:, 2]
    rs, d, rr = fr.a_len
    # sinh(eta/2) from the exact identities
    #   cosh(eta1) - 1 = (r_S b - a r_12)^2 / (r_S r_12 (m e + a b + r_S r_12))
    #   cosh(eta2) - 1 = (r_12 c - r_R b)^2 / (r_12 r_R (e l + b c + r_12 r_R))
    # with a = z1 - zS, b = z2 - z1, c = zR - z2; the numerators are n_i . zeta.
    q1 = (fr.n1 @ dirs)[:, None] * rho
    q2 = (fr.n2 @ dirs)[:, None] * rho
    x1 = q1 / np.sqrt(2.0 * rs * d * (m * e + a * b + rs * d))
    x2 = q2 / np.sqrt(2.0 * d * rr * (e * l_ + b * cc + d * rr))
    se1, ts1, _ = _beta_constants(geom.nu1, geom.phis1())
    se2, ts2, _ = _beta_constants(geom.nu2, geom.phis2())
    beta1 = _beta(x1, geom.nu1, se1, ts1)
    beta2 = _beta(x2, geom.nu2, se2, ts2)
    integrand = beta1 * beta2 / (m * e * l_) * (c * rho / np.maximum(dlen, 1e-300))
    # at s = 0 the ratio rho / dlen -> 1 (whitened curvature 1)
    integrand = np.where(rho > 0, integrand, beta1 * beta2 / (m * e * l_) * c)
    return geom.prefactor() * fr.det_w * (wphi @ integrand)


def _rho_scale(fr: _Frame, cs_max: float) -> float:
    """Largest whitened radius of the level curve c (tau - tau0) = cs_max, metres^(1/2)."""
    phi = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    k = (fr.grad @ (fr.w @ np.stack([np.cos(phi), np.sin(phi)]))).T
    rho, _ = _solve_rho(fr, k, np.array([max(cs_max, 1e-300)]))
    return float(rho.max())


def _u_panels(u_max: float, u_min_rel: float = 1e-5, ratio: float = 2.5) -> np.ndarray:
    """Panel edges in u = sqrt(s): [0, u_min], then geometric up to u_max."""
    u_min = u_max * u_min_rel
    n = int(np.ceil(np.log(u_max / u_min) / np.log(ratio)))
    return np.concatenate([[0.0], u_min * ratio ** np.arange(n), [u_max]])


def btm2_bin_integrals(
    geom: EdgePairGeometry, s_edges, c: float, n_u: int = 8, n_gl: int = 6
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
        Gauss–Legendre nodes per u panel.
    n_gl : int
        Gauss–Legendre nodes per phi panel.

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
    u_edges = np.sqrt(s_edges)
    cuts = _u_panels(float(u_edges[-1]))
    x, wq = _gauss_legendre(n_u)
    lo, hi = cuts[:-1], cuts[1:]
    mid, rad = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = mid[:, None] + rad[:, None] * x[None, :]  # (Q, n_u)
    fr = _frame(geom)
    rho_max = _rho_scale(fr, c * float(s_edges[-1]))
    g = 2.0 * u * btm2_response(geom, (u * u).ravel(), c, rho_max, n_gl).reshape(u.shape)
    # Legendre coefficients of the interpolant on each panel (exact discrete transform)
    deg = np.arange(n_u)
    vander = npleg.legvander(x, n_u - 1)  # (n_u, n_u): P_k(x_j)
    coef = (g * wq[None, :]) @ vander * ((2 * deg + 1) / 2.0)[None, :]  # (Q, n_u)
    # antiderivative in x from -1, times the half width
    anti = np.stack([npleg.legint(cf, lbnd=-1) for cf in coef]) * rad[:, None]  # (Q, n_u + 1)
    panel_total = np.array([npleg.legval(1.0, a) for a in anti])
    before = np.concatenate([[0.0], np.cumsum(panel_total)])
    idx = np.clip(np.searchsorted(cuts, u_edges, side="right") - 1, 0, len(lo) - 1)
    xe = np.clip((u_edges - mid[idx]) / rad[idx], -1.0, 1.0)
    cum = before[idx] + np.einsum("ij,ij->i", anti[idx], npleg.legvander(xe, n_u))
    return np.diff(cum)


def btm2_fine_response(
    geom: EdgePairGeometry,
    c: float,
    step: float,
    duration: float,
    t_offset: float = 0.0,
):
    """Second-order response integrated over the bins of a uniform fine time grid.

    Same grid convention as :func:`nlosloc.sim.propagation.btm.btm_fine_response`:
    grid point m stands for the bin ``[(m - 1/2) step, (m + 1/2) step)`` of
    absolute time (emission at ``t_offset``); the first bin starts at the onset.

    Returns
    -------
    m0 : int
        Fine-grid index of the first bin (the one holding the onset).
    values : (M,) array
        Bin integrals, 1/m.
    """
    tau0 = t_offset + geom.onset_distance() / c
    m0 = int(np.floor(tau0 / step + 0.5))
    n_bins = max(int(np.ceil(duration / step)), 1)
    upper = (m0 + 0.5 + np.arange(n_bins)) * step - tau0
    s_edges = np.concatenate([[0.0], np.maximum(upper, 0.0)])
    return m0, btm2_bin_integrals(geom, s_edges, c)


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
    freqs = np.asarray(freqs, dtype=float)
    n = max(int(np.ceil(duration / step)), 1)
    # the first bin split geometrically toward the onset, where h2 may vary on fine
    # scales (near a zone boundary it approaches half a first-order 1/sqrt(s) wave)
    first = step * np.geomspace(1e-8, 1.0, 40)
    s_edges = np.concatenate([[0.0], first, step * np.arange(2, n + 1)])
    vals = btm2_bin_integrals(geom, s_edges, c)
    t = (0.5 * (np.sqrt(s_edges[:-1]) + np.sqrt(s_edges[1:]))) ** 2
    if not relative_to_onset:
        t = t + geom.onset_distance() / c
    return np.exp(-2j * np.pi * freqs[:, None] * t[None, :]) @ vals
