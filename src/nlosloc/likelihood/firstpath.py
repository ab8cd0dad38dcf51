"""The first arrival as the direct sound or a wall's reflection: the likelihood without an edge.

Beyond the published method (issue 13, section 1). When the first arrival
points at no perceived edge, the edge that diffracts may be too weak to
detect (a thick wall, a far corner, a room rendered without diffraction):
then the first sound to reach the array is the direct one, or, when the
direct path is blocked, a specular reflection. For a candidate target at
cell x, with A the array centre and each perceived wall w (A'_w the array
mirrored in it), the hypotheses for the first arrival are

* direct: L_1(x) = |x - A|, from the bearing of x; the path must cross no
  perceived wall, and where it crosses a wall's continuation past the camera's
  view (:func:`~nlosloc.perception.unseen.wall_extensions`) it holds with
  probability 1 - q, q = ``wall_continues`` (section 3: a wall beyond the view
  is unknown, not absent);
* reflected by w: L_1(x) = |x - A'_w|, from the point P_w(x) where x -> A'_w
  crosses w (within its extent and margins), the legs x -> P_w and P_w -> A
  crossing no other perceived wall, and the direct path blocked by a perceived
  wall (else it would come first), or by a continuation (probability q);
* reflected by a wall not seen (the camera sees a fraction of a room's
  walls): then one of the next ``max_anchors`` arrivals, reflected by a
  perceived wall, fixes the emission time in its place (the anchor), and the
  other arrivals are timed from it.

Any arrival no perceived path explains, the first included, may have come off a
wall not seen: :func:`unseen_wall` scores how well the one wall that would
explain it, eq. (2), meets the seen walls at a right angle (rooms are mostly
rectangular; Dokmanic et al., PNAS 2013, locate such walls from echoes).

Each cell takes the hypothesis that explains the arrivals best (the larger
likelihood counts). The anchor arrival must come from the predicted direction
(sigma ``sigma_azimuth``); the other arrivals j are scored as in
:func:`~nlosloc.likelihood.physics.log_physics`
against the cell's other first- and second-order speculars (x -> w1 -> w2 -> A
through the array mirrored twice), on the time difference

    t_j - t_a = (L_w(x) - L_a(x)) / c                                     (1)

(a the anchor, L_a its path's length) and the direction of P_w(x), with the
floor ``unexplained`` for an arrival no path explains. The range along a ray
comes from (1): no emission time is needed. A half-normal prior on L_a (scale
``behind_edge_scale``) keeps cells the sound could hardly reach from weighing
as much as near ones.
"""

from __future__ import annotations

import numpy as np

from nlosloc.angles import wrap_angle
from nlosloc.likelihood.paths import (
    _mirror,
    crosses_walls,
    from_wall,
    path_crosses,
    path_match,
    second_order_images,
    second_order_legs,
    specular,
)


def _speculars(A, walls, x, y, cfg):
    """First-order specular of every wall for cells ``x``, ``y`` (1-D): lengths, bearings, valid.

    Returns three lists (one entry per wall) of ``(N,)`` arrays: L_w = |x - A'_w|,
    the bearing of P_w from A, and whether the path exists
    (:func:`~nlosloc.likelihood.paths.specular`, and both the array and the cell
    on the side the wall was seen from).
    """
    lengths, bearings, valids = [], [], []
    for k, w in enumerate(walls):
        length, bearing, ok, _, _ = specular(w, A, None, x, y, cfg, walls[:k] + walls[k + 1 :])
        ok &= ((x - w.p0[0]) * w.normal[0] + (y - w.p0[1]) * w.normal[1] > 0) & bool(
            (A - w.p0) @ w.normal > 0
        )
        lengths.append(length)
        bearings.append(bearing)
        valids.append(ok)
    return lengths, bearings, valids


