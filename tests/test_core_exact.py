"""Exact expectations of the core numerics, each able to tell a near-miss from the truth.

Written against the mutants that survived the rest of the suite: a reversed
parabolic refinement, a moved dB threshold, the corner weight not carried,
the marginalisation over the wedge kind switched off, map updates that never
reach the filter's free space, the evidence floor's value. Each expectation
comes from an oracle computed here (a naive loop, a closed form), not from the
code under test.
"""

import math

import numpy as np
import pytest

from nlosloc.audio.band import band_from_psd
from nlosloc.audio.onset import aic_onset, leading_edge
from nlosloc.filter import update
from nlosloc.likelihood.models import PhysicsModel
from nlosloc.likelihood.physics import PhysicsConfig, log_physics
from nlosloc.localizer import Localizer, free_of, sensor_items
from nlosloc.observe import EventObservation, observe_session


def _aic_oracle(y):
    """AIC(k) = k log var(y[:k]) + (N - k - 1) log var(y[k:]), k = 2 .. N - 3, by a loop."""
    n = len(y)
    ks = list(range(2, n - 2))
    return ks, [k * math.log(np.var(y[:k])) + (n - k - 1) * math.log(np.var(y[k:])) for k in ks]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_aic_onset_is_the_parabola_vertex_of_the_criterion(seed):
    rng = np.random.default_rng(seed)
    y = np.concatenate([0.05 * rng.standard_normal(120), rng.standard_normal(80)])
    ks, aic = _aic_oracle(y)
    i = int(np.argmin(aic))
    a, b, c = aic[i - 1], aic[i], aic[i + 1]
    # the vertex of the parabola through (k-1, a), (k, b), (k+1, c)
    vertex = ks[i] + 0.5 * (a - c) / (a - 2 * b + c)
    assert aic_onset(y) == pytest.approx(vertex, abs=1e-9)
    assert abs(aic_onset(y) - 120) < 3


def test_aic_onset_refinement_goes_toward_the_lower_neighbour():
    # a criterion whose minimum sits between samples: the refined onset is on the side
    # of the lower neighbour (a reversed refinement lands on the other side)
    rng = np.random.default_rng(7)
    y = np.concatenate([0.02 * rng.standard_normal(60), rng.standard_normal(60)])
    ks, aic = _aic_oracle(y)
    i = int(np.argmin(aic))
    side = np.sign(aic[i - 1] - aic[i + 1])  # +1: the right neighbour is lower
    assert np.sign(aic_onset(y) - ks[i]) == side


@pytest.mark.parametrize(("t0", "peak_at"), [(50.3, 60), (50.75, 58), (41.1, 55)])
def test_leading_edge_of_a_ramp_is_its_quarter_crossing(t0, peak_at):
    # a ramp from t0 to its peak, then a decay: the 25 % crossing is exact on a line
    n = np.arange(120, dtype=float)
    y = np.where(n <= peak_at, np.maximum(n - t0, 0.0), (peak_at - t0) * np.exp(-(n - peak_at) / 4))
    want = t0 + 0.25 * (peak_at - t0)
    assert leading_edge(y, coarse=float(int(t0)), noise_sd=1e-6, span=30) == pytest.approx(
        want, abs=1e-9
    )
    # a noise floor above a quarter of the peak moves the crossing to 3 sigma
    sd = 0.5 * (peak_at - t0) / 3
    assert leading_edge(y, coarse=float(int(t0)), noise_sd=sd, span=30) == pytest.approx(
        t0 + 3 * sd, abs=1e-9
    )


def test_band_is_where_the_event_stands_6_db_over_the_noise():
    fs = 48000.0
    f = np.arange(0.0, fs / 2, 10.0)
    # SNR falls 1 dB per 100 Hz either side of 2 kHz from 12 dB: 6 dB at 1400 and 2600 Hz
    snr_db = np.maximum(12.0 - np.abs(f - 2000.0) / 100.0, -20.0)
    pn = np.ones_like(f)
    pe = pn * (1 + 10 ** (snr_db / 10))  # event = noise + signal
    lo, hi = band_from_psd(f, pe, pn, fs)
    # the event over the noise, pe / pn = 1 + snr, crosses 6 dB (x 3.98) where snr = 4.77 dB
    edge = (12.0 - 10 * math.log10(10**0.6 - 1)) * 100.0
    assert lo == pytest.approx(2000.0 - edge, abs=40.0)
    assert hi == pytest.approx(2000.0 + edge, abs=40.0)
    lo3, hi3 = band_from_psd(f, pe, pn, fs, min_snr_db=3.0)
    assert lo - lo3 > 200.0
    assert hi3 - hi > 200.0


