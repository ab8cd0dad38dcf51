"""Auditory models: one class per method behind one interface.

An auditory model turns one observed sound event into a log-likelihood over
the grid. Each implementation owns its state across the session's events (the
physics model's belief about what each edge is); a new term is a new class,
not edits in the loop that calls it (:class:`nlosloc.localizer.Localizer`).

* :class:`DirectModel` — the baseline ``direct-only``: the first arrival taken
  as the direct sound at every event (what a line-of-sight localizer does);
* :class:`PaperModel` — the published method: the direct ray for LOS events,
  eq. 9 = diffraction (eqs. 5–6) x reflection (eqs. 7–8) for NLOS ones;
* :class:`PhysicsModel` — time difference, reflection direction and BTM
  diffraction loss predicted for every cell, the edge's kind (thin end or
  corner) carried over the events by Bayes' rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from nlosloc.filter import Grid
from nlosloc.likelihood.firstpath import log_first_path
from nlosloc.likelihood.paper import log_diffraction, log_direct, log_reflection
from nlosloc.likelihood.physics import PhysicsConfig, log_physics
from nlosloc.observe import EventObservation


@runtime_checkable
class AuditoryModel(Protocol):
    """What the localizer needs of an auditory model.

    ``state`` is the model's own (None before the first event); the localizer
    hands back what the previous call returned. ``belief`` is the prior belief
    on ``grid`` (``(ny, nx)``, sums to 1), which a model may use to weigh its
    hypotheses by their evidence.
    """

    @property
    def name(self) -> str:
        """The method's name (``physics``, ``paper``, ...)."""
        ...

    def log_likelihood(
        self, obs: EventObservation, grid: Grid, state: object, belief: np.ndarray
    ) -> tuple[np.ndarray | None, object]:
        """The event's log-likelihood ``(ny, nx)`` (None: nothing to locate with) and new state."""
        ...


def first_arrival_ray(obs: EventObservation, grid: Grid, sigma: float, range_scale: float):
    """The direct-sound likelihood: a ray from the array along the first arrival.

    ``sigma`` is its direction uncertainty (rad), ``range_scale`` the half-normal
    range prior along it (m); every model takes a LOS event this way.
    """
    assert obs.analysis.first is not None
    azimuth = obs.analysis.first.azimuth_map
    return log_direct(grid.xs, grid.ys, obs.origin, azimuth, sigma, range_scale)


@dataclass(frozen=True)
class DirectModel:
    """The first arrival as the direct sound: a ray along its direction (``direct-only``).

    Attributes
    ----------
    sigma_direct : float
        Direction uncertainty of the ray, rad.
    ray_range_scale : float
        Half-normal range prior along the ray, m.
    """

    sigma_direct: float = np.deg2rad(2.0)
    ray_range_scale: float = 5.0
    name: str = "direct-only"

    def log_likelihood(self, obs, grid, state, belief):
        """A ray from the array along the first arrival (None without an arrival)."""
        if obs.analysis.first is None:
            return None, state
        return first_arrival_ray(obs, grid, self.sigma_direct, self.ray_range_scale), state


@dataclass(frozen=True)
class PaperModel:
    """The published auditory likelihood (eqs. 5–9).

    LOS events: the direct ray. NLOS events: the diffraction ray turned by the
    NLOS angle that the measured loss maps to (eqs. 5–6, through
    ``calibration``), times the mirrored ray of the strongest later arrival off
    the wall it meets (eqs. 7–8).

    Attributes
    ----------
    calibration : nlosloc.likelihood.calibration.Calibration
        Loss-to-angle map, θ̂_d = f(L_d).
    sigma_direct, sigma_reflection, sigma_diffraction : float
        Direction uncertainty of the direct, reflected and (at least) the
        diffracted ray, rad.
    ray_range_scale : float
        Half-normal range prior along each ray, m.
    """

    calibration: object
    sigma_direct: float = np.deg2rad(2.0)
    sigma_reflection: float = np.deg2rad(3.0)
    sigma_diffraction: float = np.deg2rad(6.0)
    ray_range_scale: float = 5.0
    name: str = "paper"

    def log_likelihood(self, obs, grid, state, belief):
        """Eq. 9 over the grid (None: no arrival, or an NLOS event with no edge)."""
        an = obs.analysis
        if an.first is None:
            return None, state
        xs, ys = grid.xs, grid.ys
        if obs.kind == "los":
            return first_arrival_ray(obs, grid, self.sigma_direct, self.ray_range_scale), state
        edge = obs.edge
        if edge is None:
            return None, state
        total = np.zeros(grid.shape)
        if obs.loss_db is not None:
            # eqs. 5-6: the loss gives the NLOS angle, which turns the ray past the edge
            nlos = float(self.calibration.angle(obs.loss_db))
            spread = float(self.calibration.angle_std(obs.loss_db, 3.0))
            sigma = max(self.sigma_diffraction, spread)
            total += log_diffraction(
                xs, ys, obs.origin, edge.point, edge.side, nlos, sigma, self.ray_range_scale
            )
        later = an.strongest_later()
        if later is not None:
            # eqs. 7-8: the strongest later arrival mirrored off the wall its ray meets
            r = obs.reflections[an.arrivals.index(later) - 1]
            if r.matched:
                total += log_reflection(
                    xs,
                    ys,
                    obs.origin,
                    r.point,
                    r.wall_orientation,
                    self.sigma_reflection,
                    self.ray_range_scale,
                )
        return total, state


