"""The front end's fast paths against the straightforward computations they replace (oracles)."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.signal import butter, sosfilt, welch

from nlosloc.audio import band as bands
from nlosloc.audio import beamform, dirmap, events, onset, steering
from nlosloc.audio.events import EventConfig

FS = 48000.0


@pytest.fixture
def rng():
    return np.random.default_rng(12)


def _ring(m=8, r=0.1):
    phi = 2 * np.pi * np.arange(m) / m
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.zeros(m)])


@pytest.mark.parametrize(("n", "nper"), [(4800, 256), (1917, 256), (300, 255), (101, 101)])
@pytest.mark.parametrize(("dtype", "rtol"), [(np.float64, 1e-12), (np.float32, 1e-5)])
def test_mean_psd_is_welch(rng, n, nper, dtype, rtol):
    x = rng.normal(size=(n, 8)).astype(dtype)
    f, p = welch(x, FS, nperseg=nper, axis=0)
    f2, p2 = bands.mean_psd(x, FS, nper)
    np.testing.assert_array_equal(f2, f)
    np.testing.assert_allclose(p2, p.mean(axis=1), rtol=rtol)


def test_fminbound_takes_scipys_steps(rng):
    for _ in range(200):
        c = rng.normal(size=5)

        def f(a, c=c):
            return float(np.sin(c[0] * a + c[1]) * c[2] + c[3] * a * a + c[4] * np.cos(5 * a))

        lo = rng.uniform(-2, 2)
        hi = lo + rng.uniform(1e-3, 2)
        r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
        assert beamform._fminbound(f, lo, hi, xatol=1e-5) == (r.x, r.fun)


def test_fminbound_stops_after_maxfun_evaluations_as_scipy_does():
    """A function too wiggly to converge in a few steps: with maxfun n, n evaluations and
    scipy's iterate after its n (options maxiter = n, scipy's function-call bound)."""
    calls = []

    def f(a):
        calls.append(a)
        return float(np.sin(40.0 * a) + 0.1 * a * a)

    for n in (3, 7, 15):
        calls.clear()
        got = beamform._fminbound(f, -3.0, 3.0, xatol=1e-9, maxfun=n)
        assert len(calls) == n
        r = minimize_scalar(
            f, bounds=(-3.0, 3.0), method="bounded", options={"xatol": 1e-9, "maxiter": n}
        )
        assert got == (r.x, r.fun)


@pytest.mark.parametrize("band", [(187.5, 3000.0), (700.0, 21562.5)])
def test_band_spectra_are_the_fft_at_the_band(rng, band):
    frames = rng.normal(size=(30, 8, 48))
    X, f, power = bands.band_spectra(frames, FS, band)
    win = np.hanning(50)[1:-1]
    ref = np.fft.rfft(frames * win, 64, axis=-1)
    fb = np.fft.rfftfreq(64, 1 / FS)
    sel = (fb >= band[0]) & (fb <= band[1])
    np.testing.assert_array_equal(f, fb[sel])
    np.testing.assert_allclose(X, ref[..., sel], rtol=1e-12, atol=1e-12)
    p_ref = 2.0 * (np.abs(ref[..., sel]) ** 2).sum(-1).mean(-1) / (64 * (win**2).sum())
    np.testing.assert_allclose(power, p_ref, rtol=1e-12)


def test_lead_octave_power_is_the_filtered_smoothed_power(rng):
    audio = rng.normal(size=(3 * events._BLOCK + 123, 8)).astype(np.float32)
    cfg = EventConfig()
    sos = butter(2, (500 / np.sqrt(2), 500 * np.sqrt(2)), "bandpass", fs=FS, output="sos")
    ref = events.smoothed_power(sosfilt(sos, np.asarray(audio, float), axis=0), FS, 2 / 500, 0.0)
    np.testing.assert_allclose(events._lead_octave_power(audio, FS, 500.0, cfg), ref, rtol=1e-12)


def test_floor_model_crossings_are_those_of_noise_floor(rng):
    power = rng.gamma(4.0, 1.0, size=48000) * np.linspace(1, 3, 48000)
    power[20000:20100] *= 30
    cfg = EventConfig()
    _, thr, _ = events.noise_floor(power, FS, cfg)
    model = events._FloorModel.fit(power, FS, cfg)
    np.testing.assert_array_equal(model.above(power), np.flatnonzero(power > thr))


def _local_peaks_loop(power, grid, min_rel, min_sep):
    """The original loop over np.roll'ed maps."""
    left, right = np.roll(power, 1), np.roll(power, -1)
    idx = np.flatnonzero((power >= left) & (power > right) & (power >= min_rel * power.max()))
    idx = idx[np.argsort(power[idx])[::-1]]
    out, kept = [], []
    for i in idx:
        a = grid[i]
        if kept and np.abs(np.mod(a - np.array(kept) + np.pi, 2 * np.pi) - np.pi).min() < min_sep:
            continue
        kept.append(a)
        out.append((float(a), float(power[i])))
    return out


