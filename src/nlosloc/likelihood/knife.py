"""The knife-edge term: how much a path that grazes the diffraction edge is weakened.

A reflection whose last leg passes near the edge that the first arrival came by
loses part of its level to the edge's shadow (Fresnel-Kirchhoff knife edge,
band-averaged); the physics likelihood subtracts it from the predicted level
difference (:mod:`nlosloc.likelihood.physics`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from nlosloc.perception.wedge import Wedge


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
def band_mean_knife_loss(ratios: tuple):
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


def knife_edge_db(px, py, X, Y, edge: Wedge, freqs, c: float, mask):
    """How much the edge weakens a reflection whose last leg passes near it, dB (>= 0).

    The leg from the reflection point P to the cell x passes the edge E with a
    path excess Delta = |P - E| + |E - x| - |P - x|; the Fresnel knife-edge
    parameter is nu = +-sqrt(4 Delta / lambda) (positive when the wall blocks
    the leg: the edge's solid, from E along its ``solid_direction``, crosses the
    leg between P and x). The reflected wave keeps |F(nu)| of its amplitude, with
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
    # the wall from E along u blocks the leg where it crosses it, E + s u = P + t (x - P)
    # with s > 0 and 0 < t < 1 (a crossing of the leg's line beyond its ends does not)
    u = edge.solid_direction
    w = P - E
    den = u[0] * leg[:, 1] - u[1] * leg[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * leg[:, 1] - w[:, 1] * leg[:, 0]) / den
        t = (w[:, 0] * u[1] - w[:, 1] * u[0]) / den
    sign = np.where((s > 0) & (t > 0) & (t < 1), 1.0, -1.0)
    # well clear of the edge (|nu| > 4 at the lowest frequency) the wave is whole (lit) or
    # gone (shadow, taken as 30 dB down); only legs near the edge need the Fresnel integrals
    nu_min = np.sqrt(np.maximum(4.0 * delta * freqs[0] / c, 0.0))
    db = np.where(sign > 0, 30.0, 0.0)
    near = nu_min < 4.0
    if near.any():
        grid, mean = band_mean_knife_loss(tuple(float(f / freqs[0]) for f in freqs))
        db[near] = np.minimum(np.interp(sign[near] * nu_min[near], grid, mean), 30.0)
    out[mask] = db
    return out
