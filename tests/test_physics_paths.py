"""The physics likelihood's path model: blocking, arrivals explained by paths, two walls.

Geometry worked by hand (mirror images), independent of the code under test:
an L corridor whose convex corner E = (6, 2) hides the target T = (7, 5)
from the array A = (2, 1); the outer walls are y = 0 and x = 8.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from nlosloc.likelihood.physics import EdgeGeometry, crosses_walls, log_physics

C = 343.0


@dataclass
class Seg:
    """A perceived wall as the likelihood sees it."""

    p0: np.ndarray
    p1: np.ndarray

    @property
    def direction(self):
        d = self.p1 - self.p0
        return d / np.hypot(*d)

    @property
    def length(self):
        return float(np.hypot(*(self.p1 - self.p0)))

    @property
    def normal(self):
        d = self.direction
        return np.array([d[1], -d[0]])


def seg(a, b):
    return Seg(np.array(a, float), np.array(b, float))


E = np.array([6.0, 2.0])
A = np.array([2.0, 1.0])
T = np.array([7.0, 5.0])
# inner wall's seen face (ends at the corner), floor-side wall y = 0, far wall x = 8
# (normals, to the right of p0 -> p1, point into the corridor)
INNER = seg([1.0, 2.0], [6.0, 2.0])
FLOOR = seg([8.0, 0.0], [1.0, 0.0])
FAR = seg([8.0, 3.0], [8.0, 0.0])
EDGE = EdgeGeometry(E, 1, np.array([-1.0, 0.0]), 2 * np.pi)
XS = np.arange(4.0, 9.0, 0.05)
YS = np.arange(1.0, 8.0, 0.05)


def _at(field, x, y):
    return field[int(round((y - YS[0]) / 0.05)), int(round((x - XS[0]) / 0.05))]


def test_crossing_is_proper_and_ignores_the_ends():
    wall = [seg([0.0, -1.0], [0.0, 1.0])]
    assert crosses_walls(-1.0, 0.0, 1.0, 0.0, wall)
    assert not crosses_walls(-1.0, 2.0, 1.0, 2.0, wall)  # passes beyond the wall's end
    assert not crosses_walls(-1.0, 0.0, -0.5, 0.0, wall)  # stops short
    # a leg ending on the wall (its reflection point) is not blocked by it
    assert not crosses_walls(-1.0, 0.5, 0.0, 0.0, wall)
    got = crosses_walls(np.array([-1.0, -1.0]), np.array([0.0, 3.0]), 1.0, 0.0, wall)
    assert got.tolist() == [True, False]


def _times():
    """Delays after the diffraction of the two wall-then-edge paths, by mirror images."""
    d_diff = np.hypot(*(T - E))
    t_floor = (np.hypot(*(np.array([7.0, -5.0]) - E)) - d_diff) / C  # T mirrored in y = 0
    t_far = (np.hypot(*(np.array([9.0, 5.0]) - E)) - d_diff) / C  # T mirrored in x = 8
    return t_floor, t_far


def test_two_wall_then_edge_arrivals_intersect_at_the_target():
    # both later arrivals come through the corner (from E's direction); each alone leaves
    # the range along a hyperbola about E; together they fix the target
    t_floor, t_far = _times()
    az_e = float(np.arctan2(*(E - A)[::-1]))
    later = [(t_far, az_e), (t_floor, az_e)]
    ll = log_physics(XS, YS, A, EDGE, [INNER, FLOOR, FAR], 0.0, later, None, (500, 4000), C)
    iy, ix = np.unravel_index(np.argmax(ll), ll.shape)
    assert np.hypot(XS[ix] - T[0], YS[iy] - T[1]) <= 0.15
    # one arrival alone: a ridge, many cells as good as the target's far from it
    ll1 = log_physics(XS, YS, A, EDGE, [INNER, FLOOR, FAR], 0.0, later[:1], None, (500, 4000), C)
    X, Y = np.meshgrid(XS, YS)
    good = ll1 >= _at(ll1, *T) - 0.5
    assert np.max(np.hypot(X[good] - T[0], Y[good] - T[1])) > 1.0


def test_cells_in_view_or_behind_a_wall_get_no_support():
    t_floor, _ = _times()
    az_e = float(np.arctan2(*(E - A)[::-1]))
    walls = [INNER, FLOOR, FAR]
    ll = log_physics(XS, YS, A, EDGE, walls, 0.0, [(t_floor, az_e)], None, (500, 4000), C)
    floor = np.log(1e-4)
    assert _at(ll, 5.0, 1.5) == pytest.approx(floor)  # in plain view of the array
    assert _at(ll, 8.5, 2.5) == pytest.approx(floor)  # behind the far wall, seen from E
    assert _at(ll, *T) > floor + 5


def test_an_arrival_every_cell_explains_does_not_favour_the_edge():
    # E -> floor -> A (the diffracted wave reflected off the floor after the corner) has the
    # same delay and direction whatever the target; cells next to the edge would explain it
    # as their own specular reflection, so without the edge-then-wall path they would win
    a_img = np.array([A[0], -A[1]])
    t_ew = (np.hypot(*(a_img - E)) - np.hypot(*(A - E))) / C
    q = E + (a_img - E) * (E[1] / (E[1] - a_img[1]))  # where E -> A' meets y = 0
    az = float(np.arctan2(*(q - A)[::-1]))
    walls = [INNER, FLOOR, FAR]
    band = (500, 4000)
    ll = log_physics(XS, YS, A, EDGE, walls, 0.0, [(t_ew, az, 0.0)], None, band, C)
    # every hidden cell explains it: they differ only by the weak range prior
    assert ll.max() - _at(ll, *T) < 0.2
    # an arrival 12 dB stronger than the first is no diffracted reflection: then only the
    # cells next to the edge explain it (as their specular) and they stand out
    strong = log_physics(XS, YS, A, EDGE, walls, 0.0, [(t_ew, az, 12.0)], None, band, C)
    assert _at(strong, 6.1, 2.05) - _at(strong, *T) > 3.0


def test_knife_edge_table_is_the_fresnel_integrals():
    from scipy.special import fresnel

    from nlosloc.likelihood.physics import knife_edge_table

    nus, loss = knife_edge_table()
    nu = np.random.default_rng(0).uniform(-39.0, 39.0, 20000)
    s_, c_ = fresnel(nu)
    amp = np.abs(0.5 * (1 + 1j) * ((0.5 - c_) - 1j * (0.5 - s_)))
    exact = -20 * np.log10(amp)
    assert np.max(np.abs(np.interp(nu, nus, loss) - exact)) < 1e-3
    # the known values: half the field (6.02 dB) grazing the edge, 0 dB well lit
    assert np.interp(0.0, nus, loss) == pytest.approx(20 * np.log10(2), abs=1e-6)
    assert np.interp(-30.0, nus, loss) == pytest.approx(0.0, abs=0.05)


def test_knife_edge_loss_of_a_leg_is_the_band_mean_of_the_fresnel_integrals():
    """A reflected leg passing the edge: the band's mean of -20 log10 |F(nu)| computed directly."""
    from scipy.special import fresnel

    from nlosloc.likelihood.physics import _knife_edge_db

    rng = np.random.default_rng(3)
    n = 4000
    # reflection points on the floor y = 0 and cells beyond the edge, legs passing it closely
    px, py = rng.uniform(4.0, 7.5, n), np.zeros(n)
    X, Y = rng.uniform(4.5, 7.9, n), rng.uniform(0.5, 6.0, n)
    freqs = np.linspace(700.0, 3800.0, 8)
    got = _knife_edge_db(px, py, X, Y, EDGE, freqs, C, np.ones(n, bool))
    E, u = EDGE.point, EDGE.solid_direction
    P, x = np.stack([px, py], 1), np.stack([X, Y], 1)
    leg = x - P
    delta = np.hypot(*(E - P).T) + np.hypot(*(x - E).T) - np.hypot(*leg.T)
    # blocked when the edge's wall, from E along u, crosses the leg
    d_e = leg[:, 0] * (E[1] - P[:, 1]) - leg[:, 1] * (E[0] - P[:, 0])
    d_u = leg[:, 0] * u[1] - leg[:, 1] * u[0]
    blocked = np.sign(d_e) != np.sign(d_u)
    nu = np.where(blocked, 1.0, -1.0)[:, None] * np.sqrt(4 * delta[:, None] * freqs / C)
    s_, c_ = fresnel(nu)
    amp = np.abs(0.5 * (1 + 1j) * ((0.5 - c_) - 1j * (0.5 - s_)))
    exact = np.minimum((-20 * np.log10(amp)).mean(axis=1), 30.0)
    near = np.sqrt(4 * delta * freqs[0] / C) < 4.0
    assert near.sum() > 500
    assert (~near & blocked).sum() > 100
    assert (~near & ~blocked).sum() > 100
    assert np.max(np.abs(got[near] - exact[near])) < 2e-3
    # well clear of the edge: whole (0 dB) when lit, taken as 30 dB down in the shadow;
    # the lit side's neglected ripple is |F| - 1 ~ 1 / (pi sqrt(2) |nu|), under 0.5 dB at |nu| > 4
    far = ~near
    assert np.allclose(got[far], np.where(blocked[far], 30.0, 0.0))
    assert np.max(np.abs(got[far & ~blocked] - exact[far & ~blocked])) < 0.5