def test_local_peaks_match_the_loop(rng):
    grid = np.deg2rad(np.arange(360.0))
    maps = np.abs(np.fft.irfft(rng.normal(size=(40, 30)) + 1j * rng.normal(size=(40, 30)), 360))
    mask = beamform.local_maxima(maps, 0.6)
    for p, m in zip(maps, mask, strict=True):
        ref = _local_peaks_loop(p, grid, 0.6, np.deg2rad(10.0))
        assert beamform.local_peaks(p, grid, 0.6, np.deg2rad(10.0)) == ref
        assert beamform.separate_peaks(p, grid, np.flatnonzero(m), np.deg2rad(10.0)) == ref


def _leading_edge_loop(y, coarse, noise_sd, span, frac=0.25):
    """The per-sample search for the first strong peak (a peak within the noise: no edge)."""
    a = np.abs(np.asarray(y, dtype=float))
    i0 = max(int(np.floor(coarse)) - 4, 1)
    i1 = min(int(np.ceil(coarse)) + span, len(a) - 1)
    if i1 - i0 < 3:
        return float(coarse)
    top = a[i0:i1].max()
    peaks = [
        i for i in range(i0, i1) if a[i] >= a[i - 1] and a[i] >= a[i + 1] and a[i] >= 0.5 * top
    ]
    if not peaks:
        return float(coarse)
    thr = max(frac * a[peaks[0]], 3.0 * noise_sd)
    if a[peaks[0]] < thr:
        return float(coarse)  # a peak within the noise has no edge
    j = peaks[0]
    while j > 0 and a[j] >= thr:
        j -= 1
    if a[j] >= thr:
        return float(coarse)
    return float(j + (thr - a[j]) / (a[j + 1] - a[j]))


def test_leading_edge_matches_the_loop(rng):
    for _ in range(2000):
        y = rng.normal(size=int(rng.integers(5, 200)))
        if rng.random() < 0.3:
            y = np.round(y, 1)  # ties
        args = (rng.uniform(0, len(y)), rng.uniform(0, 1), int(rng.integers(1, 60)))
        assert onset.leading_edge(y, *args) == _leading_edge_loop(y, *args)


