"""Angles: the one wrap that the simulator and the estimator share."""

from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Wrap angles to ``(-pi, pi]``, radians (scalar or array; returns an array)."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)
