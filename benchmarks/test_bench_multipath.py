"""The joint multi-path fit's cost per sound event (pytest-benchmark).

Run: python -m pytest benchmarks --benchmark-enable.

Issue 12 asks for the whole front end in 15 ms per event on one core and for the
joint fit's cost to be stated. The fit of one event's early part: an 8-mic 0.1 m
ring at 48 kHz, a 1 kHz Ricker, three arrivals (4.5 and 8 ms apart) at 30 dB, seeded
with the first only (the two others found by the information criterion), on the
24 ms window the front end fits. The bound here is what the fit costs today
(BENCHMARKS.md, issue 12), not the 15 ms target, which it does not meet yet.
"""

import numpy as np
import pytest

from nlosloc.arrays import ring
from nlosloc.audio.beamform import plane_wave_advance
from nlosloc.audio.config import MultipathConfig
from nlosloc.audio.multipath import fit_multipath
from nlosloc.sim.signals import ricker_pulse

FS = 48000.0
C = 343.0


@pytest.fixture(scope="module")
def event():
    mics = ring(8, 0.1, height=0.0)
    p = ricker_pulse(FS, 1000.0)
    n = int(0.024 * FS)
    nfft = 4 * n
    f = np.fft.rfftfreq(nfft, 1 / FS)
    X = np.zeros((len(f), len(mics)), complex)
    for t, az, g in [(0.004, 0.3, 1.0), (0.0085, 1.3, 1.4), (0.012, -2.0, 0.5)]:
        a = plane_wave_advance(mics, C, az)[0]
        X += g * np.fft.rfft(p, nfft)[:, None] * np.exp(-2j * np.pi * f[:, None] * (t - a))
    x = np.fft.irfft(X, nfft, axis=0)[:n]
    x += 0.03 * np.random.default_rng(0).standard_normal(x.shape)
    nv = 0.03**2 * 2 * (3000.0 - 300.0) / FS
    return x, mics, nv


def test_joint_fit_of_one_event(benchmark, event):
    x, mics, nv = event
    t0 = 0.004 + 1.1e-3  # the detector's onset: the pulse's envelope edge
    fit = benchmark(
        fit_multipath, x, FS, mics, C, (300.0, 3000.0), nv, [(t0, 0.3, 0.0)], t0, MultipathConfig()
    )
    assert len(fit.paths) == 3
    if benchmark.stats is not None:
        assert benchmark.stats.stats.median < 0.5
