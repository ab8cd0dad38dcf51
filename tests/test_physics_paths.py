"""The physics likelihood's path model: blocking, arrivals explained by paths, two walls.

Geometry worked by hand (mirror images), independent of the code under test:
an L corridor whose convex corner E = (6, 2) hides the target T = (7, 5)
from the array A = (2, 1); the outer walls are y = 0 and x = 8.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from nlosloc.likelihood.paths import crosses_walls
from nlosloc.likelihood.physics import log_physics
from nlosloc.perception.wedge import Wedge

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
EDGE = Wedge(E, 1, np.array([-1.0, 0.0]), 2 * np.pi)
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

    from nlosloc.likelihood.knife import knife_edge_table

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

    from nlosloc.likelihood.knife import knife_edge_db

    rng = np.random.default_rng(3)
    n = 4000
    # reflection points on the floor y = 0 and cells beyond the edge, legs passing it closely
    px, py = rng.uniform(1.0, 7.5, n), np.zeros(n)
    X, Y = rng.uniform(1.0, 7.9, n), rng.uniform(0.5, 6.0, n)
    freqs = np.linspace(700.0, 3800.0, 8)
    got = knife_edge_db(px, py, X, Y, EDGE, freqs, C, np.ones(n, bool))
    E, u = EDGE.point, EDGE.solid_direction
    P, x = np.stack([px, py], 1), np.stack([X, Y], 1)
    leg = x - P
    delta = np.hypot(*(E - P).T) + np.hypot(*(x - E).T) - np.hypot(*leg.T)
    # blocked when the edge's wall, the ray y = 2, x < 6 from E along u = (-1, 0), crosses
    # the leg: the leg P -> x (P on y = 0) meets y = 2 at t = 2 / Y, x = Px + t (X - Px);
    # a cell below y = 2 is never blocked, though its leg's line meets the ray beyond it
    assert np.allclose(u, [-1.0, 0.0])
    assert np.allclose(E, [6.0, 2.0])
    t = 2.0 / Y
    blocked = (t < 1.0) & (px + t * (X - px) < 6.0)
    assert (blocked & (Y < 2.0)).sum() == 0
    assert ((Y < 2.0) & (X < 6.0)).sum() > 100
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


# the array further along the corridor, from where T's path off the far wall and then the
# floor clears the inner wall's corner: by hand, A1 = A2 mirrored in y = 0 = (4, -1) and
# A'' = A1 mirrored in x = 8 = (12, -1); T -> A'' meets x = 8 at (8, 3.8), and (8, 3.8) -> A1
# meets y = 0 at (4.8333, 0) (crossing y = 2 at x = 6.5, clear of the corner at x = 6)
A2 = np.array([4.0, 1.0])
L2 = float(np.hypot(12.0 - 7.0, -1.0 - 5.0))
LD2 = float(np.hypot(*(T - E)) + np.hypot(*(E - A2)))
T2 = (L2 - LD2) / C
AZ2 = float(np.arctan2(0.0 - 1.0, 4.0 + 5.0 / 6.0 - 4.0))


def test_second_order_specular_is_the_image_of_an_image():
    from nlosloc.likelihood.paths import second_order_paths
    from nlosloc.likelihood.physics import PhysicsConfig

    cfg = PhysicsConfig()
    X, Y = np.array([7.0, 7.0]), np.array([5.0, 6.5])
    l_d = np.hypot(X - E[0], Y - E[1]) + np.hypot(*(E - A2))
    ((dt, az, valid, model, kind),) = second_order_paths(
        FAR, FLOOR, A2, E, X, Y, l_d, C, cfg, [INNER], [T2]
    )
    assert kind == "specular-2"
    assert dt[0] == pytest.approx(T2, abs=1e-12)
    assert az[0] == pytest.approx(AZ2, abs=1e-9)
    assert model[1][0] == pytest.approx(L2, abs=1e-12)
    # (7, 6.5) is more than 6 sigma off the measured delay: not checked, not valid
    assert valid.tolist() == [True, False]
    # from A = (2, 1) the leg (8, y) -> floor crosses the inner wall: blocked
    l_d1 = np.hypot(X - E[0], Y - E[1]) + np.hypot(*(E - A))
    t1 = (np.hypot(*(T - np.array([14.0, -1.0]))) - l_d1[0]) / C  # A'' = (14, -1)
    ((_, _, valid1, _, _),) = second_order_paths(
        FAR, FLOOR, A, E, X, Y, l_d1, C, cfg, [INNER], [t1]
    )
    assert not valid1[0]
    # the other order (floor first) has the same image, but T -> A'' meets y = 0 at x = 11.2,
    # beyond the floor wall (seen to x = 8, allowed 2 m more): no path
    X3, Y3 = np.array([7.0]), np.array([5.0])
    out = second_order_paths(FLOOR, FAR, A2, E, X3, Y3, l_d[:1], C, cfg, [INNER], [T2])
    assert not out or not out[0][2][0]


def test_a_strong_second_order_arrival_fixes_the_target_a_weak_one_does_not():
    walls = [INNER, FLOOR, FAR]
    ll = log_physics(XS, YS, A2, EDGE, walls, 0.0, [(T2, AZ2, 10.0)], None, (500, 4000), C)
    iy, ix = np.unravel_index(np.argmax(ll), ll.shape)
    assert _at(ll, *T) > ll.max() - 0.5
    # the time difference and the direction together leave a short arc about the target
    X, Y = np.meshgrid(XS, YS)
    good = ll >= ll.max() - 0.5
    assert np.max(np.hypot(X[good] - T[0], Y[good] - T[1])) < 0.6
    # nor from a direction that misses its last wall (the floor): unexplained
    from nlosloc.likelihood.paths import from_wall
    from nlosloc.likelihood.physics import PhysicsConfig

    assert from_wall(A2, FLOOR, E, PhysicsConfig(), AZ2)
    assert not from_wall(A2, FLOOR, E, PhysicsConfig(), AZ2 + np.pi / 2)
    # 12 dB weaker than the first arrival it cannot be that undiffracted path: unexplained
    # at the target, which is then no better than the typical hidden cell, and the cells
    # near the top spread over metres instead of an arc about it
    weak = log_physics(XS, YS, A2, EDGE, walls, 0.0, [(T2, AZ2, -12.0)], None, (500, 4000), C)
    hidden = weak > np.log(PhysicsConfig().floor) + 1.0
    assert _at(weak, *T) < np.median(weak[hidden]) + 0.1
    top = weak >= weak.max() - 0.5
    assert np.max(np.hypot(X[top] - T[0], Y[top] - T[1])) > 2.0


def test_a_wall_end_seen_from_one_side_is_a_thin_end_or_a_corner():
    from nlosloc.likelihood.level import wedge_hypotheses

    (thin, w1), (corner, w2) = wedge_hypotheses(EDGE, A)
    assert (w1, w2) == (0.5, 0.5)
    assert thin is EDGE
    assert corner.wedge_angle == pytest.approx(1.5 * np.pi)
    # the hidden face turns from the seen one (along -x) toward the hidden side (+y): the
    # solid's bisector is (-1, 1) / sqrt 2
    assert corner.solid_direction == pytest.approx(np.array([-1.0, 1.0]) / np.sqrt(2))
    assert wedge_hypotheses(corner, A) == [(corner, 1.0)]


@pytest.mark.parametrize("wedge_angle", [2 * np.pi, 1.5 * np.pi])
def test_wall_then_edge_level_is_btm_of_the_image_over_btm_of_the_cell(wedge_angle):
    """M_r - M_d of the path T -> far wall -> E -> A, against BTM evaluated directly."""
    from nlosloc.likelihood.level import predicted_loss, wedge_hypotheses
    from nlosloc.likelihood.losstable import table_axes
    from nlosloc.likelihood.paths import receiver_angle
    from nlosloc.sim.propagation.btm import WedgeGeometry, btm_transfer_function

    wedge = [w for w, _ in wedge_hypotheses(EDGE, A2) if w.wedge_angle == wedge_angle][0]
    img = np.array([9.0, 5.0])  # T mirrored in x = 8
    band = (500.0, 4000.0)
    b0 = float(np.arctan2(*(E - A2)[::-1]))
    psi = np.array([np.arctan2(*(T - E)[::-1]) - b0])
    r_s = np.array([np.hypot(*(T - E))])
    r_r = float(np.hypot(*(E - A2)))
    nan = np.array([np.nan])
    got = predicted_loss(nan, img[:1], img[1:], psi, r_s, r_r, r_s + r_r, A2, wedge, b0, band, C)[0]

    # the same from BTM: angles about the edge from the face below it (y = 2, x < 6), counter-
    # clockwise through the open region
    def theta(p):
        return (np.arctan2(*(p - E)[::-1]) - np.pi) % (2 * np.pi)

    freqs = table_axes(wedge_angle, receiver_angle(A2, wedge)[0])[2]
    freqs = freqs[(freqs >= band[0]) & (freqs <= band[1])]
    level = {}
    for name, p in (("cell", T), ("image", img)):
        g = WedgeGeometry(np.hypot(*(p - E)), theta(p), r_r, theta(A2), 0.0, wedge_angle)
        h = btm_transfer_function(g, freqs, C, duration=0.01, step=5e-6)
        level[name] = np.mean(20 * np.log10(np.abs(h)))
    assert got == pytest.approx(level["image"] - level["cell"], abs=0.2)


def test_a_later_arrival_diffracted_by_another_edge_is_explained_where_it_fits():
    """A second edge E2 = (7.5, 1.5) in the array's view (a pillar's corner): T's sound
    diffracted by it arrives from E2's bearing atan2(0.5, 5.5) = 5.19 degrees,
    (|T - E2| + |E2 - A| - |T - E| - |E - A|) / c = (3.536 + 5.523 - 3.162 - 4.123) / c
    = 5.17 ms after the first (worked by hand). Without E2 that arrival is unexplained at
    every cell alike; with it, T explains it and the cell (5, 5), whose path by E2 is
    |x - E2| - |x - E| = 4.301 - 3.162 m, 0.77 m longer than T's (2.2 ms), does not."""
    E2 = np.array([7.5, 1.5])
    dt = (np.hypot(*(T - E2)) + np.hypot(*(E2 - A)) - np.hypot(*(T - E)) - np.hypot(*(E - A))) / C
    assert dt == pytest.approx(5.17e-3, abs=0.01e-3)
    az2 = float(np.arctan2(0.5, 5.5))
    walls = [INNER, FLOOR, FAR]
    args = (XS, YS, A, EDGE, walls, 0.0, [(dt, az2)], None, (500, 4000), C)
    without = log_physics(*args)
    with_e2 = log_physics(*args, other_edges=[E2])
    off = (5.0, 5.0)
    assert abs(_at(without, *T) - _at(without, *off)) < 0.5
    assert _at(with_e2, *T) - _at(with_e2, *off) > 3.0