def test_single_precision_map_is_the_srp(rng):
    mics, fs, nfft = _ring(), FS, 64
    f = np.fft.rfftfreq(nfft, 1 / fs)
    sel = (f >= 700.0) & (f <= 12000.0)
    x = rng.normal(size=(20, 8, sel.sum())) + 1j * rng.normal(size=(20, 8, sel.sum()))
    xw = x / np.abs(x)
    grid = np.deg2rad(np.arange(360.0))
    steer = steering.all_bins_steering_real(tuple(mics.ravel()), 343.0, nfft, fs, grid[1], (0.0,))
    i = np.flatnonzero(sel)
    fast = dirmap.srp_map_single(xw, steer[i[0] : i[-1] + 1])
    ref = np.array([beamform.srp_phat(w, f[sel], mics, 343.0, grid) for w in xw])
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    ("pulse", "tol_ms"),
    [
        (("ricker", 1000.0), 0.02),
        (("ricker", 1500.0), 0.02),
        (("gabor", 1000.0), 0.08),
        (("clicker", 0.0), 0.02),
    ],
)
def test_envelope_times_a_diffracted_copy_like_the_pulse_itself(pulse, tol_ms):
    # issue 12: on |y| the leading edge of a diffracted 1 kHz Ricker jumps to its grown
    # pre-lobe, 0.4 ms early; on the Hilbert envelope the copy is timed like the pulse
    from nlosloc.audio.onset import aic_onset, envelope_edge, leading_edge
    from nlosloc.sim.propagation.btm import WedgeGeometry, btm_fine_response
    from nlosloc.sim.signals import clicker_pulse, gabor_pulse, ricker_pulse

    fs = 48000.0
    kind, f0 = pulse
    p = {"ricker": lambda: ricker_pulse(fs, f0), "gabor": lambda: gabor_pulse(fs, f0, 2.0)}.get(
        kind, lambda: clicker_pulse(fs)
    )()
    x = np.concatenate([np.zeros(400), p, np.zeros(600)])
    rng = np.random.default_rng(0)

    def onsets(y):
        y = y / np.abs(y).max() + 1e-3 * rng.standard_normal(len(y))
        w = y[400 - 72 : 400 + 108]  # the window the front end times an arrival in
        a = aic_onset(w)
        return envelope_edge(w, a, 1e-3, 48) / fs * 1e3, leading_edge(w, a, 1e-3, 48) / fs * 1e3

    env0, le0 = onsets(x)
    shifts = []
    for shadow in (5, 10, 30, 60, 100):
        g = WedgeGeometry(2.0, np.deg2rad(30), 1.5, np.deg2rad(210 + shadow), 0.0, 2 * np.pi)
        _, h = btm_fine_response(g, 343.0, 1 / fs, 0.02)
        env, le = onsets(np.convolve(h, x)[: len(x)])
        assert abs(env - env0) < tol_ms
        shifts.append(le - le0)
    if kind != "clicker":
        assert max(abs(s) for s in shifts) > 0.25  # what the leading edge of |y| does


def test_onsets_stay_within_the_window_whatever_the_signal():
    # a near-flat step once put an onset at 1e292 s (a crossing interpolated over 1e-300)
    from nlosloc.audio.onset import envelope_edge, leading_edge

    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(16, 200))
        y = rng.standard_normal(n) * rng.choice([1e-300, 1e-12, 1.0]) * (rng.random(n) < 0.5)
        coarse = float(rng.uniform(0, n))
        for pick in (leading_edge, envelope_edge):
            for noise_sd in (0.0, 1e-6, 10.0):
                t = pick(y, coarse, noise_sd, n)
                assert -1.0 <= t <= n
    # a peak below three noise deviations has no edge: the coarse pick stands
    pulse = np.concatenate([np.zeros(10), [0.5, 1.0, 0.5], np.zeros(10)])
    assert leading_edge(pulse, 8.0, 10.0, 10) == 8.0


def test_noise_segment_before_an_event_near_the_start_is_the_first_10_ms():
    """An event 6 ms into the recording leaves no room before its search window (guard
    (2 + 5) ms = 336 samples): the noise is taken from the recording's first 10 ms, 480
    samples; one after a previous event that ended inside the window: the first span."""
    from nlosloc.audio.frontend import _noise_segment

    audio = np.arange(48000.0)[:, None] * np.ones((1, 4))
    seg = _noise_segment(audio, FS, 300, 0, 0.1, 0.002)
    np.testing.assert_array_equal(seg, audio[:480])
    seg = _noise_segment(audio, FS, 10000, 9900, 0.1, 0.002)
    np.testing.assert_array_equal(seg, audio[:4800])
    # room enough: the span before the guard, after the previous event
    seg = _noise_segment(audio, FS, 20000, 0, 0.1, 0.002)
    np.testing.assert_array_equal(seg, audio[20000 - 336 - 4800 : 20000 - 336])