def _second_order(A, walls, x, y, cfg, directions, gates=(), reach=0.0):
    """Second-order speculars x -> w1 -> w2 -> A for cells ``x``, ``y`` (1-D).

    Through the array mirrored in w2 and then in w1 (A''): L = |x - A''|; both
    reflection points on their walls (with margins), no leg crossing another
    wall. Only pairs whose last wall w2 some direction of ``directions`` (rad)
    meets are formed (such a path arrives from w2). With ``gates`` (each
    ``(cells, L_a, extra)``: cell indices, the anchor's path lengths on them,
    m, and the path lengths after it that arrivals ask, m), a path is checked
    only on the cells where it is within ``reach`` (m) of one (elsewhere it
    could explain nothing: invalid). Returns a list of ``(L, bearing, valid)`` of
    ``(N,)`` arrays.
    """
    out = []
    for j, w2 in enumerate(walls):
        if (A - w2.p0) @ w2.normal <= 0 or not any(
            from_wall(A, w2, None, cfg, az) for az in directions
        ):
            continue
        for i, w1 in enumerate(walls):
            images = second_order_images(w1, w2, A) if i != j else None
            if images is None:
                continue
            a2 = images[1]
            length = np.hypot(a2[0] - x, a2[1] - y)
            v = np.arange(len(x))
            if gates:
                near = np.zeros(len(x), bool)
                for cells, l_a, extra in gates:
                    off = (length[cells] - l_a)[:, None] - np.asarray(extra)[None, :]
                    near[cells[np.any(np.abs(off) < reach, axis=1)]] = True
                v = np.flatnonzero(near)
            ok, bearing = np.zeros(len(x), bool), np.zeros(len(x))
            if len(v):
                rest = [w for k, w in enumerate(walls) if k not in (i, j)]
                xv, yv = x[v], y[v]
                okv, bearing[v] = second_order_legs(w1, w2, A, None, images, xv, yv, cfg, rest)
                # (and the cell on the side w1 was seen from)
                ok[v] = okv & ((xv - w1.p0[0]) * w1.normal[0] + (yv - w1.p0[1]) * w1.normal[1] > 0)
            out.append((length, bearing, ok))
    return out


def room_orientation(walls) -> float | None:
    """The walls' dominant orientation modulo 90 degrees, rad (None without walls).

    The length-weighted circular mean of 4 phi over the walls' directions phi
    (a room's walls meet at right angles: one angle says them all).
    """
    if not walls:
        return None
    phi = np.array([np.arctan2(w.direction[1], w.direction[0]) for w in walls])
    weight = np.array([max(float(w.length), 1e-3) for w in walls])
    return float(np.angle(np.sum(weight * np.exp(4j * phi))) / 4.0)