@dataclass(frozen=True)
class EdgeBelief:
    """What the physics model holds of one edge: where it is and how likely a corner.

    Attributes
    ----------
    point : (2,) array
        Diffraction point, m, map frame (where it was first perceived).
    corner_weight : float
        Probability that the edge is a right-angle corner rather than a thin end.
    """

    point: np.ndarray
    corner_weight: float = 0.5


@dataclass(frozen=True)
class PhysicsModel:
    """Every cell's predicted paths scored on the measured arrivals (beyond the paper).

    State: a tuple of :class:`EdgeBelief`, one per edge met so far. A wall end
    seen from one side may be a thin end or a right-angle corner; the
    likelihood is marginalised over both with the edge's weight, which each
    event then updates by Bayes' rule on the two hypotheses' evidence under
    the prior belief, kept within ``weight_bounds`` so that an early event
    cannot settle it for good.

    Attributes
    ----------
    physics : PhysicsConfig
    speed_of_sound : float
        m/s (the session's).
    sigma_direct, ray_range_scale : float
        The direct ray for LOS events (rad, m), as :class:`DirectModel`.
    edge_match_distance : float
        An edge perceived within this distance of a known one is the same edge,
        m (perceived edges scatter by a few centimetres between scans).
    weight_bounds : (float, float)
        Least and largest corner weight.
    """

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    speed_of_sound: float = 343.0
    sigma_direct: float = np.deg2rad(2.0)
    ray_range_scale: float = 5.0
    edge_match_distance: float = 0.15
    weight_bounds: tuple[float, float] = (0.05, 0.95)
    name: str = "physics"

    def log_likelihood(self, obs, grid, state, belief):
        """The physics likelihood and the edges' updated corner weights.

        A target the camera sees: the direct ray. A first arrival tied to an
        edge, in an NLOS event: :func:`log_physics`. Otherwise the first arrival
        is the direct sound or a wall's reflection (:func:`log_first_path`).
        """
        edges: tuple[EdgeBelief, ...] = state or ()
        an = obs.analysis
        if an.first is None:
            return None, edges
        if obs.seen:
            return first_arrival_ray(obs, grid, self.sigma_direct, self.ray_range_scale), edges
        edge = obs.edge
        if obs.kind == "los" or edge is None:
            # the first arrival as the direct sound or a wall's reflection
            ll = log_first_path(
                grid.xs,
                grid.ys,
                obs.origin,
                an.first.azimuth_map,
                obs.walls,
                an.first.onset,
                [(a.onset, a.azimuth_map) for a in an.arrivals[1:]],
                self.speed_of_sound,
                self.physics,
                obs.extensions,
            )
            return ll, edges
        k = self._match(edges, edge.point)
        if k is None:
            edges, k = (*edges, EdgeBelief(edge.point)), len(edges)
        first = max(an.first.peak, 1e-30)
        later = [
            (a.onset, a.azimuth_map, 20 * np.log10(max(a.peak, 1e-30) / first))
            for a in an.arrivals[1:]
        ]
        ll, each = log_physics(
            grid.xs,
            grid.ys,
            obs.origin,
            edge,
            obs.walls,
            an.first.onset,
            later,
            obs.loss_db,
            an.band,
            self.speed_of_sound,
            self.physics,
            corner_weight=edges[k].corner_weight,
            parts=True,
            other_edges=[e.point for e in obs.edges],
            extensions=obs.extensions,
        )
        if "corner" in each:
            w = self.corner_weight(edges[k].corner_weight, each, belief)
            edges = edges[:k] + (EdgeBelief(edges[k].point, w),) + edges[k + 1 :]
        return ll, edges

    def corner_weight(self, w: float, each: dict, belief: np.ndarray) -> float:
        """The corner hypothesis' weight after an event: Bayes' rule on each one's evidence.

        The evidence of a hypothesis is the prior belief's mean of its
        likelihood (with the floor): p(corner | z) = w E_c / (w E_c + (1 - w) E_t).
        """
        floor = self.physics.floor
        ev = {k: float((belief * (floor + (1.0 - floor) * v)).sum()) for k, v in each.items()}
        den = w * ev["corner"] + (1.0 - w) * ev["thin"]
        if not den > 0:
            return w
        return float(np.clip(w * ev["corner"] / den, *self.weight_bounds))

    def _match(self, edges, point) -> int | None:
        """The nearest known edge within ``edge_match_distance`` of ``point``, or None."""
        if not edges:
            return None
        d = [float(np.hypot(*(e.point - point))) for e in edges]
        k = int(np.argmin(d))
        return k if d[k] <= self.edge_match_distance else None
