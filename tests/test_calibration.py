"""Loss-to-NLOS-angle calibration: geometry, BTM loss, fit, file format."""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import numpy as np
import pytest

from nlosloc.audio.spectra import diffraction_loss
from nlosloc.likelihood import calibfit as cal_mod
from nlosloc.likelihood.calibfit import (
    calibrate,
    calibration_points,
    fit_calibration,
    predicted_loss,
)
from nlosloc.likelihood.calibration import (
    CALIBRATION_FORMAT,
    Calibration,
    CalibrationError,
    CalibrationSetup,
    default_calibration,
    default_path,
    load_calibration,
)
from nlosloc.sim.propagation.btm import btm_transfer_function
from nlosloc.sim.world import Edge, build_world, nlos_angle

C = 343.0
THIN = 2.0 * np.pi
CORNER = 1.5 * np.pi


@pytest.fixture(scope="module")
def default_cal():
    return default_calibration()


# ---------------------------------------------------------------- geometry


def _edges():
    """(label, edge, receiver_angle) cases: canonical and built from walls."""
    screen = build_world([np.array([[0.0, 0.0], [4.0, 0.0]])], [1.0])
    block = build_world([np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]])], [1.0])
    canon = Edge(np.zeros(2), np.array([1.0, 0.0]), +1, THIN, 0, (0, 1))
    cases = [("canonical screen", canon, np.pi / 4)]
    cases += [(f"screen end {i}", e, np.pi / 4) for i, e in enumerate(screen.edges)]
    cases += [(f"block corner {i}", e, np.deg2rad(10.0)) for i, e in enumerate(block.edges)]
    return cases


@pytest.mark.parametrize(("label", "edge", "psi"), _edges(), ids=[c[0] for c in _edges()])
@pytest.mark.parametrize("frac", [0.0, 0.1, 0.5, 0.99])
def test_points_give_requested_nlos_angle(label, edge, psi, frac):
    alpha = frac * (edge.wedge_angle - np.pi - psi)
    rec, src = calibration_points(edge, alpha, r_receiver=2.0, r_source=1.5, receiver_angle=psi)
    assert nlos_angle(edge, rec, src) == pytest.approx(alpha, abs=1e-9)
    np.testing.assert_allclose(edge.theta(rec), [psi], atol=1e-9)
    np.testing.assert_allclose(edge.theta(src), [psi + np.pi + alpha], atol=1e-9)
    np.testing.assert_allclose(edge.radius(rec), [2.0], rtol=1e-12)
    np.testing.assert_allclose(edge.radius(src), [1.5], rtol=1e-12)


def test_points_behind_the_screen_are_hidden():
    world = build_world([np.array([[0.0, 0.0], [6.0, 0.0]])], [1.0])
    edge = world.edges[0]
    for deg in (5.0, 30.0, 89.0):
        rec, src = calibration_points(
            edge, np.deg2rad(deg), r_receiver=2.0, r_source=1.5, receiver_angle=np.pi / 4
        )
        assert world.blocked(rec, src)
        assert not world.blocked(rec, edge.apex + 1e-6 * (rec - edge.apex))


def test_source_inside_the_wall_is_rejected():
    setup = CalibrationSetup(CORNER, 2.0, 1.5, np.deg2rad(10.0), (500.0, 8000.0), C)
    assert np.rad2deg(setup.max_nlos_angle) == pytest.approx(80.0)
    with pytest.raises(CalibrationError, match=r"nlos_angle: expected \[0, 80\.000\] deg"):
        setup.wedge(np.deg2rad(81.0))
    with pytest.raises(CalibrationError, match="nlos_angle"):
        setup.wedge(-0.01)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"wedge_angle": np.pi}, "wedge_angle"),
        ({"r_receiver": 0.0}, "r_receiver"),
        ({"receiver_angle": np.pi}, "receiver_angle"),
        ({"band": (800.0, 500.0)}, "band"),
        ({"n_freq": 1}, "n_freq"),
        ({"c": float("nan")}, "c: expected a finite positive number"),
    ],
)
def test_setup_validation(kwargs, match):
    base = {
        "wedge_angle": THIN,
        "r_receiver": 2.0,
        "r_source": 1.5,
        "receiver_angle": np.pi / 4,
        "band": (500.0, 8000.0),
        "c": C,
    }
    with pytest.raises(CalibrationError, match=match):
        CalibrationSetup(**(base | kwargs))