def test_evidence_floor_is_exact():
    prior = np.zeros((3, 3))
    prior[0, 0] = 1.0
    lik = np.full((3, 3), 1e-20)
    lik[2, 2] = 1.0
    post, rep = update(prior, lik, min_evidence=1e-6)
    assert rep.downweighted
    assert rep.relative_evidence == pytest.approx(1e-20, rel=1e-9)
    # l' = (1 - w) l / max l + w with sum p l' = min_evidence: w = (1e-6 - 1e-20) / (1 - 1e-20)
    assert rep.weight == pytest.approx((1e-6 - 1e-20) / (1 - 1e-20), rel=1e-12)
    assert post[0, 0] == pytest.approx(1.0, abs=1e-12)
    # above the floor, Bayes' rule untouched
    lik[0, 0] = 1e-3
    post, rep = update(np.full((3, 3), 1 / 9), lik, min_evidence=1e-6)
    assert not rep.downweighted
    np.testing.assert_allclose(post, lik / lik.sum(), rtol=1e-12)


def test_likelihood_is_the_weighted_mixture_of_the_wedge_hypotheses(chamber_sim):
    sim = chamber_sim(5)
    obs = observe_session(sim.session)[0]
    an = obs.analysis
    first = an.first.peak
    later = [(a.onset, a.azimuth_map, 20 * np.log10(a.peak / first)) for a in an.arrivals[1:]]
    xs = np.arange(0.0, 6.0, 0.1)
    ys = np.arange(-2.0, 3.0, 0.1)
    cfg = PhysicsConfig()
    args = (xs, ys, obs.origin, obs.edge, obs.walls, an.first.onset, later, obs.loss_db, an.band)
    out = {}
    for w in (0.0, 0.3, 1.0):
        ll, each = log_physics(*args, 343.0, cfg, corner_weight=w, parts=True)
        assert set(each) == {"thin", "corner"}
        # the likelihood before its floor is (1 - w) thin + w corner, exactly
        like = (np.exp(ll) - cfg.floor) / (1 - cfg.floor)
        mix = (1 - w) * each["thin"] + w * each["corner"]
        np.testing.assert_allclose(like, mix, rtol=1e-9, atol=1e-9)
        out[w] = ll
    # the two hypotheses differ where the loss is measured: the weight matters
    assert np.max(np.abs(out[0.0] - out[1.0])) > 1.0


def test_map_updates_reach_the_filter_free_space(chamber_sim):
    sim = chamber_sim(5)
    loc = Localizer(sim.session)
    seen = 0
    for item in sensor_items(sim.session, observe_session(sim.session)):
        loc.step(item)
        if isinstance(item, EventObservation):
            assert len(item.occupied) > 0
            np.testing.assert_array_equal(loc.filter.free, free_of(item.occupied, loc.grid))
            seen += 1
            last = item
    assert seen == 3
    # the cells the map holds occupied hold no belief
    free = free_of(last.occupied, loc.grid)
    assert (~free).sum() > 10
    assert float(loc.filter.belief[~free].sum()) == 0.0


def test_corner_weight_is_carried_between_events():
    model = PhysicsModel()
    prior = np.full((4, 4), 1 / 16)
    # a corner explains the event twice as well as a thin end, at every cell
    each = {"thin": np.full((4, 4), 0.25), "corner": np.full((4, 4), 0.5)}
    w = 0.5
    for n in range(1, 4):
        w = model.corner_weight(w, each, prior)
        ev_t = model.physics.floor + (1 - model.physics.floor) * 0.25
        ev_c = model.physics.floor + (1 - model.physics.floor) * 0.5
        # odds multiply by the evidence ratio at every event
        assert w / (1 - w) == pytest.approx((ev_c / ev_t) ** n, rel=1e-9)


