"""The paths each cell would send to the array: geometry of the physics likelihood.

The NLOS angle of a cell about the edge, the receiver's angle, and for every
perceived wall the predicted time difference and direction of the first-order
specular, the wall-then-edge and edge-then-wall diffractions and the
second-order speculars, with the legs the perceived walls block
(:mod:`nlosloc.likelihood.physics` explains the model).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from nlosloc.perception.wedge import Wedge


class PredictedPath(NamedTuple):
    """One path a cell would send to the array, predicted over the grid.

    Attributes
    ----------
    dt : float or (ny, nx) array
        Its delay after the diffraction, s.
    azimuth : float or (ny, nx) array
        The direction it arrives from at the array, rad, map frame.
    valid : (ny, nx) bool array
        The cells for which the path exists (points on their walls, legs unblocked).
    model : tuple or None
        What its level is predicted from: ``("specular", L_r, P_x, P_y)``,
        ``("wall-edge", x'_x, x'_y)``, or None (no level prediction).
    kind : str
        ``specular``, ``specular-2``, ``wall-edge`` or ``edge-wall``.
    """

    dt: object
    azimuth: object
    valid: np.ndarray
    model: tuple | None
    kind: str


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


def path_crosses(vertices, walls) -> np.ndarray:
    """Whether a path through ``vertices`` crosses one of ``walls`` on any of its legs, bool.

    ``vertices`` are ``(x, y)`` pairs (arrays of one shape, or scalars), in order: leg k
    runs from vertex k to vertex k + 1, tested by :func:`crosses_walls`.
    """
    legs = zip(vertices[:-1], vertices[1:], strict=True)
    out = [crosses_walls(p[0], p[1], q[0], q[1], walls) for p, q in legs]
    return np.logical_or.reduce(out)


def _mirror(p, w) -> np.ndarray:
    """Point ``p`` (2,) mirrored in the line of wall ``w``."""
    p = np.asarray(p, float)
    return p - 2.0 * ((p - w.p0) @ w.normal) * w.normal


def _margins(w, E, cfg) -> tuple[float, float]:
    """How far wall ``w`` may reach past its ends ``p0``, ``p1``, m.

    Walls are seen only in part: they may reach ``cfg.wall_margin`` beyond what
    was seen, except at an end that is the diffraction edge ``E`` itself (there
    the wall really ends; None: no edge).
    """
    if E is None:
        return cfg.wall_margin, cfg.wall_margin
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


def from_wall(A, w, E, cfg, azimuth: float) -> bool:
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


def second_order_images(w1, w2, A):
    """The array mirrored in w2 (A') and then in w1 (A''), or None when the walls form no path.

    (The array in front of w2, its image in front of w1: Borish's image sources.)
    """
    a1 = _mirror(A, w2)
    if (A - w2.p0) @ w2.normal <= 0 or (a1 - w1.p0) @ w1.normal <= 0:
        return None
    return a1, _mirror(a1, w1)


def second_order_legs(w1, w2, A, E, images, x, y, cfg, others):
    """Whether x -> w1 -> w2 -> A exists from cells ``x``, ``y`` (1-D), and its bearing at A.

    Both reflection points on their walls (:func:`_margins`), no leg crossing
    one of ``others``; ``images`` from :func:`second_order_images`. Returns
    ``(valid, bearing)``, ``(N,)`` each (rad, map frame).
    """
    a1, a2 = images
    p1x, p1y, ok = _crossing(w1, E, cfg, x, y, a2[0], a2[1])
    p2x, p2y, ok2 = _crossing(w2, E, cfg, p1x, p1y, a1[0], a1[1])
    ok &= ok2
    if others and ok.any():
        u = np.flatnonzero(ok)
        ok[u] = ~path_crosses([(x[u], y[u]), (p1x[u], p1y[u]), (p2x[u], p2y[u]), A], others)
    return ok, np.arctan2(p2y - A[1], p2x - A[0])


def second_order_paths(w1, w2, A, E, X, Y, l_d, c, cfg, others, dts):
    """The specular path x -> w1 -> w2 -> A, predicted for the cells it could explain.

    Through the array mirrored in w2 and then in w1 (A''): L = |x - A''|
    (Borish's image sources). Only the cells whose delay after the diffraction
    lies within 6 sigma of one of the measured ``dts`` (s) are checked for
    validity (:func:`second_order_legs`); the rest are invalid. Returns
    :class:`PredictedPath` entries of :func:`wall_paths`' form, or none when the
    walls cannot form such a path.
    """
    images = second_order_images(w1, w2, A)
    if images is None:
        return []
    a2 = images[1]
    l_r = np.hypot(a2[0] - X, a2[1] - Y)
    dt = (l_r - l_d) / c
    near = np.zeros(X.shape, bool)
    for d in dts:
        near |= np.abs(dt - d) < 6.0 * cfg.sigma_time
    v = np.flatnonzero(near)
    if len(v) == 0:
        return []
    ok, bearing = second_order_legs(w1, w2, A, E, images, X[v], Y[v], cfg, others)
    valid = np.zeros(X.shape, bool)
    valid[v[ok]] = True
    az = np.zeros(X.shape)
    az[v] = bearing
    return [PredictedPath(dt, az, valid, ("specular", l_r, None, None), "specular-2")]


def specular(w, A, E, X, Y, cfg, others=()):
    """The first-order specular x -> w -> A from cells ``X``, ``Y`` (1-D).

    Through the array mirrored in the wall (A'): the path crosses the wall at P
    (within its extent and margins, :func:`_margins`), neither leg crossing one
    of ``others``. Returns ``(L, bearing, valid, P_x, P_y)``: |x - A'| (m), the
    bearing of P from A (rad; 0 where the path does not exist), whether the path
    exists, and P (m).
    """
    a_img = _mirror(A, w)
    px, py, valid = _crossing(w, E, cfg, X, Y, a_img[0], a_img[1])
    if others and valid.any():
        v = np.flatnonzero(valid)
        valid[v[path_crosses([(X[v], Y[v]), (px[v], py[v]), A], others)]] = False
    l_r = np.hypot(a_img[0] - X, a_img[1] - Y)
    # (the bearing only where the path exists: 0 elsewhere)
    bearing = np.zeros(np.shape(px))
    v = np.flatnonzero(valid)
    bearing.flat[v] = np.arctan2(py.flat[v] - A[1], px.flat[v] - A[0])
    return l_r, bearing, valid, px, py


def path_match(z_t, d_az, floor: float):
    """How well a path explains an arrival: exp(-z_t^2 / 2) (exp(-d^2 / 2) + f) / (1 + f).

    ``z_t`` and ``d_az`` are the delay and direction errors in sigmas; the
    direction's part is a robust mixture (errors of overlapping arrivals have a
    heavy tail), ``floor`` f its outlier part relative to its inlier peak
    (:attr:`~nlosloc.likelihood.physics.PhysicsConfig.azimuth_floor`); 1 for a
    perfect match.
    """
    return np.exp(-0.5 * z_t**2) * (np.exp(-0.5 * d_az**2) + floor) / (1.0 + floor)


def wall_paths(w, A, E, X, Y, r_s, l_d, c, cfg, others=()):
    """The paths that reflect once off wall ``w``, predicted for every cell.

    Each entry is (delay after the diffraction, direction of arrival, valid,
    loss model, kind); the loss model is what the arrival's level over the
    first one is predicted from (see :func:`predicted_loss`), None for none:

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
    out: list[PredictedPath] = []

    # specular: x -> A' (A mirrored) crosses the wall at P
    a_img = _mirror(A, w)
    l_r, az, valid, px, py = specular(w, A, E, X, Y, cfg, others)
    out.append(PredictedPath((l_r - l_d) / c, az, valid, ("specular", l_r, px, py), "specular"))
    # wall then edge: x' (x mirrored) -> E crosses the wall
    side = (X - w.p0[0]) * n[0] + (Y - w.p0[1]) * n[1]
    xi, yi = X - 2 * side * n[0], Y - 2 * side * n[1]
    hx, hy, ok2 = _crossing(w, E, cfg, xi, yi, np.full(X.shape, E[0]), np.full(X.shape, E[1]))
    ok2 &= side > 0
    if others and ok2.any():
        v = np.flatnonzero(ok2)
        ok2[v[path_crosses([(X[v], Y[v]), (hx[v], hy[v]), E], others)]] = False
    l_rd = np.hypot(E[0] - xi, E[1] - yi)
    out.append(
        PredictedPath(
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
        ok3 = not path_crosses([E, (qx, qy), A], others)
    if ok3 and (E - w.p0) @ n > 0:
        dt3 = (np.hypot(*(a_img - E)) - np.hypot(*(A - E))) / c
        az3 = float(np.arctan2(qy - A[1], qx - A[0]))
        out.append(PredictedPath(dt3, az3, np.ones(X.shape, bool), None, "edge-wall"))
    return out
