"""The joint multi-path fit (issue 12, section 2) on plane-wave mixtures with known paths."""

import numpy as np
import pytest

from nlosloc.arrays import preset, ring
from nlosloc.audio.beamform import plane_wave_advance
from nlosloc.audio.config import MultipathConfig
from nlosloc.audio.multipath import fit_multipath
from nlosloc.sim.signals import clicker_pulse, gabor_pulse, ricker_pulse

FS = 48000.0
C = 343.0


def mixture(mics, paths, n=1440, noise=1e-3, seed=0):
    """Channels ``(n, M)``: each path ``(time, azimuth, waveform)`` a plane wave (w[0] at time)."""
    nfft = 4 * n
    f = np.fft.rfftfreq(nfft, 1 / FS)
    X = np.zeros((len(f), len(mics)), complex)
    for t, az, w in paths:
        a = plane_wave_advance(mics, C, az)[0]
        X += np.fft.rfft(w, nfft)[:, None] * np.exp(-2j * np.pi * f[:, None] * (t - a[None, :]))
    x = np.fft.irfft(X, nfft, axis=0)[:n]
    return x + noise * np.random.default_rng(seed).standard_normal(x.shape)


def turned(w, phase):
    """``w`` with every frequency's phase turned by ``phase`` rad (an edge's constant turn)."""
    W = np.fft.rfft(w, 4 * len(w))
    return np.fft.irfft(W * np.exp(1j * phase), 4 * len(w))[: 2 * len(w)]


def edge(w) -> float:
    """Where a pulse's envelope edge lies after its first sample, s (the detector's onset)."""
    from nlosloc.audio.onset import envelope_edge

    x = np.concatenate([np.zeros(100), w / np.abs(w).max(), np.zeros(100)])
    return (envelope_edge(x, 90.0, 1e-6, len(w)) - 100) / FS


def fit(mics, x, band, noise, init, **kw):
    nv = noise**2 * 2 * (band[1] - band[0]) / FS  # in-band variance of white noise
    return fit_multipath(x, FS, mics, C, band, nv, init, init[0][0], MultipathConfig(**kw))


def test_two_arrivals_half_a_pulse_and_five_degrees_apart_are_both_found():
    # the case: a diffraction (turned -45 degrees), then a specular 1.5 ms and 5
    # degrees after it and 5 dB stronger; the detector handed on only the first
    mics = ring(8, 0.1, height=0.0)
    p = ricker_pulse(FS, 1000.0)
    az0, az1 = 0.3, 0.3 + np.deg2rad(5.0)
    x = mixture(mics, [(0.0085, az0, turned(p, -np.pi / 4)), (0.010, az1, 10 ** (5 / 20) * p)])
    out = fit(mics, x, (300.0, 3000.0), 1e-3, [(0.0098, az0, 0.0)]).paths
    assert len(out) == 2
    a, b = out
    assert abs((b.time - a.time) - 1.5e-3) < 0.03e-3
    assert abs(np.degrees(a.azimuth - az0)) < 1.0
    assert abs(np.degrees(b.azimuth - az1)) < 1.0
    assert abs(20 * np.log10(abs(b.gain) / abs(a.gain)) - 5.0) < 1.5
    # the relative phase is the edge's turn
    turn = np.degrees(np.angle(b.gain / a.gain))
    assert abs(turn - 45.0) < 10.0


@pytest.mark.parametrize("kind", ["ricker", "gabor", "clicker"])
def test_separate_arrivals_are_timed_scaled_and_counted(kind):
    # three arrivals of any pulse, 4.5 and 8 ms apart, at 30 dB: three paths, no more
    mics = ring(8, 0.1, height=0.0)
    p = {
        "ricker": lambda: ricker_pulse(FS, 1000.0),
        "gabor": lambda: gabor_pulse(FS, 1000.0, 2.0),
        "clicker": lambda: clicker_pulse(FS),
    }[kind]()
    p = p / np.abs(p).max()
    band = (300.0, 3000.0) if kind != "clicker" else (300.0, 8000.0)
    truth = [(0.008, 0.3, 1.0), (0.0125, 1.3, 10 ** (3 / 20)), (0.016, -2.0, 0.5)]
    x = mixture(mics, [(t, az, g * p) for t, az, g in truth], noise=0.03)
    out = fit(mics, x, band, 0.03, [(0.008 + edge(p), 0.3, 0.0)]).paths
    assert len(out) == 3
    for q, (t, az, g) in zip(out, truth, strict=True):
        assert abs((q.time - out[0].time) - (t - truth[0][0])) < 0.03e-3
        assert abs(np.degrees(np.angle(np.exp(1j * (q.azimuth - az))))) < 1.0
        assert abs(20 * np.log10(abs(q.gain) / abs(out[0].gain) / g)) < 1.0