# ---------------------------------------------------------------- predicted loss


@pytest.mark.parametrize(
    ("wedge", "psi_deg"),
    [(THIN, 45.0), (CORNER, 0.5)],
    ids=["thin screen", "corner grazing"],
)
@pytest.mark.parametrize("band", [(707.0, 1414.0), (2828.0, 5657.0)], ids=["1k", "4k"])
def test_loss_increases_with_nlos_angle(wedge, psi_deg, band):
    # 1..89 deg (a corner reaches 89 deg only with the receiver grazing its face; at
    # 10 deg from it, the table's geometry, see test_calibrate_small_corner)
    angles = np.deg2rad(np.arange(1, 90))
    kw = {
        "wedge_angle": wedge,
        "r_receiver": 2.0,
        "r_source": 1.5,
        "band": band,
        "c": C,
        "n_freq": 6,
        "receiver_angle": np.deg2rad(psi_deg),
    }
    # a 10 ms response is plenty above 700 Hz and five times faster than the default 50 ms
    loss = predicted_loss(angles, duration=0.01, **kw)
    assert loss.shape == angles.shape
    assert np.all(np.diff(loss) > 0)
    assert loss[-1] - loss[0] > 8.0  # a usable spread, not a flat curve
    np.testing.assert_allclose(
        loss[[0, 44, 88]], predicted_loss(angles[[0, 44, 88]], **kw), atol=0.05
    )


# physics-notes.md, "Diffracted level relative to free field at the same path length"
# (UTD, rigid faces), dB at 0.5 / 1 / 2 / 4 kHz. "~0 deg" taken as 0.5 deg, the
# corner's last row is at 80 deg.
THIN_TABLE = {
    0.5: (4.4, 5.0, 5.4, 5.7),
    10.0: (5.8, 6.9, 8.2, 9.8),
    20.0: (7.2, 8.9, 10.9, 13.3),
    45.0: (10.1, 12.6, 15.4, 18.3),
    90.0: (13.1, 16.0, 19.0, 22.0),
}
CORNER_TABLE = {
    0.5: (1.4, 2.3, 3.1, 3.9),
    10.0: (3.0, 4.5, 6.2, 8.1),
    20.0: (4.5, 6.5, 8.8, 11.5),
    45.0: (7.2, 10.0, 12.9, 15.8),
    80.0: (8.6, 11.5, 14.5, 17.5),
}


@pytest.mark.parametrize(
    ("wedge", "r_r", "r_s", "psi_deg", "table"),
    [
        # thin screen, s = s' = 1 m, the fixed end 45 deg from the screen
        (THIN, 1.0, 1.0, 45.0, THIN_TABLE),
        # 90 deg corner, s' = 1 m, s = 2 m, the fixed end 10 deg from its face
        (CORNER, 2.0, 1.0, 10.0, CORNER_TABLE),
    ],
    ids=["thin screen", "corner"],
)
def test_loss_matches_utd_table(wedge, r_r, r_s, psi_deg, table):
    got = np.array(
        [
            [
                predicted_loss(
                    np.deg2rad(deg),
                    wedge_angle=wedge,
                    r_receiver=r_r,
                    r_source=r_s,
                    band=(0.98 * f, 1.02 * f),
                    c=C,
                    n_freq=3,
                    receiver_angle=np.deg2rad(psi_deg),
                )
                for f in (500.0, 1000.0, 2000.0, 4000.0)
            ]
            for deg in table
        ]
    )
    want = np.array(list(table.values()))
    # the table is rounded to 0.1 dB; BTM and UTD agree to a few hundredths here
    np.testing.assert_allclose(got, want, atol=0.2)


