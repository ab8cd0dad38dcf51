"""Second-order (edge-to-edge) BTM diffraction, tested against physics.

Conventions as in test_btm_physics.py: direct wave e^{-jkr}/r, H(f) = int h(t) e^{-j2 pi f t} dt,
angles from a wedge's reference face through its open region.

The checks, each against something computed independently of the quadrature in btm2.py:
  - the double edge integral accumulated on a fine grid of edge elements (EDtoolbox style);
  - the step at the onset and the high-frequency limit against Keller/UTD double diffraction;
  - the thin-end limit: a wall end of thickness d -> 0 tends to one 2 pi wedge;
  - the half-field rule at the zone boundaries of either edge;
  - reciprocity;
  - the level and time of the two-corner first arrival against full-wave FDTD runs.
"""

from __future__ import annotations

import json
import time
from pathlib import Path as FsPath

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt, upfirdn

from nlosloc.sim.propagation.btm import WedgeGeometry, btm_transfer_function
from nlosloc.sim.propagation.btm2 import (
    EdgePairGeometry,
    btm2_bin_integrals,
    btm2_fine_response,
    btm2_fine_responses,
    btm2_response,
    btm2_transfer_function,
)
from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.propagation.render import (
    RenderConfig,
    render_diffraction,
    render_paths,
    sinc_kernel,
)
from nlosloc.sim.propagation.utd import utd_diffraction_coefficient
from nlosloc.sim.world import build_world, nlos_angle

C = 343.0
CORNER = 1.5 * np.pi
THIN = 2.0 * np.pi
FULLWAVE = FsPath(__file__).resolve().parents[1] / ".." / "shared" / "fullwave"


def db(x):
    return 20.0 * np.log10(np.abs(x))


def beta_sum(nu, phis, x):
    """beta(eta) = sum sin(nu phi) / (cosh(nu eta) - cos(nu phi)), written out."""
    x = np.asarray(x, dtype=float)
    return sum(np.sin(nu * p) / (np.cosh(nu * x) - np.cos(nu * p)) for p in phis)


def phis(a, b):
    return np.pi + np.array([a + b, a - b, -a + b, -a - b])


# A thick wall end: the wall occupies x < 0, 0 < y < d; corner E1 = (0, d) (top), E2 = (0, 0).
# About E1 angles are measured from the end face (pointing -y) counter-clockwise, about E2 from
# the end face (pointing +y) clockwise; so E2 is at theta = 0 about E1 and vice versa.


def end_pair(source, receiver, d, dz=0.0):
    """EdgePairGeometry source -> E1 (0, d) -> E2 (0, 0) -> receiver (plan points)."""
    s = np.asarray(source, float) - [0.0, d]
    r = np.asarray(receiver, float)
    th_s = np.mod(np.arctan2(s[1], s[0]) + 0.5 * np.pi, 2 * np.pi)
    th_r = np.mod(0.5 * np.pi - np.arctan2(r[1], r[0]), 2 * np.pi)
    return EdgePairGeometry(
        float(np.hypot(*s)), th_s, d, 0.0, 0.0, float(np.hypot(*r)), th_r, dz, CORNER, CORNER, True
    )


def end_first_order_top(source, receiver, d):
    """First order at E1 (0, d), same angle convention (None if the receiver is not in view)."""
    s = np.asarray(source, float) - [0.0, d]
    r = np.asarray(receiver, float) - [0.0, d]
    th_s = np.mod(np.arctan2(s[1], s[0]) + 0.5 * np.pi, 2 * np.pi)
    th_r = np.mod(np.arctan2(r[1], r[0]) + 0.5 * np.pi, 2 * np.pi)
    if not 0.0 < th_r < CORNER:
        return None
    return WedgeGeometry(float(np.hypot(*s)), th_s, float(np.hypot(*r)), th_r, 0.0, CORNER)


def thin_edge(source, receiver, dz=0.0):
    """The d -> 0 limit: a thin screen along y = 0, x < 0, angles from its face (-x) clockwise."""
    s, r = np.asarray(source, float), np.asarray(receiver, float)
    th_s = np.mod(np.pi - np.arctan2(s[1], s[0]), 2 * np.pi)
    th_r = np.mod(np.pi - np.arctan2(r[1], r[0]), 2 * np.pi)
    return WedgeGeometry(float(np.hypot(*s)), th_s, float(np.hypot(*r)), th_r, dz, THIN)


SOURCE = (-0.5, 1.0)


# --------------------------------------------------------------------------------------------
# the double integral itself
# --------------------------------------------------------------------------------------------


