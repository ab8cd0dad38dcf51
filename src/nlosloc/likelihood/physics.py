"""The physics likelihood: every cell scored on the paths it would send to the array.

Beyond the published method. For a candidate target at cell x, with A the
array centre, E the diffraction point (the occluding edge the first arrival
came by) and each perceived wall w (A'_w the array mirrored in it):

* the first arrival must be a diffraction: x lies in the region E hides from A
  (turned past the line of sight A -> E toward the hidden side by
  psi(x) in (0, psi_max)); cells in plain view get no support;
* the diffraction path is L_d(x) = |x - E| + |E - A|;
* a reflection off w is L_r(x) = |x - A'_w|, arriving from the point P_w(x)
  where x -> A'_w crosses w, i.e. from the direction of P_w(x) seen from A;
* the other predicted paths: off a wall and then through the edge (from the
  cell's image x'_w, arriving from the edge's direction), through the edge
  and then off a wall (the same from every cell), and second-order speculars
  x -> w1 -> w2 -> A (through A mirrored twice; in a corridor often the
  strongest later arrival, being undiffracted);
* each later arrival j is scored against every predicted path on the
  time difference t_j - t_1 = (L_r - L_d) / c (no emission time needed) and
  on its direction; the best assignment counts, with a floor for arrivals no
  path explains (the strongest later arrival is not always the specular);
* the measured diffraction loss (eq. 5, band average: the strongest later
  arrival over the first) is compared with what BTM predicts for the cell, by
  the path that explains that arrival: for a specular,
  M_r - M_d = loss_BTM(psi, L) - 20 log10(L_r / L_d) - K(x), with
  loss_BTM = -20 log10(|H_BTM| (r_S + r_R)) averaged over the band and K the
  knife-edge weakening of a reflection whose last leg passes near the same
  edge (walls otherwise taken lossless, as in the paper); for a wall then the
  edge, loss_BTM(x) - loss_BTM(x'_w) - 20 log10(L_d(x'_w) / L_d(x));
* a wall's end seen from one side only may be a thin end or a thick wall's
  (or an L's) right-angle corner whose other face is out of sight: the loss
  cue is marginalised over the two (:func:`wedge_hypotheses`), with the
  corner's weight learnt over the session's events.

Deep in the shadow the time difference barely changes along the reflection
ray; the loss cue and a second viewpoint (the robot moving) carry the range.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nlosloc.configfile import ConfigError, require_finite, require_positive
from nlosloc.likelihood.losstable import tabulated_loss
from nlosloc.perception.wedge import Wedge


@dataclass(frozen=True)
class PhysicsConfig:
    """Uncertainties of the physics likelihood.

    Attributes
    ----------
    sigma_time : float
        Of a measured arrival-time difference, s (two onsets of ~2 samples each,
        and the diffracted pulse's reshaping, which wave physics shows to delay
        its peak by tens of microseconds).
    sigma_azimuth : float
        Of a reflection's direction, rad.
    azimuth_outlier : float
        Weight of the outlier part of the direction model (a direction far off
        still matches at this fraction when the time difference does).
    sigma_loss : float
        Of the measured diffraction loss, dB (spectral estimates of single
        arrivals scatter by a few dB).
    floor : float
        Likelihood of cells no observation supports (keeps the belief alive).
    unexplained : float
        Likelihood of a cell from which no predicted path explains any later arrival.
    wall_margin : float
        Metres beyond a perceived wall's ends that still reflect (walls are
        seen only in part), except at the diffraction edge, where the wall ends.
    behind_edge_scale : float
        Half-normal scale of the distance behind the edge, m (a weak prior).
    edge_wall_max_db : float
        An arrival this much stronger than the first (dB) is not the diffracted
        wave reflected off a wall (whose level is at most the first's, less the
        reflection and the longer path, plus a margin for overlapping arrivals).
    specular2_min_db : float
        An arrival weaker than the first by more than this (dB) is not a
        second-order specular: that path is not diffracted, so it loses to the
        first arrival at most its extra spreading and two reflections, against
        the diffraction's 6 dB or more (a margin for overlapping arrivals).
    """

    sigma_time: float = 1.0e-4
    sigma_azimuth: float = np.deg2rad(2.0)
    azimuth_outlier: float = 0.1
    sigma_loss: float = 3.0
    floor: float = 1e-4
    unexplained: float = 1e-3
    wall_margin: float = 2.0
    behind_edge_scale: float = 6.0
    edge_wall_max_db: float = 6.0
    specular2_min_db: float = -6.0

    def __post_init__(self):
        require_positive(self, "sigma_time", "sigma_azimuth", "sigma_loss", "floor")
        require_positive(self, "unexplained", "behind_edge_scale")
        require_finite(self, "azimuth_outlier", "wall_margin", "edge_wall_max_db")
        require_finite(self, "specular2_min_db")
        if not self.floor < 1 or not 0 <= self.azimuth_outlier < 1:
            raise ConfigError("floor and azimuth_outlier: expected values in [0, 1)")


def nlos_angle(edge: Wedge, b0: float, x, y):
    """How far each point lies past the shadow boundary, about the edge, rad.

    ``b0`` is the bearing of the edge from the array (the boundary's
    direction); positive toward the hidden side (``edge.side``), in [-pi, pi).
    """
    E = edge.point
    return edge.side * ((np.arctan2(y - E[1], x - E[0]) - b0 + np.pi) % (2 * np.pi) - np.pi)


def receiver_angle(origin, edge: Wedge) -> tuple[float, float]:
    """The array's angle about the edge from the far face, and the largest NLOS angle.

    Returns
    -------
    theta_r : float
        rad, in (pi, theta_W) for an array that sees past the edge.
    psi_max : float
        Largest angle behind the shadow boundary before the far face, rad.
    """
    v = np.asarray(origin, float) - edge.point
    u = edge.solid_direction / np.hypot(*edge.solid_direction)
    alpha = float(np.arccos(np.clip(v @ u / np.hypot(*v), -1, 1)))  # from the solid's axis
    half_solid = 0.5 * (2 * np.pi - edge.wedge_angle)
    theta_r = edge.wedge_angle - (alpha - half_solid)
    return theta_r, max(theta_r - np.pi, 1e-3)


@lru_cache(maxsize=1)
def knife_edge_table(step: float = 0.002, limit: float = 40.0):
    """Fresnel knife-edge loss -20 log10 |F(nu)|, dB, tabulated over nu in [-limit, limit].

    F(nu) = (1 + j)/2 [(1/2 - C(nu)) - j (1/2 - S(nu))] (C, S the Fresnel
    integrals); interpolated linearly, the table is within 1e-3 dB of the
    integrals (``tests/test_physics_paths.py``); beyond the limit the end values
    hold (0 dB lit, over 40 dB deep in the shadow, where the loss is clipped
    at 30 dB anyway).
    """
    from scipy.special import fresnel

    nus = np.arange(-limit, limit + step / 2, step)
    s_, c_ = fresnel(nus)
    amp = np.abs(0.5 * (1 + 1j) * ((0.5 - c_) - 1j * (0.5 - s_)))
    return nus, -20.0 * np.log10(np.maximum(amp, 1e-6))


@lru_cache(maxsize=16)
def _band_mean_knife_loss(ratios: tuple):
    """The knife-edge loss averaged over frequencies ``f_0 * ratios``, against nu(f_0).

    nu(f) = nu(f_0) sqrt(f / f_0), so the band's mean loss is a function of
    nu(f_0) alone: tabulated on [-4, 4] every 0.002 (the table's step; rows of
    increasing nu, which np.interp walks fastest), once per band shape.
    Returns ``(nu_0 grid, mean loss dB)``.
    """
    nus, loss = knife_edge_table()
    grid = np.linspace(-4.0, 4.0, 4001)
    scale = np.sqrt(np.asarray(ratios, float))
    mean = np.interp(scale[:, None] * grid[None, :], nus, loss).mean(axis=0)
    for a in (grid, mean):
        a.flags.writeable = False
    return grid, mean


def _knife_edge_db(px, py, X, Y, edge: Wedge, freqs, c: float, mask):
    """How much the edge weakens a reflection whose last leg passes near it, dB (>= 0).

    The leg from the reflection point P to the cell x passes the edge E with a
    path excess Delta = |P - E| + |E - x| - |P - x|; the Fresnel knife-edge
    parameter is nu = +-sqrt(4 Delta / lambda) (positive when the wall blocks
    the leg). The reflected wave keeps |F(nu)| of its amplitude, with
    F(nu) = (1 + j)/2 [(1/2 - C(nu)) - j (1/2 - S(nu))] (C, S the Fresnel
    integrals): 1 well clear of the edge, 1/2 grazing it, 0 deep behind.
    Averaged in dB over ``freqs``. Only cells in ``mask`` are computed.
    """
    out = np.zeros(X.shape)
    if not mask.any():
        return out
    P = np.stack([px[mask], py[mask]], axis=-1)
    x = np.stack([X[mask], Y[mask]], axis=-1)
    E = edge.point
    leg = x - P
    delta = np.hypot(*(E - P).T) + np.hypot(*(x - E).T) - np.hypot(*leg.T)
    # the wall from E along u crosses the leg's line when it heads toward it
    d_e = leg[:, 0] * (E[1] - P[:, 1]) - leg[:, 1] * (E[0] - P[:, 0])
    d_u = leg[:, 0] * edge.solid_direction[1] - leg[:, 1] * edge.solid_direction[0]
    sign = np.where(np.sign(d_e) == np.sign(d_u), -1.0, 1.0)
    # well clear of the edge (|nu| > 4 at the lowest frequency) the wave is whole (lit) or
    # gone (shadow, taken as 30 dB down); only legs near the edge need the Fresnel integrals
    nu_min = np.sqrt(np.maximum(4.0 * delta * freqs[0] / c, 0.0))
    db = np.where(sign > 0, 30.0, 0.0)
    near = nu_min < 4.0
    if near.any():
        grid, mean = _band_mean_knife_loss(tuple(float(f / freqs[0]) for f in freqs))
        db[near] = np.minimum(np.interp(sign[near] * nu_min[near], grid, mean), 30.0)
    out[mask] = db
    return out


def crosses_walls(px, py, qx, qy, walls, tol: float = 0.1) -> np.ndarray:
    """Whether each segment p -> q crosses one of ``walls`` (a proper crossing), bool.

    A leg of a predicted path that crosses a perceived wall is blocked.
    Crossings within ``tol`` metres of either end do not count, so a leg may
    start or end on a wall (its reflection point) or at the edge, whose
    perceived position and wall ends scatter by centimetres.

    Parameters
    ----------
    px, py, qx, qy : arrays of one shape (or scalars)
        Ends of the legs, m.
    walls : list of Segment
        ``p0``, ``p1`` (m).
    tol : float
        m.
    """
    dx, dy = np.subtract(qx, px), np.subtract(qy, py)
    eps = tol / np.maximum(np.hypot(dx, dy), 1e-9)
    out = np.zeros(np.broadcast(px, py, qx, qy).shape, dtype=bool)
    for w in walls:
        ex, ey = w.p1[0] - w.p0[0], w.p1[1] - w.p0[1]
        den = dx * ey - dy * ex
        ax, ay = w.p0[0] - px, w.p0[1] - py
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax * ey - ay * ex) / den
            u = (ax * dy - ay * dx) / den
        out |= (t > eps) & (t < 1 - eps) & (u > 0) & (u < 1)
    return out


def _mirror(p, w) -> np.ndarray:
    """Point ``p`` (2,) mirrored in the line of wall ``w``."""
    p = np.asarray(p, float)
    return p - 2.0 * ((p - w.p0) @ w.normal) * w.normal


def _margins(w, E, cfg) -> tuple[float, float]:
    """How far wall ``w`` may reach past its ends ``p0``, ``p1``, m.

    Walls are seen only in part: they may reach ``cfg.wall_margin`` beyond what
    was seen, except at an end that is the diffraction edge ``E`` itself (there
    the wall really ends).
    """
    m0 = 0.0 if np.hypot(*(w.p0 - E)) < 0.1 else cfg.wall_margin
    m1 = 0.0 if np.hypot(*(w.p1 - E)) < 0.1 else cfg.wall_margin
    return m0, m1


def _crossing(w, E, cfg, px0, py0, qx, qy):
    """Where segments p -> q cross the line of wall ``w``, and whether on it (:func:`_margins`)."""
    n = w.normal
    m0, m1 = _margins(w, E, cfg)
    dx, dy = qx - px0, qy - py0
    den = n[0] * dx + n[1] * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = (n @ w.p0 - (n[0] * px0 + n[1] * py0)) / den
    hx, hy = px0 + tau * dx, py0 + tau * dy
    u = (hx - w.p0[0]) * w.direction[0] + (hy - w.p0[1]) * w.direction[1]
    ok = (tau > 0) & (tau < 1) & (u > -m0) & (u < w.length + m1)
    return hx, hy, ok


def _from_wall(A, w, E, cfg, azimuth: float) -> bool:
    """Whether a direction from ``A`` (rad) meets wall ``w`` (with its margins), within 3 sigma."""
    m0, m1 = _margins(w, E, cfg)
    q0, q1 = w.p0 - m0 * w.direction, w.p1 + m1 * w.direction
    a0, a1 = np.arctan2(*(q0 - A)[::-1]), np.arctan2(*(q1 - A)[::-1])
    # the arc from a0 to a1 that the wall spans (under pi: A sees the wall from one side)
    span = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
    off = (azimuth - a0 + np.pi) % (2 * np.pi) - np.pi
    tol = 3.0 * cfg.sigma_azimuth
    lo, hi = (0.0, span) if span >= 0 else (span, 0.0)
    return bool(lo - tol <= off <= hi + tol)


def _second_order_paths(w1, w2, A, E, X, Y, l_d, c, cfg, others, dts):
    """The specular path x -> w1 -> w2 -> A, predicted for the cells it could explain.

    Through the array mirrored in w2 and then in w1 (A''): L = |x - A''|
    (Borish's image sources). Only the cells whose delay after the diffraction
    lies within 6 sigma of one of the measured ``dts`` (s) are checked for
    validity (both reflection points on their walls, no leg crossing one of
    ``others``); the rest are invalid. Returns the entries of
    :func:`_wall_paths`' form, or none when the walls cannot form such a path.
    """
    a1 = _mirror(A, w2)
    a2 = _mirror(a1, w1)
    # the array in front of w2, its image in front of w1
    if (A - w2.p0) @ w2.normal <= 0 or (a1 - w1.p0) @ w1.normal <= 0:
        return []
    l_r = np.hypot(a2[0] - X, a2[1] - Y)
    dt = (l_r - l_d) / c
    near = np.zeros(X.shape, bool)
    for d in dts:
        near |= np.abs(dt - d) < 6.0 * cfg.sigma_time
    v = np.flatnonzero(near)
    if len(v) == 0:
        return []
    x, y = X[v], Y[v]
    p1x, p1y, ok = _crossing(w1, E, cfg, x, y, a2[0], a2[1])
    p2x, p2y, ok2 = _crossing(w2, E, cfg, p1x, p1y, a1[0], a1[1])
    ok &= ok2
    if others and ok.any():
        ok &= ~(
            crosses_walls(x, y, p1x, p1y, others)
            | crosses_walls(p1x, p1y, p2x, p2y, others)
            | crosses_walls(p2x, p2y, A[0], A[1], others)
        )
    valid = np.zeros(X.shape, bool)
    valid[v[ok]] = True
    az = np.zeros(X.shape)
    az[v] = np.arctan2(p2y - A[1], p2x - A[0])
    return [(dt, az, valid, ("specular", l_r, None, None), "specular-2")]


def _wall_paths(w, A, E, X, Y, r_s, l_d, c, cfg, others=()):
    """The paths that reflect once off wall ``w``, predicted for every cell.

    Each entry is (delay after the diffraction, direction of arrival, valid,
    loss model, kind); the loss model is what the arrival's level over the
    first one is predicted from (see :func:`_predicted_loss`), None for none:

    * specular x -> w -> A: through the array mirrored in the wall;
    * wall then edge, x -> w -> E -> A: through the cell mirrored in the wall,
      arriving from the edge's direction.

    * edge then wall, x -> E -> w -> A: its delay after the diffraction and its
      direction are the same from every cell, so it says nothing of where the
      target is; but it explains an arrival equally well from every cell, so
      that no cell is credited for explaining it by some other path (a cell
      next to the edge would explain it as a specular).

    A path is valid where it meets the wall within its (extended) extent and
    none of its legs crosses one of the ``others`` walls (as perceived). The
    specular entry's model is ``("specular", L_r, P_x, P_y)``, with its
    reflection point, from which the knife-edge term is computed later, on the
    cells that need it; the wall-then-edge entry's is ``("wall-edge", x'_x,
    x'_y)``, the cell's image, a source diffracted by the same edge.
    """
    n = w.normal
    out = []

    # specular: x -> A' (A mirrored) crosses the wall at P
    a_img = _mirror(A, w)
    px, py, valid = _crossing(w, E, cfg, X, Y, a_img[0], a_img[1])
    if others and valid.any():
        v = np.flatnonzero(valid)
        blocked = crosses_walls(X[v], Y[v], px[v], py[v], others) | crosses_walls(
            px[v], py[v], A[0], A[1], others
        )
        valid[v[blocked]] = False
    l_r = np.hypot(a_img[0] - X, a_img[1] - Y)
    az = np.arctan2(py - A[1], px - A[0])
    out.append(((l_r - l_d) / c, az, valid, ("specular", l_r, px, py), "specular"))
    # wall then edge: x' (x mirrored) -> E crosses the wall
    side = (X - w.p0[0]) * n[0] + (Y - w.p0[1]) * n[1]
    xi, yi = X - 2 * side * n[0], Y - 2 * side * n[1]
    hx, hy, ok2 = _crossing(w, E, cfg, xi, yi, np.full(X.shape, E[0]), np.full(X.shape, E[1]))
    ok2 &= side > 0
    if others and ok2.any():
        v = np.flatnonzero(ok2)
        blocked = crosses_walls(X[v], Y[v], hx[v], hy[v], others) | crosses_walls(
            hx[v], hy[v], E[0], E[1], others
        )
        ok2[v[blocked]] = False
    l_rd = np.hypot(E[0] - xi, E[1] - yi)
    out.append(
        (
            (l_rd - r_s) / c,
            float(np.arctan2(*(E - A)[::-1])),
            ok2,
            ("wall-edge", xi, yi),
            "wall-edge",
        )
    )
    # edge then wall: E -> A' crosses the wall at Q
    qx, qy, ok3 = _crossing(w, E, cfg, np.array(E[0]), np.array(E[1]), a_img[0], a_img[1])
    if ok3 and others:
        ok3 = not (crosses_walls(E[0], E[1], qx, qy, others) | crosses_walls(qx, qy, *A, others))
    if ok3 and (E - w.p0) @ n > 0:
        dt3 = (np.hypot(*(a_img - E)) - np.hypot(*(A - E))) / c
        az3 = float(np.arctan2(qy - A[1], qx - A[0]))
        out.append((dt3, az3, np.ones(X.shape, bool), None, "edge-wall"))
    return out


def wedge_hypotheses(edge: Wedge, origin) -> list[tuple[Wedge, float]]:
    """What the edge may be, with prior weights, for the diffraction tables.

    A corner the map shows (3 pi / 2) is taken as it is. A wall's end seen
    from one side only may be a thin end (2 pi) or the corner of a thick wall
    or of an L, whose other face the array cannot see: a right-angle corner
    whose hidden face turns from the seen one toward the hidden side. Each is
    given half the weight here; :func:`log_physics` takes the corner's weight
    (``nlosloc.localizer`` carries it from event to event by Bayes' rule on each
    hypothesis' evidence), and the loss cue is marginalised over them.
    """
    if abs(edge.wedge_angle - 2 * np.pi) > 1e-6:
        return [(edge, 1.0)]
    f = edge.solid_direction / np.hypot(*edge.solid_direction)
    A = np.asarray(origin, float)
    b0 = np.arctan2(*(edge.point - A)[::-1])
    best = None
    for sgn in (1.0, -1.0):
        h = np.array([-sgn * f[1], sgn * f[0]])  # f turned by +-90 degrees
        psi_h = nlos_angle(edge, b0, edge.point[0] + h[0], edge.point[1] + h[1])
        if best is None or psi_h > best[0]:
            best = (psi_h, h)
    u = f + best[1]
    corner = edge.with_angle(1.5 * np.pi, u)
    return [(edge, 0.5), (corner, 0.5)]


# the names of the hypotheses of :func:`wedge_hypotheses`, in its order
HYPOTHESES = ("thin", "corner")


def _loss_paths(entries, best_e, near_e, X, Y, edge, b0, l_d, freqs, c):
    """What each cell's level prediction rests on, whatever the edge turns out to be.

    The path is the one that explains the strongest later arrival best
    (``best_e``); where it predicts nothing (edge then wall, or wall then edge
    from an image on the lit side, which the tables do not hold), the
    first-order specular nearest in delay (``near_e``). Returns ``spec`` (dB,
    NaN where the path is no specular): 20 log10(L_r / L_d) + K, with K the
    knife-edge weakening of a first-order reflection whose last leg passes
    near the edge; and ``img_x``, ``img_y`` (m, NaN elsewhere): the cell's
    image, for a wall-then-edge path.
    """
    use = best_e.copy()
    img_x, img_y = np.full(X.shape, np.nan), np.full(X.shape, np.nan)
    for e_i in np.unique(best_e[best_e >= 0]).tolist():
        model, on = entries[e_i][3], best_e == e_i
        if model is None:
            use[on] = near_e[on]
        elif model[0] == "wall-edge":
            xi, yi = model[1][on], model[2][on]
            lit = nlos_angle(edge, b0, xi, yi) <= 0
            idx = np.flatnonzero(on)
            use[idx[lit]] = near_e[idx[lit]]
            img_x[idx[~lit]], img_y[idx[~lit]] = xi[~lit], yi[~lit]
    spec = np.full(X.shape, np.nan)
    for e_i in np.unique(use[use >= 0]).tolist():
        model, on = entries[e_i][3], use == e_i
        if model is None or model[0] != "specular":
            continue
        _, l_r, px, py = model
        knife = 0.0
        if px is not None:
            knife = _knife_edge_db(px, py, X, Y, edge, freqs, c, on)[on]
        spec[on] = 20 * np.log10(l_r[on] / l_d[on]) + knife
    return spec, img_x, img_y


def _predicted_loss(spec, img_x, img_y, psi, r_s, r_r, l_d, A, wedge, b0, band, c):
    """The level of the strongest later arrival over the first's, dB (NaN: none), for one wedge.

    The first arrival, diffracted, has level -20 log10 L_d - loss_BTM(x). The
    later one (``spec``, ``img_x``, ``img_y`` from :func:`_loss_paths`):

    * a specular of length L_r (walls taken lossless, as in the paper):
      M_r - M_d = loss_BTM(x) - 20 log10(L_r / L_d) - K;
    * wall then edge, diffracted by the same edge from the cell's image x':
      M_r - M_d = loss_BTM(x) - loss_BTM(x') - 20 log10(L_d(x') / L_d(x)).

    ``wedge`` is the edge as the BTM tables take it (its wedge angle and faces,
    see :func:`wedge_hypotheses`).
    """
    pred = np.full(psi.shape, np.nan)
    is_spec, is_img = np.isfinite(spec), np.isfinite(img_x)
    if not (is_spec.any() or is_img.any()):
        return pred
    theta_r, psi_max = receiver_angle(A, wedge)
    E = wedge.point
    if is_spec.any():
        pred[is_spec] = (
            tabulated_loss(psi[is_spec], r_s[is_spec], r_r, wedge.wedge_angle, theta_r, band, c)
            - spec[is_spec]
        )
    if is_img.any():
        idx = np.flatnonzero(is_img)
        xi, yi = img_x[idx], img_y[idx]
        psi_i = nlos_angle(wedge, b0, xi, yi)
        ok = psi_i < psi_max
        idx, xi, yi, psi_i = idx[ok], xi[ok], yi[ok], psi_i[ok]
        if len(idx):
            r_i = np.hypot(xi - E[0], yi - E[1])
            both = tabulated_loss(
                np.concatenate([psi[idx], psi_i]),
                np.concatenate([r_s[idx], r_i]),
                r_r,
                wedge.wedge_angle,
                theta_r,
                band,
                c,
            )
            loss_x, loss_i = both[: len(idx)], both[len(idx) :]
            pred[idx] = loss_x - loss_i - 20 * np.log10((r_i + r_r) / l_d[idx])
    return pred


def log_physics(
    xs,
    ys,
    origin,
    edge: Wedge,
    walls,
    first_onset: float,
    later,
    loss_db: float | None,
    band,
    c: float,
    cfg: PhysicsConfig | None = None,
    corner_weight: float = 0.5,
    parts: bool = False,
):
    """Log-likelihood of the physics model over the grid.

    Parameters
    ----------
    xs, ys : arrays
        Cell centres, m.
    origin : (2,) array
        Array centre, m.
    edge : Wedge
    walls : list of Segment
        Perceived walls (``p0``, ``p1``, ``normal``, ``direction``, ``length``).
    first_onset : float
        Onset of the first (diffracted) arrival, s.
    later : list of (onset, azimuth_map[, level_db])
        The later arrivals, s and rad, and optionally each one's peak level
        over the first arrival's, dB.
    loss_db : float or None
        Measured diffraction loss, band average, dB (None: not used).
    band : (f_lo, f_hi)
        Hz.
    c : float
        m/s.
    cfg : PhysicsConfig, optional
    corner_weight : float
        Prior weight, in [0, 1], of the corner hypothesis for a wall's end seen
        from one side (:func:`wedge_hypotheses`); the thin end gets the rest.
    parts : bool
        Also return the likelihood under each hypothesis alone.

    Returns
    -------
    (ny, nx) array
        With ``parts``, also a dict of the likelihood (linear, on the same scale
        as the returned one before its floor, ``(ny, nx)``) under each hypothesis
        alone, keyed by its name (``thin`` and ``corner`` for a wall end seen
        from one side, :data:`HYPOTHESES`; ``edge`` where the edge is known): the
        evidence for each, given a belief, is the belief's mean of it.
    """
    cfg = cfg or PhysicsConfig()
    A = np.asarray(origin, float)
    E = edge.point
    X, Y = np.meshgrid(xs, ys)
    # NLOS angle of each cell behind the shadow boundary (positive into the hidden side)
    b0 = np.arctan2(*(E - A)[::-1])
    psi = nlos_angle(edge, b0, X, Y)
    theta_r, psi_max = receiver_angle(A, edge)
    r_s = np.hypot(X - E[0], Y - E[1])
    r_r = float(np.hypot(*(E - A)))
    hidden = (psi > 0) & (psi < psi_max) & (r_s > 0.05)
    # only hidden cells can be supported: compute on them alone (1-D), the rest is the floor
    shape, keep = X.shape, hidden
    X, Y, psi, r_s = X[keep], Y[keep], psi[keep], r_s[keep]
    # the diffraction's own leg x -> E must be clear of the perceived walls, and the cell
    # out of the array's sight (behind a perceived wall or within a few cm of the edge's
    # line of sight, where the edge's own wall is seen to end)
    ok = ~crosses_walls(X, Y, E[0], E[1], walls) & (
        crosses_walls(A[0], A[1], X, Y, walls) | (psi < np.deg2rad(5.0))
    )
    # from here on only the cells that can hold the target (1-D)
    keep[keep] = ok
    X, Y, psi, r_s = X[ok], Y[ok], psi[ok], r_s[ok]
    hidden = np.ones(X.shape, dtype=bool)
    l_d = r_s + r_r

    freqs = np.linspace(band[0], band[1], 8)
    others = [[o for o in walls if o is not w] for w in walls]
    entries = [
        e
        for w, o in zip(walls, others, strict=True)
        for e in _wall_paths(w, A, E, X, Y, r_s, l_d, c, cfg, o)
    ]
    # second-order speculars x -> w1 -> w2 -> A (in a corridor often the strongest later
    # arrival: it is not diffracted), checked only where they could explain an arrival
    strong = [
        arrival
        for arrival in later
        if len(arrival) < 3 or arrival[2] is None or arrival[2] >= cfg.specular2_min_db
    ]
    for w2 in walls if strong else ():
        # such a path arrives from its last wall: only arrivals from that wall's direction
        dts = [a[0] - first_onset for a in strong if _from_wall(A, w2, E, cfg, a[1])]
        for w1 in walls if dts else ():
            if w1 is not w2:
                rest = [o for o in walls if o is not w1 and o is not w2]
                entries += _second_order_paths(w1, w2, A, E, X, Y, l_d, c, cfg, rest, dts)
    # the measured loss compares the first arrival with the strongest later one: its level
    # is predicted from the path that explains that arrival best (any arrival, when the
    # levels are not given)
    levels = [arrival[2] if len(arrival) > 2 else None for arrival in later]
    known = bool(later) and all(v is not None for v in levels)
    for_loss = {int(np.argmax(levels))} if known else set(range(len(later)))
    # each later arrival is assigned to the predicted path that explains it best (by
    # geometric consistency: time difference and direction), at the cost
    # ``unexplained`` when none does; the arrivals' factors multiply (the strongest later
    # arrival need not be the specular one)
    refl = np.ones(X.shape)
    best_s = np.zeros(X.shape)
    best_e = np.full(X.shape, -1)
    near_z = np.full(X.shape, np.inf)
    near_e = np.full(X.shape, -1)
    for j, arrival in enumerate(later):
        az_meas, level = arrival[1], levels[j]
        dt = arrival[0] - first_onset
        match = np.full(X.shape, cfg.unexplained)
        for e_i, (dt_pred, az_pred, valid, _, kind) in enumerate(entries):
            if kind == "edge-wall" and level is not None and level > cfg.edge_wall_max_db:
                # the diffracted wave reflected once is no stronger than the first
                # arrival: a much stronger arrival is not this path
                continue
            if kind == "specular-2" and level is not None and level < cfg.specular2_min_db:
                # nor is a much weaker one an undiffracted path
                continue
            z_t = (dt - np.broadcast_to(dt_pred, X.shape)) / cfg.sigma_time
            if j in for_loss and kind == "specular":
                # the first-order specular nearest in delay, for cells no path explains well
                nearer = valid & (np.abs(z_t) < near_z)
                near_z[nearer] = np.abs(z_t[nearer])
                near_e[nearer] = e_i
            # only cells within 6 sigma of the path's delay can match (1-D)
            i = np.flatnonzero(valid & (np.abs(z_t) < 6.0))
            if len(i) == 0:
                continue
            # direction errors have a heavy tail (arrivals overlapping in time bias the
            # direction map): a robust mixture keeps the time match's support
            a_p = np.broadcast_to(az_pred, X.shape)[i]
            d_az = np.angle(np.exp(1j * (a_p - az_meas))) / cfg.sigma_azimuth
            s = np.exp(-0.5 * z_t[i] ** 2) * (
                cfg.azimuth_outlier + (1 - cfg.azimuth_outlier) * np.exp(-0.5 * d_az**2)
            )
            match[i] = np.maximum(match[i], s)
            if j in for_loss:
                better = s > best_s[i]
                best_s[i] = np.maximum(best_s[i], s)
                best_e[i[better]] = e_i
        refl *= match

    like = np.where(hidden, refl * np.exp(-0.5 * (r_s / cfg.behind_edge_scale) ** 2), 0.0)
    # where no path explains the arrival, the loss is predicted for the first-order specular
    # nearest in delay
    fallback = (best_e < 0) & (near_e >= 0)
    best_e[fallback] = near_e[fallback]
    if loss_db is not None:
        # marginalised over what the edge may be (a thin end or a corner); under a corner
        # hypothesis the cells past its hidden face cannot hold the target
        spec, img_x, img_y = _loss_paths(entries, best_e, near_e, X, Y, edge, b0, l_d, freqs, c)
        hyps = wedge_hypotheses(edge, A)
        if len(hyps) > 1:
            w = float(np.clip(corner_weight, 0.0, 1.0))
            hyps = [(hyps[0][0], 1.0 - w), (hyps[1][0], w)]
        terms = []
        names = HYPOTHESES if len(hyps) > 1 else ("edge",)
        for name, (wedge, weight) in zip(names, hyps, strict=True):
            pred = _predicted_loss(spec, img_x, img_y, psi, r_s, r_r, l_d, A, wedge, b0, band, c)
            g = np.where(
                np.isfinite(pred), np.exp(-0.5 * ((loss_db - pred) / cfg.sigma_loss) ** 2), 1.0
            )
            terms.append((name, weight, np.where(psi < receiver_angle(A, wedge)[1], g, 0.0)))
        base = like
        like = base * sum(weight * g for _, weight, g in terms)
    else:
        base, terms = like, [("edge", 1.0, np.ones(X.shape))]
    # relative to the best-supported cell (what factors all cells share cancels)
    scale = 1.0 / like.max() if like.size and like.max() > 0 else 1.0
    out = np.zeros(shape)
    out[keep] = like * scale
    loglik = np.log(cfg.floor + (1.0 - cfg.floor) * out)
    if not parts:
        return loglik
    each = {}
    for name, _, g in terms:
        full = np.zeros(shape)
        full[keep] = base * g * scale
        each[name] = full
    return loglik, each
