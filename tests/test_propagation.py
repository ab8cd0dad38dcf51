"""Paths and rendering against hand-derived cases and free-field physics."""

import numpy as np
import pytest

from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.propagation.render import RenderConfig, render_impulse, render_paths
from nlosloc.sim.world import build_world

FS = 48000.0
C = 343.0


def _world(*walls, refl=None):
    refl = refl or [0.9] * len(walls)
    return build_world([np.asarray(w, float) for w in walls], refl)


def _kinds(paths, kind):
    return sorted((p for p in paths if p.kind == kind), key=lambda p: p.length)


def _delay_and_gain(ir, n0, fs, fmax_frac=0.6):
    """Group delay (samples, from the phase slope) and mean |H| over the passband.

    Independent of how the impulse was rendered: a least-squares line through
    the unwrapped phase of the DFT over 5..60 % of Nyquist.
    """
    n = 4096
    h = np.fft.rfft(ir, n)
    f = np.fft.rfftfreq(n, 1 / fs)
    band = (f > 0.05 * fs / 2) & (f < fmax_frac * fs / 2)
    ph = np.unwrap(np.angle(h[band]))
    slope = np.polyfit(2 * np.pi * f[band], ph, 1)[0]
    return n0 - slope * fs, float(np.mean(np.abs(h[band])))


@pytest.mark.parametrize("r", [0.7, 1.0, 2.345, 3.1416, 5.0001, 7.77])
def test_free_field_delay_and_spreading(r):
    world = _world()
    src = np.array([0.0, 0.0, 1.2])
    rcv = np.array([r * np.cos(0.3), r * np.sin(0.3), 1.2])
    paths = find_paths(world, src, rcv, PathConfig())
    assert [p.kind for p in paths] == ["direct"]
    n0, ir = render_paths(paths, FS, C, RenderConfig())
    delay, gain = _delay_and_gain(ir, n0, FS)
    # delay r/c within a tenth of a sample
    assert abs(delay - r / C * FS) < 0.1
    # amplitude proportional to 1/r (passband gain of the band-limited impulse)
    assert gain * r == pytest.approx(1.0, rel=0.01)


def test_free_field_with_height_difference():
    world = _world()
    src, rcv = np.array([0.0, 0.0, 1.6]), np.array([3.0, 4.0, 1.0])
    (p,) = find_paths(world, src, rcv, PathConfig())
    assert p.length == pytest.approx(np.sqrt(25 + 0.36), abs=1e-12)
    assert p.elevation == pytest.approx(np.arctan2(0.6, 5.0), abs=1e-12)


def test_render_integer_delay_is_a_single_sample():
    n0, taps = render_impulse(100 / FS, 0.5, FS, RenderConfig())
    k = np.arange(n0, n0 + len(taps))
    assert taps[k == 100][0] == pytest.approx(0.5)
    assert np.max(np.abs(taps[k != 100])) < 1e-12


def test_single_reflection_hand_case():
    # wall along y = 0; source (0, 1), receiver (2, 1): image (0, -1), reflection point (1, 0)
    world = _world([[-5, 0], [5, 0]], refl=[0.8])
    paths = find_paths(
        world, [0, 1, 1], [2, 1, 1], PathConfig(reflection_order=1, diffraction=False)
    )
    (refl,) = _kinds(paths, "reflection")
    assert refl.length == pytest.approx(np.sqrt(8.0), abs=1e-12)
    np.testing.assert_allclose(refl.points[1], [1.0, 0.0], atol=1e-12)
    assert refl.gain == pytest.approx(0.8)
    assert refl.azimuth() == pytest.approx(np.arctan2(-1, -1), abs=1e-12)
    assert len(_kinds(paths, "direct")) == 1


@pytest.mark.parametrize(
    ("wall_end", "expected"),
    [(0.5, 0), (0.999, 0), (1.001, 1), (5.0, 1)],
)
def test_reflection_point_off_the_end_of_a_wall_is_rejected(wall_end, expected):
    # the reflection point is at x = 1: a wall ending before it gives no reflection
    world = _world([[-5, 0], [wall_end, 0]])
    paths = find_paths(
        world, [0, 1, 1], [2, 1, 1], PathConfig(reflection_order=2, diffraction=False)
    )
    assert len(_kinds(paths, "reflection")) == expected


def test_receiver_behind_the_wall_gets_no_reflection():
    world = _world([[-5, 0], [5, 0]])
    paths = find_paths(
        world, [0, 1, 1], [2, -1, 1], PathConfig(reflection_order=2, diffraction=False)
    )
    assert paths == []


def test_second_order_between_parallel_walls():
    # walls y = 0 and y = 3; source (0, 1), receiver (4, 1)
    world = _world([[-20, 0], [20, 0]], [[-20, 3], [20, 3]], refl=[0.9, 0.8])
    paths = find_paths(
        world, [0, 1, 1], [4, 1, 1], PathConfig(reflection_order=2, diffraction=False)
    )
    lengths = sorted(round(p.length, 9) for p in paths)
    # direct 4; first order: images (0,-1), (0,5); second order: images (0,7), (0,-5)
    expected = sorted([4.0, np.hypot(4, 2), np.hypot(4, 4), np.hypot(4, 6), np.hypot(4, 6)])
    np.testing.assert_allclose(lengths, expected, atol=1e-9)
    second = [p for p in paths if len(p.faces) == 2]
    assert sorted(round(p.gain, 12) for p in second) == [0.72, 0.72]
    for p in second:  # both reflection points lie on their walls
        ys = sorted(p.points[1:3, 1])
        np.testing.assert_allclose(ys, [0.0, 3.0], atol=1e-12)