def brute_cumulative(g: EdgePairGeometry, s_list, half_len=1.2, h=0.002):
    """int int_{tau < tau0 + s} f_plane (nu1 nu2 / 16 pi^2) beta1 beta2 / (m e l) dz1 dz2.

    Eq. (1) of btm2.py on a grid of edge elements of size h (EDtoolbox's BIGEDGESTEPMATRIX
    approach), cosh(eta) written as in EDwedge2nd.m.
    """
    z = np.arange(-half_len, half_len, h) + 0.5 * h
    z1, z2 = np.meshgrid(z, z, indexing="ij")
    zr = g.dz
    m = np.hypot(g.r_s, z1)
    e = np.hypot(g.r_12, z2 - z1)
    l_ = np.hypot(g.r_r, z2 - zr)
    ch1 = (m * e + z1 * (z1 - z2)) / (g.r_s * g.r_12)
    ch2 = (e * l_ + (z2 - z1) * (z2 - zr)) / (g.r_12 * g.r_r)
    eta1 = np.arccosh(np.maximum(ch1, 1.0))
    eta2 = np.arccosh(np.maximum(ch2, 1.0))
    f_plane = 0.5 if g.along_plane else 1.0
    amp = (
        f_plane
        * g.nu1
        * g.nu2
        / (16 * np.pi**2)
        * beta_sum(g.nu1, g.phis1(), eta1)
        * beta_sum(g.nu2, g.phis2(), eta2)
        / (m * e * l_)
        * h
        * h
    )
    tau = (m + e + l_ - g.onset_distance()) / C
    order = np.argsort(tau.ravel())
    return np.interp(s_list, tau.ravel()[order], np.cumsum(amp.ravel()[order]))


@pytest.mark.parametrize(
    "geom",
    [
        # adjacent corners of a 0.3 m thick end, receiver deep in the shadow
        EdgePairGeometry(
            1.0, 0.5 * np.pi, 0.3, 0.0, 1.5 * np.pi, 1.5, 1.2, 0.0, CORNER, CORNER, True
        ),
        # two separate thin-screen edges, oblique (dz != 0)
        EdgePairGeometry(0.8, 2.0, 0.5, 4.0, 0.7, 1.1, 5.0, 0.4, THIN, THIN, False),
    ],
)
def test_bin_integrals_match_edge_element_sum(geom):
    s = np.array([2e-5, 1e-4, 3e-4, 1e-3])  # level curves well inside the +-1.2 m grid
    ours = np.cumsum(btm2_bin_integrals(geom, np.concatenate([[0.0], s]), C))
    ref = brute_cumulative(geom, s)
    # grid of 2 mm elements: its own error is ~1e-3 at 20 us, < 2e-4 beyond
    np.testing.assert_allclose(ours[:1], ref[:1], rtol=2e-3)
    np.testing.assert_allclose(ours[1:], ref[1:], rtol=5e-4)


def test_onset_step_equals_stationary_point_value():
    # h2(tau0+) = 2 pi c K beta1(0) beta2(0) / sqrt(L r_S r_12 r_R) (dz = 0): the 2-D
    # stationary-phase value (Hessian of m + e + l: [[1/rS + 1/d, -1/d], [-1/d, 1/d + 1/rR]])
    for g in (
        EdgePairGeometry(1.0, 3.6, 0.3, 0.0, 0.0, 1.5, 3.9, 0.0, CORNER, CORNER, True),
        EdgePairGeometry(1.1, 0.9, 0.6, 4.4, 1.2, 1.4, 3.9, 0.0, THIN, CORNER, False),
    ):
        b1 = beta_sum(g.nu1, g.phis1(), 0.0)
        b2 = beta_sum(g.nu2, g.phis2(), 0.0)
        expected = (
            2
            * np.pi
            * C
            * g.prefactor()
            * b1
            * b2
            / np.sqrt(g.plan_length * g.r_s * g.r_12 * g.r_r)
        )
        got = btm2_response(g, np.array([1e-12]), C)[0]
        assert got == pytest.approx(expected, rel=1e-6)


def test_high_frequency_limit_is_keller_double_diffraction():
    # Away from zone boundaries H2 -> D1 D2 e^{-jkL} / sqrt(r_S r_12 r_R L) (Keller's GTD for
    # two parallel edges, D from the UTD module with F -> 1): checks nu1 nu2 / 16 pi^2 and the sign
    g = EdgePairGeometry(1.1, 0.9, 0.6, 4.4, 1.2, 1.4, 3.9, 0.0, THIN, CORNER, False)
    f = np.array([4000.0, 16000.0, 32000.0])
    k = 2 * np.pi * f / C
    h2 = btm2_transfer_function(g, f, C, duration=0.02, step=5e-7)
    # distance parameters of the two diffractions (any large k L gives F ~ 1 here)
    l1 = g.r_s * g.r_12 / (g.r_s + g.r_12)
    l2 = g.r_r * (g.r_s + g.r_12) / g.plan_length
    d1 = utd_diffraction_coefficient(g.theta_21, g.theta_s, THIN, k, l1)
    d2 = utd_diffraction_coefficient(g.theta_r, g.theta_12, CORNER, k, l2)
    gtd = d1 * d2 / np.sqrt(g.r_s * g.r_12 * g.r_r * g.plan_length)
    ratio = h2 / gtd
    mag, phase = np.abs(np.abs(ratio) - 1.0), np.abs(np.angle(ratio))
    # the O(1/k) corrections shrink with frequency: |H| 6.4 %, 0.6 %, 0.04 %; phase 0.11,
    # 0.042, 0.023 rad
    assert np.all(np.diff(mag) < 0)
    assert np.all(np.diff(phase) < 0)
    assert mag[-1] < 3e-3
    assert phase[-1] < 0.03


