"""Microphone array layouts: rings and the commodity arrays robots and belts carry.

A layout is a ``(M, 3)`` array of microphone positions in the robot frame
(x forward, y left, z up from the floor), metres. Presets are the geometries
of widely sold boards, named by their shape (the boards' own channel order
varies with firmware; here channel i sits at the i-th angle counter-clockwise
from the robot's x axis):

========== ===================================================== ==========
preset     layout                                                 radius
========== ===================================================== ==========
square-32  4 mics on a square, half-diagonal 32 mm (USB 4-mic)    0.032
square-46  4 mics on a square, half-diagonal 46 mm (4-mic HAT)    0.046
ring6-46   6-mic ring, 46 mm (6-mic circular boards)              0.046
uma8       6-mic ring, 43 mm, and one mic at the centre (6 + 1)   0.043
ring8-49   8-mic ring, 49 mm                                      0.049
ring8-100  8-mic ring, 100 mm (our reference rig)                 0.100
========== ===================================================== ==========

:func:`preset` also takes the name of a real board (:mod:`nlosloc.boards`: its true
geometry, in its channel order); ``nlosloc arrays`` lists them.
"""

from __future__ import annotations

import numpy as np

from nlosloc.boards import boards


def ring(count: int, radius: float, height: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """A uniform circular array in the horizontal plane.

    Parameters
    ----------
    count : int
        Number of microphones, >= 2.
    radius : float
        m, > 0.
    height : float
        Height above the floor, m.
    offset : float
        Angle of channel 0 from the robot's x axis, rad.

    Returns
    -------
    numpy.ndarray
        ``(count, 3)`` positions, m.
    """
    if count < 2 or not radius > 0:
        raise ValueError(f"ring: expected count >= 2 and radius > 0, got {count}, {radius}")
    phi = offset + 2.0 * np.pi * np.arange(count) / count
    return np.column_stack([radius * np.cos(phi), radius * np.sin(phi), np.full(count, height)])


def preset_names() -> tuple[str, ...]:
    """The commodity layouts :func:`preset` knows."""
    return ("square-32", "square-46", "ring6-46", "uma8", "ring8-49", "ring8-100")


def preset(name: str, height: float = 1.0) -> np.ndarray:
    """The microphone positions of a commodity layout (see the module's table).

    Parameters
    ----------
    name : str
        One of :func:`preset_names`.
    height : float
        Height of the board above the floor, m.

    Returns
    -------
    numpy.ndarray
        ``(M, 3)`` positions in the robot frame, m.
    """
    if name == "square-32":
        return ring(4, 0.032, height, np.pi / 4)
    if name == "square-46":
        return ring(4, 0.046, height, np.pi / 4)
    if name == "ring6-46":
        return ring(6, 0.046, height)
    if name == "uma8":
        return np.vstack([ring(6, 0.043, height), [[0.0, 0.0, height]]])
    if name == "ring8-49":
        return ring(8, 0.049, height)
    if name == "ring8-100":
        return ring(8, 0.100, height)
    known = boards()
    if name in known:
        return known[name].positions + np.array([0.0, 0.0, height])
    names = ", ".join([*preset_names(), *known])
    raise ValueError(f"array preset: expected one of {names}, got {name!r}")


def aperture(positions) -> float:
    """Largest distance between two microphones in plan, m (``positions`` ``(M, 2+)``)."""
    p = np.asarray(positions, float)[:, :2]
    d = p[:, None, :] - p[None, :, :]
    return float(np.max(np.hypot(d[..., 0], d[..., 1])))