def test_the_direction_match_is_the_robust_mixture_over_its_inlier_peak():
    """p(d) = (1 - eps) N(d; 0, sigma) + eps / (2 pi) (outliers uniform over the circle),
    written out here independently: path_match is p(d) / p(0) for every d, and the outlier
    part alone is about 0.0015 of the peak for eps = 0.1, sigma = 2 degrees."""
    from nlosloc.likelihood.paths import path_match
    from nlosloc.likelihood.physics import PhysicsConfig

    cfg = PhysicsConfig(direction_outliers=0.1, sigma_azimuth=np.deg2rad(2.0))
    sigma, eps = np.deg2rad(2.0), 0.1

    def p(d):
        return (1 - eps) * np.exp(-0.5 * (d / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma) + (
            eps / (2 * np.pi)
        )

    d = np.deg2rad(np.array([0.0, 1.0, 3.0, 6.0, 30.0, 180.0]))
    got = path_match(np.zeros(len(d)), d / sigma, cfg.azimuth_floor)
    np.testing.assert_allclose(got, p(d) / p(0.0), rtol=1e-12)
    assert got[-1] == pytest.approx(0.00155, rel=0.01)
    # a time error of 2 sigma multiplies it by exp(-2)
    assert path_match(2.0, 0.0, cfg.azimuth_floor) == pytest.approx(np.exp(-2.0))
    with pytest.raises(ValueError, match="direction_outliers"):
        PhysicsConfig(direction_outliers=1.0)


def test_a_cell_hidden_only_by_a_wall_beyond_the_view_holds_with_its_probability():
    """The inner wall seen only from x = 1 to 3, its line going on (unseen) to the corner;
    no later arrival, no loss: the likelihood is the hidden-region weight times the
    behind-edge prior exp(-r_s^2 / 2 s^2), s = 6 m, relative to the best cell (worked by
    hand). T's line of sight meets y = 2 at x = 2 + 5 / 4 = 3.25: past the seen part, in
    view without the continuation (the floor), hidden with q = 0.7 with it:
    log 0.7 - 0.5 (sqrt(10) / 6)^2 = -0.4956. The cell (6.5, 6) is behind the seen part
    (x = 2.9): -0.5 (4.031 / 6)^2 = -0.2257 either way. The cell (8.6, 3.4) is hidden by the
    continuation (x = 4.75; the far wall x = 8 reaches 3.18 > 3 there): q, and its leg to
    the corner crosses the far wall's continuation above y = 3 (at y = 3.077): 1 - q more,
    log 0.7 + log 0.3 - 0.5 (2.953 / 6)^2 = -1.682."""
    inner_seen = seg([1.0, 2.0], [3.0, 2.0])
    inner_on, far_on = seg([3.0, 2.0], [6.0, 2.0]), seg([8.0, 3.0], [8.0, 9.0])
    args = (XS, YS, A, EDGE, [inner_seen, FLOOR, FAR], 0.0, [], None, (500, 4000), C)
    none = log_physics(*args)
    one = log_physics(*args, extensions=[inner_on])
    both = log_physics(*args, extensions=[inner_on, far_on])
    assert _at(none, *T) == pytest.approx(np.log(1e-4), abs=1e-6)
    assert _at(one, *T) == pytest.approx(-0.4956, abs=2e-3)
    for field in (none, one, both):
        assert _at(field, 6.5, 6.0) == pytest.approx(-0.2257, abs=2e-3)
    assert _at(one, 8.6, 3.4) == pytest.approx(np.log(0.7) - 0.1211, abs=2e-3)
    assert _at(both, 8.6, 3.4) == pytest.approx(-1.682, abs=2e-3)


def test_the_level_is_predicted_only_for_the_path_that_explains_the_arrival():
    """Three cells: the first's strongest later arrival is explained best by a path with no
    level model (another edge's diffraction), the second's by a specular; the third's by
    none, for which log_physics hands on the nearest specular in delay. The first gets no
    level prediction (NaN: the nearest specular's level says nothing of another path's);
    the other two the specular's spreading 20 log10(L_r / L_d) (no reflection point given:
    no knife-edge term)."""
    from nlosloc.likelihood.level import loss_paths
    from nlosloc.likelihood.paths import PredictedPath

    X, Y = np.array([7.0, 7.2, 7.4]), np.array([5.0, 5.0, 5.0])
    valid = np.ones(3, bool)
    l_r, l_d = np.array([9.0, 9.5, 10.0]), np.array([7.0, 7.5, 8.0])
    entries = [
        PredictedPath(np.zeros(3), 0.1, valid, None, "edge-2"),
        PredictedPath(np.zeros(3), 0.2, valid, ("specular", l_r, None, None), "specular"),
    ]
    best_e = np.array([0, 1, 1])
    freqs = np.array([500.0, 4000.0])
    spec, img_x, _ = loss_paths(entries, best_e, X, Y, EDGE, 0.0, l_d, freqs, C)
    assert np.isnan(spec[0])
    np.testing.assert_allclose(spec[1:], 20 * np.log10(l_r[1:] / l_d[1:]), rtol=1e-12)
    assert np.all(np.isnan(img_x))
