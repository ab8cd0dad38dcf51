"""Walls beyond what the camera saw: each wall's line continued through space not seen free.

Issue 13, section 3. A depth camera sees a wall only within its field of view
and range, so a perceived wall often ends where the view ends, not where the
wall does. The occupancy map tells the two apart: past a true end (an
occluding edge, a doorway) the camera saw free space along the wall's line;
past an end at the border of the view every cell is still unknown (log-odds 0,
:class:`~nlosloc.perception.occupancy.OccupancyGrid`). A wall beyond the field
of view is then unknown, not absent: :func:`wall_extensions` continues each
wall from either end for as long as its line runs through cells not seen
free, and the likelihoods treat a path that crosses such a continuation as
blocked with a probability of their own (a wall usually goes on; rooms are
closed).
"""

from __future__ import annotations

import numpy as np

from nlosloc.perception._validate import PerceptionError
from nlosloc.perception.occupancy import OccupancyGrid, logit
from nlosloc.perception.segments import Segment


def wall_extensions(
    walls,
    grid: OccupancyGrid,
    max_reach: float = 12.0,
    free_threshold: float = 0.45,
    clearance: float = 0.1,
) -> list[Segment]:
    """The walls' lines continued from each end through cells the map has not seen free.

    From each end p of a wall (direction d away from the wall), the points
    p + s d, s in (0, ``max_reach``], are read on ``grid`` every half cell;
    the continuation stops at the first cell seen free (probability below
    ``free_threshold``) more than ``clearance`` past the end (the cells just
    past a true end scatter with the end's position). A continuation shorter
    than a cell is dropped.

    Parameters
    ----------
    walls : list of Segment
        Map frame, m.
    grid : OccupancyGrid
        The map when the event is heard.
    max_reach : float
        Longest continuation, m (off the grid every cell is unknown).
    free_threshold : float
        Probability below which a cell counts as seen free (one beam through it
        is enough: one miss takes a cell to 0.4,
        :class:`~nlosloc.perception.occupancy.SensorModel`).
    clearance : float
        m.

    Returns
    -------
    list of Segment
        One per continued end: ``p0`` at the wall's end, ``p1`` where the
        continuation stops, the wall's normal, ``n_points = 0`` (nothing
        supports it) and ``rms = nan``.
    """
    for name, v in (("max_reach", max_reach), ("clearance", clearance)):
        if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
            raise PerceptionError(f"wall_extensions: {name} must be a number >= 0, got {v!r}")
    if not 0.0 < free_threshold < 0.5:
        raise PerceptionError(
            f"wall_extensions: free_threshold must be in (0, 0.5), got {free_threshold!r}"
        )
    step = 0.5 * grid.resolution
    s = np.arange(step, max_reach + 1e-12, step)
    l_free = float(logit(free_threshold))
    out = []
    for w in walls:
        d = w.direction
        for end, u in ((w.p1, d), (w.p0, -d)):
            pts = end[None, :] + s[:, None] * u[None, :]
            free = (grid.logodds_at(pts) < l_free) & (s > clearance)
            stop = int(np.argmax(free)) if free.any() else len(s)
            reach = s[stop - 1] if stop > 0 else 0.0
            if reach < grid.resolution:
                continue
            out.append(
                Segment(
                    np.array(end, dtype=float),
                    end + reach * u,
                    np.array(w.normal, dtype=float),
                    0,
                    float("nan"),
                )
            )
    return out