@pytest.mark.parametrize(
    "setup",
    [
        CalibrationSetup(THIN, 2.0, 1.5, np.pi / 4, (500.0, 8000.0), C),
        CalibrationSetup(CORNER, 0.7, 3.0, 0.1, (200.0, 3000.0), 340.0, n_freq=7, duration=2e-3),
    ],
    ids=["default", "corner short"],
)
def test_batched_spectra_equal_btm_transfer_function(setup):
    """Oracle: the kernel-once Fourier sum == btm_transfer_function, angle by angle."""
    alphas = np.linspace(0.0, setup.max_nlos_angle, 5)
    got = cal_mod._btm_spectra(setup, alphas)
    want = [
        np.abs(
            btm_transfer_function(setup.wedge(a), setup.freqs(), setup.c, duration=setup.duration)
        )
        for a in alphas
    ]
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_loss_is_reciprocal_in_the_distances():
    kw = {"wedge_angle": THIN, "band": (500.0, 8000.0), "c": C, "n_freq": 8}
    a = np.deg2rad([5.0, 40.0, 80.0])
    np.testing.assert_allclose(
        predicted_loss(a, r_receiver=2.0, r_source=1.5, **kw),
        predicted_loss(a, r_receiver=1.5, r_source=2.0, **kw),
        atol=1e-6,
    )


def test_loss_equals_front_end_band_average():
    """Oracle: the front end's diffraction_loss(mean=True) on BTM's spectra."""
    setup = CalibrationSetup(THIN, 2.0, 1.5, np.pi / 4, (500.0, 8000.0), C, n_freq=20)
    alpha = np.deg2rad(33.0)
    f = setup.freqs()
    h = btm_transfer_function(setup.wedge(alpha), f, C)
    length = setup.r_receiver + setup.r_source
    # reflection: lossless path of length L_r = 3 L, spreading added back
    refl = SimpleNamespace(freqs=f, spectrum_db=np.full(f.shape, 20 * np.log10(1 / (3 * length))))
    diff = SimpleNamespace(freqs=f, spectrum_db=20 * np.log10(np.abs(h)))
    want = diffraction_loss(diff, refl, spreading_db=20 * np.log10(3.0), mean=True)
    got = predicted_loss(
        alpha,
        wedge_angle=THIN,
        r_receiver=2.0,
        r_source=1.5,
        band=(500.0, 8000.0),
        c=C,
        n_freq=20,
    )
    assert isinstance(got, float)
    assert got == pytest.approx(want, abs=1e-9)


def test_weights():
    kw = {"wedge_angle": THIN, "r_receiver": 2.0, "r_source": 1.5, "c": C, "n_freq": 5}
    a = np.deg2rad(30.0)
    trap = np.array([0.5, 1.0, 1.0, 1.0, 0.5])
    assert predicted_loss(a, band=(500.0, 8000.0), weights=trap, **kw) == pytest.approx(
        predicted_loss(a, band=(500.0, 8000.0), **kw), abs=1e-12
    )
    # all the weight on the lowest bin: the 500 Hz loss alone
    only_low = predicted_loss(a, band=(500.0, 8000.0), weights=[1, 0, 0, 0, 0], **kw)
    assert only_low == pytest.approx(
        predicted_loss(a, band=(500.0, 500.001), **(kw | {"n_freq": 2})), abs=1e-3
    )
    with pytest.raises(CalibrationError, match="weights: expected 5"):
        predicted_loss(a, band=(500.0, 8000.0), weights=[1, 1], **kw)


# ---------------------------------------------------------------- fit and default file


@pytest.mark.slow
def test_default_file_regenerates(default_cal):
    fresh = calibrate()
    assert fresh.setup == default_cal.setup
    np.testing.assert_allclose(fresh.coefficients, default_cal.coefficients, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fresh.loss_range, default_cal.loss_range, atol=1e-9)
    assert fresh.residual_rms_deg == pytest.approx(default_cal.residual_rms_deg, abs=1e-9)