def test_reciprocity_of_the_pair_response():
    for g in (
        EdgePairGeometry(1.0, 3.6, 0.3, 0.0, 0.0, 1.5, 3.9, 0.25, CORNER, CORNER, True),
        EdgePairGeometry(0.8, 2.0, 0.5, 4.0, 0.7, 1.1, 4.1, -0.4, THIN, CORNER, False),
    ):
        s_edges = np.concatenate([[0.0], (0.4 + np.arange(2000)) * 2.6e-6])
        a = btm2_bin_integrals(g, s_edges, C)
        b = btm2_bin_integrals(g.reversed(), s_edges, C)
        assert g.reversed().onset_distance() == pytest.approx(g.onset_distance(), abs=1e-12)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-7 * np.abs(a).max())


# --------------------------------------------------------------------------------------------
# thin-end limit
# --------------------------------------------------------------------------------------------

BAND = np.array([500.0, 1000.0, 2000.0, 3000.0])
RAPIDITY = np.arange(-40.0, 40.0, 0.01)


def _thick_end_total(source, receiver, d, freqs):
    """H of a thick end: second order plus first order at E1 when the receiver sees it.

    The source (above, x < 0) is in the solid wedge of E2, so E2 has no first order.
    """
    h = btm2_transfer_function(end_pair(source, receiver, d), freqs, C, relative_to_onset=False)
    top = end_first_order_top(source, receiver, d)
    if top is not None:
        h = h + btm_transfer_function(top, freqs, C, relative_to_onset=False)
    return h


def limit_directivity(receiver, orders=(2,)):
    """Directivities of the thick end for d -> 0 and of the thin screen, vs rapidity eta.

    With z2 = z1 + d sinh(w) the edge-to-edge leg gives dz2 / e = dw, and cosh(eta) of each
    edge becomes the cosh of a difference of rapidities (cosh eta1 = cosh(alpha - w) with
    sinh(alpha) = (z1 - zS) / r_S, ...). So in the limit the line integrals over z2, z3, ...
    collapse to convolutions: the along-face path of order n has the directivity
    (-nu/4 pi)^n (1/2)^(n-1) (beta1 * beta_mid^(n-2) * beta2)(eta), with 1/2 per leg along
    the face (EDwedgeN.m's multfac) and beta_mid the beta sum of a corner seen from its own
    face toward its own face (theta = 0, 0). The first order at E1, when the receiver sees
    it, is added as is. The thin screen's is -(1/8 pi) beta_thin(eta), with the same eta.
    Even orders only: the receivers used see E2 alone, so every path ends E1 -> E2.
    """
    nu, w = 2.0 / 3.0, RAPIDITY
    kf, h = nu / (4 * np.pi), w[1] - w[0]
    th_s = np.mod(np.arctan2(SOURCE[1], SOURCE[0]) + 0.5 * np.pi, 2 * np.pi)
    th_r = np.mod(0.5 * np.pi - np.arctan2(receiver[1], receiver[0]), 2 * np.pi)
    b1 = beta_sum(nu, phis(th_s, 0.0), w)
    b2 = beta_sum(nu, phis(0.0, th_r), w)
    bm = beta_sum(nu, phis(0.0, 0.0), w)
    out = np.zeros_like(w)
    for n in orders:
        x = b1
        for _ in range(n - 2):
            x = np.convolve(x, bm, "same") * h
        out += kf**n * 0.5 ** (n - 1) * np.convolve(x, b2, "same") * h
    th_r1 = np.mod(np.arctan2(receiver[1], receiver[0]) + 0.5 * np.pi, 2 * np.pi)
    if 0.0 < th_r1 < CORNER:  # E1 in view (d -> 0)
        out += -kf * beta_sum(nu, phis(th_s, th_r1), w)
    thin = thin_edge(SOURCE, receiver)
    return out, -(1 / (8 * np.pi)) * beta_sum(0.5, thin.phis(), w)


def _receiver(deg, r=1.3):
    return r * np.array([np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))])


