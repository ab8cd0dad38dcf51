"""The diffraction edge as the estimator uses it: one type for every perceived edge.

A scan's :class:`~nlosloc.perception.edges.OccludingEdge` and a map's
:class:`~nlosloc.perception.mapfeatures.MapEdge` are what perception found; each
turns into a :class:`Wedge` (their ``wedge`` method), the one thing the observation
and the likelihoods read: the point, the side the hidden region lies on as seen
from the array, the direction into the solid and the open wedge angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.perception._validate import PerceptionError


@dataclass(frozen=True)
class Wedge:
    """A diffracting vertical edge seen from the array.

    Attributes
    ----------
    point : (2,) array
        Diffraction point, m, map frame.
    side : int
        +1 when the hidden region lies counter-clockwise of the line of sight
        from the array to ``point``, -1 clockwise.
    solid_direction : (2,) array
        Unit vector from the edge into the solid (along a thin wall; the
        bisector of a corner).
    wedge_angle : float
        Open wedge angle theta_W, rad: 2 pi for a wall's free end, 3 pi / 2 for
        a right-angle corner.
    """

    point: np.ndarray
    side: int
    solid_direction: np.ndarray
    wedge_angle: float = 2 * np.pi

    def __post_init__(self):
        p = np.asarray(self.point, dtype=float).reshape(-1)
        u = np.asarray(self.solid_direction, dtype=float).reshape(-1)
        n = float(np.hypot(*u)) if u.shape == (2,) else 0.0
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise PerceptionError(f"wedge point: expected a finite (2,) point, got {self.point!r}")
        if not n > 0 or not np.isfinite(n):
            raise PerceptionError(
                "wedge solid_direction: expected a non-zero (2,) vector, "
                f"got {self.solid_direction!r}"
            )
        if self.side not in (-1, 1):
            raise PerceptionError(f"wedge side: expected +1 or -1, got {self.side!r}")
        if not np.pi < float(self.wedge_angle) <= 2 * np.pi:
            raise PerceptionError(
                f"wedge_angle: expected a value in (pi, 2 pi], got {self.wedge_angle!r}"
            )
        object.__setattr__(self, "point", p)
        object.__setattr__(self, "solid_direction", u / n)
        object.__setattr__(self, "wedge_angle", float(self.wedge_angle))

    def with_angle(self, wedge_angle: float, solid_direction=None) -> Wedge:
        """The same edge as another wedge (a thin end taken as a corner, say)."""
        u = self.solid_direction if solid_direction is None else solid_direction
        return Wedge(self.point, self.side, u, wedge_angle)


def side_of_solid(point, solid_direction, origin) -> int:
    """The side, seen from ``origin``, of the line of sight to ``point`` on which the solid lies.

    +1 counter-clockwise, -1 clockwise: the sign of ``(point - origin) x u``;
    a solid straight along the line of sight counts as +1.
    """
    d = np.asarray(point, float) - np.asarray(origin, float)
    u = np.asarray(solid_direction, float)
    s = float(np.sign(d[0] * u[1] - d[1] * u[0]))
    return int(s) if s != 0 else 1
