"""The channel order against the array geometry: the first arrivals' TDOAs and a plane wave.

The first arrival of an impulsive event is one wavefront. Its time differences
between microphones, ``tau_ij = t_j - t_i``, are those of a plane wave,
``tau_ij = (p_j - p_i) . s`` for a slowness vector ``s`` (|s| <= 1/c), when
the channels are in the order of the array's positions. With two channels
swapped the differences fit no plane wave, and the swap that restores the fit
names the mistake. TDOAs by GCC-PHAT (Knapp & Carter, IEEE TASSP 24(4), 1976),
the peak refined by a parabola.
"""

from __future__ import annotations

import itertools

import numpy as np

from nlosloc.audio.beamform import whitened_spectra
from nlosloc.checks.finding import Finding


def gcc_tdoas(x: np.ndarray, fs: float, max_lag: float, band=None, up: int = 8) -> np.ndarray:
    """GCC-PHAT time differences of every channel pair: ``(M, M)``, s, ``tau[i, j] = t_j - t_i``.

    The PHAT cross-spectrum ``X_j X_i* / |X_j X_i*|`` is the product of the two
    channels' whitened spectra (:func:`nlosloc.audio.beamform.whitened_spectra`),
    kept in ``band`` (out of band PHAT would weigh the noise as the signal), and
    zero-padded ``up`` times for a lag resolution of ``1 / (up fs)``.

    Parameters
    ----------
    x : (N, M) array
        A window of the recording.
    fs : float
        Hz.
    max_lag : float
        Largest |tau| searched, s.
    band : (2,) float, optional
        The signal's band, Hz (default: all of it).
    up : int
    """
    n, m = x.shape
    nfft = 1 << int(np.ceil(np.log2(max(2 * n, 64))))
    Xw, f = whitened_spectra(x.T, fs, band if band is not None else (0.0, fs / 2), nfft)
    full = np.zeros(nfft // 2 + 1, dtype=bool)
    full[np.searchsorted(np.fft.rfftfreq(nfft, 1 / fs), f)] = True
    tau = np.zeros((m, m))
    k = max(int(np.ceil(max_lag * fs * up)), 1)
    for i, j in itertools.combinations(range(m), 2):
        # R(l) = IFFT(X_j X_i* / |X_j X_i*|): a peak at the lag of j behind i
        cross = np.zeros(nfft // 2 + 1, dtype=complex)
        cross[full] = Xw[j] * np.conj(Xw[i])
        r = np.fft.irfft(cross, up * nfft)
        lags = np.concatenate([r[-k:], r[: k + 1]])
        p = int(np.argmax(lags))
        frac = 0.0
        if 0 < p < len(lags) - 1:
            a, b, c = lags[p - 1], lags[p], lags[p + 1]
            den = a - 2 * b + c
            frac = 0.5 * (a - c) / den if den < 0 else 0.0
        tau[i, j] = (p - k + frac) / (up * fs)
        tau[j, i] = -tau[i, j]
    return tau


def plane_wave_rms(tau: np.ndarray, positions: np.ndarray) -> float:
    """RMS misfit of ``tau`` (M, M) s to the best plane wave over ``positions`` (M, 3) m, s."""
    m = len(positions)
    iu, ju = np.triu_indices(m, 1)
    A = positions[ju] - positions[iu]
    y = tau[iu, ju]
    s, *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(np.sqrt(np.mean((A @ s - y) ** 2)))


def first_arrival_tdoas(
    session, analyses, *, window: tuple[float, float] = (-0.5e-3, 1e-3), min_snr: float = 15.0
) -> list[np.ndarray]:
    """GCC-PHAT TDOAs ``(M, M)`` s of ``window`` s about each first arrival ``min_snr`` dB up.

    One matrix per event whose first arrival stands ``min_snr`` dB over the
    noise and whose window lies inside the recording, in time order.
    """
    pos = np.asarray(session.array, dtype=float)
    fs, c = float(session.sample_rate), float(session.speed_of_sound)
    max_lag = float(np.max(np.linalg.norm(pos[:, None] - pos[None], axis=-1))) / c + 2.0 / fs
    out = []
    for an in analyses:
        first = getattr(an, "first", None)
        if first is None or not first.snr_db >= min_snr:
            continue
        i0 = int(round((first.onset + window[0] - session.start_time) * fs))
        i1 = int(round((first.onset + window[1] - session.start_time) * fs))
        if i0 < 0 or i1 > len(session.audio) or i1 - i0 < 16:
            continue
        x = np.asarray(session.audio[i0:i1], dtype=float)
        out.append(gcc_tdoas(x, fs, max_lag, getattr(an, "band", None)))
    return out


def check_channel_order(
    session,
    analyses,
    *,
    window: tuple[float, float] = (-0.5e-3, 1e-3),
    gain: float = 3.0,
    min_snr: float = 15.0,
    taus=None,
) -> list[Finding]:
    """Finding ``channel-order`` when swapping two channels makes the first arrivals' TDOAs fit.

    Per event with a first arrival, the GCC-PHAT TDOAs of ``window`` s about its
    onset are fitted with a plane wave in the given order and with every pair
    of channels swapped. A swap whose median misfit over the events is
    ``gain`` times smaller names the channels (sure when it is so for 80 % of
    at least three events). Only first arrivals ``min_snr`` dB over the noise
    count. A misfit alone is no evidence: a weak diffracted first arrival with
    a reflection close behind fits no plane wave either (as in the bench's
    corridors at 10 dB); a swap that restores the fit is.
    ``taus``: the events' TDOAs (:func:`first_arrival_tdoas`), if at hand.
    """
    pos = np.asarray(session.array, dtype=float)
    m = len(pos)
    fs = float(session.sample_rate)
    if m < 4:
        return []
    swaps = list(itertools.combinations(range(m), 2))
    rows = []
    if taus is None:
        taus = first_arrival_tdoas(session, analyses, window=window, min_snr=min_snr)
    for tau in taus:
        row = [plane_wave_rms(tau, pos)]
        for a, b in swaps:
            perm = np.arange(m)
            perm[[a, b]] = perm[[b, a]]
            row.append(plane_wave_rms(tau[np.ix_(perm, perm)], pos))
        rows.append(row)
    if len(rows) < 2:
        return []
    r = np.asarray(rows) * fs  # samples
    med = np.median(r, axis=0)
    best = 1 + int(np.argmin(med[1:]))
    name = getattr(session, "source", "session")
    if med[0] > gain * med[best] and med[0] > 0.25:
        a, b = swaps[best - 1]
        helped = np.mean(r[:, 0] > gain * r[:, best])
        return [
            Finding(
                "channel-order",
                f"{name}/audio: the first arrivals' TDOAs fit a plane wave "
                f"{med[0] / med[best]:.0f} times better with channels {a} and {b} swapped "
                f"(misfit {med[0]:.2f} against {med[best]:.2f} samples, {len(r)} events)",
                bool(len(r) >= 3 and helped >= 0.8),
            )
        ]
    return []