def _ricker_fit(az: float):
    """A 1 kHz Ricker plane wave from ``az`` at 8 ms on the 8-mic ring, in noise 60 dB
    down, and the joint fit of it: ``(fit, mics, advances)``."""
    from nlosloc.arrays import ring
    from nlosloc.audio.beamform import plane_wave_advance
    from nlosloc.audio.config import MultipathConfig
    from nlosloc.audio.multipath import fit_multipath
    from nlosloc.sim.signals import ricker_pulse

    mics = ring(8, 0.1, height=0.0)
    p = ricker_pulse(FS, 1000.0)
    n = 1440
    t = np.arange(n) / FS
    adv = plane_wave_advance(mics, 343.0, az)[0]
    x = np.zeros((n, len(mics)))
    for m in range(len(mics)):
        x[:, m] = np.interp(t - 0.008 + adv[m], np.arange(len(p)) / FS, p, left=0, right=0)
    x += 1e-3 * np.random.default_rng(1).standard_normal(x.shape)
    nv = 1e-6 * 2 * 2700.0 / FS
    init = [(0.0081, az, 0.0)]
    fit = fit_multipath(x, FS, mics, 343.0, (300.0, 3000.0), nv, init, 0.0081, MultipathConfig())
    return fit, mics, adv


def test_matched_filter_over_a_few_delays_equals_the_long_transform():
    """The joint fit's matched filter sums the band's bins directly over a few delays and
    by the zoomed inverse transform over many: the same values where both are taken."""
    from nlosloc.audio.multipath import _correlations

    res, _, _ = _ricker_fit(0.0)
    dirs = np.array([[0.0, 0.0], [1.0, 0.0], [-2.5, 0.0]])
    few, i0 = _correlations(res, res.data, dirs, 0.0079, 0.0083)
    many, j0 = _correlations(res, res.data, dirs, 0.0, (res.nfft - 2) / FS)
    assert few.shape[1] * 8 < res.nfft <= many.shape[1] * 8
    np.testing.assert_allclose(
        few, many[:, i0 - j0 : i0 - j0 + few.shape[1]], rtol=1e-9, atol=1e-12
    )


def test_wavelet_window_when_the_onset_falls_past_the_envelope_peak():
    """A Gaussian-enveloped 2 kHz tone peaking at sample 100 (sigma 20 samples), the onset
    given at 160: from 0.5 ms before it (sample 136) the envelope only falls, so no peak
    lies inside the search and the search's first sample stands for it. The window runs
    out either way to a twentieth of the envelope there: back past the true peak, forward
    to where the Gaussian has fallen by ln 20 more (all worked from the envelope itself)."""
    from nlosloc.audio.onset import analytic_envelope
    from nlosloc.audio.wavelet import wavelet_window

    n = np.arange(600)
    y = np.exp(-0.5 * ((n - 100) / 20.0) ** 2) * np.cos(2 * np.pi * 2000.0 * n / FS)
    env = analytic_envelope(y)
    got = wavelet_window(y, FS, 1e-9, 160.0, 0.004, lobe=False)
    assert got is not None
    i0, i1 = got
    ip = 136
    low = 0.05 * env[ip]
    assert i0 < 100 < ip < i1
    assert env[i0] < low <= env[i0 + 1]
    assert env[i1 - 1] < low <= env[i1 - 2]


def test_a_click_at_the_first_sample_is_an_event_from_sample_0():
    """A 1 ms Hann click at the recording's first sample, in noise 60 dB down: the centred
    smoothed power crosses the threshold from the very first sample, and so the event
    starts there."""
    rng = np.random.default_rng(2)
    x = 1e-3 * rng.standard_normal((int(FS), 4))
    x[:48] += np.hanning(48)[:, None]
    ev = events.detect_events(x, FS)
    assert len(ev) == 1
    assert ev[0].start == 0


