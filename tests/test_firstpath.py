"""The first arrival as a wall's reflection or the direct sound (issue 13, section 1).

Geometry worked by hand (mirror images), independent of the code under test: the array
A = (0, 0), the target T = (3, 1) hidden by a short wall x = 1.5 (y from -1 to 1.2), in a
room whose walls y = 2 and y = -2 the camera saw. The first arrival is T's reflection off
y = 2: A mirrored is (0, 4), and T -> (0, 4) crosses y = 2 at P = (2, 2), so it comes from
45 degrees, over L_1 = |T - (0, 4)| = sqrt(18). The next is the reflection off y = -2: A
mirrored is (0, -4), L_2 = sqrt(34), crossing y = -2 at (1.2, -2), from atan2(-2, 1.2) =
-59.04 degrees, (sqrt(34) - sqrt(18)) / c = 4.631 ms later.
"""

import dataclasses

import numpy as np
import pytest

from nlosloc.likelihood.firstpath import log_first_path, room_orientation, unseen_wall
from nlosloc.likelihood.physics import PhysicsConfig
from nlosloc.perception.segments import Segment

C = 343.0
CFG = PhysicsConfig()


def seg(a, b):
    """A perceived wall from ``a`` to ``b``, seen from its right (its normal points there)."""
    p0, p1 = np.array(a, float), np.array(b, float)
    d = (p1 - p0) / np.hypot(*(p1 - p0))
    return Segment(p0, p1, np.array([d[1], -d[0]]), 2, 0.0)


TOP = seg([-1.0, 2.0], [6.0, 2.0])
BOTTOM = seg([6.0, -2.0], [-1.0, -2.0])
SCREEN = seg([1.5, -1.0], [1.5, 1.2])
WALLS = [TOP, BOTTOM, SCREEN]
XS = np.arange(-0.5, 5.0, 0.05)
YS = np.arange(-1.9, 3.5, 0.05)
FIRST = np.deg2rad(45.0)
SECOND = (np.sqrt(34.0) - np.sqrt(18.0)) / C, np.arctan2(-2.0, 1.2)


def _at(field, x, y):
    return field[int(round((y - YS[0]) / 0.05)), int(round((x - XS[0]) / 0.05))]


def test_a_reflection_first_and_one_later_arrival_fix_the_target():
    ll = log_first_path(XS, YS, [0.0, 0.0], FIRST, WALLS, 0.0, [SECOND], C, CFG)
    iy, ix = np.unravel_index(int(np.argmax(ll)), ll.shape)
    assert np.hypot(XS[ix] - 3.0, YS[iy] - 1.0) < 0.15
    # along the mirrored ray, half a metre off the target, the time difference is off by
    # (|x - A'_2| - |x - A'_1|) / c - 4.631 ms = 0.36 ms, 3.6 sigma: no perceived path
    # explains the second arrival there, at best a wall not seen (CFG.unseen_wall)
    assert _at(ll, 3.35, 0.65) < _at(ll, 3.0, 1.0) + np.log(CFG.unseen_wall) + 0.05


def test_the_direction_alone_gives_the_mirrored_ray_and_the_direct_ray_in_view():
    ll = log_first_path(XS, YS, [0.0, 0.0], FIRST, WALLS, 0.0, [], C, CFG)
    floor = np.log(CFG.floor)
    # the mirrored ray from P = (2, 2) toward -45 degrees: cells behind the screen
    for x, y in ((2.5, 1.5), (3.0, 1.0), (3.5, 0.5)):
        assert _at(ll, x, y) > np.log(0.5)
    # the direct ray at 45 degrees: in view (nothing blocks it) up to the wall y = 2
    assert _at(ll, 1.0, 1.0) > np.log(0.5)
    # beyond the wall: neither direct (blocked) nor reflected (the wall's other side)
    assert _at(ll, 3.0, 3.0) == pytest.approx(floor)
    # a cell off both rays
    assert _at(ll, 1.0, -1.0) == pytest.approx(floor)


def test_a_cell_in_plain_view_is_not_explained_by_a_reflection():
    """Without the screen, T's direct path is clear: the direct sound would come first, so
    the reflected hypothesis does not hold there and the later arrival does not help it."""
    ll = log_first_path(XS, YS, [0.0, 0.0], FIRST, [TOP, BOTTOM], 0.0, [SECOND], C, CFG)
    assert _at(ll, 3.0, 1.0) == pytest.approx(np.log(CFG.floor))