@pytest.mark.parametrize("receiver_deg", [-150.0, -100.0, -85.0])
def test_thin_end_limit(receiver_deg):
    """Thickness d -> 0: first order at both corners + second order -> the 2 pi wedge.

    -150 and -100 deg (x < 0) get the second order alone, -85 deg (x > 0) also the first order
    at E1. The level difference to the thin screen at 0.5-3 kHz shrinks with d (about linearly)
    toward the d -> 0 limit of these two orders, a deficit of 0.2-0.5 dB: the higher orders along
    the end face, which BTM truncated at second order leaves out, survive d -> 0 (see
    test_thin_end_limit_of_the_order_series). Tolerance: within 0.2 dB of that limit at
    d = 3 mm; the deviation decreases monotonically over d = 0.3, 0.1, 0.03, 0.01, 0.003 m.
    """
    rec = _receiver(receiver_deg)
    d_lim, d_thin = limit_directivity(rec)
    i0 = int(np.argmin(np.abs(RAPIDITY)))
    limit_db = db(d_lim[i0] / d_thin[i0])
    assert -0.5 < limit_db < -0.15
    ref = btm_transfer_function(thin_edge(SOURCE, rec), BAND, C, relative_to_onset=False)
    dev = []
    for d in (0.3, 0.1, 0.03, 0.01, 0.003):
        level = db(_thick_end_total(SOURCE, rec, d, BAND) / ref)
        dev.append(float(np.max(np.abs(level - limit_db))))
    assert np.all(np.diff(dev) < 0), dev
    assert dev[-1] < 0.2, dev
    assert dev[0] > 1.0, dev  # a 0.3 m end is not thin: the test discriminates


@pytest.mark.parametrize("receiver_deg", [-150.0, -100.0])
def test_thin_end_limit_of_the_order_series(receiver_deg):
    """(a) Our 2-D quadrature at d = 1 mm follows the d -> 0 limit of the second order;
    (b) the along-face series 2 + 4 + 6 converges to the thin screen: it is the truncation,
    not the factor 1/2, that leaves the few-tenths-of-a-dB deficit of the second order alone.
    """
    rec = _receiver(receiver_deg)
    w = RAPIDITY
    d2, d_thin = limit_directivity(rec, (2,))
    d246, _ = limit_directivity(rec, (2, 4, 6))
    early = np.abs(w) < 1.0  # the early part of the response, where the level is decided
    r2 = np.abs(d2[early] / d_thin[early] - 1).max()
    r246 = np.abs(d246[early] / d_thin[early] - 1).max()
    assert 0.02 < r2 < 0.08  # second order alone: 3-6 % low
    assert r246 < 0.012

    # (a) h2(s) at d = 1 mm against h_thin(s) D2(eta(s)) / D_thin(eta(s)), eta(s) the thin
    # screen's (the same line integral over the edge, with another directivity)
    thin = thin_edge(SOURCE, rec)
    s = np.array([1e-4, 3e-4, 1e-3, 3e-3])  # >> d / c = 3 us
    tau0 = (thin.r_s + thin.r_r) / C
    q = C * C * s * (s + 2 * tau0) / (2 * thin.r_s * thin.r_r)
    eta = np.arccosh(1 + q)
    h_thin = (
        -(C * 0.5 / (2 * np.pi))
        * beta_sum(0.5, thin.phis(), eta)
        / (thin.r_s * thin.r_r * np.sinh(eta))
    )
    predicted = h_thin * np.interp(eta, w, d2) / np.interp(eta, w, d_thin)
    np.testing.assert_allclose(
        btm2_response(end_pair(SOURCE, rec, 1e-3), s, C), predicted, rtol=0.01
    )


# --------------------------------------------------------------------------------------------
# half-field rule at the zone boundaries
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("delta", [1e-3, 1e-6])
def test_half_field_rule_at_the_second_edges_shadow_boundary(delta):
    """The receiver crosses the extension of the end face below the wall (theta_R = pi about E2).

    On the x > 0 side it sees E1 and the first-order wave E1 -> R exists; on the other side it is
    gone, and the second-order term must jump by exactly that wave (+- half of it on either side).
    """
    d, r_r = 0.3, 1.2
    freqs = np.array([300.0, 1000.0, 3000.0])
    sides = []
    for sign in (-1.0, 1.0):
        alpha = 0.5 * np.pi - (np.pi + sign * delta)  # direction of R from E2
        rec = r_r * np.array([np.cos(alpha), np.sin(alpha)])
        sides.append(
            btm2_transfer_function(
                end_pair(SOURCE, rec, d), freqs, C, duration=0.03, relative_to_onset=False
            )
        )
    alpha = 0.5 * np.pi - (np.pi - delta)
    rec_lit = r_r * np.array([np.cos(alpha), np.sin(alpha)])  # x > 0: E1 in view
    h1 = btm_transfer_function(
        end_first_order_top(SOURCE, rec_lit, d), freqs, C, duration=0.03, relative_to_onset=False
    )
    jump = sides[1] - sides[0]
    # the jump is the first-order wave, to O(delta) (1.1e-3 at 1e-3 rad)
    np.testing.assert_allclose(np.abs(jump / h1 - 1), 0.0, atol=max(4 * delta, 5e-5))


