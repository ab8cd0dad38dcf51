"""Auditory front end: event detection, arrivals, directions, onsets, the published NLOS test."""

import dataclasses

import numpy as np
import pytest

from nlosloc.audio.band import estimate_band
from nlosloc.audio.beamform import SrpPhat, local_peaks
from nlosloc.audio.config import ArrivalConfig
from nlosloc.audio.events import detect_events
from nlosloc.audio.frontend import analyse_audio
from nlosloc.audio.onset import aic_onset, leading_edge
from nlosloc.bench.arrivals import score_arrivals, summarize
from nlosloc.bench.bounds import crb_azimuth_uca
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate
from simcache import simulated_copy as _sim

FS = 48000.0


def _pink(rng, n, m):
    """Pink (1/f) noise by spectral shaping, unit variance per channel."""
    x = np.fft.rfft(rng.normal(size=(n, m)), axis=0)
    f = np.fft.rfftfreq(n, 1 / FS)
    x[1:] /= np.sqrt(f[1:, None])
    x[0] = 0
    y = np.fft.irfft(x, n, axis=0)
    return y / y.std(axis=0)


@pytest.mark.slow
@pytest.mark.parametrize("colour", ["white", "pink"])
def test_no_false_events_in_a_minute_of_noise(colour):
    rng = np.random.default_rng(7)
    n = int(60 * FS)
    noise = rng.normal(size=(n, 8)) if colour == "white" else _pink(rng, n, 8)
    assert len(detect_events(0.01 * noise, FS)) < 1


def _scaled_noise_scene(k: int, snr_db: float, seed: int = 0):
    """chamber:k with the noise set so the first arrival's SNR is ``snr_db``.

    The SNR is the first arrival's in-band power over its first millisecond
    against the in-band noise, measured at a low noise level first.
    """
    scene = load_scene(f"chamber:{k}")
    quiet = dataclasses.replace(scene, noise_rms=1e-5, seed=seed)
    an = analyse_audio(simulate(quiet).session)
    snr0 = np.median([e.arrivals[0].snr_db for e in an])
    rms = 1e-5 * 10 ** ((snr0 - snr_db) / 20)
    return dataclasses.replace(scene, noise_rms=float(rms), seed=seed)


@pytest.mark.parametrize("k", [1, 5, 9])
def test_every_click_at_10_db_is_found(k):
    sim = simulate(_scaled_noise_scene(k, 10.0))
    events = analyse_audio(sim.session)
    first = [rec.t + min(p.length for p in rec.centre_paths) / 343.0 for rec in sim.events]
    assert len(events) == len(first)
    # each timed within 0.2 ms of its first arrival (the detector alone may fire only on
    # the stronger reflection; the front end looks back for the weak first arrival)
    np.testing.assert_allclose([e.t for e in events], first, atol=2e-4)


@pytest.fixture(scope="module")
def chamber_scores():
    scores, decisions = [], []
    for k in range(1, 10):
        sim = _sim(f"chamber:{k}")
        an = analyse_audio(sim.session)
        scores += score_arrivals(sim, an)
        decisions += [(e.published_nlos_test(), k > 1) for e in an]
    return scores, decisions


@pytest.mark.slow
def test_chamber_arrivals_at_20_db_or_more(chamber_scores):
    scores, _ = chamber_scores
    summ = summarize(scores)
    for j in (0, 1):
        s = summ[j]
        assert s["missing"] == 0
        assert s["snr_min_db"] >= 20.0
        assert s["azimuth_rms_deg"] <= 1.5
        assert s["onset_max_samples"] <= 2.0
    # the first arrival is the diffraction at every NLOS position
    assert {x.kind for x in scores if x.index == 0} == {"direct", "diffraction"}


def test_published_nlos_test_on_chamber(chamber_scores):
    _, decisions = chamber_scores
    correct = np.mean([d == truth for d, truth in decisions])
    assert correct >= 0.95


