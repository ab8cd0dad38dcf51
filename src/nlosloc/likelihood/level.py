"""The level cue: the diffraction loss each cell predicts, under each wedge hypothesis.

BTM's band-averaged loss for the path that explains the strongest later
arrival (a specular, or a wall-then-edge diffraction from the cell's image),
less the spreading and knife-edge terms; a wall end seen from one side is a
thin end or a right-angle corner (:func:`wedge_hypotheses`).
"""

from __future__ import annotations

import numpy as np

from nlosloc.likelihood.knife import knife_edge_db
from nlosloc.likelihood.losstable import tabulated_loss
from nlosloc.likelihood.paths import nlos_angle, receiver_angle
from nlosloc.perception.wedge import Wedge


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
    # f turned by +-90 degrees: the corner's hidden face is the one deeper in the shadow
    turned = [np.array([-sgn * f[1], sgn * f[0]]) for sgn in (1.0, -1.0)]
    depth = [
        float(nlos_angle(edge, b0, edge.point[0] + h[0], edge.point[1] + h[1])) for h in turned
    ]
    u = f + turned[int(np.argmax(depth))]
    corner = edge.with_angle(1.5 * np.pi, u)
    return [(edge, 0.5), (corner, 0.5)]


# the names of the hypotheses of :func:`wedge_hypotheses`, in its order
HYPOTHESES = ("thin", "corner")


def loss_paths(entries, best_e, X, Y, edge, b0, l_d, freqs, c):
    """What each cell's level prediction rests on, whatever the edge turns out to be.

    The path is the one that explains the strongest later arrival best
    (``best_e``). Where it has no level model (edge then wall, another edge, or
    wall then edge from an image on the lit side, which the tables do not hold)
    the cue predicts nothing there: another path's level says nothing of this
    one's. (Where no path explains the arrival, :func:`log_physics` hands on the
    first-order specular nearest in delay as ``best_e``.) Returns ``spec`` (dB,
    NaN where the path is no specular): 20 log10(L_r / L_d) + K, with K the
    knife-edge weakening of a first-order reflection whose last leg passes
    near the edge; and ``img_x``, ``img_y`` (m, NaN elsewhere): the cell's
    image, for a wall-then-edge path.
    """
    use = best_e.copy()
    img_x, img_y = np.full(X.shape, np.nan), np.full(X.shape, np.nan)
    for e_i in np.unique(best_e[best_e >= 0]).tolist():
        model, on = entries[e_i].model, best_e == e_i
        if model is None:
            use[on] = -1
        elif model[0] == "wall-edge":
            xi, yi = model[1][on], model[2][on]
            lit = nlos_angle(edge, b0, xi, yi) <= 0
            idx = np.flatnonzero(on)
            use[idx[lit]] = -1
            img_x[idx[~lit]], img_y[idx[~lit]] = xi[~lit], yi[~lit]
    spec = np.full(X.shape, np.nan)
    for e_i in np.unique(use[use >= 0]).tolist():
        model, on = entries[e_i].model, use == e_i
        if model is None or model[0] != "specular":
            continue
        _, l_r, px, py = model
        knife = 0.0
        if px is not None:
            knife = knife_edge_db(px, py, X, Y, edge, freqs, c, on)[on]
        spec[on] = 20 * np.log10(l_r[on] / l_d[on]) + knife
    return spec, img_x, img_y


def predicted_loss(spec, img_x, img_y, psi, r_s, r_r, l_d, A, wedge, b0, band, c):
    """The level of the strongest later arrival over the first's, dB (NaN: none), for one wedge.

    The first arrival, diffracted, has level -20 log10 L_d - loss_BTM(x). The
    later one (``spec``, ``img_x``, ``img_y`` from :func:`loss_paths`):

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
    if theta_r <= np.pi:
        return pred  # the array does not look past this edge: no shadow to predict a level in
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