def test_half_field_rule_at_the_first_edges_shadow_boundary():
    """The source crosses the extension of the end face above the wall (theta_S = pi about E1).

    For x > 0 the source sees E2 and S -> E2 -> R exists; the second order takes it over.
    """
    d, r_s, delta = 0.3, 1.1, 1e-6
    rec = 1.3 * np.array([np.cos(np.deg2rad(-140.0)), np.sin(np.deg2rad(-140.0))])
    freqs = np.array([300.0, 1000.0, 3000.0])
    sides = []
    for sign in (-1.0, 1.0):
        th_s = np.pi + sign * delta  # about E1 from the end face (pointing -y), counter-clockwise
        src = np.array([0.0, d]) + r_s * np.array(
            [np.cos(th_s - 0.5 * np.pi), np.sin(th_s - 0.5 * np.pi)]
        )
        sides.append(
            btm2_transfer_function(
                end_pair(src, rec, d), freqs, C, duration=0.03, relative_to_onset=False
            )
        )
    th_s = np.pi - delta
    src = np.array([0.0, d]) + r_s * np.array(
        [np.cos(th_s - 0.5 * np.pi), np.sin(th_s - 0.5 * np.pi)]
    )
    assert src[0] > 0  # this side sees E2
    th_src_e2 = np.mod(0.5 * np.pi - np.arctan2(src[1], src[0]), 2 * np.pi)
    th_rec_e2 = np.mod(0.5 * np.pi - np.arctan2(rec[1], rec[0]), 2 * np.pi)
    g1 = WedgeGeometry(float(np.hypot(*src)), th_src_e2, 1.3, th_rec_e2, 0.0, CORNER)
    h1 = btm_transfer_function(g1, freqs, C, duration=0.03, relative_to_onset=False)
    jump = sides[1] - sides[0]  # dark side minus the side that also has S -> E2 -> R
    np.testing.assert_allclose(np.abs(jump / h1 - 1), 0.0, atol=5e-5)


# --------------------------------------------------------------------------------------------
# paths in a world
# --------------------------------------------------------------------------------------------


def _end_world(d, reflector=True, far=-30.0):
    """A semi-infinite wall of thickness d ending at x = 0 (0 < y < d), and a reflector."""
    walls = [np.array([[far, 0.0], [0.0, 0.0], [0.0, d], [far, d]])]
    if reflector:
        walls.append(np.array([[1.8, -0.6], [1.8, 2.4]]))
    return build_world(walls, [1.0] * len(walls))


def test_total_field_continuous_across_the_end_face_extension():
    """Rendered total response just left and right of x = 0 below the wall: no jump.

    Right of it the first-order path via E1 exists, left of it not; the pair path makes up for it.
    """
    world = _end_world(0.3, reflector=False)
    fs = 48000.0
    src = np.array([-0.5, 1.0, 1.2])
    irs = []
    kinds = []
    for x in (-1e-7, 1e-7):
        paths = find_paths(world, src, np.array([x, -1.0, 1.2]), PathConfig())
        near = [p for p in paths if p.length < 10.0]  # not those around the far end, 30 m away
        kinds.append(sorted(p.kind for p in near))
        irs.append(render_paths(near, fs, C, RenderConfig()))
    assert kinds == [["diffraction-diffraction"], ["diffraction", "diffraction-diffraction"]]
    (n0a, a), (n0b, b) = irs
    assert n0a == n0b
    assert len(a) == len(b)
    assert np.max(np.abs(a - b)) < 2e-4 * np.max(np.abs(b))


def test_reciprocity_in_a_world():
    world = _end_world(0.1)
    a3, b3 = np.array([-1.16, 0.95, 1.0]), np.array([-1.4, -1.2, 1.3])
    fwd = [p for p in find_paths(world, a3, b3, PathConfig()) if p.pair is not None]
    bwd = [p for p in find_paths(world, b3, a3, PathConfig()) if p.pair is not None]
    assert len(fwd) == len(bwd) > 0
    assert sorted(round(p.length, 9) for p in fwd) == sorted(round(p.length, 9) for p in bwd)
    n0a, ira = render_paths(fwd, 48000.0, C, RenderConfig())
    n0b, irb = render_paths(bwd, 48000.0, C, RenderConfig())
    assert n0a == n0b
    np.testing.assert_allclose(irb, ira, rtol=0, atol=1e-6 * np.abs(ira).max())