def test_a_small_square_resolves_two_arrivals_within_three_degrees():
    # issue 12's small-array target: 3 degrees RMS with the 4-mic 46 mm square
    mics = preset("square-46")
    p = ricker_pulse(FS, 1500.0)
    truth = [(0.008, 0.5, 1.0), (0.011, 2.0, 1.2)]
    errs = []
    for seed in range(4):
        x = mixture(mics, [(t, az, g * p) for t, az, g in truth], noise=0.01, seed=seed)
        out = fit(mics, x, (300.0, 4000.0), 0.01, [(0.008 + edge(p), 0.5, 0.0)]).paths
        assert len(out) == 2
        errs += [
            np.degrees(np.angle(np.exp(1j * (q.azimuth - az))))
            for q, (_, az, _) in zip(out, truth, strict=True)
        ]
    assert np.sqrt(np.mean(np.square(errs))) < 3.0


def test_a_sound_that_does_not_die_away_is_not_fitted():
    # a voice or a tone has no wavelet to copy: the detector's arrivals stand
    mics = ring(8, 0.1, height=0.0)
    t = np.arange(int(0.03 * FS)) / FS
    tone = np.sin(2 * np.pi * 800.0 * t)
    x = mixture(mics, [(0.005, 0.3, tone)], n=1920)
    assert fit(mics, x, (300.0, 3000.0), 1e-3, [(0.005, 0.3, 0.0)]) is None


def test_the_information_criterion_adds_nothing_to_noise():
    # one arrival at 20 dB SNR: the criterion (eq. 3) keeps one path
    mics = ring(8, 0.1, height=0.0)
    p = ricker_pulse(FS, 1000.0)
    x = mixture(mics, [(0.008, 1.0, 0.3 * p)], noise=0.03)
    out = fit(mics, x, (300.0, 3000.0), 0.03, [(0.008 + edge(p), 1.0, 0.0)]).paths
    assert len(out) == 1


def test_phasors_are_the_exponentials_on_an_fft_band():
    """The running product equals exp(-j 2 pi f tau) to 1e-12 over 2,000 bins."""
    from nlosloc.audio.multipath import phasors

    f = np.fft.rfftfreq(8192, 1 / FS)[40:2040]
    tau = np.random.default_rng(3).uniform(-4e-4, 4e-4, (5, 8))
    direct = np.exp(-2j * np.pi * tau[:, None, :] * f[None, :, None])
    got = phasors(f, tau)
    assert got.shape == (5, 2000, 8)
    assert np.abs(got - direct).max() < 1e-12
    # bins that are not equally spaced are computed directly
    g = np.concatenate([f[:10], f[20:30]])
    assert (
        np.abs(phasors(g, tau) - np.exp(-2j * np.pi * tau[:, None, :] * g[None, :, None])).max()
        < 1e-15
    )


def test_zoom_reads_the_inverse_transform_at_the_delays_asked():
    """The chirp-z read equals the sum over the band's bins at each delay (a direct DFT)."""
    from nlosloc.audio.multipath import _zoom

    rng = np.random.default_rng(4)
    f = np.fft.rfftfreq(4096, 1 / FS)[25:420]
    spec = rng.standard_normal((len(f), 3)) + 1j * rng.standard_normal((len(f), 3))
    t0, dt, n = 1.3e-3, 1 / (6 * FS), 300
    t = t0 + dt * np.arange(n)
    direct = np.einsum("fm,ft->tm", spec, np.exp(2j * np.pi * f[:, None] * t[None, :]))
    cache = {}
    got = _zoom(spec, f, t0, dt, n, cache)
    assert np.abs(got - direct).max() < 1e-9 * np.abs(direct).max()
    assert len(cache) == 1
    again = _zoom(spec[:, :1], f, t0, dt, n, cache)  # the kept transform, on one column
    assert np.abs(again[:, 0] - direct[:, 0]).max() < 1e-9 * np.abs(direct).max()
    # a band of one bin has no spacing for a chirp: the sum itself, still delay by delay
    one = _zoom(spec[:1], f[:1], t0, dt, n)
    expected = np.exp(2j * np.pi * f[0] * t)[:, None] * spec[:1]
    assert np.abs(one - expected).max() < 1e-12 * np.abs(expected).max()


def test_pruning_drops_the_path_that_explains_nothing_and_keeps_the_rest():
    """Two arrivals fitted, then a third path put where there is no sound (6 ms later, from
    the opposite side): with the gains solved jointly it explains less than the criterion's
    penalty and goes; removing either real path would cost far more, so both stay."""
    from nlosloc.audio.multipath import FittedPath, _penalty, _prune, _solve_gains

    mics = ring(8, 0.1, height=0.0)
    p = ricker_pulse(FS, 1000.0)
    p = p / np.abs(p).max()
    x = mixture(mics, [(0.008, 0.3, p), (0.0125, 1.3, 0.7 * p)], noise=0.01)
    res = fit(mics, x, (300.0, 3000.0), 0.01, [(0.008 + edge(p), 0.3, 0.0)])
    assert len(res.paths) == 2
    spurious = FittedPath(res.paths[1].time + 0.006, 1.3 + np.pi, 0.0, 0j)
    paths, res.residual = _solve_gains(res, [*res.paths, spurious])
    assert abs(paths[2].gain) < 0.1 * abs(paths[1].gain)
    kept = _prune(res, paths, _penalty(res, MultipathConfig()))
    assert [q.time for q in kept] == [q.time for q in paths[:2]]
