"""Sources beyond the clicker, real microphone channels, and commodity array layouts."""

import dataclasses

import numpy as np
import pytest

from nlosloc.arrays import aperture, preset, preset_names, ring
from nlosloc.sim.channels import ChannelConfig, apply_channels, channel_responses, mems_channels
from nlosloc.sim.propagation.btm import WedgeGeometry, btm_fine_response
from nlosloc.sim.scene import load_scene, scene_from_dict
from nlosloc.sim.signals import clap_pulse, ricker_pulse, voice_pulse
from nlosloc.sim.simulate import simulate

FS = 48000.0


def _band_fraction(x, fs, lo, hi):
    p = np.abs(np.fft.rfft(x, 1 << 16)) ** 2
    f = np.fft.rfftfreq(1 << 16, 1 / fs)
    return p[(f >= lo) & (f <= hi)].sum() / p.sum()


def _lobes(y):
    """Pre-lobe and post-lobe of a pulse relative to its main lobe."""
    i = int(np.argmax(np.abs(y)))
    y = y * np.sign(y[i])
    return -np.min(y[:i]) / y[i], -np.min(y[i:]) / y[i]


@pytest.mark.parametrize("f0", [800.0, 1000.0, 1500.0])
def test_diffracted_ricker_grows_a_pre_lobe(f0):
    # the figure: a plain Ricker's side lobes are 2 exp(-3/2) = 0.446 of its peak; its
    # copy diffracted by a thin screen (BTM, 10-100 degrees into the shadow) has 0.5-0.7 in front
    r = ricker_pulse(FS, f0)
    assert _lobes(r) == pytest.approx((2 * np.exp(-1.5),) * 2, abs=0.005)
    for shadow in (10, 30, 60, 100):
        g = WedgeGeometry(2.0, np.deg2rad(30), 1.5, np.deg2rad(210 + shadow), 0.0, 2 * np.pi)
        _, h = btm_fine_response(g, 343.0, 1 / FS, 0.02)
        pre, post = _lobes(np.convolve(h, r))
        assert 0.5 <= pre <= 0.7
        assert post < 0.36


def test_voice_is_in_the_telephone_band():
    x = voice_pulse(FS, seed=3)
    assert len(x) == int(0.25 * FS)
    assert np.max(np.abs(x)) == pytest.approx(1.0)
    assert _band_fraction(x, FS, 300.0, 3400.0) > 0.99
    # the 10 ms linear attack: silent at emission, within a tenth of the peak after 1 ms
    assert x[0] == 0.0
    assert np.max(np.abs(x[: int(1e-3 * FS)])) < 0.1
    assert not np.allclose(x, voice_pulse(FS, seed=4))


def test_clap_is_a_short_burst_peaked_near_one_and_a_half_kilohertz():
    x = clap_pulse(FS, seed=1)
    i = int(np.argmax(np.abs(x)))
    assert i < int(2e-3 * FS)
    e = np.cumsum(x**2) / np.sum(x**2)
    assert np.searchsorted(e, 0.9) < int(0.015 * FS)
    assert _band_fraction(x, FS, 400.0, 6000.0) > 0.95
    assert _band_fraction(x, FS, 1000.0, 2500.0) > 0.35


def test_scene_sources_voice_and_clap_simulate():
    for sig in ("voice", "clap"):
        sc = load_scene("chamber:4")
        sc = dataclasses.replace(sc, source=dataclasses.replace(sc.source, signal=sig))
        sim = simulate(dataclasses.replace(sc, events=sc.events[:1], duration=0.6))
        assert np.max(np.abs(sim.session.audio)) > 10 * sc.noise_rms


def test_channel_spread_has_its_statistics():
    rng = np.random.default_rng(0)
    cfg = ChannelConfig(gain_db_std=0.5, delay_std=3e-6, lowcut_hz=80.0, lowcut_spread=0.1)
    f = np.array([80.0, 1000.0, 8000.0])
    h = channel_responses(f, cfg, 4000, rng)
    # 1 kHz: the gain spread in dB, the high-pass 12.5x above its corner (0.03 dB)
    assert np.std(20 * np.log10(np.abs(h[1]))) == pytest.approx(0.5, rel=0.05)
    # 8 kHz: phase = -2 pi f tau + the high-pass' 0.6 degrees
    ph = np.angle(h[2]) - np.arctan(80.0 / 8000.0)
    assert np.std(ph / (2 * np.pi * 8000.0)) == pytest.approx(3e-6, rel=0.05)
    # at the mean corner the high-pass is 3 dB down and 45 degrees ahead, on the median part
    ideal = ChannelConfig(lowcut_hz=80.0)
    h0 = channel_responses(f, ideal, 1, rng)[0, 0]
    assert 20 * np.log10(abs(h0)) == pytest.approx(-3.0103, abs=1e-3)
    assert np.degrees(np.angle(h0)) == pytest.approx(45.0, abs=1e-9)


def test_self_noise_level_and_slope():
    cfg = ChannelConfig(self_noise_rms=1e-3, self_noise_corner_hz=1000.0)
    x = apply_channels(np.zeros((1 << 17, 4)), FS, cfg, np.random.default_rng(1))
    assert np.sqrt(np.mean(x**2)) == pytest.approx(1e-3, rel=0.01)
    p = np.mean(np.abs(np.fft.rfft(x, axis=0)) ** 2, axis=1)
    f = np.fft.rfftfreq(len(x), 1 / FS)

    def level(lo, hi):
        return 10 * np.log10(np.mean(p[(f > lo) & (f < hi)]))

    # 1/f below the corner: 100 Hz is 10 dB above the flat part
    assert level(90, 110) - level(3000, 6000) == pytest.approx(10.0, abs=1.0)
    assert level(6000, 8000) - level(3000, 6000) == pytest.approx(0.0, abs=0.5)
    d = np.diff(x, axis=0)  # whitened: independent channels are uncorrelated
    assert np.corrcoef(d[:, 0], d[:, 1])[0, 1] == pytest.approx(0.0, abs=0.01)