def test_first_arrival_behind_a_thick_end_is_the_corner_pair():
    """0.1 m thick semi-infinite occluder, a reflector, target 100 deg into the shadow."""
    d = 0.1
    world = _end_world(d)
    robot = np.array([-1.4, -1.2])
    corner = np.array([0.0, 0.0])
    e2 = next(i for i, e in enumerate(world.edges) if np.allclose(e.apex, corner))
    e1 = next(i for i, e in enumerate(world.edges) if np.allclose(e.apex, [0.0, d]))
    b = np.arctan2(*(corner - robot)[::-1])
    target = corner + 1.5 * np.array([np.cos(b + np.deg2rad(100)), np.sin(b + np.deg2rad(100))])
    assert np.rad2deg(nlos_angle(world.edges[e2], robot, target)) == pytest.approx(100.0)
    src, rcv = np.r_[target, 1.0], np.r_[robot, 1.0]

    paths = sorted(find_paths(world, src, rcv, PathConfig()), key=lambda p: p.length)
    first, second = paths[0], paths[1]
    assert first.kind == "diffraction-diffraction"
    assert (first.edge, first.edge2, first.order) == (e1, e2, 2)
    assert first.pair is not None
    assert first.pair.along_plane
    assert first.wedge is None
    expected = np.hypot(*(target - [0, d])) + d + np.hypot(*robot)
    assert first.length == pytest.approx(expected, abs=1e-12)
    assert first.azimuth() == pytest.approx(np.arctan2(*(corner - robot)[::-1]), abs=1e-12)
    assert second.kind == "reflection"
    assert second.length - first.length > 3.0  # the reflection is ~9 ms later
    # no first-order path from either corner of the end: each sees only one of them
    assert not [p for p in paths if p.kind == "diffraction" and p.edge in (e1, e2)]
    assert all(p.order <= 3 for p in paths)
    kinds = {p.kind for p in paths}
    assert {"reflection-diffraction-diffraction", "diffraction-diffraction-reflection"} <= kinds

    # the rendered response up to the reflection is the pair's pulse alone
    fs = 48000.0
    n0, ir = render_paths(paths, fs, C, RenderConfig())
    m0, pulse = render_diffraction(first, fs, C, RenderConfig())
    assert n0 == m0
    stop = int(second.delay(C) * fs) - RenderConfig().half_width - n0
    np.testing.assert_allclose(ir[:stop], pulse[:stop], rtol=0, atol=1e-12)
    assert np.abs(pulse).max() > 0.02 * np.abs(ir).max()  # ~30 dB below the reflection

    # switched off, the target has no first arrival from the end at all
    off = find_paths(world, src, rcv, PathConfig(second_order_diffraction=False))
    assert min(p.length for p in off) == pytest.approx(second.length)


def test_rendering_a_pair_path_is_fast():
    world = _end_world(0.1)
    paths = find_paths(world, [-1.16, 0.95, 1.0], [-1.4, -1.2, 1.3], PathConfig())
    pair = next(p for p in paths if p.kind == "diffraction-diffraction")
    cfg = RenderConfig(oversample=8, diffraction_duration=0.005)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        render_diffraction(pair, 48000.0, C, cfg)
        best = min(best, time.perf_counter() - t)
    assert best < 0.2


# --------------------------------------------------------------------------------------------
# the fast rules used for rendering, against the full-accuracy ones
# --------------------------------------------------------------------------------------------

FS = 48000.0
STEP = 1.0 / (RenderConfig().oversample * FS)


def _near_e2_boundary(delta, d=0.3, r_r=1.2):
    """Receiver delta rad off the extension of the end face below the wall (theta_R = pi)."""
    alpha = 0.5 * np.pi - (np.pi + delta)
    return end_pair(SOURCE, r_r * np.array([np.cos(alpha), np.sin(alpha)]), d)


def _near_e1_boundary(delta, d=0.3, r_s=1.1):
    """Source delta rad off the extension of the end face above the wall (theta_S = pi)."""
    th_s = np.pi + delta
    src = np.array([0.0, d]) + r_s * np.array(
        [np.cos(th_s - 0.5 * np.pi), np.sin(th_s - 0.5 * np.pi)]
    )
    return end_pair(src, _receiver(-140.0), d)


