"""Rendering paths into band-limited impulse responses at the sample rate.

A specular path of amplitude A and delay tau becomes A k(n - tau fs), with
k(x) = sinc(x) w(x / K) a Kaiser-windowed sinc of half-width K samples
(cut-off at Nyquist, so an integer delay renders as a single sample). A
diffraction path is first integrated over a fine grid (``oversample`` bins
per sample, :func:`nlosloc.sim.propagation.btm.btm_fine_response`, or for the
edge pairs :func:`nlosloc.sim.propagation.btm2.btm2_fine_responses`, all of a
``render_paths`` call's in one pass) and each bin is then rendered with the
same kernel, so all kinds share one band limit and sub-sample timing.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import upfirdn
from scipy.special import i0

from nlosloc.sim.propagation.btm import btm_fine_response
from nlosloc.sim.propagation.btm2 import btm2_fine_responses
from nlosloc.sim.propagation.paths import Path


@dataclass(frozen=True)
class RenderConfig:
    """How impulse responses are rendered.

    Attributes
    ----------
    half_width : int
        Half-width K of the windowed-sinc kernel, samples.
    kaiser_beta : float
        Kaiser window shape parameter.
    oversample : int
        Fine-grid bins per sample for diffraction.
    diffraction_duration : float
        Length of each diffraction response kept after its onset, seconds.
    """

    half_width: int = 16
    kaiser_beta: float = 8.0
    oversample: int = 8
    diffraction_duration: float = 0.01

    def __post_init__(self):
        if self.half_width < 1 or self.oversample < 1 or self.diffraction_duration <= 0:
            raise ValueError("half_width, oversample and diffraction_duration must be positive")


def sinc_kernel(x, half_width: int, beta: float) -> np.ndarray:
    """Kaiser-windowed sinc k(x), zero for |x| >= half_width.

    Parameters
    ----------
    x : array
        Offsets in samples.
    half_width : int
        K, samples.
    beta : float
        Kaiser shape parameter.
    """
    x = np.asarray(x, dtype=float)
    r = np.clip(x / half_width, -1.0, 1.0)
    w = i0(beta * np.sqrt(1.0 - r * r)) / i0(beta)
    return np.where(np.abs(x) < half_width, np.sinc(x) * w, 0.0)


@lru_cache(maxsize=8)
def _fine_kernel(oversample: int, half_width: int, beta: float) -> np.ndarray:
    """The sinc kernel sampled on the fine grid, ``(2 P K + 1,)`` taps (cached)."""
    p, k = oversample, half_width
    kern = sinc_kernel((np.arange(2 * p * k + 1) - p * k) / p, k, beta)
    kern.setflags(write=False)
    return kern


def render_impulse(delay: float, amplitude: float, fs: float, cfg: RenderConfig):
    """Band-limited impulse of ``amplitude`` at ``delay`` seconds.

    Returns
    -------
    n0 : int
        Sample index of the first tap.
    taps : (2K,) array
    """
    d = delay * fs
    n0 = int(np.floor(d)) - cfg.half_width + 1
    n = n0 + np.arange(2 * cfg.half_width)
    return n0, amplitude * sinc_kernel(n - d, cfg.half_width, cfg.kaiser_beta)


def render_diffraction(path: Path, fs: float, c: float, cfg: RenderConfig, t_offset: float = 0.0):
    """Band-limited BTM response of a diffraction path (first or second order).

    Returns
    -------
    n0 : int
        Sample index of the first tap.
    taps : (N,) array
        Impulse response samples, 1/m, times the path's gain.
    """
    step = 1.0 / (cfg.oversample * fs)
    dur = cfg.diffraction_duration
    if path.pair is not None:
        m0, vals = btm2_fine_responses([path.pair], c, step, dur, [t_offset])[0]
    elif path.wedge is not None:
        m0, vals = btm_fine_response(path.wedge, c, step, dur, t_offset)
    else:
        raise ValueError("render_diffraction: not a diffraction path (no wedge or edge pair)")
    return _render_fine(m0, vals, path.gain, cfg)


def _render_fine(m0: int, vals, gain: float, cfg: RenderConfig):
    """Render fine-grid bin integrals (first bin at fine index ``m0``) at the sample rate."""
    p = cfg.oversample
    # pad in front so the first fine bin sits at a multiple of the oversampling factor
    m_start = p * (m0 // p)
    x = np.concatenate([np.zeros(m0 - m_start), vals])
    k = cfg.half_width
    y = upfirdn(_fine_kernel(p, k, cfg.kaiser_beta), x, up=1, down=p)
    return m_start // p - k, gain * y


def render_paths(paths, fs: float, c: float, cfg: RenderConfig, t_offset: float = 0.0):
    """Sum of all paths' band-limited responses.

    Parameters
    ----------
    paths : list of Path
    fs : float
        Sample rate, Hz.
    c : float
        Speed of sound, m/s.
    cfg : RenderConfig
    t_offset : float
        Emission time, seconds (may fall between samples).

    Returns
    -------
    n0 : int
        Sample index (from time zero) of the response's first sample.
    ir : (N,) array
        Impulse response, pressure per unit source amplitude at 1 m.
    """
    parts = []
    # the edge-pair paths are evaluated together (one vectorised pass for all of them)
    pairs = [p for p in paths if p.pair is not None]
    if pairs:
        step = 1.0 / (cfg.oversample * fs)
        fine = btm2_fine_responses(
            [p.pair for p in pairs], c, step, cfg.diffraction_duration, [t_offset] * len(pairs)
        )
        for p, (m0, vals) in zip(pairs, fine, strict=True):
            parts.append(_render_fine(m0, vals, p.gain, cfg))
    for path in paths:
        if path.pair is not None:
            continue
        if path.wedge is None:
            parts.append(render_impulse(t_offset + path.delay(c), path.gain / path.length, fs, cfg))
        else:
            parts.append(render_diffraction(path, fs, c, cfg, t_offset))
    if not parts:
        return 0, np.zeros(0)
    n0 = min(p[0] for p in parts)
    n1 = max(p[0] + len(p[1]) for p in parts)
    ir = np.zeros(n1 - n0)
    for start, taps in parts:
        ir[start - n0 : start - n0 + len(taps)] += taps
    return n0, ir
