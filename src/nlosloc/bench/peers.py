"""Peer direction finders: pyroomacoustics' SRP and NormMUSIC behind our interface.

Used only to compare against our SRP-PHAT on the same arrival windows
(``nlosloc bench --doa``). pyroomacoustics is an optional dependency (the
``test`` extra); importing this module without it raises ImportError.
"""

from __future__ import annotations

import numpy as np
import pyroomacoustics as pra


class PraDirectionFinder:
    """A pyroomacoustics DOA algorithm on the plane, over the same grid as ours.

    Parameters
    ----------
    algorithm : str
        A key of ``pyroomacoustics.doa.algorithms`` (``SRP``, ``NormMUSIC``, ...).
    mics : (M, 3) array
        Array geometry, metres (only x, y are used: azimuth-only, far field).
    c : float
        m/s.
    fs : float
        Hz.
    nfft : int
        STFT length; the window is cut into snapshots hopping by ``nfft // 8``.
    step_deg : float
        Azimuth grid step, degrees.
    """

    def __init__(
        self, algorithm: str, mics, c: float, fs: float, nfft: int = 64, step_deg: float = 1.0
    ):
        self.name = f"pra-{algorithm}"
        self.nfft = nfft
        self.grid = np.deg2rad(np.arange(0.0, 360.0, step_deg))
        self.doa = pra.doa.algorithms[algorithm](
            np.asarray(mics, dtype=float)[:, :2].T, fs, nfft, c=c, num_src=1, azimuth=self.grid
        )

    def locate(self, frames: np.ndarray, fs: float, band) -> float:
        """Azimuth (rad, [0, 2 pi)) of the strongest source in ``frames`` ``(M, n)``."""
        hop = max(self.nfft // 8, 1)
        m, n = frames.shape
        starts = range(0, max(n - self.nfft, 0) + 1, hop)
        win = np.hanning(self.nfft)
        X = np.stack(
            [np.fft.rfft(frames[:, s : s + self.nfft] * win, axis=1) for s in starts], axis=2
        )  # (M, F, snapshots)
        self.doa.locate_sources(X, num_src=1, freq_range=[float(band[0]), float(band[1])])
        return float(np.mod(self.doa.azimuth_recon[0], 2 * np.pi))