FAST_CASES = {
    # the receiver 1e-3 rad from edge 2's shadow boundary, on either side (and closer)
    "receiver 1e-3 in shadow": _near_e2_boundary(1e-3),
    "receiver 1e-3 lit": _near_e2_boundary(-1e-3),
    "receiver 1e-6 in shadow": _near_e2_boundary(1e-6),
    # the source near edge 1's boundary
    "source 1e-3 dark": _near_e1_boundary(1e-3),
    "source 1e-3 sees E2": _near_e1_boundary(-1e-3),
    # close edges: adjacent corners of a thin wall end, f_plane = 1/2
    "end 0.02 m": end_pair(SOURCE, _receiver(-140.0), 0.02),
    "end 0.02 m near boundary": _near_e2_boundary(1e-3, d=0.02),
    "end 0.1 m": end_pair(SOURCE, _receiver(-100.0), 0.1),
    "end 0.3 m deep shadow": end_pair(SOURCE, _receiver(-30.0), 0.3),
    # distant edges: two thin screens 3 m apart
    "screens 3 m apart": EdgePairGeometry(1.0, 2.0, 3.0, 4.0, 0.7, 1.5, 5.0, 0.0, THIN, THIN),
    "screens 3 m apart, near boundary": EdgePairGeometry(
        1.0, np.pi + 0.3, 3.0, 4.0, 2.0, 1.5, np.pi + 2.0 + 1e-3, 0.0, THIN, THIN
    ),
    # dz != 0: floor and ceiling images
    "end 0.02 m, dz 0.9": end_pair(SOURCE, _receiver(-170.0), 0.02, dz=0.9),
    "end 0.1 m, dz 2.4": end_pair(SOURCE, _receiver(-140.0), 0.1, dz=2.4),
    "screens 3 m apart, dz 3": EdgePairGeometry(
        1.0, 0.5, 3.0, 3.64, 1.0, 1.5, 5.0, 3.0, THIN, THIN
    ),
    "corner and screen, dz -3.1": EdgePairGeometry(
        1.1, 0.9, 0.6, 4.4, 1.2, 1.4, 3.9, -3.1, THIN, CORNER, False
    ),
}


def _rendered(fine):
    """Fine-grid bins ``(m0, values)`` rendered at 48 kHz as render_diffraction does."""
    m0, vals = fine
    cfg = RenderConfig()
    p, k = cfg.oversample, cfg.half_width
    m_start = p * (m0 // p)
    kernel = sinc_kernel((np.arange(2 * p * k + 1) - p * k) / p, k, cfg.kaiser_beta)
    y = upfirdn(kernel, np.concatenate([np.zeros(m0 - m_start), vals]), up=1, down=p)
    return m_start // p - k, y


@pytest.mark.parametrize("name", list(FAST_CASES))
def test_fast_rules_render_like_the_full_accuracy_ones(name):
    """The rendered pair response with the rules sized for the fine grid (what render.py uses)
    against the full-accuracy quadrature: within 1e-3 of its peak (measured: <= 3e-5).

    The onset falls at the start, the middle and the end of its fine bin.
    """
    g = FAST_CASES[name]
    for frac in (1e-3, 0.5, 0.999):
        # emission time putting the first bin's upper edge frac * STEP after the onset
        tau = g.onset_distance() / C
        t_offset = (np.ceil(tau / STEP) + 0.5 - frac) * STEP - tau
        dur = RenderConfig().diffraction_duration
        fast = btm2_fine_responses([g], C, STEP, dur, [t_offset])[0]
        ref = btm2_fine_response(g, C, STEP, dur, t_offset, fast=False)
        (n_fast, y_fast), (n_ref, y_ref) = _rendered(fast), _rendered(ref)
        assert n_fast == n_ref
        assert len(y_fast) == len(y_ref)
        assert np.max(np.abs(y_fast - y_ref)) < 1e-3 * np.max(np.abs(y_ref)), frac


def test_fast_rules_batch_is_bit_for_bit_each_alone_and_reciprocal():
    """btm2_fine_responses evaluates all the pairs in one pass: each result equals its own
    evaluation alone exactly, and the fast rules keep reciprocity to rounding."""
    geoms = list(FAST_CASES.values())
    offsets = list(np.linspace(0.0, 1e-4, len(geoms)))
    together = btm2_fine_responses(geoms, C, STEP, 0.005, offsets)
    for g, t, (m0, vals) in zip(geoms, offsets, together, strict=True):
        alone = btm2_fine_responses([g], C, STEP, 0.005, [t])[0]
        assert alone[0] == m0
        np.testing.assert_array_equal(alone[1], vals)
    for g in geoms[::3]:
        (m0, a), (m1, b) = btm2_fine_responses([g, g.reversed()], C, STEP, 0.005)
        assert m0 == m1
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * np.abs(a).max())


# --------------------------------------------------------------------------------------------
# against full-wave FDTD (the shared `fullwave` runs)
# --------------------------------------------------------------------------------------------


def _ricker(t, f0=1000.0):
    a = (np.pi * f0 * t) ** 2
    return (1.0 - 2.0 * a) * np.exp(-a)


def _peak(y, i):
    """Parabolic interpolation of a sampled peak: (fractional index, value)."""
    a, b, c = y[i - 1], y[i], y[i + 1]
    p = 0.5 * (a - c) / (a - 2 * b + c)
    return i + p, b - 0.25 * (a - c) * p


