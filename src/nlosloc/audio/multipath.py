"""The early part of an event as a sum of delayed, steered, scaled copies of one wavelet.

Model of the band-limited spectra of the M channels (far field, plane waves):

    X_m(f) = sum_k g_k W(f) exp(-j 2 pi f (t_k - a_m(u_k))) + N_m(f)          (1)

with W the source wavelet (estimated from the event itself: the beam toward its
strongest arrival, windowed), t_k the arrival time of path k at the array
centre, a_m(u) = r_m . u / c how early microphone m hears a wave from u
(:func:`~nlosloc.audio.beamform.plane_wave_advance`), and g_k a complex gain: its
modulus is the path's amplitude relative to the wavelet, its phase the
near-constant phase turn of an edge diffraction (-45 degrees deep in the
shadow), so one template fits direct, reflected and diffracted copies alike.

The paths are fitted by space-alternating generalised EM (SAGE; Fessler & Hero
1994, Fleury et al. 1999): each in turn is re-estimated on the data less the
others' fitted copies, by the maximum over delay and direction of the beam's
matched filter

    c_k(t, u) = sum_f conj(W(f)) B_k(f, u) exp(j 2 pi f t) / sum_f |W(f)|^2,   (2)

B_k the residual's beam toward u; then all gains are solved jointly by least
squares, which splits the energy of paths that overlap in time and direction.
Each copy also has a tilted part, W(f) ln(f / f_c) with its own complex
coefficient, which takes up an edge's spectral slope (f^(-1/2) deep in the
shadow) to first order. New paths are added from the residual's largest
matched-filter peak while the Bayesian information criterion improves
(Schwarz 1978; p = 6 real parameters per path: delay, azimuth, gain, tilt):

    (E_K - E_{K+1}) / sigma^2 > p ln(N_obs)                                    (3)

with E the residual energy summed over channels, sigma^2 the in-band noise
variance per sample and N_obs = 2 F M the real degrees of freedom of the band's
F bins on M channels.

The wavelet's time origin is its own envelope edge
(:func:`~nlosloc.audio.onset.envelope_edge`); the front end times each fitted
path by that same rule on its own beam (the data less every other path's copy),
so that measured and predicted arrival times are one feature whatever a path's
shape (:func:`nlosloc.audio.arrivals.joint_arrivals`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nlosloc.audio.beamform import plane_wave_advance
from nlosloc.audio.config import MultipathConfig
from nlosloc.audio.wavelet import (
    envelope_origin,
    tapered,
    wavelet_window,
)


@dataclass(frozen=True)
class FittedPath:
    """One path of the fit.

    Attributes
    ----------
    time : float
        Arrival time at the array centre, s from the segment's first sample.
    azimuth, elevation : float
        rad, robot frame.
    gain : complex
        Complex amplitude relative to the wavelet.
    tilt : complex
        Coefficient of the wavelet's tilted copy W(f) ln(f / f_c) (f_c the band's
        geometric centre), ``gain`` times a real slope: a spectral slope such as
        an edge's f^(-1/2), to first order, so that a diffraction fitted with a
        reflection's wavelet leaves no satellite copy beside it.
    """

    time: float
    azimuth: float
    elevation: float
    gain: complex
    tilt: complex = 0j


@dataclass
class MultipathFit:
    """The fitted model of an event's early part.

    Attributes
    ----------
    paths : list of FittedPath
        In time order.
    wavelet : (F,) complex
        W(f) at ``freqs``, time origin at its envelope edge.
    freqs : (F,) array
        Hz (the band's bins of an ``nfft``-point FFT).
    bins : (F,) int array
        Their indices among the FFT's.
    nfft : int
    residual : (F, M) complex
        Spectra of the data less every path's copy.
    noise_var : float
        In-band noise variance per sample and channel.
    mics : (M, 3) array
        m.
    c, fs : float
        m/s, Hz.
    data : (F, M) complex
        Spectra of the data.
    w_energy : float
        sum_f |W(f)|^2.
    duration : float
        The length of the wavelet's first envelope lobe, s.
    n_samples : int
        Length of the segment fitted.
    support : float
        Where the reference beam's envelope stays above a twentieth of its peak, s
        (the wavelet with every lobe; its re-estimates are limited to it).
    min_coherence : float
        SRP-PHAT a new path must reach (see :func:`_grow`).
    """

    paths: list[FittedPath]
    wavelet: np.ndarray
    freqs: np.ndarray
    bins: np.ndarray
    nfft: int
    residual: np.ndarray
    noise_var: float
    mics: np.ndarray
    c: float
    fs: float
    data: np.ndarray
    w_energy: float
    duration: float
    n_samples: int
    support: float = 0.0
    min_coherence: float = 0.0
    cache: dict = field(default_factory=dict, repr=False)

    def copy_spectra(self, k: int) -> np.ndarray:
        """Spectra ``(F, M)`` of path ``k``'s fitted copy at every channel (eq. 1)."""
        return _copy(self, self.paths[k])

    def coherence(self, spectra: np.ndarray, t: float, az: float, el: float) -> float:
        """SRP-PHAT (0..1) of ``spectra`` ``(F, M)`` toward a direction, the wavelet at ``t``."""
        from nlosloc.audio.beamform import srp_phat, whitened_spectra

        x = np.fft.irfft(_full(spectra, self.bins, self.nfft), self.nfft, axis=0)
        i0 = max(int(round((t - 0.25 * self.duration) * self.fs)), 0)
        i1 = min(i0 + max(int(round(self.duration * self.fs)), 16), self.nfft)
        band = (float(self.freqs[0]), float(self.freqs[-1]))
        Xw, f = whitened_spectra(x[i0:i1].T, self.fs, band)
        return float(srp_phat(Xw, f, self.mics, self.c, np.array([az]), el)[0])


def others_signals(fit: MultipathFit, k: int) -> np.ndarray:
    """Channels ``(nfft, M)`` of every fitted path's copy but ``k``'s (band-limited).

    The data less these is what the array would have heard of path ``k`` alone
    (with the noise and whatever the model leaves).
    """
    model = fit.data - fit.residual - fit.copy_spectra(k)
    return np.fft.irfft(_full(model, fit.bins, fit.nfft), fit.nfft, axis=0)


def _full(spec, bins, nfft) -> np.ndarray:
    """One-sided spectra on all ``nfft // 2 + 1`` bins from those on the band's (axis 0)."""
    full = np.zeros((nfft // 2 + 1, *np.shape(spec)[1:]), dtype=complex)
    full[bins] = spec
    return full


def _steer(fit, az, el) -> np.ndarray:
    """exp(j 2 pi f a_m(u)) of one direction, ``(F, M)`` (channel m hears the wave early)."""
    return np.conj(_steering(fit, np.array([[az, el]]))[0])


def _atoms(fit, paths, wavelet: bool = True) -> list[np.ndarray]:
    """Unit-gain copies ``(F, M)`` of paths (eq. 1 with g = 1; without W unless ``wavelet``).

    The delay-and-direction factors are kept in ``fit.cache`` (the sweeps and the
    criterion's trials come back to the same paths).
    """
    cache = fit.cache.setdefault("atoms", {})
    out = []
    for p in paths:
        key = (float(p.time), float(p.azimuth), float(p.elevation))
        a = cache.get(key)
        if a is None:
            delay = np.exp(-2j * np.pi * fit.freqs * p.time)
            a = delay[:, None] * _steer(fit, p.azimuth, p.elevation)
            if len(cache) > 512:
                cache.clear()
            cache[key] = a
        out.append(fit.wavelet[:, None] * a if wavelet else a)
    return out


def _tilt(fit) -> np.ndarray:
    """ln(f / f_c) at the band's bins, f_c their geometric centre, ``(F,)``."""
    f = fit.freqs
    return np.log(f / np.sqrt(f[0] * f[-1])) if f[0] > 0 else np.zeros(len(f))


def _copy(fit, p: FittedPath) -> np.ndarray:
    """Spectra ``(F, M)`` of one path's copy: (g + h ln(f / f_c)) W(f) e^{...} (eq. 1)."""
    return (p.gain + p.tilt * _tilt(fit))[:, None] * _atoms(fit, [p])[0]


def _solve_gains(fit, paths) -> tuple[list[FittedPath], np.ndarray]:
    """Least-squares gains and tilts of all paths jointly, and the residual spectra."""
    if not paths:
        return [], fit.residual
    L = _tilt(fit)[:, None]
    cols = []
    for a in _atoms(fit, paths):
        cols += [a.ravel(), (a * L).ravel()]
    A = np.stack(cols, axis=1)  # (F M, 2 K)
    x = fit.data.ravel()
    # (einsum, not BLAS: the same sums in the same order whatever the BLAS threads, so a
    # case gives the same figures in any process)
    gram = np.einsum("ik,il->kl", A.conj(), A)
    rhs = np.einsum("ik,i->k", A.conj(), x)
    reg = 1e-9 * np.trace(gram).real / len(cols)
    g = np.linalg.solve(gram + reg * np.eye(len(cols)), rhs)
    # the tilt is a slope of the magnitude, h = g beta with beta real: its part in
    # quadrature with g would be a phase slope, which a delay already has
    beta = (g[1::2] / np.where(g[::2] != 0, g[::2], 1.0)).real
    g[1::2] = g[::2] * beta
    res = (x - np.einsum("ik,k->i", A, g)).reshape(fit.data.shape)
    out = [
        FittedPath(p.time, p.azimuth, p.elevation, complex(g[2 * k]), complex(g[2 * k + 1]))
        for k, p in enumerate(paths)
    ]
    return out, res


def _correlations(fit, R, dirs, t_lo, t_hi, steer=None):
    """The matched filter (eq. 2) of the residual's beams toward ``dirs`` over delays.

    Parameters
    ----------
    R : (F, M) complex
        Residual spectra.
    dirs : (D, 2) array
        Azimuth, elevation, rad.
    t_lo, t_hi : float
        Delays searched, s from the segment start.
    steer : (D, F, M) complex, optional
        :func:`_steering` of ``dirs``, when already at hand.

    Returns
    -------
    cc : (D, T) complex
        c(t, u) at ``t = (i0 + j) / fs``.
    i0 : int
    """
    fs = fit.fs
    i0 = max(int(np.floor(t_lo * fs)), 0)
    i1 = min(int(np.ceil(t_hi * fs)) + 1, fit.nfft)
    if i1 <= i0:
        return np.zeros((len(dirs), 0), complex), i0
    steer = _steering(fit, dirs) if steer is None else steer
    b = np.conj(fit.wavelet)[None, :] * np.einsum("dfm,fm->df", steer, R) / fit.mics.shape[0]
    if (i1 - i0) * 8 < fit.nfft:
        # a few delays: the sum over the band's bins directly
        key = ("delays", i1 - i0)
        if key not in fit.cache:
            fit.cache[key] = np.exp(2j * np.pi * fit.freqs[:, None] * np.arange(i1 - i0) / fs)
        cc = np.einsum("df,ft->dt", b * np.exp(2j * np.pi * fit.freqs * i0 / fs), fit.cache[key])
    else:
        cc = _zoom(b.T, fit.freqs, i0 / fs, 1.0 / fs, i1 - i0, fit.cache).T
    return cc / fit.w_energy, i0


def _steering(fit, dirs) -> np.ndarray:
    """exp(-j 2 pi f a_m(u)) of directions ``(D, 2)``, ``(D, F, M)``: the beam's phases.

    Kept per direction (to 1e-6 rad) in ``fit.cache``: the sweeps come back to
    the directions of converged paths.
    """
    cache = fit.cache.setdefault("steer", {})
    keys = [(round(float(a), 6), round(float(e), 6)) for a, e in dirs]
    new = [i for i, k in enumerate(keys) if k not in cache]
    if new:
        d = dirs[new]
        adv = plane_wave_advance(fit.mics, fit.c, d[:, 0], d[:, 1])  # (D, M)
        st = phasors(fit.freqs, adv)
        for j, i in enumerate(new):
            cache[keys[i]] = st[j]
    return np.stack([cache[k] for k in keys])


def phasors(freqs: np.ndarray, delays: np.ndarray) -> np.ndarray:
    """exp(-j 2 pi f tau) of delays ``tau`` ``(D, M)`` s at ``freqs`` ``(F,)`` Hz, ``(D, F, M)``.

    On equally spaced bins f_k = f_0 + k df (a band of an FFT's) as
    exp(-j 2 pi f_0 tau) exp(-j 2 pi df tau)^k, a running product: one complex
    multiply per element instead of an exponential (relative error ~ k eps).
    """
    freqs = np.asarray(freqs, dtype=float)
    tau = np.asarray(delays, dtype=float)
    F = len(freqs)
    df = freqs[1] - freqs[0] if F > 1 else 0.0
    if F < 3 or not np.allclose(np.diff(freqs), df, rtol=0, atol=1e-9 * max(abs(df), 1.0)):
        return np.exp(-2j * np.pi * tau[:, None, :] * freqs[None, :, None])
    out = np.empty((tau.shape[0], F, tau.shape[1]), dtype=complex)
    out[:, 0] = np.exp(-2j * np.pi * freqs[0] * tau)
    out[:, 1:] = np.exp(-2j * np.pi * df * tau)[:, None, :]
    return np.cumprod(out, axis=1, out=out)


def _zoom(
    spec: np.ndarray, freqs: np.ndarray, t0: float, dt: float, n: int, cache=None
) -> np.ndarray:
    """sum_f spec(f) exp(j 2 pi f (t0 + i dt)) for i < n, along axis 0 of ``spec`` ``(F, ...)``.

    The inverse transform read at ``n`` delays only, as a chirp-z transform
    (Rabiner, Schafer & Rader 1969; :func:`scipy.signal.czt`) on the band's equally
    spaced bins: FFTs of about F + n points instead of one as long as the delays'
    grid (the matched filters need a few hundred delays of a grid 2-8 times finer
    than the samples). Returns ``(n, ...)``; ``cache`` (a dict) keeps the transforms
    (their chirps) for the next call of the same size and step.
    """
    from scipy.signal import CZT

    f = np.asarray(freqs, dtype=float)
    if len(f) < 2:  # (no bin spacing for a chirp: the sum itself)
        t = t0 + dt * np.arange(n)
        return np.tensordot(np.exp(2j * np.pi * np.outer(t, f)), spec, axes=(1, 0))
    x = spec * np.exp(2j * np.pi * f * t0).reshape((-1,) + (1,) * (spec.ndim - 1))
    df = f[1] - f[0]
    # x_k z_i^{-k} with z_i = exp(-j 2 pi df dt i): w = exp(j 2 pi df dt), a = 1
    key = ("czt", len(f), n, float(df * dt))
    cache = {} if cache is None else cache
    if key not in cache:
        cache[key] = CZT(len(f), m=n, w=np.exp(2j * np.pi * df * dt), a=1.0)
    y = cache[key](x, axis=0)
    ramp = np.exp(2j * np.pi * f[0] * dt * np.arange(n))
    return y * ramp.reshape((-1,) + (1,) * (spec.ndim - 1))


def _peak(fit, cc, i0, dirs, mask=None):
    """The best (score, t, azimuth, elevation, gain) of correlations, sub-sample and sub-step.

    The score is the energy the copy would explain, |c|^2 sum|W|^2 M, in the
    spectral units of the residual. Delay and azimuth are refined by parabolas
    through the neighbours of the peak of |c|.
    """
    if cc.shape[1] == 0:
        return -np.inf, 0.0, 0.0, 0.0, 0j
    mag = np.abs(cc)
    d, i = np.unravel_index(int(np.argmax(mag if mask is None else mag * mask)), mag.shape)
    off = 0.0
    if 0 < i < mag.shape[1] - 1:
        off = _vertex(*mag[d, i - 1 : i + 2])
    az = float(dirs[d, 0])
    if 0 < d < len(dirs) - 1 and dirs[d - 1, 1] == dirs[d, 1] == dirs[d + 1, 1]:
        step = float(dirs[d + 1, 0] - dirs[d, 0])
        if abs(step - (dirs[d, 0] - dirs[d - 1, 0])) < 1e-9:
            az += step * _vertex(*mag[d - 1 : d + 2, i])
    g = complex(cc[d, i])
    score = abs(g) ** 2 * fit.w_energy * fit.mics.shape[0]
    return float(score), (i0 + i + off) / fit.fs, az, float(dirs[d, 1]), g


def _vertex(a: float, m: float, z: float) -> float:
    """Offset (-0.5..0.5) of the vertex of the parabola through three equally spaced values."""
    den = a - 2 * m + z
    return float(np.clip(0.5 * (a - z) / den, -0.5, 0.5)) if den < 0 else 0.0


def _best(fit, R, dirs, t_lo, t_hi, paths=(), cfg=None, steer=None):
    """The best path in ``dirs`` and ``[t_lo, t_hi]``, its gain re-read at the refined direction.

    With ``paths`` (and ``cfg``), cells that overlap a fitted path and are
    weaker than ``cfg.overlap_db`` relative to it are not candidates.
    """
    cc, i0 = _correlations(fit, R, dirs, t_lo, t_hi, steer)
    mask = _overlap_mask(fit, cc, i0, dirs, paths, cfg) if paths else None
    s, t, az, el, g = _peak(fit, cc, i0, dirs, mask)
    if mask is not None and not mask.any():
        return -np.inf, t, az, el, g
    if not np.isfinite(s):
        return s, t, az, el, g
    one = np.array([[az, el]])
    cc, i0 = _correlations(fit, R, one, t - 1.0 / fit.fs, t + 1.0 / fit.fs)
    s1, t1, _, _, g1 = _peak(fit, cc, i0, one)
    return (s1, t1, az, el, g1) if s1 >= s else (s, t, az, el, g)


def _overlap_mask(fit, cc, i0, dirs, paths, cfg) -> np.ndarray:
    """Cells ``(D, T)`` of ``cc`` that may hold a new path (see :class:`MultipathConfig`)."""
    t = (i0 + np.arange(cc.shape[1])) / fit.fs
    mag = np.abs(cc)
    ok = np.ones(cc.shape, dtype=bool)
    rel = 10 ** (cfg.overlap_db / 20)
    cell = _cell(fit)
    for p in paths:
        near_t = np.abs(t - p.time) < fit.duration
        dd = np.abs(np.angle(np.exp(1j * (dirs[:, 0] - p.azimuth))))
        level = np.abs(dirs[:, 1] - p.elevation) < cfg.overlap_direction
        near_d = (dd < cfg.overlap_direction) & level
        # (a centre-symmetric array hears a wave from u and its time reverse from -u alike)
        mirror = (np.pi - dd < cfg.overlap_direction) & level
        zone = (near_d | mirror)[:, None] & near_t[None, :]
        same = near_d[:, None] & (np.abs(t - p.time) < cell)[None, :]
        ok &= ~(zone & (mag < rel * abs(p.gain))) & ~same
    return ok


def _refine(fit, R, p: FittedPath, cfg) -> FittedPath:
    """Path ``p`` re-estimated on ``R`` (the data less the others) near its delay and direction.

    The maximum of |c(t, u)| (eq. 2) over ``p.time +- cfg.refine_delay`` and
    ``p.azimuth +- cfg.refine_width``, from per-channel matched filters:
    c(t, u) = mean_m q_m(t - a_m(u)) with q_m(t) = sum_f conj(W) R_m e^{j 2 pi f t} / sum|W|^2,
    each computed once on a delay grid ``up`` times finer than the samples
    (64 points per period of the band's top, 2-8 times the sample rate) and read
    by linear interpolation.
    The peak is refined by parabolas in delay and azimuth.
    """
    fs = fit.fs
    up = int(np.clip(np.ceil(64 * float(fit.freqs[-1]) / fs), 2, 8))
    reach = float(np.max(np.linalg.norm(fit.mics, axis=1))) / fit.c
    tau0 = p.time - cfg.refine_delay - reach - 2 / fs
    nt = int(np.ceil(2 * (cfg.refine_delay + reach + 2 / fs) * up * fs)) + 2
    w = np.conj(fit.wavelet) / fit.w_energy
    # q_m(tau0 + j / (up fs)), (M, nt), exact at the grid's delays (and an FFT, unlike
    # BLAS, sums alike in any process)
    q = _zoom(w[:, None] * R, fit.freqs, tau0, 1.0 / (up * fs), nt, fit.cache).T
    azs = p.azimuth + np.arange(-cfg.refine_width, cfg.refine_width + 1e-12, cfg.refine_width / 8)
    adv = plane_wave_advance(fit.mics, fit.c, azs, p.elevation)  # (D, M)
    ts = p.time + np.arange(-cfg.refine_delay, cfg.refine_delay + 1e-12, 1 / (up * fs))
    pos = ((ts[None, :, None] - adv[:, None, :]) - tau0) * up * fs  # (D, T, M)
    j = np.clip(np.floor(pos).astype(int), 0, nt - 2)
    frac = pos - j
    m = np.arange(fit.mics.shape[0])
    cc = (q[m, j] * (1 - frac) + q[m, j + 1] * frac).mean(axis=2)  # (D, T)
    mag = np.abs(cc)
    d, i = np.unravel_index(int(np.argmax(mag)), mag.shape)
    dt = _vertex(*mag[d, i - 1 : i + 2]) if 0 < i < len(ts) - 1 else 0.0
    da = _vertex(*mag[d - 1 : d + 2, i]) if 0 < d < len(azs) - 1 else 0.0
    t = float(ts[i] + dt / (up * fs))
    az = float(azs[d] + da * (azs[1] - azs[0]))
    g = complex(cc[d, i])
    return FittedPath(t, az, p.elevation, g)


def _cell(fit) -> float:
    """Half the inverse bandwidth, s: two copies closer than this are one path."""
    return 0.5 / max(float(fit.freqs[-1] - fit.freqs[0]), 1.0)


def _local_dirs(az, el, width, step):
    """A line of directions ``az +- width`` at one elevation, ``(D, 2)``."""
    azs = az + np.arange(-width, width + 1e-12, step)
    return np.column_stack([azs, np.full(azs.shape, el)])


def band_spectra_of(seg: np.ndarray, fs: float, band, nfft: int):
    """RFFT spectra ``(F, M)`` of an ``(n, M)`` segment at the bins within ``band``; the bins."""
    f = np.fft.rfftfreq(nfft, 1 / fs)
    bins = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    X = np.fft.rfft(np.asarray(seg, dtype=float), nfft, axis=0)[bins]
    return X, f[bins], bins


def fit_multipath(
    seg: np.ndarray,
    fs: float,
    mics,
    c: float,
    band,
    noise_var: float,
    init,
    t_first: float,
    cfg: MultipathConfig | None = None,
    reference: int = 0,
    min_coherence: float = 0.0,
) -> MultipathFit | None:
    """Fit the paths of an event's early part (eqs. 1-3).

    The wavelet starts as the first envelope lobe of the beam toward the
    reference arrival (:func:`estimate_wavelet`); it is then re-estimated
    from all the paths together (:func:`_update_wavelet`), alternately with
    the paths, so that two copies that overlap in the reference's window do
    not both end up in the template.

    Parameters
    ----------
    seg : (n, M) array
        The event's audio; times are from its first sample.
    fs : float
        Hz.
    mics : (M, 3) array
        Robot frame, m.
    c : float
        m/s.
    band : (f_lo, f_hi)
        Hz.
    noise_var : float
        In-band noise variance per sample and channel.
    init : list of (time, azimuth, elevation)
        Arrivals already found (s from the segment start, rad).
    t_first : float
        The first arrival's time, s; paths are sought up to ``t_first + cfg.span``.
    cfg : MultipathConfig, optional
    reference : int
        Index in ``init`` of the arrival whose beam gives the first wavelet (a
        clean, strong one: the direct sound, or the strongest reflection).
    min_coherence : float
        SRP-PHAT a new path must reach (e.g. :func:`~nlosloc.audio.config.coherence_floor`).

    Returns
    -------
    MultipathFit, or None when the reference's beam holds no impulsive wavelet
    (its envelope does not decay within ``cfg.max_wavelet`` s: a voice, a tone).
    """
    from nlosloc.audio.steering import beam

    cfg = cfg or MultipathConfig()
    mics = np.asarray(mics, dtype=float)
    n = seg.shape[0]
    # (room for a copy's tail past the end: the transforms are circular)
    nfft = int(2 ** np.ceil(np.log2(n + cfg.max_wavelet * fs)))
    X, f, bins = band_spectra_of(seg, fs, band, nfft)
    noise_sd = float(np.sqrt(max(noise_var, 1e-300) / mics.shape[0]))
    t_ref, az_ref, el_ref = init[reference]
    y = beam(seg, fs, mics, c, az_ref, el_ref)
    support = wavelet_window(y, fs, noise_sd, t_ref * fs, cfg.max_wavelet, lobe=False)
    if support is None:
        return None
    lobe = wavelet_window(y, fs, noise_sd, t_ref * fs, cfg.max_wavelet, lobe=True) or support
    w = tapered(y, lobe[0], lobe[1], fs)
    fit = _fit(X, f, bins, nfft, noise_var, mics, c, fs, w, envelope_origin(w, noise_sd), n)
    if not (np.isfinite(fit.w_energy) and fit.w_energy > 0):
        return None  # no wavelet in the band (e.g. a window of zeros)
    # (the wavelet's own length: the overlap and satellite rules work within it, and its
    # re-estimates reach as far again either side)
    fit.duration = (lobe[1] - lobe[0]) / fs
    fit.support = (support[1] - support[0]) / fs
    fit.min_coherence = float(min_coherence)
    paths = [FittedPath(t, az, el, 0j) for t, az, el in init]
    t_lo, t_hi = max(t_first - 1e-3, 0.0), min(t_first + cfg.span, n / fs)
    penalty = _penalty(fit, cfg)
    paths, fit.residual = _solve_gains(fit, paths)
    paths = _grow(fit, _sweep(fit, paths, cfg, cfg.sweeps), cfg, t_lo, t_hi, penalty)
    # the wavelet from all the paths, the paths with it, in turn; then what they leave
    for _ in range(cfg.alternations):
        # a copy of a path from its own direction, within the wavelet's length of it, is
        # the part of the wavelet the first window missed (a second lobe): it goes back in
        paths = _drop_satellites(fit, paths, cfg)
        paths = _update_wavelet(fit, paths, fit.support)
        paths = _prune(fit, _sweep(fit, paths, cfg, 1), penalty)
    paths = _grow(fit, paths, cfg, t_lo, t_hi, penalty)
    paths = _drop_residues(fit, _prune(fit, paths, penalty), cfg)
    top = max(abs(p.gain) for p in paths)
    weak = [p for p in paths if abs(p.gain) < top * 10 ** (-cfg.dynamic_range_db / 20)]
    if weak:
        paths, fit.residual = _solve_gains(fit, [p for p in paths if p not in weak])
    fit.paths = sorted(paths, key=lambda p: p.time)
    return fit


def _penalty(fit, cfg) -> float:
    """Energy a path must explain (eq. 3), in the spectral units of the residual.

    Eq. 3 in time, (E_K - E_{K+1}) / sigma^2 > p ln(N_obs); an energy over the
    band's bins of a one-sided spectrum is nfft / 2 times that in time.
    """
    n_obs = 2 * len(fit.freqs) * fit.mics.shape[0]
    return cfg.bic_params * np.log(n_obs) * fit.noise_var * fit.nfft / 2.0


def _grow(fit, paths, cfg, t_lo, t_hi, penalty) -> list[FittedPath]:
    """Add paths from the residual, largest first, while eq. 3 allows.

    A candidate must also be a plane wave: the SRP-PHAT of the residual over
    its window, toward it, must reach ``fit.min_coherence`` (what noise alone
    does not reach); and it must be within ``cfg.dynamic_range_db`` of the
    strongest path; or the growth stops.
    """
    vertical = bool(np.ptp(fit.mics[:, 2]) > 0.01)
    els = np.deg2rad([-60.0, -30.0, 0.0, 30.0, 60.0]) if vertical else np.zeros(1)
    grid = np.arange(0.0, 2 * np.pi, cfg.search_step)
    dirs = np.array([(az, el) for el in els for az in grid])
    if "search" not in fit.cache:
        fit.cache["search"] = _steering(fit, dirs)
    while len(paths) < cfg.max_paths:
        s, t, az, el, g = _best(
            fit, fit.residual, dirs, t_lo, t_hi, paths, cfg, fit.cache["search"]
        )
        if not s > penalty:
            break
        fine = _local_dirs(az, el, cfg.search_step, cfg.search_step / 8)
        s, t, az, el, g = _best(fit, fit.residual, fine, t - 0.25e-3, t + 0.25e-3)
        strongest = max((abs(p.gain) for p in paths), default=0.0)
        if abs(g) < strongest * 10 ** (-cfg.dynamic_range_db / 20):
            break
        if fit.coherence(fit.residual, t, az, el) < fit.min_coherence:
            break
        e0 = _energy(fit.residual)
        trial, res = _solve_gains(fit, [*paths, FittedPath(t, az, el, g)])
        if not e0 - _energy(res) > penalty:
            break
        fit.residual = res
        # (only the new path and those it overlaps in time move much)
        near = [k for k, p in enumerate(trial) if abs(p.time - t) < 2 * fit.duration]
        paths = _sweep(fit, trial, cfg, 1, near)
    return paths


def _drop_satellites(fit, paths, cfg) -> list[FittedPath]:
    """Drop paths within the wavelet's support and ``cfg.satellite_direction`` of a stronger one.

    (``cfg.satellite_db`` weaker at least: a lobe the first window missed is weaker
    than the one it kept; the re-estimated wavelet, over the support, takes it back.)
    """
    keep = [
        p
        for p in paths
        if not any(
            abs(p.gain) < abs(q.gain) * 10 ** (cfg.satellite_db / 20)
            and abs(q.time - p.time) < fit.support
            and abs(np.angle(np.exp(1j * (q.azimuth - p.azimuth)))) < cfg.satellite_direction
            and abs(q.elevation - p.elevation) < cfg.satellite_direction
            for q in paths
        )
    ]
    if len(keep) == len(paths):
        return paths
    keep, fit.residual = _solve_gains(fit, keep)
    return keep


def _drop_residues(fit, paths, cfg) -> list[FittedPath]:
    """Drop paths that overlap a stronger one and are ``cfg.overlap_db`` or more below it.

    Overlap: within the wavelet's length, from its direction or the opposite one
    (the ghost of a centre-symmetric array); within the resolution cell from its
    direction, whatever the level.
    """
    rel = 10 ** (cfg.overlap_db / 20)
    cell = _cell(fit)
    keep = []
    for p in paths:
        residue = False
        for q in paths:
            if not abs(q.gain) > abs(p.gain):
                continue
            dd = abs(np.angle(np.exp(1j * (q.azimuth - p.azimuth))))
            dt = abs(q.time - p.time)
            weak = abs(q.gain) * rel > abs(p.gain)
            if dd < cfg.overlap_direction and (dt < cell or (dt < fit.duration and weak)):
                residue = True
            if np.pi - dd < cfg.overlap_direction and dt < fit.duration and weak:
                residue = True
        if not residue:
            keep.append(p)
    if len(keep) == len(paths):
        return paths
    keep, fit.residual = _solve_gains(fit, keep)
    return keep


def _prune(fit, paths, penalty) -> list[FittedPath]:
    """Drop, weakest first, the paths whose removal costs less than the penalty (eq. 3)."""
    paths = list(paths)
    while len(paths) > 1:
        k = int(np.argmin([abs(p.gain) for p in paths]))
        rest, res = _solve_gains(fit, paths[:k] + paths[k + 1 :])
        if _energy(res) - _energy(fit.residual) > penalty:
            break
        paths, fit.residual = rest, res
    return paths


def _update_wavelet(fit, paths, support: float) -> list[FittedPath]:
    """The wavelet that best explains the data given the paths, time-limited; paths re-timed.

    Per bin, eq. 1 is linear in W(f): W = sum_m conj(H_m) X_m / sum_m |H_m|^2
    with H_m(f) = sum_k g_k exp(-j 2 pi f (t_k - a_m(u_k))), over the paths
    that have no other within ``support`` of them and are at least half as strong
    as the strongest (the rest's copies taken out of X first; none such, no
    update). The result is
    limited to ``support`` s around its time origin, its energy kept, its
    origin put where it best matches the previous wavelet (every path's time
    moves with it),
    and the gains solved again; kept only if the residual shrinks.
    """
    # only copies that stand alone tell the wavelet (two within a support of each other
    # are as well a different wavelet and different paths); the others are taken out
    top = max(abs(p.gain) for p in paths)
    clean = [
        p
        for p in paths
        if not any(q is not p and abs(q.time - p.time) < support for q in paths)
        and abs(p.gain) >= 0.5 * top  # (and strong: a weak copy tells mostly noise)
    ]
    if not clean:
        return paths
    L = _tilt(fit)[:, None]
    data = fit.data - sum((_copy(fit, p) for p in paths if p not in clean), 0.0)
    atoms = _atoms(fit, clean, wavelet=False)
    H = sum((p.gain + p.tilt * L) * a for p, a in zip(clean, atoms, strict=True))
    den = (np.abs(H) ** 2).sum(axis=1)
    ok = den > 1e-12 * den.max()
    W = fit.wavelet.copy()
    W[ok] = (np.conj(H[ok]) * data[ok]).sum(axis=1) / den[ok]
    # back to time (origin at sample nfft / 2), limited to [-pre, support - pre]
    half = fit.nfft // 2
    shifted = W * np.exp(-2j * np.pi * fit.freqs * half / fit.fs)
    y = np.fft.irfft(_full(shifted, fit.bins, fit.nfft), fit.nfft)
    # (a turned copy's tails reach beyond its envelope: a lobe's length more either side)
    lobe = int(round(fit.duration * fit.fs))
    i0 = max(half - lobe, 0)
    i1 = min(half + int(round(support * fit.fs)) + lobe, fit.nfft)
    w = tapered(y, i0, i1, fit.fs)
    if len(w) < 8:
        return paths
    # the new origin, samples after the old: where the new wavelet best matches the old
    # (its own envelope edge would move with whatever noise the estimate holds)
    Wt = np.fft.rfft(w, fit.nfft)[fit.bins] * np.exp(2j * np.pi * fit.freqs * (half - i0) / fit.fs)
    shift = _lag(fit, fit.wavelet, Wt, lobe)
    if not np.isfinite(shift):
        return paths
    # w[0] is (i0 - half - shift) samples after the new origin: advance it by as much
    Wn = np.fft.rfft(w, fit.nfft)[fit.bins] * np.exp(
        2j * np.pi * fit.freqs * (half + shift - i0) / fit.fs
    )
    Wn *= np.sqrt(fit.w_energy / max(np.sum(np.abs(Wn) ** 2), 1e-300))
    if not (np.all(np.isfinite(Wn)) and np.sum(np.abs(Wn) ** 2) > 0):
        return paths
    old, before = fit.wavelet, fit.residual
    fit.wavelet = Wn
    moved = [
        FittedPath(p.time + shift / fit.fs, p.azimuth, p.elevation, p.gain, p.tilt) for p in paths
    ]
    moved, res = _solve_gains(fit, moved)
    if not _energy(res) < _energy(before):
        fit.wavelet = old  # (an update that explains less is no update)
        return paths
    fit.residual = res
    return moved


def _lag(fit, A: np.ndarray, B: np.ndarray, reach: int) -> float:
    """Delay of ``B`` after ``A`` (spectra on the band's bins) within +-``reach`` samples.

    The peak of |sum_f conj(A) B e^{j 2 pi f tau}|, refined by a parabola; fractional samples.
    """
    taus = np.arange(-reach, reach + 1)
    c = np.abs(
        np.einsum(
            "f,ft->t", np.conj(A) * B, np.exp(2j * np.pi * np.outer(fit.freqs, taus) / fit.fs)
        )
    )
    i = int(np.argmax(c))
    off = _vertex(*c[i - 1 : i + 2]) if 0 < i < len(c) - 1 else 0.0
    return float(taus[i] + off)


def _fit(X, f, bins, nfft, noise_var, mics, c, fs, w, origin, n) -> MultipathFit:
    """A fit with no path yet, of wavelet ``w`` whose time origin is sample ``origin``."""
    W = np.fft.rfft(w, nfft)[bins] * np.exp(2j * np.pi * f * origin / fs)
    return MultipathFit(
        [],
        W,
        f,
        bins,
        nfft,
        X.copy(),
        float(noise_var),
        mics,
        float(c),
        float(fs),
        X,
        float(np.sum(np.abs(W) ** 2)),
        len(w) / fs,
        int(n),
    )


def _energy(R) -> float:
    """Residual energy summed over channels, in spectral units."""
    return float(np.sum(np.abs(R) ** 2))


def _sweep(fit, paths, cfg: MultipathConfig, sweeps: int, which=None) -> list[FittedPath]:
    """SAGE sweeps: each path (of ``which``) re-fitted on the data less the others, then gains."""
    paths = list(paths)
    for _ in range(sweeps):
        for k in range(len(paths)) if which is None else which:
            p = paths[k]
            R = fit.residual + _copy(fit, p)
            paths[k] = _refine(fit, R, p, cfg)
            fit.residual = R - _copy(fit, paths[k])
        paths, fit.residual = _solve_gains(fit, paths)
    return paths