def test_overlap_mask_bars_a_new_path_within_a_resolution_cell_of_one_fitted():
    """A fitted path at (t_p, az_p): a new path may not be put within half the inverse
    bandwidth of it from its own direction (the same path twice), however strong the
    matched filter there; from 90 degrees away, or 2 ms later, it may."""
    from nlosloc.audio.config import MultipathConfig
    from nlosloc.audio.multipath import _cell, _overlap_mask

    cfg = MultipathConfig()
    fit, _, _ = _ricker_fit(0.0)
    path = fit.paths[0]
    dirs = np.array([[path.azimuth, path.elevation], [path.azimuth + np.pi / 2, path.elevation]])
    i0 = int(round(path.time * FS)) - 200
    cc = np.full((2, 400), 10.0 * abs(path.gain), complex)  # strong everywhere
    ok = _overlap_mask(fit, cc, i0, dirs, [path], cfg)
    times = (i0 + np.arange(400)) / FS
    same = np.abs(times - path.time) < _cell(fit)
    assert same.sum() >= 3
    assert not ok[0, same].any()
    assert ok[0, ~same].all()
    assert ok[1].all()


def test_a_copys_score_is_the_residual_energy_it_removes():
    """The joint fit scores a candidate copy by the energy it would explain: for the copy
    A_m(f) = W(f) exp(-j 2 pi f (t - a_m)) (a_m the plane wave's advance at mic m) and its
    best gain, E(R) - E(R - g A) = |<A, R>|^2 / <A, A>, built here from the array geometry
    directly, at the matched filter's own peak over a delay grid."""
    from nlosloc.audio.multipath import _correlations, _peak

    az = 0.7
    fit, _, adv = _ricker_fit(az)
    dirs = np.array([[az, 0.0]])
    R = fit.data
    cc, i0 = _correlations(fit, R, dirs, 0.006, 0.011)
    score = _peak(fit, cc, i0, dirs)[0]
    t_grid = (i0 + int(np.argmax(np.abs(cc[0])))) / FS
    f = fit.freqs[:, None]
    A = fit.wavelet[:, None] * np.exp(-2j * np.pi * f * (t_grid - adv[None, :]))
    explained = abs(np.vdot(A, R)) ** 2 / np.vdot(A, A).real
    assert score == pytest.approx(explained, rel=1e-6)


def test_arrival_spectrum_is_the_fft_of_the_window_with_its_last_quarter_tapered(rng):
    """The docstring's definition written out: the first ``length`` samples, the last
    quarter of them (25 of 100) faded by the falling half of a 50-point Hann window, the
    1024-point FFT's magnitude in dB at the bins within the band."""
    from nlosloc.audio.spectra import arrival_spectrum

    y = rng.normal(size=300)
    w = np.ones(100)
    w[75:] = np.hanning(50)[25:]
    spec = np.abs(np.fft.rfft(y[:100] * w, 1024))
    f = np.fft.rfftfreq(1024, 1 / FS)
    sel = (f >= 500.0) & (f <= 8000.0)
    got_f, got_db = arrival_spectrum(y, FS, (500.0, 8000.0), 100)
    np.testing.assert_array_equal(got_f, f[sel])
    np.testing.assert_allclose(got_db, 20 * np.log10(spec[sel]), rtol=1e-12)


def test_the_best_new_path_is_not_the_fitted_one_again():
    """Searched on the data themselves (the fitted path not taken out), the matched filter
    peaks at the fitted path; the search for a new one must look elsewhere: at least a
    resolution cell away in delay, or off its direction."""
    from nlosloc.audio.config import MultipathConfig
    from nlosloc.audio.multipath import _best, _cell

    cfg = MultipathConfig()
    fit, _, _ = _ricker_fit(0.7)
    assert len(fit.paths) == 1
    path = fit.paths[0]
    dirs = np.column_stack([np.linspace(-0.3, 0.3, 13) + path.azimuth, np.zeros(13)])
    free = _best(fit, fit.data, dirs, path.time - 1e-3, path.time + 1e-3)
    assert abs(free[1] - path.time) < _cell(fit)  # alone, the peak is the path itself
    _, t_new, az_new, _, _ = _best(
        fit, fit.data, dirs, path.time - 1e-3, path.time + 1e-3, [path], cfg
    )
    off_direction = abs(np.angle(np.exp(1j * (az_new - path.azimuth)))) >= cfg.overlap_direction
    assert abs(t_new - path.time) >= _cell(fit) or off_direction
