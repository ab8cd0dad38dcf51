"""Observation likelihoods: rays, camera (eq. 4), the published ones (eqs. 5-8), physics."""

import numpy as np
import pytest

from nlosloc.io import Scan
from nlosloc.likelihood.paper import diffraction_direction, reflection_direction
from nlosloc.likelihood.paths import receiver_angle
from nlosloc.likelihood.physics import log_physics
from nlosloc.likelihood.rays import log_gaussian, log_ray
from nlosloc.likelihood.visual import log_camera
from nlosloc.observe import observe_session
from nlosloc.perception.wedge import Wedge
from simcache import simulated_copy as _sim

XS = np.arange(-1.0, 6.0, 0.05)
YS = np.arange(-4.0, 3.0, 0.05)


def _at(field, x, y):
    return field[int(round((y - YS[0]) / 0.05)), int(round((x - XS[0]) / 0.05))]


def test_ray_is_narrow_in_angle_and_wide_in_range():
    ll = log_ray(XS, YS, np.array([0.0, 0.0]), 0.0, np.deg2rad(2.0), 4.0)
    assert _at(ll, 1.0, 0.0) == pytest.approx(np.log(1e-3 + (1 - 1e-3) * np.exp(-1 / 32)), abs=1e-9)
    # a cell 0.15 m off the ray at 2 m: Gaussian in its angle (and the range term)
    off, on = _at(ll, 2.0, 0.15), _at(ll, 2.0, 0.0)
    dphi = np.arctan2(0.15, 2.0) / np.deg2rad(2.0)
    expect = np.exp(-0.5 * dphi**2 - 0.5 * (2.0**2 + 0.15**2 - 4.0) / 16.0)
    assert np.exp(off - on) == pytest.approx(expect, rel=0.02)
    # behind the origin: the floor
    assert _at(ll, -0.5, 0.0) == pytest.approx(np.log(1e-3))


def test_gaussian_peaks_at_its_mean():
    ll = log_gaussian(XS, YS, np.array([1.0, -1.0]), np.eye(2) * 0.01)
    iy, ix = np.unravel_index(np.argmax(ll), ll.shape)
    assert XS[ix] == pytest.approx(1.0, abs=1e-9)
    assert YS[iy] == pytest.approx(-1.0, abs=1e-9)


def test_camera_no_detection_clears_only_the_detectable_region():
    # robot at the origin facing +x, 90 deg field of view, a wall 2 m ahead
    n = 181
    scan = Scan(0.0, -np.pi / 4, (np.pi / 2) / (n - 1), np.full(n, np.nan), np.zeros((0, 2)))
    ang = scan.angle_min + scan.angle_increment * np.arange(n)
    scan.ranges = 2.0 / np.cos(ang)
    ll = log_camera(scan, np.array([0.0, 0.0, 0.0]), 6.0, 0.9, XS, YS)
    assert _at(ll, 1.0, 0.0) == pytest.approx(np.log(0.1))  # visible, in range
    assert _at(ll, 3.0, 0.0) == 0.0  # behind the wall
    assert _at(ll, -0.5, 0.0) == 0.0  # behind the camera
    assert _at(ll, 1.0, 1.5) == 0.0  # outside the field of view


def test_camera_detection_is_a_gaussian_at_the_map_position():
    scan = Scan(0.0, -0.5, 0.01, np.full(101, 3.0), np.array([[1.0, 0.5]]))
    pose = np.array([1.0, -1.0, np.pi / 2])  # robot frame (1, 0.5) -> map (0.5, 0)
    ll = log_camera(scan, pose, 6.0, 0.9, XS, YS, detection_sigma=0.1)
    iy, ix = np.unravel_index(np.argmax(ll), ll.shape)
    assert (XS[ix], YS[iy]) == (pytest.approx(0.5, abs=1e-9), pytest.approx(0.0, abs=1e-9))
    assert scan.detections is not None
    no_verdict = Scan(0.0, -0.5, 0.01, np.full(101, 3.0), None)
    assert log_camera(no_verdict, pose, 6.0, 0.9, XS, YS) is None
    # a frame without a depth profile: a detection still places the target, but "none seen"
    # says nothing (there is no region it is known to have looked at)
    blind = Scan(0.0, -0.5, 0.01, np.array([]), np.array([[1.0, 0.5]]))
    np.testing.assert_array_equal(log_camera(blind, pose, 6.0, 0.9, XS, YS), ll)
    blind.detections = np.zeros((0, 2))
    assert log_camera(blind, pose, 6.0, 0.9, XS, YS) is None


@pytest.mark.parametrize("k", [3, 5, 8])
def test_published_directions_point_at_the_target(k):
    """eq. 6 with the true NLOS angle, and eqs. 7-8 with the true reflection point."""
    sim = _sim(f"chamber:{k}")
    rec = sim.events[0]
    a, e, s = rec.pose[:2], np.array([2.0, 0.5]), rec.source[:2]
    nlos = np.arctan2(*(s - e)[::-1]) - np.arctan2(*(e - a)[::-1])
    theta = diffraction_direction(a, e, -1, abs(nlos))
    assert np.angle(np.exp(1j * (theta - np.arctan2(*(s - e)[::-1])))) == pytest.approx(0, abs=1e-9)
    refl = next(p for p in rec.centre_paths if p.kind == "reflection" and len(p.faces) == 1)
    point = refl.points[1]
    theta_r = reflection_direction(a, point, 0.0)  # the reflecting wall runs along x
    assert np.angle(np.exp(1j * (theta_r - np.arctan2(*(s - point)[::-1])))) == pytest.approx(
        0, abs=1e-6
    )


def test_receiver_angle_of_the_chamber():
    edge = Wedge(np.array([2.0, 0.5]), -1, np.array([0.0, -1.0]))
    theta_r, psi_max = receiver_angle(np.array([0.0, 0.0]), edge)
    # the array sees the screen's end at 284 deg from its face; 104 deg of shadow behind it
    assert np.degrees(theta_r) == pytest.approx(284.04, abs=0.01)
    assert np.degrees(psi_max) == pytest.approx(104.04, abs=0.01)


@pytest.mark.parametrize("k", [2, 4, 7])
def test_physics_likelihood_supports_the_target_and_not_the_lit_region(k):
    sim = _sim(f"chamber:{k}")
    obs = observe_session(sim.session)[0]
    an = obs.analysis
    later = [(a.onset, a.azimuth_map) for a in an.arrivals[1:]]
    ll = log_physics(
        XS,
        YS,
        obs.origin,
        obs.edge,
        obs.walls,
        an.first.onset,
        later,
        obs.loss_db,
        an.band,
        343.0,
    )
    truth = sim.events[0].source[:2]
    # the true cell is within the top 1 % of the grid
    assert _at(ll, *truth) >= np.quantile(ll, 0.99)
    # a cell in plain view of the array (in front of the screen) gets the floor
    assert _at(ll, 1.0, 0.0) == pytest.approx(np.log(1e-4))
