"""What a real microphone channel does to the pressure: gain, phase and self-noise.

MEMS microphones of one model differ in sensitivity (typically ±1 dB, down to
±0.25 dB for matched parts), in the low-frequency corner set by their vent
(tens of Hz, varying between parts, which shifts the phase well above it) and,
with the converter, in timing; each adds its own self-noise, flat above about
1 kHz and rising as 1/f below (datasheets give the A-weighted level, e.g. 29
dBA SPL for a 65 dB SNR part). :class:`ChannelConfig` draws one such array,
seeded, and :func:`apply_channels` applies it to rendered pressure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChannelConfig:
    """Spread of the channels of a microphone array (all zero: ideal channels).

    Attributes
    ----------
    gain_db_std : float
        Standard deviation of the per-channel sensitivity, dB.
    delay_std : float
        Standard deviation of the per-channel timing offset, s.
    lowcut_hz : float
        Mean low-frequency corner of the first-order high-pass of each capsule,
        Hz (0: none).
    lowcut_spread : float
        Standard deviation of log10 of the corner (0.1 = ±26 %).
    self_noise_rms : float
        Self-noise per channel, Pa RMS over the band, flat above
        ``self_noise_corner_hz`` and rising as 1/f below.
    self_noise_corner_hz : float
        Hz.
    """

    gain_db_std: float = 0.0
    delay_std: float = 0.0
    lowcut_hz: float = 0.0
    lowcut_spread: float = 0.0
    self_noise_rms: float = 0.0
    self_noise_corner_hz: float = 1000.0

    @property
    def ideal(self) -> bool:
        """True when every channel is a perfect pressure sensor."""
        return not (self.gain_db_std or self.delay_std or self.lowcut_hz or self.self_noise_rms)


def mems_channels() -> ChannelConfig:
    """The spread of a typical array of bottom-port MEMS microphones.

    Sensitivity ±1 dB (taken as ±2 sigma: 0.5 dB), 3 µs of timing spread (±2
    degrees of phase at 1 kHz), a vent corner near 80 Hz varying by ±26 %, and
    29 dBA SPL of self-noise (5.6e-4 Pa, a 65 dB SNR part), as in the
    datasheets of the common parts (e.g. Knowles SPH0645, InvenSense ICS-43434).
    """
    return ChannelConfig(
        gain_db_std=0.5,
        delay_std=3e-6,
        lowcut_hz=80.0,
        lowcut_spread=0.1,
        self_noise_rms=20e-6 * 10 ** (29.0 / 20.0),
        self_noise_corner_hz=1000.0,
    )


def channel_responses(freqs, cfg: ChannelConfig, n_channels: int, rng) -> np.ndarray:
    """Per-channel transfer functions drawn for one array.

    H_m(f) = g_m e^{-j 2 pi f tau_m} (j f / f_m) / (1 + j f / f_m): a gain, a
    delay and a first-order high-pass of corner f_m.

    Parameters
    ----------
    freqs : (F,) array
        Hz.
    cfg : ChannelConfig
    n_channels : int
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray
        ``(F, M)`` complex responses.
    """
    f = np.asarray(freqs, float)[:, None]
    g = 10.0 ** (cfg.gain_db_std * rng.standard_normal(n_channels) / 20.0)
    tau = cfg.delay_std * rng.standard_normal(n_channels)
    h = g[None, :] * np.exp(-2j * np.pi * f * tau[None, :])
    if cfg.lowcut_hz > 0:
        fc = cfg.lowcut_hz * 10.0 ** (cfg.lowcut_spread * rng.standard_normal(n_channels))
        x = 1j * f / fc[None, :]
        h = h * x / (1.0 + x)
    return h


def self_noise(n: int, fs: float, cfg: ChannelConfig, n_channels: int, rng) -> np.ndarray:
    """Self-noise, flat above the corner and 1/f below, RMS ``cfg.self_noise_rms``.

    Returns
    -------
    numpy.ndarray
        ``(n, M)`` noise, Pa.
    """
    w = rng.standard_normal((n, n_channels))
    if cfg.self_noise_rms == 0 or n == 0:
        return np.zeros((n, n_channels))
    spec = np.fft.rfft(w, axis=0)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    shape = np.sqrt(np.maximum(cfg.self_noise_corner_hz / np.maximum(f, 1.0), 1.0))
    x = np.fft.irfft(spec * shape[:, None], n=n, axis=0)
    return x * (cfg.self_noise_rms / np.sqrt(np.mean(x**2)))


def apply_channels(audio: np.ndarray, fs: float, cfg: ChannelConfig, rng) -> np.ndarray:
    """The channels' outputs for rendered pressure ``audio`` ``(N, M)`` (Pa) at ``fs`` Hz.

    Returns
    -------
    numpy.ndarray
        ``(N, M)``; ``audio`` itself when the channels are ideal.
    """
    if cfg.ideal:
        return audio
    n, m = audio.shape
    n_fft = int(2 ** np.ceil(np.log2(max(n, 2))))
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    h = channel_responses(f, cfg, m, rng)
    y = np.fft.irfft(np.fft.rfft(audio, n=n_fft, axis=0) * h, n=n_fft, axis=0)[:n]
    return y + self_noise(n, fs, cfg, m, rng)
