"""Physics checks of the BTM edge-diffraction model and of the UTD cross-check.

Conventions (both modules): incident / direct wave e^{-jkr}/r, H(f) = int h(t) e^{-j2 pi f t} dt,
angles from the reference face (theta = 0) through the open region, open wedge angle theta_W.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy.special import modfresnelm

from nlosloc.sim.propagation.btm import WedgeGeometry, btm_bin_integrals, btm_transfer_function
from nlosloc.sim.propagation.utd import (
    kurze_anderson_attenuation,
    maekawa_attenuation,
    utd_diffraction_coefficient,
    utd_transfer_function,
    utd_transition_function,
)

C = 343.0
THIN = 2.0 * np.pi
CORNER = 1.5 * np.pi
BAND = np.array([500.0, 1000.0, 2000.0, 4000.0, 8000.0])


def db(x):
    return 20.0 * np.log10(np.abs(x))


# --------------------------------------------------------------------------------------------
# a. oracle: bin integrals against quad of the closed-form h(t)
# --------------------------------------------------------------------------------------------


def h_closed_form(s, r_s, th_s, r_r, th_r, dz, wedge, c):
    """Svensson et al. 1999 eq. 4 written out, as a function of s = t - tau0 > 0.

    cosh(eta) - 1 = (c^2 t^2 - (r_s + r_r)^2 - dz^2) / (2 r_s r_r)
                  = c^2 s (s + 2 tau0) / (2 r_s r_r)
    (the notes' cosh eta, rearranged to avoid cancellation near the onset).
    """
    nu = np.pi / wedge
    tau0 = np.hypot(r_s + r_r, dz) / c
    q = c * c * s * (s + 2.0 * tau0) / (2.0 * r_s * r_r)
    sinh_eta = np.sqrt(q * (q + 2.0))
    eta = np.arccosh(1.0 + q) if q > 1e-3 else np.log1p(q + sinh_eta)
    beta = 0.0
    for phi in (
        np.pi + th_s + th_r,
        np.pi + th_s - th_r,
        np.pi - th_s + th_r,
        np.pi - th_s - th_r,
    ):
        beta += np.sin(nu * phi) / (np.cosh(nu * eta) - np.cos(nu * phi))
    return -(c * nu / (2.0 * np.pi)) * beta / (r_s * r_r * sinh_eta)


ORACLE_GEOMS = [
    # thin screen, generic shadow-zone receiver
    (1.0, 0.4, 2.0, 4.6, 0.0, THIN),
    # thin screen, one beta term with |nu phi| = 0.6 rad: exercises the Lorentzian subtraction
    (1.5, np.pi / 3, 0.7, np.pi / 3 + np.pi + 1.2, 0.3, THIN),
    # right-angled corner, oblique (dz != 0), lit zone
    (0.8, 0.5, 1.7, 2.2, -0.9, CORNER),
]


@pytest.mark.parametrize("geom_args", ORACLE_GEOMS)
@pytest.mark.parametrize("n_gauss", [4, 6])
def test_bin_integrals_match_quad_of_closed_form(geom_args, n_gauss):
    r_s, th_s, r_r, th_r, dz, wedge = geom_args
    geom = WedgeGeometry(r_s, th_s, r_r, th_r, dz, wedge)
    rng = np.random.default_rng(20240611)
    # bins of the widths used in practice (1-10 us), at random offsets after the onset,
    # plus the two bins touching the onset (where h ~ 1/sqrt(s))
    starts = np.sort(rng.uniform(1e-5, 2e-2, size=6))
    widths = rng.uniform(1e-6, 1e-5, size=6)
    bins = [(0.0, 2e-6), (2e-6, 6e-6)] + list(zip(starts, starts + widths, strict=True))
    edges_list = [np.array(b) for b in bins]
    got = np.array([btm_bin_integrals(geom, e, C, n_gauss=n_gauss)[0] for e in edges_list])

    def h(s):
        return h_closed_form(s, r_s, th_s, r_r, th_r, dz, wedge, C)

    ref = []
    for lo, hi in bins:
        if lo == 0.0:
            # integrable 1/sqrt(s) singularity at the onset: quad in u = sqrt(s), ds = 2 u du
            # (Gauss–Kronrod never evaluates the end point u = 0)
            val, _ = integrate.quad(
                lambda u: 2.0 * u * h(u * u), 0.0, np.sqrt(hi), epsabs=0.0, epsrel=1e-12
            )
        else:
            val, _ = integrate.quad(h, lo, hi, epsabs=0.0, epsrel=1e-12, limit=200)
        ref.append(val)
    ref = np.array(ref)
    rel = np.abs(got - ref) / np.abs(ref)
    assert rel.max() < 1e-6, f"max relative error {rel.max():.2e}"


# --------------------------------------------------------------------------------------------
# b. shadow and reflection boundaries
# --------------------------------------------------------------------------------------------

DELTA = 1e-3  # rad either side of the zone boundary


def _geometric_wave_rel_onset(r_s, r_r, dz, angle_between, freqs, c):
    """Free-field e^{-jkR}/R over an angle |theta_R -+ theta_S|, phase relative to onset."""
    rr_ = np.sqrt(r_s**2 + r_r**2 - 2.0 * r_s * r_r * np.cos(angle_between) + dz**2)
    l0 = np.hypot(r_s + r_r, dz)
    return np.exp(-2j * np.pi * freqs * (rr_ - l0) / c) / rr_


BOUNDARY_CASES = [
    # (wedge, theta_s, r_s, r_r, dz)
    (THIN, np.pi / 3, 1.0, 2.0, 0.0),
    (THIN, 0.7, 1.5, 0.8, 0.6),
    (CORNER, np.pi / 4, 1.0, 2.0, 0.0),
    (CORNER, 0.3, 0.6, 1.4, -0.5),
]


@pytest.mark.parametrize(("wedge", "th_s", "r_s", "r_r", "dz"), BOUNDARY_CASES)
def test_shadow_boundary_jump_is_geometric_wave(wedge, th_s, r_s, r_r, dz):
    # Shadow boundary theta_R = pi + theta_S: for theta_R < pi + theta_S the receiver sees the
    # source (lit), for theta_R > pi + theta_S the edge hides it (shadow; requires
    # pi + theta_S < theta_W).
    tb = np.pi + th_s
    assert tb + DELTA < wedge
    lit = btm_transfer_function(WedgeGeometry(r_s, th_s, r_r, tb - DELTA, dz, wedge), BAND, C)
    shadow = btm_transfer_function(WedgeGeometry(r_s, th_s, r_r, tb + DELTA, dz, wedge), BAND, C)
    l0 = np.hypot(r_s + r_r, dz)
    jump = (shadow - lit) * l0  # should be the geometric wave 1/L0 at phase 0, times L0
    assert np.max(np.abs(db(jump))) < 1.0, db(jump)
    assert np.max(np.abs(np.angle(jump, deg=True))) < 3.0, np.angle(jump, deg=True)
    # total field continuity: direct + diffracted (lit) vs diffracted alone (shadow)
    direct = _geometric_wave_rel_onset(r_s, r_r, dz, tb - DELTA - th_s, BAND, C)
    mismatch = db((lit + direct) / shadow)
    assert np.max(np.abs(mismatch)) < 1.0, mismatch


@pytest.mark.parametrize(("wedge", "th_s", "r_s", "r_r", "dz"), BOUNDARY_CASES)
def test_reflection_boundary_jump_is_reflected_wave(wedge, th_s, r_s, r_r, dz):
    # The face theta = 0 mirrors the source to theta = -theta_S. The specular reflection reaches
    # the receiver for theta_R < pi - theta_S (the image's line of sight crosses that face) and
    # not for theta_R > pi - theta_S. Rigid face: reflection coefficient +1.
    tb = np.pi - th_s
    assert tb - DELTA > 0
    with_refl = btm_transfer_function(WedgeGeometry(r_s, th_s, r_r, tb - DELTA, dz, wedge), BAND, C)
    without = btm_transfer_function(WedgeGeometry(r_s, th_s, r_r, tb + DELTA, dz, wedge), BAND, C)
    l0 = np.hypot(r_s + r_r, dz)
    jump = (without - with_refl) * l0
    assert np.max(np.abs(db(jump))) < 1.0, db(jump)
    assert np.max(np.abs(np.angle(jump, deg=True))) < 3.0, np.angle(jump, deg=True)
    # the direct wave is continuous here; reflected + diffracted vs diffracted alone
    reflected = _geometric_wave_rel_onset(r_s, r_r, dz, tb - DELTA + th_s, BAND, C)
    mismatch = db((with_refl + reflected) / without)
    assert np.max(np.abs(mismatch)) < 1.0, mismatch


# --------------------------------------------------------------------------------------------
# c. reciprocity
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args",
    [
        (1.0, 0.4, 2.3, 4.9, 0.7, THIN),
        (0.6, 1.1, 1.9, 2.5, -1.2, THIN),
        (1.3, 0.2, 0.5, 4.1, 0.4, CORNER),
        (2.0, np.pi / 4, 1.0, np.pi + np.pi / 4 + 3e-3, 0.0, CORNER),  # near a boundary
    ],
)
def test_reciprocity(args):
    r_s, th_s, r_r, th_r, dz, wedge = args
    fwd = WedgeGeometry(r_s, th_s, r_r, th_r, dz, wedge)
    rev = WedgeGeometry(r_r, th_r, r_s, th_s, -dz, wedge)
    edges = np.concatenate([[0.0], np.geomspace(1e-8, 1e-2, 300)])
    b_f = btm_bin_integrals(fwd, edges, C)
    b_r = btm_bin_integrals(rev, edges, C)
    rel_bins = np.max(np.abs(b_f - b_r) / np.max(np.abs(b_f)))
    assert rel_bins < 1e-10
    h_f = btm_transfer_function(fwd, BAND, C, relative_to_onset=False)
    h_r = btm_transfer_function(rev, BAND, C, relative_to_onset=False)
    rel_h = np.max(np.abs(h_f - h_r) / np.abs(h_f))
    assert rel_h < 1e-10
    u_f = utd_transfer_function(r_s, th_s, r_r, th_r, wedge, BAND, C, dz=dz)
    u_r = utd_transfer_function(r_r, th_r, r_s, th_s, wedge, BAND, C, dz=-dz)
    assert np.max(np.abs(u_f - u_r) / np.abs(u_f)) < 1e-10


# --------------------------------------------------------------------------------------------
# d. level falls monotonically deeper into the shadow
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("wedge", "th_s_deg", "max_nlos_deg"),
    [(THIN, 10.0, 170.0), (CORNER, 10.0, 80.0)],
)
def test_level_falls_monotonically_into_shadow(wedge, th_s_deg, max_nlos_deg):
    # NLOS angle alpha = theta_R - (pi + theta_S); the largest puts the receiver on the far face.
    th_s = np.radians(th_s_deg)
    alphas = np.radians(np.concatenate([np.arange(2.0, max_nlos_deg, 4.0), [max_nlos_deg]]))
    freqs = np.array([1000.0, 4000.0])
    levels = np.array(
        [
            db(
                btm_transfer_function(
                    WedgeGeometry(1.0, th_s, 2.0, min(np.pi + th_s + a, wedge), 0.0, wedge),
                    freqs,
                    C,
                )
            )
            for a in alphas
        ]
    )  # (n_angles, 2)
    steps = np.diff(levels, axis=0)
    assert steps.max() < 0.0, f"largest step {steps.max():.4f} dB"
    # and the fall is substantial (not a flat curve that passes by rounding)
    assert np.all(levels[0] - levels[-1] > 8.0)


# --------------------------------------------------------------------------------------------
# e. Maekawa
# --------------------------------------------------------------------------------------------

MAEKAWA_D = 1.0  # m, source and receiver distance from the edge
MAEKAWA_F = 2000.0  # Hz; k d = 36.6


def test_maekawa_insertion_loss():
    """Thin rigid screen vs Maekawa's 10 log10(3 + 20 N) within 2 dB for N in [0.1, 10].

    Geometry: source and receiver mirror-symmetric about the screen plane, each at d = 1 m
    from the edge (theta_S = psi, theta_R = 2 pi - psi), f = 2 kHz (k d = 36.6, d = 5.8 lambda);
    N = 2 delta / lambda is swept by the angle psi: delta = 2 d (1 - sin psi), direct
    R = 2 d sin psi.

    Why this geometry: the exact rigid half-plane (BTM, and UTD) at fixed N tends, as
    d / lambda -> infinity, to the paraxial Fresnel–Kirchhoff knife edge (9.8 / 16.3 / 26.0 dB at
    N = 0.1 / 1 / 10), which is 2.7–2.9 dB *above* Maekawa's chart. Maekawa's curve (an
    empirical fit to measurements at a few wavelengths; its large-N asymptote 10 log10(20 N) is
    3 dB below the single-edge-term Kirchhoff value 10 log10(40 N)) is matched when the rigid
    face's image term (beta = phi + phi') contributes, i.e. at moderate k d. For this symmetric
    geometry the deviation over N in [0.1, 10] stays within 2 dB for k d ~ 35–60 (max 1.75 dB
    at k d = 35, 1.99 dB at 60, 2.35 dB at 200; below k d ~ 30 the N = 10 point needs
    near-grazing angles where the image term doubles the field and the error exceeds 2.5 dB).
    """
    lam = C / MAEKAWA_F
    n_values = np.geomspace(0.1, 10.0, 10)
    dev = []
    for n_f in n_values:
        delta = n_f * lam / 2.0
        psi = np.arcsin(1.0 - delta / (2.0 * MAEKAWA_D))
        geom = WedgeGeometry(MAEKAWA_D, psi, MAEKAWA_D, 2.0 * np.pi - psi, 0.0, THIN)
        r_direct = 2.0 * MAEKAWA_D * np.sin(psi)
        # N check from the geometry itself
        assert abs(2.0 * (2.0 * MAEKAWA_D - r_direct) / lam - n_f) < 1e-9 * n_f
        h = btm_transfer_function(geom, [MAEKAWA_F], C)[0]
        insertion_loss = -db(h * r_direct)
        dev.append(insertion_loss - float(maekawa_attenuation(n_f)))
    dev = np.array(dev)
    assert np.max(np.abs(dev)) < 2.0, np.round(dev, 2)


def test_kurze_anderson_close_to_maekawa():
    n_values = np.geomspace(0.1, 10.0, 50)
    diff = kurze_anderson_attenuation(n_values) - maekawa_attenuation(n_values)
    assert np.max(np.abs(diff)) < 1.0
    assert abs(float(kurze_anderson_attenuation(0.0)) - 5.0) < 1e-12
    assert abs(float(maekawa_attenuation(0.0)) - 10.0 * np.log10(3.0)) < 1e-12


# --------------------------------------------------------------------------------------------
# f. UTD implementation and UTD vs BTM
# --------------------------------------------------------------------------------------------


def test_transition_function():
    # against scipy's modified Fresnel integral fm(x) = int_x^inf e^{-j t^2} dt
    x = np.concatenate([np.geomspace(1e-8, 1e6, 200), [999.9, 1000.1]])
    fm, _ = modfresnelm(np.sqrt(x))
    ref = 2j * np.sqrt(x) * np.exp(1j * x) * fm
    assert np.max(np.abs(utd_transition_function(x) - ref)) < 1e-9
    # against direct quadrature of the definition at a few points
    for xv in (0.05, 0.7, 3.0):
        # int_a^inf = int_0^inf - int_0^a, with int_0^inf cos(t^2) = int_0^inf sin(t^2) = sqrt(pi/8)
        re = np.sqrt(np.pi / 8.0) - integrate.quad(lambda t: np.cos(t * t), 0.0, np.sqrt(xv))[0]
        im = -(np.sqrt(np.pi / 8.0) - integrate.quad(lambda t: np.sin(t * t), 0.0, np.sqrt(xv))[0])
        f_ref = 2j * np.sqrt(xv) * np.exp(1j * xv) * (re + 1j * im)
        assert abs(utd_transition_function(xv) - f_ref) < 1e-10
    assert abs(utd_transition_function(1e8) - 1.0) < 1e-8
    assert abs(utd_transition_function(0.0)) == 0.0


def test_utd_boundary_term_is_half_geometric_wave():
    # just on either side of the shadow boundary the UTD field jumps by the incident wave
    ts, rs, rr = np.pi / 3, 1.0, 2.0
    tb = np.pi + ts
    lit = utd_transfer_function(rs, ts, rr, tb - 1e-7, THIN, BAND, C, relative_to_onset=True)
    sh = utd_transfer_function(rs, ts, rr, tb + 1e-7, THIN, BAND, C, relative_to_onset=True)
    assert np.max(np.abs((sh - lit) * (rs + rr) - 1.0)) < 1e-5
    on = utd_transfer_function(rs, ts, rr, tb, THIN, BAND, C, relative_to_onset=True)
    assert np.max(np.abs(on - 0.5 * (sh + lit)) * (rs + rr)) < 1e-5


UTD_CASES = [
    # (wedge, theta_s, theta_r) in degrees; every case >= 15 deg from the shadow boundary
    # pi + theta_S and the reflection boundaries pi - theta_S, 2 theta_W - pi - theta_S
    (THIN, 30.0, 240.0),
    (THIN, 30.0, 330.0),
    (THIN, 60.0, 45.0),  # lit, between face 0 and the reflection boundary (120 deg)
    (THIN, 100.0, 200.0),  # lit, beyond the reflection boundary 80 deg
    (CORNER, 20.0, 230.0),
    (CORNER, 20.0, 260.0),
    (CORNER, 40.0, 100.0),
    (CORNER, 120.0, 30.0),
]


@pytest.mark.parametrize(("wedge", "ts_deg", "tr_deg"), UTD_CASES)
@pytest.mark.parametrize("dz", [0.0, 0.8])
def test_btm_matches_utd_at_high_frequency(wedge, ts_deg, tr_deg, dz):
    ts, tr = np.radians(ts_deg), np.radians(tr_deg)
    for b in (np.pi + ts, np.pi - ts, 2.0 * wedge - np.pi - ts):
        assert abs(tr - b) >= np.radians(15.0) - 1e-12
    r_s, r_r = 1.0, 2.0
    freqs = np.array([2000.0, 4000.0, 8000.0])
    h_btm = btm_transfer_function(WedgeGeometry(r_s, ts, r_r, tr, dz, wedge), freqs, C)
    h_utd = utd_transfer_function(r_s, ts, r_r, tr, wedge, freqs, C, dz=dz, relative_to_onset=True)
    # k L >= 2 pi 2000 / 343 * 2/3 = 24
    assert np.max(np.abs(db(h_btm / h_utd))) < 1.0
    # the two share phase conventions too (checked loosely: a sign or a conjugation error fails)
    assert np.max(np.abs(np.angle(h_btm / h_utd, deg=True))) < 10.0
    # and the same with absolute phase
    h_btm_abs = btm_transfer_function(
        WedgeGeometry(r_s, ts, r_r, tr, dz, wedge), freqs, C, relative_to_onset=False
    )
    h_utd_abs = utd_transfer_function(r_s, ts, r_r, tr, wedge, freqs, C, dz=dz)
    assert np.max(np.abs(np.angle(h_btm_abs / h_utd_abs, deg=True))) < 10.0


# The table of physics-notes.md, "Diffracted level relative to free field at the same path
# length". It is reproduced by loss = -20 log10(|u_d| (s + s')) with c = 343 m/s,
# NLOS angle alpha = theta_R - (pi + theta_S), and
#   thin screen: s' = s = 1 m, theta_S = 45 deg;
#   90 deg corner (theta_W = 3 pi / 2): s' = 1 m (source), s = 2 m (receiver), theta_S = 10 deg
#   (so alpha = 80 deg puts the receiver on the far face, the table's last corner row);
#   the "~0 deg" row is alpha ~ 0.5 deg (at alpha = 0 exactly the 4 kHz values are 5.4 and 3.7).
TABLE_FREQS = np.array([500.0, 1000.0, 2000.0, 4000.0])
TABLE = {
    "thin": (
        THIN,
        1.0,
        1.0,
        45.0,
        {
            0.5: [4.4, 5.0, 5.4, 5.7],
            10.0: [5.8, 6.9, 8.2, 9.8],
            20.0: [7.2, 8.9, 10.9, 13.3],
            45.0: [10.1, 12.6, 15.4, 18.3],
            90.0: [13.1, 16.0, 19.0, 22.0],
        },
    ),
    "corner": (
        CORNER,
        1.0,
        2.0,
        10.0,
        {
            0.5: [1.4, 2.3, 3.1, 3.9],
            10.0: [3.0, 4.5, 6.2, 8.1],
            20.0: [4.5, 6.5, 8.8, 11.5],
            45.0: [7.2, 10.0, 12.9, 15.8],
            80.0: [8.6, 11.5, 14.5, 17.5],
        },
    ),
}


@pytest.mark.parametrize("name", ["thin", "corner"])
def test_utd_reproduces_notes_table(name):
    wedge, s_src, s_rec, ts_deg, rows = TABLE[name]
    ts = np.radians(ts_deg)
    worst = 0.0
    for alpha, expected in rows.items():
        tr = np.pi + ts + np.radians(alpha)
        u = utd_transfer_function(s_src, ts, s_rec, tr, wedge, TABLE_FREQS, C)
        loss = -db(u * (s_src + s_rec))
        worst = max(worst, np.max(np.abs(loss - np.array(expected))))
    assert worst < 0.5, worst


@pytest.mark.parametrize("name", ["thin", "corner"])
def test_btm_reproduces_notes_table_at_2_and_4_khz(name):
    wedge, s_src, s_rec, ts_deg, rows = TABLE[name]
    ts = np.radians(ts_deg)
    worst = 0.0
    for alpha, expected in rows.items():
        geom = WedgeGeometry(s_src, ts, s_rec, np.pi + ts + np.radians(alpha), 0.0, wedge)
        loss = -db(btm_transfer_function(geom, TABLE_FREQS[2:], C) * (s_src + s_rec))
        worst = max(worst, np.max(np.abs(loss - np.array(expected[2:]))))
    assert worst < 1.0, worst


def test_utd_coefficient_high_frequency_scaling():
    # deep shadow, away from boundaries: |D| proportional to k^{-1/2} (3 dB per octave)
    k = 2.0 * np.pi * np.array([1000.0, 2000.0, 4000.0, 8000.0]) / C
    d = utd_diffraction_coefficient(np.radians(300.0), np.radians(30.0), THIN, k, 0.5)
    steps = np.diff(db(d))
    assert np.max(np.abs(steps + 10.0 * np.log10(2.0))) < 0.05