def test_paper_reflection_is_that_of_the_strongest_later_arrival(chamber_sim):
    import dataclasses

    from nlosloc.filter import Grid
    from nlosloc.likelihood.calibration import default_calibration
    from nlosloc.likelihood.models import PaperModel
    from nlosloc.likelihood.paper import log_diffraction, log_reflection
    from nlosloc.perception import Association

    obs = observe_session(chamber_sim(5).session)[0]
    an = obs.analysis
    first, refl = an.arrivals[0], an.arrivals[1]
    # a weak later arrival first, off another wall; then the true reflection, strongest
    weak = dataclasses.replace(refl, onset=refl.onset - 1e-4, peak=0.1 * refl.peak)
    other = Association("reflection", np.array([1.0, -1.0]), 0, 0.0, 0.0)
    obs2 = dataclasses.replace(
        obs,
        analysis=dataclasses.replace(an, arrivals=[first, weak, refl]),
        reflections=[other, obs.reflections[0]],
    )
    grid = Grid.covering((-1.0, 6.0, -2.0, 4.0), 0.1, 0.0)
    model = PaperModel(default_calibration())
    ll, _ = model.log_likelihood(obs2, grid, None, None)
    cal, r = model.calibration, obs.reflections[0]
    assert r.matched
    sigma = max(model.sigma_diffraction, float(cal.angle_std(obs.loss_db, 3.0)))
    want = log_diffraction(
        grid.xs, grid.ys, obs.origin, obs.edge.point, obs.edge.side,
        float(cal.angle(obs.loss_db)), sigma, model.ray_range_scale,
    ) + log_reflection(
        grid.xs, grid.ys, obs.origin, r.point, r.wall_orientation,
        model.sigma_reflection, model.ray_range_scale,
    )  # fmt: skip
    np.testing.assert_allclose(ll, want, rtol=1e-12, atol=1e-12)


def _far_field_noise(session, azimuth: float, level: float, seed: int = 3) -> np.ndarray:
    """Band-limited (400-4000 Hz) noise from one far-field direction (robot frame), Pa."""
    from scipy.signal import butter, sosfilt

    fs, (n, m) = session.sample_rate, session.audio.shape
    w = np.random.default_rng(seed).standard_normal(n + 4096)
    w = sosfilt(butter(4, [400, 4000], btype="band", fs=fs, output="sos"), w)
    W, f = np.fft.rfft(w), np.fft.rfftfreq(len(w), 1 / fs)
    u = np.array([np.cos(azimuth), np.sin(azimuth)])
    out = np.zeros((n, m))
    for k in range(m):
        tau = -(session.array[k, :2] @ u) / session.speed_of_sound  # plane-wave lead, s
        out[:, k] = level * np.fft.irfft(W * np.exp(-2j * np.pi * f * tau), len(w))[:n]
    return out


def test_a_coherent_interferer_makes_no_arrival(chamber_sim):
    import dataclasses

    from nlosloc.audio.frontend import analyse_audio

    s = chamber_sim(5).session
    clean = analyse_audio(s)
    # every clean event: the diffraction, the reflection and at most two weak paths; no more
    assert all(2 <= len(an.arrivals) <= 4 for an in clean)
    interferer = np.deg2rad(120.0)
    noisy = dataclasses.replace(
        s, audio=s.audio + _far_field_noise(s, interferer, 0.1 * np.abs(s.audio).max())
    )
    found = analyse_audio(noisy)
    assert len(found) >= 2
    for an in found:
        # nothing from the interferer, which is coherent but not an arrival of the click
        for a in an.arrivals:
            assert abs(np.angle(np.exp(1j * (a.azimuth - interferer)))) > np.deg2rad(10.0)
        # and the first arrival is the clean one's
        assert abs(np.degrees(an.first.azimuth - clean[0].first.azimuth)) < 2.0