def test_srp_phat_finds_a_plane_wave_within_a_tenth_of_a_degree():
    rng = np.random.default_rng(3)
    phi = 2 * np.pi * np.arange(8) / 8
    mics = np.column_stack([0.1 * np.cos(phi), 0.1 * np.sin(phi), np.zeros(8)])
    finder = SrpPhat(mics, 343.0)
    for az in np.deg2rad([0.3, 37.7, 181.2, 299.9]):
        u = np.array([np.cos(az), np.sin(az), 0.0])
        n = 96
        f = np.fft.rfftfreq(256, 1 / FS)
        s = np.fft.rfft(rng.normal(size=n), 256)
        # a plane wave from az reaches mic m earlier by r_m . u / c
        X = s[None, :] * np.exp(2j * np.pi * f[None, :] * (mics @ u)[:, None] / 343.0)
        frames = np.fft.irfft(X, 256, axis=1)[:, :n]
        frames += 1e-3 * rng.normal(size=frames.shape)
        est = finder.locate(frames, FS, (500.0, 8000.0))
        assert abs(np.angle(np.exp(1j * (est - az)))) < np.deg2rad(0.1)


def test_local_peaks_on_a_circle():
    grid = np.deg2rad(np.arange(360.0))
    p = np.exp(-0.5 * (np.angle(np.exp(1j * (grid - np.deg2rad(359.0)))) / 0.05) ** 2)
    p += 0.8 * np.exp(-0.5 * (np.angle(np.exp(1j * (grid - np.deg2rad(90.0)))) / 0.05) ** 2)
    peaks = local_peaks(p, grid, min_rel=0.5)
    assert [round(np.degrees(a)) for a, _ in peaks] == [359, 90]


def test_onset_pickers_on_a_sharp_onset():
    rng = np.random.default_rng(4)
    y = 0.01 * rng.normal(size=400)
    t = np.arange(200)
    y[150:350] += np.sin(2 * np.pi * 0.05 * t) * np.exp(-t / 40)  # starts rising at 150
    coarse = aic_onset(y)
    assert abs(coarse - 150) < 3
    # the leading edge: the first crossing of 25 % of the first peak, ~0.8 samples in
    assert leading_edge(y, coarse, 0.01, 40) == pytest.approx(150.8, abs=0.5)


def test_band_estimate_follows_the_signal():
    rng = np.random.default_rng(5)
    n = 4800
    noise = 0.1 * rng.normal(size=(n, 4))
    f = np.fft.rfftfreq(n, 1 / FS)
    spec = np.fft.rfft(rng.normal(size=(n, 4)), axis=0)
    spec[(f < 1000) | (f > 4000)] = 0
    sig = np.fft.irfft(spec, n, axis=0)  # about 17 dB above the noise in its band
    lo, hi = estimate_band(sig + 0.1 * rng.normal(size=(n, 4)), noise, FS)
    assert 700 < lo < 1200
    assert 3800 < hi < 4500


def test_cramer_rao_bound_matches_the_notes_example():
    # physics-notes: M = 8, r = 5 cm, T = 10 ms, 1-8 kHz: 0.54 deg at 0 dB, 0.17 deg at 10 dB
    assert np.degrees(crb_azimuth_uca(8, 0.05, 1.0, 0.01, 1000, 8000, 343.0)) == pytest.approx(
        0.54, abs=0.01
    )
    assert np.degrees(crb_azimuth_uca(8, 0.05, 10.0, 0.01, 1000, 8000, 343.0)) == pytest.approx(
        0.17, abs=0.01
    )


def _two_storey():
    phi = 2 * np.pi * np.arange(8) / 8
    lower = np.column_stack([0.1 * np.cos(phi), 0.1 * np.sin(phi), np.full(8, 0.95)])
    upper = np.column_stack(
        [0.1 * np.cos(phi + np.pi / 8), 0.1 * np.sin(phi + np.pi / 8), np.full(8, 1.05)]
    )
    return np.vstack([lower, upper])