def _fullwave(run):
    """World, microphone traces (low-passed), source, receivers, time axis, pulse, filter."""
    scenes = json.loads((FULLWAVE / "scenes.json").read_text())
    outlines = []
    for w in scenes["scenes"]["thick"]["walls"]:
        x0, x1, y0, y1 = w["rect"]
        if "-x" in w["continues_into_absorbing_layer"]:
            x0 = -60.0  # continues into the absorbing layer: no far end within the window
        outlines.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    world = build_world(outlines, [1.0] * len(outlines))
    data = np.load(FULLWAVE / "runs" / f"{run}.npz")
    dt, t0 = float(data["dt"]), float(data["t0"])
    fs = 1.0 / dt
    t = np.arange(len(data["traces"])) * dt
    sos = butter(8, 2800.0, fs=fs, output="sos")
    fd = sosfiltfilt(sos, data["traces"].astype(float), axis=0)
    return world, fd, data["source"], data["receivers"], t, _ricker(t - t0), sos, t0


def _simulated(paths, t, pulse, sos):
    """Our paths rendered at the run's rate, convolved with its pulse, low-passed alike."""
    fs = 1.0 / (t[1] - t[0])
    n = len(t)
    n0, ir = render_paths(paths, fs, C, RenderConfig(diffraction_duration=0.01))
    sim = np.zeros(n)
    y = np.convolve(ir, pulse)[: n - n0]
    sim[n0 : n0 + len(y)] = y
    return sosfiltfilt(sos, sim)


FULLWAVE_SKIP = pytest.mark.skipif(
    not FULLWAVE.is_dir(), reason=f"full-wave reference runs absent: {FULLWAVE}"
)


@FULLWAVE_SKIP
@pytest.mark.parametrize("run", ["thick-2", "thick-4"])
def test_two_corner_first_arrival_against_fullwave(run):
    """Peak level and time of the first arrival behind a 0.3 m thick end, 8 microphones.

    The FD run is 3-D with absorbing floor and ceiling and rigid walls spanning the height (our
    2-D plan with 3-D spreading). Both traces: Ricker f0 = 1 kHz, zero-phase low-pass at
    2.8 kHz (8th-order Butterworth, forward-backward). Measured: peak within 0.12 dB and 8 us at
    every microphone, waveform residual 2.6-4.3 % rms over the arrival (-0.5 .. +2 ms).
    """
    world, fd, src, receivers, t, pulse, sos, t0 = _fullwave(run)
    dt = t[1] - t[0]
    for k, rec in enumerate(receivers):
        paths = sorted(find_paths(world, src, rec, PathConfig()), key=lambda p: p.length)
        first = paths[0]
        assert first.kind == "diffraction-diffraction"
        assert first.pair.along_plane
        assert paths[1].length - first.length > 0.6  # alone in its window
        sim = _simulated([first], t, pulse, sos)
        ta = t0 + first.length / C
        win = (t > ta - 0.25e-3) & (t < ta + 1.5e-3)
        i_fd, a_fd = _peak(fd[:, k], int(np.argmax(np.abs(fd[:, k]) * win)))
        i_sim, a_sim = _peak(sim, int(np.argmax(np.abs(sim) * win)))
        assert np.sign(a_sim) == np.sign(a_fd)
        assert db(a_sim / a_fd) == pytest.approx(0.0, abs=0.5)
        assert (i_sim - i_fd) * dt == pytest.approx(0.0, abs=3e-5)
        wave = (t > ta - 0.5e-3) & (t < ta + 2.0e-3)
        resid = np.linalg.norm(sim[wave] - fd[wave, k]) / np.linalg.norm(fd[wave, k])
        assert resid < 0.06


@FULLWAVE_SKIP
@pytest.mark.parametrize("run", ["thick-1", "thick-3"])
def test_corner_arrival_needs_the_pair_term_against_fullwave(run):
    """thick-1, thick-3: the first arrival is first order at the lower corner, but the pair
    path via both corners follows 0.1-0.4 ms later and overlaps it. Measured waveform residual
    over the arrival: 1.2-2.0 % rms with it, 10 % (thick-1) and 24 % (thick-3) without it.
    """
    world, fd, src, receivers, t, pulse, sos, t0 = _fullwave(run)
    for k, rec in enumerate(receivers):
        paths = sorted(find_paths(world, src, rec, PathConfig()), key=lambda p: p.length)
        assert paths[0].kind == "diffraction"
        window = [p for p in paths if p.length < paths[0].length + 0.6]
        assert any(p.kind == "diffraction-diffraction" for p in window)
        ta = t0 + paths[0].length / C
        wave = (t > ta - 0.5e-3) & (t < ta + 2.0e-3)
        ref = np.linalg.norm(fd[wave, k])
        with_pair = np.linalg.norm(_simulated(window, t, pulse, sos)[wave] - fd[wave, k]) / ref
        first_only = [p for p in window if p.pair is None]
        without = np.linalg.norm(_simulated(first_only, t, pulse, sos)[wave] - fd[wave, k]) / ref
        assert with_pair < 0.03
        assert without > 4 * with_pair