def unseen_wall(A, x, y, length, azimuth: float, orientation, cfg, extensions=()) -> np.ndarray:
    """How well a wall not seen explains an arrival over a path of ``length`` from each cell.

    The arrival comes from ``azimuth`` (rad) over ``length`` (m, ``(N,)``, from the
    emission time the anchor fixes). A single reflection point P = A + d u (u the
    arrival's direction) makes d + |x - P| = length:

        d = (length^2 - |x - A|^2) / (2 (length - u . (x - A)))                (2)

    and the wall through P reflects it where its normal bisects P -> A and P -> x.
    Any such wall explains the time and the direction; what tells is whether it
    meets the seen walls at a right angle (``orientation``, :func:`room_orientation`):
    ``cfg.unseen_wall`` times a robust Gaussian of the angle's offset from the
    nearest multiple of 90 degrees (sigma ``cfg.sigma_wall_orientation``, outlier
    part ``cfg.orientation_floor``, 1 at right angles; without seen walls,
    ``cfg.unseen_wall`` alone). 0 where no such point exists; times 1 - q where a
    leg A -> P or P -> x crosses a wall's continuation past the camera's view
    (``extensions``, q = ``cfg.wall_continues``, as for the direct path). (Legs
    across the perceived walls themselves are not refused: measured on the
    pra-reverb suite, that put the estimate farther off, 2.83 m median against
    2.41 m; see BENCHMARKS.md.)
    """
    u = np.array([np.cos(azimuth), np.sin(azimuth)])
    rx, ry = x - A[0], y - A[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = (length**2 - rx**2 - ry**2) / (2.0 * (length - (u[0] * rx + u[1] * ry)))
    ok = np.isfinite(d) & (d > 0.2) & (d < length - 0.2) & (length > np.hypot(rx, ry) + 1e-3)
    scale = np.where(ok, cfg.unseen_wall, 0.0)
    if len(extensions) and ok.any():
        i = np.flatnonzero(ok)
        px, py = A[0] + d[i] * u[0], A[1] + d[i] * u[1]
        hit = path_crosses([A, (px, py), (x[i], y[i])], list(extensions))
        scale[i[hit]] *= 1.0 - cfg.wall_continues
    if orientation is None:
        return scale
    vx, vy = rx - d * u[0], ry - d * u[1]  # P -> x
    norm = np.hypot(vx, vy)
    with np.errstate(divide="ignore", invalid="ignore"):
        nx, ny = vx / norm - u[0], vy / norm - u[1]  # the normal: P -> x and P -> A bisected
    phi = np.arctan2(ny, nx) + np.pi / 2  # the wall's direction
    off = (phi - orientation + np.pi / 4) % (np.pi / 2) - np.pi / 4
    f = cfg.orientation_floor
    g = (np.exp(-0.5 * (off / cfg.sigma_wall_orientation) ** 2) + f) / (1.0 + f)
    return scale * g


def log_first_path(
    xs, ys, origin, azimuth: float, walls, first_onset, later, c, cfg, extensions=()
):
    """Log-likelihood over the grid of an event whose first arrival no edge explains.

    log(floor + (1 - floor) L / max L), L of :func:`first_path_likelihood`
    (same parameters).
    """
    like = first_path_likelihood(
        xs, ys, origin, azimuth, walls, first_onset, later, c, cfg, extensions
    )
    top = like.max() if like.size else 0.0
    return np.log(cfg.floor + (1.0 - cfg.floor) * (like / top if top > 0 else like))


def first_path_likelihood(
    xs, ys, origin, azimuth: float, walls, first_onset, later, c, cfg, extensions=()
):
    """The likelihood over the grid of the first arrival as a direct or reflected path.

    Parameters
    ----------
    xs, ys : arrays
        Cell centres, m.
    origin : (2,) array
        Array centre, m, map frame.
    azimuth : float
        The first arrival's direction, rad, map frame.
    walls : list of Segment
        Perceived walls (``p0``, ``p1``, ``normal``, ``direction``, ``length``).
    first_onset : float
        s.
    later : list of (onset, azimuth_map[, level_db])
        The later arrivals, s and rad.
    c : float
        m/s.
    cfg : PhysicsConfig
    extensions : list of Segment
        The walls' continuations past the camera's view (``p0``, ``p1``), which
        block a path with probability ``cfg.wall_continues``.

    Returns
    -------
    (ny, nx) array
        The likelihood of the module's docstring, not normalised (0 where no
        hypothesis holds): a product of the same kinds of factors as
        :func:`~nlosloc.likelihood.physics.log_physics`' (with ``linear``), so
        that the two weigh against each other.
    """
    A = np.asarray(origin, float)
    X, Y = np.meshgrid(xs, ys)
    arrivals = [(float(first_onset), float(azimuth))] + [(float(a[0]), float(a[1])) for a in later]
    # the anchors: (arrival, wall or None for the direct sound) whose path fixes the
    # emission time; the first arrival direct or off a wall, a later one off a wall (the
    # first then came off one not seen)
    anchors = [(0, None)] + [
        (j, k)
        for j, (_, az) in enumerate(arrivals[: 1 + cfg.max_anchors])
        for k, w in enumerate(walls)
        if from_wall(A, w, None, cfg, az)
    ]
    # the cells each anchor could explain its arrival's direction from (1-D from here on)
    tol = 3.0 * cfg.sigma_azimuth
    bearing = np.arctan2(Y - A[1], X - A[0])
    cand = (np.abs(wrap_angle(bearing - azimuth)) < tol) & (np.hypot(X - A[0], Y - A[1]) > 0.2)
    for j, k in anchors[1:]:
        # x -> P -> A unfolds to A'_w -> x through P: from A'_w, x lies along the arrival's
        # direction mirrored in the wall (2 phi - azimuth, phi the wall's direction)
        w = walls[k]
        img, phi = _mirror(A, w), np.arctan2(w.direction[1], w.direction[0])
        to_x = np.arctan2(Y - img[1], X - img[0])
        cand |= np.abs(wrap_angle(to_x - (2 * phi - arrivals[j][1]))) < tol
    shape, keep = X.shape, cand.ravel()
    x, y = X.ravel()[keep], Y.ravel()[keep]
    out = np.zeros(X.size)
    if len(x):
        out[keep] = _likelihood(A, arrivals, walls, anchors, x, y, c, cfg, extensions)
    return out.reshape(shape)


def _likelihood(A, arrivals, walls, anchors, x, y, c, cfg, extensions=()):
    """The likelihood (linear, unnormalised) on cells ``x``, ``y`` (1-D), over the anchors."""
    lengths, bearings, valids = _speculars(A, walls, x, y, cfg)
    blocked = crosses_walls(A[0], A[1], x, y, walls) if walls else np.zeros(x.shape, bool)
    # the probability that the direct path is blocked: 1 by a perceived wall, q by a
    # wall's continuation past the camera's view, else 0
    q = cfg.wall_continues
    p_blocked = blocked.astype(float)
    if len(extensions) and q > 0:
        p_blocked[~blocked & crosses_walls(A[0], A[1], x, y, list(extensions))] = q
    reach = 6.0 * cfg.sigma_time * c  # (a path more than 6 sigma off in delay explains nothing)
    # each anchor: its path's length, and the cells from which it comes from its arrival's
    # direction (the direct sound first, or off wall k with the direct path blocked)
    hyps = []
    for j, k in anchors:
        if k is None:
            l_a, b_a = np.hypot(x - A[0], y - A[1]), np.arctan2(y - A[1], x - A[0])
            p_a = 1.0 - p_blocked
        else:
            l_a, b_a, p_a = lengths[k], bearings[k], np.where(valids[k], p_blocked, 0.0)
        d_a = wrap_angle(b_a - arrivals[j][1]) / cfg.sigma_azimuth
        i = np.flatnonzero((p_a > 0) & (np.abs(d_a) < 3.0))
        if len(i):
            hyps.append((j, k, i, l_a[i], d_a[i], p_a[i]))
    # the paths an arrival may have taken: each wall's specular, and the second-order ones
    # (in a room often as strong as the first-order), checked where they could explain one
    paths = [(lengths[k], bearings[k], valids[k], k) for k in range(len(walls))]
    if len(arrivals) > 1 and hyps:
        gates = [
            (i, l_a, [c * (t - arrivals[j][0]) for m, (t, _) in enumerate(arrivals) if m != j])
            for j, _, i, l_a, _, _ in hyps
        ]
        two = _second_order(A, walls, x, y, cfg, [a[1] for a in arrivals[1:]], gates, reach)
        paths += [(length, b, v, None) for length, b, v in two]
    orientation = room_orientation(walls)
    best = np.zeros(x.shape)
    for j, k, i, l_a, d_a, p_a in hyps:
        t_a = arrivals[j][0]
        s = p_a * np.exp(-0.5 * d_a**2)
        # the range prior on the path the anchor's arrival took
        s *= np.exp(-0.5 * (l_a / cfg.behind_edge_scale) ** 2)
        for m, (t_m, az_m) in enumerate(arrivals):
            if m == j:
                continue
            # an arrival no perceived path explains: by a wall not seen, or none
            l_m = l_a + c * (t_m - t_a)
            match = np.maximum(
                cfg.unexplained,
                unseen_wall(A, x[i], y[i], l_m, az_m, orientation, cfg, extensions),
            )
            if m > 0 or j == 0:  # (a later anchor: the first came by a wall not seen)
                for length, bearing, valid, w in paths:
                    if w is not None and w == k:
                        continue
                    # eq. 1: the delay after the anchor, in metres of path
                    off = length[i] - l_m
                    near = np.flatnonzero((np.abs(off) < reach) & valid[i])
                    if len(near) == 0:
                        continue
                    z_t = off[near] / (c * cfg.sigma_time)
                    d_az = wrap_angle(bearing[i[near]] - az_m) / cfg.sigma_azimuth
                    mm = path_match(z_t, d_az, cfg.azimuth_floor)
                    match[near] = np.maximum(match[near], mm)
            s *= match
        best[i] = np.maximum(best[i], s)
    return best