def test_default_file_describes_itself(default_cal):
    s = default_cal.setup
    assert (s.wedge_angle, s.r_receiver, s.r_source, s.band) == (THIN, 2.0, 1.5, (500.0, 8000.0))
    assert default_cal.format == CALIBRATION_FORMAT
    assert default_cal.residual_rms_deg < 0.5
    assert np.rad2deg(default_cal.angle_range) == pytest.approx((1.0, 89.0))
    assert load_calibration() == default_cal
    assert load_calibration(default_path()) == default_cal


def test_round_trip_angle_loss_angle(default_cal):
    degs = np.array([5.0, *np.arange(7.5, 85.0, 5.0), 85.0])  # mostly between samples
    s = default_cal.setup
    loss = predicted_loss(
        np.deg2rad(degs),
        wedge_angle=s.wedge_angle,
        r_receiver=s.r_receiver,
        r_source=s.r_source,
        band=s.band,
        c=s.c,
        n_freq=s.n_freq,
        receiver_angle=s.receiver_angle,
        duration=s.duration,
    )
    back = np.rad2deg(default_cal.angle(loss))
    assert not np.any(default_cal.is_clipped(loss))
    np.testing.assert_allclose(back, degs, atol=1.0)
    assert np.sqrt(np.mean((back - degs) ** 2)) < 2.0 * default_cal.residual_rms_deg


def test_fit_residual_is_what_it_reports(default_cal):
    a = np.array(default_cal.samples_angle)
    loss = np.array(default_cal.samples_loss)
    cubic = fit_calibration(default_cal.setup, a, loss, degree=3)
    err = np.rad2deg(cubic.angle(loss) - a)
    assert cubic.degree == 3
    assert np.sqrt(np.mean(err**2)) == pytest.approx(cubic.residual_rms_deg, rel=1e-9)
    assert 0.5 < cubic.residual_rms_deg < 2.0  # a cubic leaves ~1.1 deg here; degree 5 ~0.2
    assert default_cal.residual_rms_deg < 0.5 * cubic.residual_rms_deg
    # the fit covers exactly the angles and losses it was given
    assert cubic.angle_range == (a[0], a[-1])
    assert cubic.loss_range == (loss[0], loss[-1])


def test_fit_rejects_non_monotonic_loss(default_cal):
    a = np.deg2rad(np.arange(1.0, 21.0))
    loss = np.linspace(5.0, 15.0, 20)
    loss[12] = loss[11] - 0.1
    with pytest.raises(CalibrationError, match="not increasing with the NLOS angle"):
        fit_calibration(default_cal.setup, a, loss, degree=3)


def test_fit_rejects_a_non_monotonic_polynomial(default_cal):
    # on the default samples a quartic turns over near the deep-shadow end
    with pytest.raises(CalibrationError, match="degree-4 fit is not increasing"):
        fit_calibration(
            default_cal.setup, default_cal.samples_angle, default_cal.samples_loss, degree=4
        )


def test_calibrate_rejects_angles_inside_the_wall():
    with pytest.raises(CalibrationError, match=r"angles_deg: expected angles in \[0, 45\.000\]"):
        calibrate(wedge_angle=CORNER)


def test_calibrate_small_corner():
    cal = calibrate(
        wedge_angle=CORNER,
        receiver_angle=np.deg2rad(10.0),
        angles_deg=range(2, 80, 4),
        band=(1000.0, 4000.0),
        n_freq=6,
        degree=3,
    )
    assert cal.setup.wedge_angle == CORNER
    back = np.rad2deg(cal.angle(np.array(cal.samples_loss)))
    np.testing.assert_allclose(back, np.arange(2, 80, 4), atol=4.0 * cal.residual_rms_deg + 1e-9)


# ---------------------------------------------------------------- clipping and uncertainty


