"""The physics likelihood: every cell scored on the paths it would send to the array.

Beyond the published method. For a candidate target at cell x, with A the
array centre, E the diffraction point (the occluding edge the first arrival
came by) and each perceived wall w (A'_w the array mirrored in it):

* the first arrival must be a diffraction: x lies in the region E hides from A
  (turned past the line of sight A -> E toward the hidden side by
  psi(x) in (0, psi_max)), behind a perceived wall, or behind a wall's
  continuation beyond the camera's view (hidden with the probability q that the
  wall goes on), with its leg x -> E clear (across a continuation: 1 - q);
  cells in plain view get no support;
* the diffraction path is L_d(x) = |x - E| + |E - A|;
* a reflection off w is L_r(x) = |x - A'_w|, arriving from the point P_w(x)
  where x -> A'_w crosses w, i.e. from the direction of P_w(x) seen from A;
* the other predicted paths: off a wall and then through the edge (from the
  cell's image x'_w, arriving from the edge's direction), through the edge
  and then off a wall (the same from every cell), second-order speculars
  x -> w1 -> w2 -> A (through A mirrored twice; in a corridor often the
  strongest later arrival, being undiffracted), and the diffraction by each
  other perceived edge E2, x -> E2 -> A (a doorway's other jamb, a pillar's
  other side), from E2's direction where both legs are clear;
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

This module holds the settings and the model that combines the cues; the
predicted paths are in :mod:`.paths`, the level cue and the wedge hypotheses
in :mod:`.level`, the knife-edge term in :mod:`.knife`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.angles import wrap_angle
from nlosloc.configfile import ConfigError, require_finite, require_positive
from nlosloc.likelihood.level import HYPOTHESES, loss_paths, predicted_loss, wedge_hypotheses
from nlosloc.likelihood.paths import (
    PredictedPath,
    crosses_walls,
    from_wall,
    path_match,
    receiver_angle,
    second_order_paths,
    wall_paths,
)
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
    direction_outliers : float
        Fraction of the arrivals whose measured direction is an outlier, drawn
        uniformly over the circle (arrivals overlapping in time bias the
        direction map). Measured on the bench's arrivals, the share more than
        3 ``sigma_azimuth`` off is 0-11 % per suite; see :attr:`azimuth_floor`.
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
    unseen_wall : float
        Likelihood of an arrival explained by a wall not seen that meets the seen
        ones at right angles (:func:`~nlosloc.likelihood.firstpath.unseen_wall`;
        below a perceived path's match, which tells the time and direction too).
    sigma_wall_orientation : float
        Of that wall's angle to the seen walls' (modulo 90 degrees), rad.
    wall_outliers : float
        Fraction of the walls not seen, inferred from arrivals, that are not at
        right angles to the seen ones (their angle uniform over 90 degrees; see
        :attr:`orientation_floor`). Half: the inference is tried for every
        arrival no perceived path explains, among which floor and ceiling
        echoes, diffractions by edges not seen and higher-order paths, whose
        "wall" has any angle. (0.1 put the pra-reverb median at 2.73 m against
        2.41 m.)
    max_anchors : int
        Later arrivals (the earliest) each tried as the one whose wall reflection
        fixes the emission time, the first having come off a wall not seen
        (:mod:`~nlosloc.likelihood.firstpath`).
    wall_continues : float
        Probability that a perceived wall goes on past an end where the map has
        not seen free space (beyond the camera's view): a path that crosses such a
        continuation (:func:`~nlosloc.perception.unseen.wall_extensions`) is
        blocked with this probability, and a cell whose line of sight to the
        array crosses only a continuation is hidden with it (both models).
    specular2_min_db : float
        An arrival weaker than the first by more than this (dB) is not a
        second-order specular: that path is not diffracted, so it loses to the
        first arrival at most its extra spreading and two reflections, against
        the diffraction's 6 dB or more (a margin for overlapping arrivals).
    """

    sigma_time: float = 1.0e-4
    sigma_azimuth: float = np.deg2rad(2.0)
    direction_outliers: float = 0.1
    sigma_loss: float = 3.0
    floor: float = 1e-4
    unexplained: float = 1e-3
    wall_margin: float = 2.0
    behind_edge_scale: float = 6.0
    edge_wall_max_db: float = 6.0
    specular2_min_db: float = -6.0
    max_anchors: int = 3
    unseen_wall: float = 0.1
    sigma_wall_orientation: float = np.deg2rad(3.0)
    wall_outliers: float = 0.5
    wall_continues: float = 0.7

    def __post_init__(self):
        require_positive(self, "sigma_time", "sigma_azimuth", "sigma_loss", "floor")
        require_positive(self, "unexplained", "behind_edge_scale", "unseen_wall")
        require_positive(self, "sigma_wall_orientation")
        require_finite(self, "direction_outliers", "wall_outliers")
        require_finite(self, "wall_margin", "edge_wall_max_db")
        require_finite(self, "specular2_min_db")
        n = self.max_anchors
        if isinstance(n, bool) or not (isinstance(n, int) and n >= 0):
            raise ConfigError("max_anchors: expected a whole number >= 0")
        require_finite(self, "wall_continues")
        for name in ("floor", "direction_outliers", "wall_outliers", "wall_continues"):
            if not 0 <= getattr(self, name) < 1:
                raise ConfigError(
                    f"{name}: expected a value in [0, 1), got {getattr(self, name)!r}"
                )

    @property
    def azimuth_floor(self) -> float:
        """The direction model's outlier part relative to its inlier peak.

        A robust mixture (e.g. Bishop, *Pattern Recognition and Machine Learning*,
        2006, Sec. 2.3.7, a Gaussian and a broad component): with outlier share
        eps and the outliers uniform over 2 pi,

            p(d) = (1 - eps) N(d; 0, sigma) + eps / (2 pi),

        whose ratio to the inlier peak (1 - eps) / (sqrt(2 pi) sigma) is
        exp(-d^2 / 2 sigma^2) + eps / (1 - eps) * sigma / sqrt(2 pi): about 0.0015
        for eps = 0.1, sigma = 2 degrees.
        """
        eps = self.direction_outliers
        return eps / (1.0 - eps) * self.sigma_azimuth / np.sqrt(2.0 * np.pi)

    @property
    def orientation_floor(self) -> float:
        """The wall-orientation model's outlier part relative to its inlier peak.

        As :attr:`azimuth_floor`, the outliers uniform over 90 degrees:
        eps / (1 - eps) * sqrt(2 pi) sigma / (pi / 2).
        """
        eps = self.wall_outliers
        return eps / (1.0 - eps) * np.sqrt(2.0 * np.pi) * self.sigma_wall_orientation / (np.pi / 2)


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
    other_edges=(),
    extensions=(),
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
    other_edges : sequence of (2,) arrays
        The other perceived edges' points, m: a later arrival may be the sound
        diffracted by one of them (a doorway's other jamb, a pillar's other side).
    extensions : list of Segment
        The perceived walls' continuations beyond the camera's view
        (:func:`~nlosloc.perception.unseen.wall_extensions`): a cell whose line of
        sight to the array crosses one, and no perceived wall, is hidden with
        probability q = ``cfg.wall_continues``; a cell whose diffraction leg
        x -> E crosses one reaches the edge with 1 - q.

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
    # NLOS angle of each cell behind the shadow boundary (positive into the hidden side),
    # psi = atan2(s, c) with c, s the cell's coordinates along the boundary A -> E and
    # across it toward the hidden side; psi in (0, psi_max) (psi_max < pi) where s > 0
    # and c sin(psi_max) - s cos(psi_max) > 0, which needs no angle of every cell
    b0 = np.arctan2(*(E - A)[::-1])
    theta_r, psi_max = receiver_angle(A, edge)
    r_r = float(np.hypot(*(E - A)))
    vx, vy = X - E[0], Y - E[1]
    cb, sb = np.cos(b0), np.sin(b0)
    c_b, s_b = vx * cb + vy * sb, edge.side * (cb * vy - sb * vx)
    hidden = (s_b > 0) & (c_b * np.sin(psi_max) - s_b * np.cos(psi_max) > 0)
    hidden &= c_b**2 + s_b**2 > 0.05**2
    # only hidden cells can be supported: compute on them alone (1-D), the rest is the floor
    shape, keep = X.shape, hidden
    X, Y, c_b, s_b = X[keep], Y[keep], c_b[keep], s_b[keep]
    psi, r_s = np.arctan2(s_b, c_b), np.hypot(c_b, s_b)
    # the diffraction's own leg x -> E must be clear of the perceived walls, and the cell
    # out of the array's sight (behind a perceived wall or within a few cm of the edge's
    # line of sight, where the edge's own wall is seen to end)
    clear = ~crosses_walls(X, Y, E[0], E[1], walls)
    behind = crosses_walls(A[0], A[1], X, Y, walls) | (psi < np.deg2rad(5.0))
    # or behind a wall's continuation beyond the camera's view, hidden with probability q
    maybe = np.zeros(X.shape, bool)
    if extensions:
        u = np.flatnonzero(clear & ~behind)
        maybe[u] = crosses_walls(A[0], A[1], X[u], Y[u], extensions)
    ok = clear & (behind | maybe)
    # from here on only the cells that can hold the target (1-D)
    keep[keep] = ok
    X, Y, psi, r_s = X[ok], Y[ok], psi[ok], r_s[ok]
    # the probability that the cell is hidden and its diffraction leg clear: q behind a
    # continuation alone; the leg across a continuation holds with 1 - q
    held = np.where(maybe[ok], cfg.wall_continues, 1.0)
    if extensions:
        held = held * np.where(
            crosses_walls(X, Y, E[0], E[1], extensions), 1.0 - cfg.wall_continues, 1.0
        )
    l_d = r_s + r_r

    freqs = np.linspace(band[0], band[1], 8)
    others = [[o for o in walls if o is not w] for w in walls]
    entries = [
        e
        for w, o in zip(walls, others, strict=True)
        for e in wall_paths(w, A, E, X, Y, r_s, l_d, c, cfg, o)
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
        dts = [a[0] - first_onset for a in strong if from_wall(A, w2, E, cfg, a[1])]
        for w1 in walls if dts else ():
            if w1 is not w2:
                rest = [o for o in walls if o is not w1 and o is not w2]
                entries += second_order_paths(w1, w2, A, E, X, Y, l_d, c, cfg, rest, dts)
    # diffracted by another edge, x -> E2 -> A: from E2's direction, where both legs are clear
    for E2 in other_edges:
        E2 = np.asarray(E2, float)
        if np.hypot(*(E2 - E)) < 0.2 or crosses_walls(E2[0], E2[1], A[0], A[1], walls):
            continue
        l_2 = np.hypot(X - E2[0], Y - E2[1]) + float(np.hypot(*(E2 - A)))
        clear = ~crosses_walls(X, Y, E2[0], E2[1], walls)
        az2 = float(np.arctan2(*(E2 - A)[::-1]))
        entries.append(PredictedPath((l_2 - l_d) / c, az2, clear, None, "edge-2"))
    # the measured loss compares the first arrival with the strongest later one: its level
    # is predicted from the path that explains that arrival best (any arrival, when the
    # levels are not given)
    levels: list[float | None] = [float(a[2]) if len(a) > 2 else None for a in later]
    given = [v for v in levels if v is not None]
    known = bool(later) and len(given) == len(later)
    for_loss = {int(np.argmax(given))} if known else set(range(len(later)))
    # each later arrival is assigned to the predicted path that explains it best (by
    # geometric consistency: time difference and direction), at the cost
    # ``unexplained`` when none does; the arrivals' factors multiply (the strongest later
    # arrival need not be the specular one)
    refl = np.ones(X.shape)
    best_s = np.zeros(X.shape)
    best_e = np.full(X.shape, -1)
    near_z = np.full(X.shape, np.inf)
    near_e = np.full(X.shape, -1)
    # each path on the cells where it exists: their indices, its delays and directions there
    on = []
    for dt_pred, az_pred, valid, _, _ in entries:
        v = np.flatnonzero(valid)
        on.append((v, np.broadcast_to(dt_pred, X.shape)[v], np.broadcast_to(az_pred, X.shape)[v]))
    for j, arrival in enumerate(later):
        az_meas, level = arrival[1], levels[j]
        dt = arrival[0] - first_onset
        match = np.full(X.shape, cfg.unexplained)
        for e_i, ((v, dt_v, az_v), entry) in enumerate(zip(on, entries, strict=True)):
            kind = entry.kind
            if kind == "edge-wall" and level is not None and level > cfg.edge_wall_max_db:
                # the diffracted wave reflected once is no stronger than the first
                # arrival: a much stronger arrival is not this path
                continue
            if kind == "specular-2" and level is not None and level < cfg.specular2_min_db:
                # nor is a much weaker one an undiffracted path
                continue
            z_v = np.abs(dt - dt_v) / cfg.sigma_time
            if j in for_loss and kind == "specular":
                # the first-order specular nearest in delay, for cells no path explains well
                nearer = z_v < near_z[v]
                near_z[v[nearer]] = z_v[nearer]
                near_e[v[nearer]] = e_i
            # only cells within 6 sigma of the path's delay can match
            k = np.flatnonzero(z_v < 6.0)
            if len(k) == 0:
                continue
            i = v[k]
            # direction errors have a heavy tail (arrivals overlapping in time bias the
            # direction map): a robust mixture keeps the time match's support
            d_az = wrap_angle(az_v[k] - az_meas) / cfg.sigma_azimuth
            s = path_match(z_v[k], d_az, cfg.azimuth_floor)
            match[i] = np.maximum(match[i], s)
            if j in for_loss:
                better = s > best_s[i]
                best_s[i] = np.maximum(best_s[i], s)
                best_e[i[better]] = e_i
        refl *= match

    like = held * refl * np.exp(-0.5 * (r_s / cfg.behind_edge_scale) ** 2)
    # where no path explains the arrival, the loss is predicted for the first-order specular
    # nearest in delay
    fallback = (best_e < 0) & (near_e >= 0)
    best_e[fallback] = near_e[fallback]
    if loss_db is not None:
        # marginalised over what the edge may be (a thin end or a corner); under a corner
        # hypothesis the cells past its hidden face cannot hold the target
        spec, img_x, img_y = loss_paths(entries, best_e, X, Y, edge, b0, l_d, freqs, c)
        hyps = wedge_hypotheses(edge, A)
        if len(hyps) > 1:
            w = float(np.clip(corner_weight, 0.0, 1.0))
            hyps = [(hyps[0][0], 1.0 - w), (hyps[1][0], w)]
        terms = []
        names = HYPOTHESES if len(hyps) > 1 else ("edge",)
        for name, (wedge, weight) in zip(names, hyps, strict=True):
            pred = predicted_loss(spec, img_x, img_y, psi, r_s, r_r, l_d, A, wedge, b0, band, c)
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