@pytest.mark.parametrize(("elevation_deg", "vertical"), [(0.0, False), (-40.0, True), (45.0, True)])
def test_two_storey_array_flags_steep_arrivals(elevation_deg, vertical, request):
    from nlosloc.audio.arrivals import extract_arrivals
    from nlosloc.audio.beamform import unit_vectors
    from nlosloc.audio.dirmap import noise_reference
    from nlosloc.sim.signals import clicker_pulse

    rng = np.random.default_rng(11)
    mics = _two_storey() - [0, 0, 1.0]
    n = int(0.08 * FS)
    u = unit_vectors(np.deg2rad(30.0), np.deg2rad(elevation_deg))
    pulse = clicker_pulse(FS)
    f = np.fft.rfftfreq(n, 1 / FS)
    t0 = 0.04
    P = np.fft.rfft(pulse, n)
    # plane wave: mic m hears it earlier by r_m . u / c
    X = P[None, :] * np.exp(-2j * np.pi * f[None, :] * (t0 - (mics @ u)[:, None] / 343.0))
    audio = np.fft.irfft(X, n, axis=1).T + 1e-3 * rng.normal(size=(n, len(mics)))
    band = (500.0, 9000.0)
    ref = noise_reference(audio[: int(0.01 * FS)], FS, mics, 343.0, band)
    arrs, _ = extract_arrivals(audio, FS, int(t0 * FS), mics, 343.0, band, ref)
    # one plane wave: one arrival (its pulse's later windows are its tail, not arrivals)
    assert len(arrs) >= 1
    a = arrs[0]
    assert a.onset == pytest.approx(t0, abs=3 / FS)
    assert np.degrees(a.elevation) == pytest.approx(elevation_deg, abs=8.0)
    assert a.vertical is vertical
    assert np.degrees(a.azimuth) == pytest.approx(30.0, abs=1.5)
    # its level on the beam steered to its own elevation: the pulse's own peak, whole
    assert a.peak == pytest.approx(np.abs(pulse).max(), rel=0.1)
    # one plane wave, one arrival: its pulse's later lobes are its tail, and the same
    # arrival is not kept twice
    if not vertical:
        # known defect: with a vertical aperture the clicker's later lobes (0.4-0.8 ms on)
        # pass as four more arrivals from the same direction (the tail test misses them)
        request.applymarker(pytest.mark.xfail(strict=True, reason="tails kept, two storeys"))
    assert len(arrs) == 1


@pytest.mark.slow
def test_floor_and_ceiling_echoes_never_kept_with_a_two_storey_array():
    scene = load_scene("chamber:5")
    scene = dataclasses.replace(
        scene,
        array=_two_storey(),
        paths=dataclasses.replace(
            scene.paths, floor_reflection=0.8, ceiling_height=2.6, ceiling_reflection=0.7
        ),
    )
    sim = simulate(scene)
    analyses = analyse_audio(sim.session)
    assert len(analyses) == len(sim.events)
    c = scene.speed_of_sound
    steep = ArrivalConfig().max_elevation
    for an, rec in zip(analyses, sim.events, strict=True):
        for a in an.arrivals:
            # the true path nearest in time (0.3 ms) and direction (10 degrees), among all, is
            # in the plane, or a floor/ceiling echo shallower than the rule can tell (a long
            # path's ceiling echo arrives 14 degrees up: issue 12 labels such arrivals)
            def cost(p, a=a, rec=rec):
                dt = abs(rec.t + p.delay(c) - a.onset) / 3e-4
                da = abs(np.angle(np.exp(1j * (p.azimuth() - rec.pose[2] - a.azimuth))))
                return dt + np.degrees(np.hypot(da, p.elevation - a.elevation)) / 10.0

            near = min(rec.centre_paths, key=cost)
            assert near.vertical == "none" or abs(near.elevation) < steep
        assert [p.vertical for p in _nearest_first(rec, an, c)] == ["none"] * 3
        assert an.arrivals[0].elevation == pytest.approx(0.0, abs=np.deg2rad(10))


def _nearest_first(rec, an, c):
    """The true paths nearest in time to the first three arrivals of an event."""
    return [
        min(rec.centre_paths, key=lambda p, a=a: abs(rec.t + p.delay(c) - a.onset))
        for a in an.arrivals[:3]
    ]