def test_srp_phat_locates_at_the_elevation_it_is_given():
    from nlosloc.audio.beamform import SrpPhat, unit_vectors

    fs, c = 48000.0, 343.0
    # a 6-mic ring with every other microphone 8 cm higher: elevation changes the delays
    ang = np.arange(6) * np.pi / 3
    mics = np.column_stack([0.05 * np.cos(ang), 0.05 * np.sin(ang), 0.08 * (np.arange(6) % 2)])
    az, el = np.deg2rad(40.0), np.deg2rad(35.0)
    u = unit_vectors(np.array([az]), el)[0]
    s = np.random.default_rng(0).standard_normal(2248)
    S, f = np.fft.rfft(s), np.fft.rfftfreq(len(s), 1 / fs)
    # a plane wave from (az, el): microphone m hears it m.u / c early
    x = np.array([np.fft.irfft(S * np.exp(2j * np.pi * f * (m @ u) / c), len(s)) for m in mics])
    frames = x[:, 100:2148]
    finder = SrpPhat(mics, c, 1.0)
    assert np.degrees(finder.locate(frames, fs, (500.0, 4000.0), elevation=el)) == pytest.approx(
        40.0, abs=0.2
    )
    # taken at the wrong elevation, the same wave points elsewhere
    wrong = np.degrees(finder.locate(frames, fs, (500.0, 4000.0), elevation=0.0))
    assert abs(wrong - 40.0) > 5.0


def test_smoothed_power_high_pass_is_the_butterworth_response():
    from nlosloc.audio.events import smoothed_power

    fs = 48000.0
    t = np.arange(int(2 * fs)) / fs
    mid = slice(int(0.5 * fs), int(1.5 * fs))  # past the filter's transient
    for f0, fc in ((50.0, 300.0), (3000.0, 300.0)):
        x = np.sin(2 * np.pi * f0 * t)[:, None] * np.ones((1, 2))
        p = smoothed_power(x, fs, 0.05, highpass=fc)
        # 2nd-order Butterworth high-pass: |H|^2 = (f / fc)^4 / (1 + (f / fc)^4)
        r = (f0 / fc) ** 4
        assert np.mean(p[mid]) == pytest.approx(0.5 * r / (1 + r), rel=0.02)
    # no high-pass: the sine's own power
    p = smoothed_power(np.sin(2 * np.pi * 50.0 * t)[:, None], fs, 0.05)
    assert np.mean(p[mid]) == pytest.approx(0.5, rel=1e-3)


def test_level_tables_hold_for_an_array_just_past_or_before_the_edge():
    # fullwave pillar-3 / doorway-2: an array 2 degrees past a corner's face rounded to the
    # receiver bin at pi, which has no shadow, and the table's source fell outside the wedge
    from nlosloc.likelihood.losstable import tabulated_loss, theta_bins

    w = 1.5 * np.pi
    first = theta_bins(w, np.deg2rad(5.0))[0]
    psi, r_s = np.array([0.02, 0.3]), np.array([1.0, 2.0])
    just_past = tabulated_loss(psi, r_s, 1.5, w, np.pi + 0.04, (500.0, 3000.0), 343.0)
    at_first = tabulated_loss(psi, r_s, 1.5, w, first, (500.0, 3000.0), 343.0)
    assert np.all(np.isfinite(just_past))
    assert just_past == pytest.approx(at_first)
    assert just_past[1] > just_past[0] + 0.3  # deeper in the shadow, more loss


def test_no_level_is_predicted_for_an_edge_the_array_does_not_look_past():
    from nlosloc.likelihood.level import predicted_loss
    from nlosloc.likelihood.paths import receiver_angle
    from nlosloc.perception.wedge import Wedge

    # a corner at the origin, solid toward -x/-y; from (1, 1) the line through the corner runs
    # into the solid: no shadow past it (theta_r = 3 pi / 4)
    edge = Wedge(np.array([0.0, 0.0]), 1, np.array([-1.0, -1.0]), 1.5 * np.pi)
    psi = np.array([0.1, 0.2])
    spec = np.array([3.0, 3.0])
    nan = np.full(2, np.nan)
    out = predicted_loss(
        spec,
        nan,
        nan,
        psi,
        np.ones(2),
        1.0,
        np.ones(2),
        np.array([1.0, 1.0]),
        edge,
        np.array([1.0, 0.0]),
        (500.0, 3000.0),
        343.0,
    )
    assert receiver_angle(np.array([1.0, 1.0]), edge)[0] == pytest.approx(0.75 * np.pi)
    assert np.all(np.isnan(out))
