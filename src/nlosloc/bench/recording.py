"""A benchmark recording: a session and the truth it is judged against.

Every suite, whether its audio comes from our simulator, from an independent
full-wave solver or from a peer simulator, hands the measurement the same
thing: a :class:`Recording`, a session in our format with, per click, where
the target was and the true paths that reached the array centre
(:class:`TruePath`), so that positions and arrivals are scored alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from nlosloc.io import Session
    from nlosloc.sim.simulate import Simulation


@dataclass(frozen=True)
class TruePath:
    """One true path from the target to the array centre.

    Attributes
    ----------
    kind : str
        ``direct``, ``diffraction`` (over one edge), ``diffraction-diffraction``
        (two edges in series), ``reflection`` (specular) or a combination such
        as ``reflection-diffraction``.
    time : float
        Arrival time at the array centre on the session clock, s.
    azimuth : float
        Direction it arrives from, map frame, rad.
    length : float
        Path length, m.
    order : int
        Walls and edges met on the way (0 for the direct sound).
    spectrum : ((F,) array, (F,) array) or None
        Frequencies (Hz) and the path's transfer magnitude there, dB re 1 at 1 m,
        when the simulation knows it (the true levels the diffraction loss, eq. 5,
        is scored against).
    """

    kind: str
    time: float
    azimuth: float
    length: float
    order: int = 1
    spectrum: tuple | None = field(default=None, compare=False, repr=False)

    def level_db(self, freqs) -> np.ndarray:
        """The path's transfer magnitude at ``freqs`` (Hz), dB; NaN without a spectrum."""
        if self.spectrum is None:
            return np.full(np.shape(freqs), np.nan)
        f, db = self.spectrum
        return np.interp(freqs, f, db)

    @property
    def family(self) -> str:
        """``direct``, ``diffracted`` (an edge on the way, no wall) or ``specular`` (a wall)."""
        if self.kind == "direct":
            return "direct"
        return "specular" if "reflection" in self.kind else "diffracted"


@dataclass
class EventTruth:
    """What a click really was, seen from the array centre.

    Attributes
    ----------
    t : float
        Emission time, s.
    x, y : float
        Target plan position, map frame, m.
    los : bool
        Whether the earliest path is the direct one.
    nlos_angle_deg : float
        How far past the shadow boundary of its first edge the target lies,
        degrees (negative in view; NaN when no edge applies).
    paths : list of TruePath
        Known paths, earliest first (possibly only the first arrival and the
        first-order speculars, as an external solver lists them).
    """

    t: float
    x: float
    y: float
    los: bool
    nlos_angle_deg: float
    paths: list[TruePath] = field(default_factory=list, repr=False)


@dataclass
class Recording:
    """A session with its truth, ready to be measured.

    Attributes
    ----------
    session : nlosloc.io.Session
    truths : list of EventTruth
        One per click, in time order.
    sim : nlosloc.sim.simulate.Simulation or None
        The simulation behind it, when it is ours (the direction finders'
        benchmark needs the exact paths per microphone).
    meta : dict
        Anything worth reporting beside the case (RT60, source, array...).
    """

    session: Session
    truths: list[EventTruth]
    sim: Simulation | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def turn_angle_deg(a, b, c) -> float:
    """Turning angle of the polyline ``a -> b -> c`` at ``b``, degrees in [0, 180]."""
    u = np.asarray(b, float) - np.asarray(a, float)
    v = np.asarray(c, float) - np.asarray(b, float)
    turn = np.arctan2(v[1], v[0]) - np.arctan2(u[1], u[0])
    return float(np.degrees(abs(np.angle(np.exp(1j * turn)))))