def test_reflection_leg_blocked_by_a_screen():
    # the screen between the reflection point (1, 0) and the receiver (2, 1) blocks that leg
    world = _world([[-5, 0], [5, 0]], [[1.5, 0.2], [1.5, 0.9]])
    cfg = PathConfig(reflection_order=1, diffraction=False)
    paths = find_paths(world, [0, 1, 1], [2, 1, 1], cfg)
    assert [p for p in paths if p.faces and p.faces[0] in (0, 1)] == []


def test_thick_wall_reflects_from_its_outer_face_only():
    # a 0.2 m thick wall occupying y in [-0.2, 0]
    world = _world([[-5, -0.2], [5, -0.2], [5, 0.0], [-5, 0.0]])
    paths = find_paths(
        world, [0, 1, 1], [2, 1, 1], PathConfig(reflection_order=1, diffraction=False)
    )
    (refl,) = _kinds(paths, "reflection")
    np.testing.assert_allclose(refl.points[1], [1.0, 0.0], atol=1e-12)


def test_floor_and_ceiling_images():
    world = _world()
    cfg = PathConfig(floor_reflection=0.7, ceiling_height=2.5, ceiling_reflection=0.6)
    paths = find_paths(world, [0, 0, 1.0], [3, 0, 1.2], cfg)
    by = {p.vertical: p for p in paths}
    assert by["none"].length == pytest.approx(np.hypot(3, 0.2))
    assert by["floor"].length == pytest.approx(np.hypot(3, 2.2))
    assert by["ceiling"].length == pytest.approx(np.hypot(3, 4.0 - 1.2))
    assert by["floor"].gain == pytest.approx(0.7)
    assert by["floor"].elevation < 0 < by["ceiling"].elevation


def test_diffraction_path_around_a_thin_screen():
    # screen along x = 0 from y = 0 down to y = -5: its end (0, 0) diffracts
    world = _world([[0, 0], [0, -5]])
    src, rcv = np.array([1.0, -1.0, 1.0]), np.array([-2.0, -1.0, 1.5])
    paths = find_paths(world, src, rcv, PathConfig())
    assert not _kinds(paths, "direct")
    (d,) = [p for p in _kinds(paths, "diffraction") if np.allclose(p.points[1], [0, 0])]
    rs, rr = np.sqrt(2.0), np.sqrt(5.0)
    assert d.length == pytest.approx(np.hypot(rs + rr, 0.5), abs=1e-12)
    assert d.wedge.r_s == pytest.approx(rs)
    assert d.wedge.r_r == pytest.approx(rr)
    assert d.wedge.wedge_angle == pytest.approx(2 * np.pi)
    # the receiver is deep behind the screen: theta_r - theta_s > pi
    assert d.wedge.theta_r - d.wedge.theta_s > np.pi


def test_edge_then_wall_path_hand_case():
    # screen end at (0, 0) (screen going down), reflecting wall along y = 2
    world = _world([[0, 0], [0, -5]], [[-10, 2], [10, 2]])
    src, rcv = np.array([1.0, -1.0, 1.0]), np.array([-2.0, -1.0, 1.0])
    paths = find_paths(world, src, rcv, PathConfig())
    dr = [
        p for p in paths if p.kind == "diffraction-reflection" and np.allclose(p.points[1], [0, 0])
    ]
    assert len(dr) == 1
    # receiver mirrored in y = 2 is (-2, 5): path = |S - apex| + |apex - R'|
    assert dr[0].length == pytest.approx(np.sqrt(2) + np.hypot(2, 5), abs=1e-12)
    assert dr[0].points[2][1] == pytest.approx(2.0)


def test_total_field_is_continuous_across_the_shadow_boundary():
    """Direct + diffraction just lit equals diffraction alone just shadowed (within 1 dB)."""
    world = _world([[0, 0], [0, -5]])
    src = np.array([1.0, -1.0, 1.0])  # boundary from src through the apex: direction (-1, 1)
    levels = []
    for side in (-1, 1):
        delta = side * 2e-3
        ang = 3 * np.pi / 4 + delta  # rotate the receiver about the apex
        rcv = np.array([2.0 * np.cos(ang), 2.0 * np.sin(ang), 1.0])
        paths = find_paths(world, src, rcv, PathConfig(reflection_order=0))
        n0, ir = render_paths(paths, FS, C, RenderConfig(diffraction_duration=0.02))
        h = np.fft.rfft(ir, 8192)
        f = np.fft.rfftfreq(8192, 1 / FS)
        band = (f >= 500) & (f <= 8000)
        levels.append(20 * np.log10(np.abs(h[band])))
        kinds = {p.kind for p in paths}
        assert ("direct" in kinds) == (side < 0)
    assert np.max(np.abs(levels[0] - levels[1])) < 1.0


def test_no_path_goes_through_a_thin_screen():
    """Regression: a reflection off both sides of a thin screen at one point passed through it."""
    world = _world([[2.0, 0.5], [2.0, -3.5]], [[-1.0, 2.5], [6.0, 2.5]])
    src = np.array([3.4919, 0.3442, 1.0])
    rcv = np.array([0.0940, -0.0342, 1.0])
    paths = find_paths(world, src, rcv, PathConfig(reflection_order=3))
    for p in paths:
        for a, b in zip(p.points[:-1], p.points[1:], strict=True):
            assert not world.blocked(a, b)
            # every leg stays on one side of the screen's line, or crosses above its end
            if (a[0] - 2.0) * (b[0] - 2.0) < 0:
                y = a[1] + (b[1] - a[1]) * (2.0 - a[0]) / (b[0] - a[0])
                assert y >= 0.5 - 1e-9
    assert min(p.length for p in paths) == pytest.approx(
        np.hypot(*(src[:2] - [2.0, 0.5])) + np.hypot(*(rcv[:2] - [2.0, 0.5]))
    )