def test_clipping_is_flagged(default_cal):
    lo, hi = default_cal.loss_range
    assert default_cal.is_clipped(lo - 1.0) is True
    assert default_cal.is_clipped(hi + 1.0) is True
    assert default_cal.is_clipped(0.5 * (lo + hi)) is False
    np.testing.assert_array_equal(
        default_cal.is_clipped([lo - 1.0, lo, hi, hi + 1.0]), [True, False, False, True]
    )
    assert default_cal.angle(lo - 3.0) == default_cal.angle(lo)
    assert default_cal.angle(hi + 3.0) == default_cal.angle(hi)
    assert np.rad2deg(default_cal.angle(hi)) == pytest.approx(89.0, abs=1.0)
    assert isinstance(default_cal.angle(10.0), float)
    assert default_cal.angle(np.full((2, 3), 10.0)).shape == (2, 3)


def test_angle_std(default_cal):
    lo, hi = default_cal.loss_range
    mid = 0.5 * (lo + hi)
    fit = np.deg2rad(default_cal.residual_rms_deg)
    assert default_cal.angle_std(mid) == pytest.approx(fit)
    with_noise = default_cal.angle_std(mid, loss_std_db=1.0)
    assert with_noise == pytest.approx(np.hypot(fit, default_cal.slope(mid)))
    # clipping gives up the extrapolation: the uncertainty grows with the excess
    assert (
        default_cal.angle_std(hi + 2.0)
        > default_cal.angle_std(hi + 1.0)
        > default_cal.angle_std(hi)
    )
    with pytest.raises(CalibrationError, match="loss_std_db"):
        default_cal.angle_std(mid, loss_std_db=-1.0)


# ---------------------------------------------------------------- files


def test_json_round_trip_is_exact(default_cal, tmp_path):
    path = default_cal.to_json(tmp_path / "cal.json")
    back = Calibration.from_json(path)
    assert back == default_cal
    assert back.to_dict() == default_cal.to_dict()
    assert json.loads(path.read_text())["format"] == "nlosloc-calibration/1"


def _write(tmp_path, data, name="bad.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def _broken(default_cal, edit):
    d = json.loads(json.dumps(default_cal.to_dict()))
    edit(d)
    return d


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.pop("coefficients"), "missing key 'coefficients'"),
        (lambda d: d["setup"].pop("band_hz"), "missing key 'setup.band_hz'"),
        (lambda d: d.update(format="nlosloc-calibration/0"), "format: expected"),
        (lambda d: d.update(format="nlosloc-session/1"), "written by nlosloc 0"),
        (lambda d: d["coefficients"].__setitem__(2, float("nan")), r"coefficients\[2\]: .*finite"),
        (lambda d: d["coefficients"].__setitem__(0, "1.0"), r"coefficients\[0\]: expected a num"),
        (lambda d: d.update(loss_range_db=[20.0, 10.0]), "loss_range: expected"),
        (lambda d: d["setup"].update(r_source_m=-1.0), "r_source"),
        (lambda d: d.update(setup=[1, 2]), "setup: expected a JSON object"),
    ],
)
def test_malformed_files_name_the_file(default_cal, tmp_path, edit, match):
    path = _write(tmp_path, _broken(default_cal, edit))
    with pytest.raises(CalibrationError, match=re.escape(str(path)) + ": .*" + match) as info:
        Calibration.from_json(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", r"not a JSON file \(.* at line 1"),
        ("[1, 2, 3]", "expected a JSON object at the top level, got list"),
        ("", "not a JSON file"),
    ],
)
def test_not_json_names_the_file(tmp_path, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(CalibrationError, match=re.escape(str(path)) + ": " + match):
        Calibration.from_json(path)


def test_missing_file_names_the_file(tmp_path):
    path = tmp_path / "nowhere.json"
    with pytest.raises(CalibrationError, match=re.escape(str(path)) + ": cannot read"):
        load_calibration(path)


def test_constructor_rejects_nan(default_cal):
    with pytest.raises(CalibrationError, match="coefficients"):
        Calibration(**(default_cal.__dict__ | {"coefficients": (0.0, float("nan"))}))