def test_ideal_channels_leave_the_audio_alone():
    a = np.random.default_rng(2).normal(size=(100, 3))
    assert apply_channels(a, FS, ChannelConfig(), None) is a
    assert not mems_channels().ideal


def test_delay_mismatch_shifts_the_pulse():
    cfg = ChannelConfig(delay_std=20e-6)
    draw = np.random.default_rng(5)
    draw.standard_normal(3)  # the gains are drawn first (0 dB spread here)
    taus = 20e-6 * draw.standard_normal(3)
    x = np.zeros((4096, 3))
    x[1000] = 1.0
    y = apply_channels(x, FS, cfg, np.random.default_rng(5))
    k = np.arange(1, 400)
    w = 2 * np.pi * k / 4096
    for m in range(3):
        # the phase of the output against the impulse's falls as -w tau fs
        ph = np.unwrap(np.angle(np.fft.rfft(y[:, m])[k] * np.exp(1j * w * 1000)))
        assert -np.polyfit(w, ph, 1)[0] / FS == pytest.approx(taus[m], abs=1e-9)
        assert np.sum(y[:, m] ** 2) == pytest.approx(1.0, abs=1e-3)  # an all-pass


def test_presets_have_their_geometry():
    assert preset_names() == ("square-32", "square-46", "ring6-46", "uma8", "ring8-49", "ring8-100")
    sq = preset("square-32", height=0.8)
    assert sq.shape == (4, 3)
    assert np.hypot(sq[:, 0], sq[:, 1]) == pytest.approx([0.032] * 4)
    # a square: its side is the half-diagonal times sqrt(2)
    assert np.hypot(*(sq[0, :2] - sq[1, :2])) == pytest.approx(0.032 * np.sqrt(2))
    assert np.all(sq[:, 2] == 0.8)
    uma = preset("uma8")
    assert uma.shape == (7, 3)
    assert np.allclose(uma[6], [0, 0, 1.0])
    assert aperture(preset("ring8-49")) == pytest.approx(0.098)
    assert aperture(preset("ring6-46")) == pytest.approx(0.092)
    assert np.allclose(preset("ring8-100"), ring(8, 0.1))
    with pytest.raises(ValueError, match="array preset"):
        preset("ring9")


def test_scene_takes_a_preset_and_channels():
    data = {
        "walls": [{"points": [[2.0, -2.0], [2.0, 2.0]]}],
        "array": {"layout": "preset", "preset": "square-46", "height": 0.9},
        "channels": {"gain_db_std": 1.0, "delay_us_std": 5.0, "self_noise_rms": 1e-4},
        "target": {"position": [4.0, 0.5], "times": [0.2]},
        "robot": {"pose": [0.0, 0.0, 0.0]},
    }
    sc = scene_from_dict(data, "x.toml")
    assert sc.array.shape == (4, 3)
    assert np.allclose(sc.array[:, 2], 0.9)
    got = dataclasses.astuple(sc.channels)
    assert got == pytest.approx(dataclasses.astuple(ChannelConfig(1.0, 5e-6, 0.0, 0.0, 1e-4)))
    with pytest.raises(Exception, match=r"x.toml.*preset"):
        scene_from_dict({**data, "array": {"layout": "preset", "preset": "nope"}}, "x.toml")


def test_coherence_floor_is_relative_for_many_pairs_and_headroom_for_few():
    from nlosloc.audio.config import ArrivalConfig, coherence_floor

    cfg = ArrivalConfig()
    assert coherence_floor(0.40, cfg) == pytest.approx(0.48)  # 1.2 c: an 8-mic ring
    assert coherence_floor(0.90, cfg) == pytest.approx(0.93)  # c + 0.3 (1 - c): a 4-mic square
    assert coherence_floor(0.6, cfg) == pytest.approx(0.72)  # where the two meet
    floors = [coherence_floor(c, cfg) for c in np.linspace(0.0, 1.0, 101)]
    assert np.all(np.diff(floors) >= 0)
    assert max(floors) <= 1.0


def test_a_4_mic_square_finds_every_click_in_a_noisy_room():
    # rooms:1 at 17 dB: with 4 mics (6 pairs) the noise's own SRP peak is 0.92-0.94, and the
    # relative floor (1.2 x) asked for more than a perfect plane wave: no click was found
    from nlosloc.audio.frontend import analyse_audio
    from nlosloc.bench.suites import Case, case_scene

    sc = case_scene(Case("arrays", "rooms:1", 0, array="square-46", mems=True))
    sim = simulate(sc)
    analyses = analyse_audio(sim.session)
    assert len(analyses) == len(sc.events) == 5
    for an, rec in zip(analyses, sim.events, strict=True):
        first = min(rec.centre_paths, key=lambda p: p.length)
        err = np.angle(np.exp(1j * (an.arrivals[0].azimuth + rec.pose[2] - first.azimuth())))
        assert abs(np.degrees(err)) < 5.0