def test_the_wall_not_seen_that_explains_an_arrival_is_the_mirror_wall():
    """From A = (0, 0) an arrival from 45 degrees over 2 sqrt(2) m from the cell (2, 0) came
    off the point (1, 1) of a wall y = 1 (eq. 2): at right angles to axis-aligned walls it
    scores ``unseen_wall``; against walls at 30 degrees, the outlier part; a path shorter
    than the cell's distance has no such wall."""
    A = np.array([0.0, 0.0])
    x, y, L = np.array([2.0]), np.array([0.0]), np.array([2.0 * np.sqrt(2.0)])
    az = np.deg2rad(45.0)
    assert unseen_wall(A, x, y, L, az, 0.0, CFG)[0] == pytest.approx(CFG.unseen_wall, rel=1e-6)
    tilted = unseen_wall(A, x, y, L, az, np.deg2rad(30.0), CFG)[0]
    # (30 degrees is 10 sigma off: the outlier part alone, eps / (1 - eps) sqrt(2 pi) sigma
    # / (pi / 2) for the outliers uniform over 90 degrees, relative to the inlier peak;
    # eps = 0.5 and sigma = 3 degrees by default)
    assert (CFG.wall_outliers, CFG.sigma_wall_orientation) == (0.5, np.deg2rad(3.0))
    f = 0.5 / 0.5 * np.sqrt(2 * np.pi) * np.deg2rad(3.0) / (np.pi / 2)
    assert tilted == pytest.approx(CFG.unseen_wall * f / (1 + f), rel=1e-3)
    assert unseen_wall(A, x, y, np.array([1.9]), az, 0.0, CFG)[0] == 0.0
    # the leg P -> x = (1, 1) -> (2, 0) crosses a wall's continuation x = 1.5: held with
    # probability 1 - q; a continuation x = 3 crosses neither leg
    across, beyond = [seg([1.5, -1.0], [1.5, 2.0])], [seg([3.0, -1.0], [3.0, 2.0])]
    held = unseen_wall(A, x, y, L, az, 0.0, CFG, across)[0]
    assert held == pytest.approx((1 - CFG.wall_continues) * CFG.unseen_wall, rel=1e-6)
    assert unseen_wall(A, x, y, L, az, 0.0, CFG, beyond)[0] == pytest.approx(CFG.unseen_wall)
    # the seen walls' orientation modulo 90 degrees
    assert room_orientation(WALLS) == pytest.approx(0.0, abs=1e-9)
    assert room_orientation([]) is None


def test_a_wall_going_on_past_the_view_blocks_the_direct_ray_with_its_probability():
    """Issue 13, section 3. The camera saw only the part x < 1.5 of the wall y = 2; the rest
    is its continuation through unknown space. The direct ray at 45 degrees crosses it at
    (2, 2): beyond, the direct hypothesis holds with probability 1 - q (q =
    ``wall_continues``), where before the wall was taken as absent. In front of the wall and
    along the seen part nothing changes."""
    seen = seg([-1.0, 2.0], [1.5, 2.0])
    walls = [seen, BOTTOM, SCREEN]
    cont = [seg([1.5, 2.0], [6.0, 2.0])]
    free = log_first_path(XS, YS, [0.0, 0.0], FIRST, walls, 0.0, [], C, CFG)
    held = log_first_path(XS, YS, [0.0, 0.0], FIRST, walls, 0.0, [], C, CFG, cont)
    q = CFG.wall_continues
    # the likelihood's top (the ray's nearest cells) is in front of the wall in both
    lin = lambda ll: (np.exp(ll) - CFG.floor) / (1.0 - CFG.floor)  # noqa: E731
    assert lin(_at(held, 3.0, 3.0)) == pytest.approx((1 - q) * lin(_at(free, 3.0, 3.0)), rel=1e-6)
    assert _at(held, 1.0, 1.0) == pytest.approx(_at(free, 1.0, 1.0))
    assert lin(_at(free, 3.0, 3.0)) > 0.5
    # q = 0: the continuation is ignored
    none = log_first_path(
        XS,
        YS,
        [0.0, 0.0],
        FIRST,
        walls,
        0.0,
        [],
        C,
        dataclasses.replace(CFG, wall_continues=0.0),
        cont,
    )
    np.testing.assert_allclose(none, free)
