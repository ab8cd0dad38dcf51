"""The localizer: camera frames and sound events fused in a grid recursive Bayesian estimator.

The per-event step reads like the algorithm (the paper's Fig. 2 and eqs. 1–9):
predict the belief to the event's time (eq. 1), build the event's auditory
likelihood (eq. 9: diffraction x reflection, or the physics model), multiply
it with the prior and normalise (eq. 2), estimate. Camera frames in between
update the belief with the detection / no-detection likelihood (eq. 4), so
eq. 3's visual x auditory product is taken over time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from nlosloc.checks import Finding, check_session, input_findings
from nlosloc.configfile import config_to_dict, config_to_toml, load_config
from nlosloc.errors import NlosError
from nlosloc.evaluate import RESULT_FORMAT
from nlosloc.filter import (
    FilterConfig,
    Grid,
    GridFilter,
    UpdateReport,
    credible_areas,
    mean_cov,
    regrid,
    resample_nearest,
    sigma_radius,
)
from nlosloc.io import Scan
from nlosloc.io.files import atomic_text
from nlosloc.likelihood.models import AuditoryModel, DirectModel, PaperModel, PhysicsModel
from nlosloc.likelihood.physics import PhysicsConfig
from nlosloc.likelihood.visual import log_camera
from nlosloc.observe import EventObservation, ObserveConfig, observe_session
from nlosloc.poses import interpolate_pose
from nlosloc.timing import stage
from nlosloc.verdict import Verdict, VerdictConfig, event_reasons, evidence

METHODS = ("physics", "paper", "direct-only", "visual-only")


@dataclass(frozen=True)
class LocalizeConfig:
    """Settings of the localizer.

    Attributes
    ----------
    method : str
        ``physics`` (default) or ``paper`` (camera x auditory, eq. 3); the
        baselines ``direct-only`` (the first arrival's direction as if it were
        the direct path, at every event, and nothing else: what a line-of-sight
        localizer does) and ``visual-only`` (the camera's detection /
        no-detection likelihood alone: search and track without sound).
    resolution : float
        Grid cell, m.
    margin : float
        Grid margin beyond everything seen so far, m (the grid grows with the
        map). A hidden target is by definition beyond what the camera saw (a
        corridor's other arm, behind a wall), so this reaches a few metres past it.
    max_extent : float
        Largest grid side, m. Past it the grid is a window that follows the
        robot (the robot and ``margin`` about it always inside), so that walks of
        any length keep the target's surroundings on the grid.
    speed : float
        Typical target speed for the random-walk motion model, m/s (the
        filter's default, :class:`nlosloc.filter.FilterConfig`).
    sigma_direct : float
        Direction uncertainty of a direct (LOS) arrival, rad.
    sigma_reflection : float
        Direction uncertainty of the mirrored reflection ray, rad.
    sigma_diffraction : float
        Least direction uncertainty of the diffraction ray (paper method), rad.
    ray_range_scale : float
        Half-normal range prior along the direct, diffracted and reflected rays, m.
    detection_sigma : float
        Standard deviation of a camera detection, m.
    p_detect : float
        Probability of detection when the session does not give it.
    observe : ObserveConfig
    physics : PhysicsConfig
    outlier : float
        Weight of the robust outlier component of each event's auditory
        likelihood, in [0, 1): ``L' = (1 - w) L / mean(L) + w`` (the mean over
        the grid), the chance that the event's model is wrong (an arrival
        mistaken, a wall not perceived) and the event says nothing of where the
        target is.
    repeat_discount : float
        Weigh the k-th event heard from the same place (within
        ``viewpoint_spacing``) by ``k^-repeat_discount`` in the log domain
        (0: every event in full): clicks heard from one viewpoint share the
        model's errors (the same geometry, the same walls unseen), so repeating
        them does not multiply the evidence as independent events would.
    viewpoint_spacing : float
        Events heard this close together (array centres, m) share a viewpoint.
    temper : float
        Every event's auditory log-likelihood is weighed by this, in (0, 1]
        (a tempered, or power, likelihood: the model is not the physics, and
        its errors repeat from event to event, so each event counts for less
        than an independent measurement would; Grünwald & van Ommen, Bayesian
        Analysis 12(4), 2017).
    edge_reach : float
        From a click whose first arrival is tied to an edge on, the grid covers
        the disc of this radius about the edge (m; 0, the default: never): the
        sound came round that edge, and the target may lie further beyond it
        than what was seen plus the margin (a corridor's other arm the camera
        has not looked up). 6 m brings the bench's corridor targets 4.4 m past
        the corner onto the grid, at some 10-20 % more time per click and a
        larger grid for a second mode to grow in (BENCHMARKS.md, issue 14).
    verdict : VerdictConfig
        When an event's estimate is ``ok``, ``uncertain`` or ``abstain``.
    credible_levels : tuple of float
        Levels of the HPD credible regions reported per event, each in (0, 1).
    """

    method: str = "physics"
    resolution: float = 0.05
    margin: float = 4.0
    max_extent: float = 24.0
    speed: float = FilterConfig.speed
    sigma_direct: float = np.deg2rad(2.0)
    sigma_reflection: float = np.deg2rad(3.0)
    sigma_diffraction: float = np.deg2rad(6.0)
    ray_range_scale: float = 5.0
    detection_sigma: float = 0.1
    p_detect: float = 0.9
    observe: ObserveConfig = field(default_factory=ObserveConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    outlier: float = 0.1
    repeat_discount: float = 1.0
    viewpoint_spacing: float = 0.25
    temper: float = 1.0
    edge_reach: float = 0.0
    verdict: VerdictConfig = field(default_factory=VerdictConfig)
    credible_levels: tuple[float, ...] = (0.5, 0.9)

    def __post_init__(self):
        if self.method not in METHODS:
            raise NlosError(f"method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if not self.resolution > 0 or not self.speed >= 0:
            raise NlosError("resolution must be > 0 and speed >= 0")
        if not self.margin >= 0 or not self.max_extent > self.resolution:
            raise NlosError("margin must be >= 0 and max_extent larger than a cell")
        for name in ("sigma_direct", "sigma_reflection", "sigma_diffraction"):
            if not 0 < getattr(self, name) < np.pi:
                raise NlosError(f"{name}: expected an angle in (0, pi) rad")
        if not self.ray_range_scale > 0 or not self.detection_sigma > 0:
            raise NlosError("ray_range_scale and detection_sigma must be > 0")
        if not 0 < self.p_detect <= 1:
            raise NlosError(f"p_detect: expected a probability in (0, 1], got {self.p_detect}")
        if not 0 <= self.outlier < 1:
            raise NlosError(f"outlier: expected a weight in [0, 1), got {self.outlier!r}")
        if not 0 <= self.repeat_discount < np.inf:
            raise NlosError(f"repeat_discount: expected >= 0, got {self.repeat_discount!r}")
        if not 0 <= self.edge_reach < np.inf:
            raise NlosError(f"edge_reach: expected >= 0 m, got {self.edge_reach!r}")
        if not 0 < self.temper <= 1:
            raise NlosError(f"temper: expected a weight in (0, 1], got {self.temper!r}")
        if not self.viewpoint_spacing > 0:
            raise NlosError(f"viewpoint_spacing: expected > 0 m, got {self.viewpoint_spacing!r}")
        if not all(0 < float(a) < 1 for a in self.credible_levels):
            raise NlosError(
                f"credible_levels: expected levels in (0, 1), got {self.credible_levels}"
            )

    @classmethod
    def from_toml(cls, path) -> LocalizeConfig:
        """A config from a TOML file holding the keys it changes (``[observe.frontend]``...)."""
        return load_config(cls, path)

    def to_toml(self) -> str:
        """Every setting as TOML (what :meth:`from_toml` reads back)."""
        return config_to_toml(self)


@dataclass
class EventResult:
    """The estimate after one sound event (one entry of ``nlosloc-result/1``).

    ``x``, ``y`` are the heaviest mode's estimate (its core's mean, see
    :class:`~nlosloc.filter.estimates.Mode`) and ``cov`` the belief's second
    moment about it; ``mean`` is the belief's mean, which for a multimodal
    belief lies between the modes; ``modes`` are all modes, heaviest first.
    ``verdict`` says whether to act on ``x``, ``y`` (:mod:`nlosloc.verdict`),
    ``sigma`` is the 1-sigma radius of ``cov`` (m), ``credible`` the area (m^2)
    of the belief's HPD region per level, ``evidence`` what the estimate
    stands on (:func:`nlosloc.verdict.evidence`).
    """

    t: float
    kind: str
    x: float
    y: float
    cov: np.ndarray
    modes: list = field(default_factory=list)
    entropy: float = float("nan")
    mean: np.ndarray | None = None
    observation: EventObservation | None = None
    log_likelihood: np.ndarray | None = None
    prior: np.ndarray | None = None
    posterior: np.ndarray | None = None
    report: UpdateReport | None = None
    grid: Grid | None = None
    verdict: Verdict | None = None
    sigma: float = float("nan")
    credible: dict = field(default_factory=dict)
    evidence: dict | None = None

    def to_json(self) -> dict:
        """The spec's entry plus our extra keys (readers ignore those they do not know)."""
        out = {
            "t": float(self.t),
            "kind": self.kind,
            "x": float(self.x),
            "y": float(self.y),
            "cov": np.asarray(self.cov, dtype=float).tolist(),
        }
        if self.verdict is not None:
            out["status"] = self.verdict.status
            out["reasons"] = [r.to_json() for r in self.verdict.reasons]
        out |= {
            "sigma_m": float(self.sigma),
            "credible": [
                {"level": float(k), "area_m2": float(v)} for k, v in sorted(self.credible.items())
            ],
            "entropy": float(self.entropy),
            "estimate": "heaviest mode",
            "modes": [
                {
                    "x": float(m.estimate[0]),
                    "y": float(m.estimate[1]),
                    "mass": float(m.mass),
                    "cov": np.asarray(m.cov, dtype=float).tolist(),
                }
                for m in self.modes
            ],
        }
        if self.mean is not None:
            out["mean"] = {"x": float(self.mean[0]), "y": float(self.mean[1])}
        if self.report is not None and self.report.downweighted:
            out["downweighted"] = str(self.report.reason)
        if self.evidence is not None:
            out["evidence"] = self.evidence
        return out


@dataclass
class LocalizeResult:
    """All estimates of a session, and the grid they live on."""

    events: list[EventResult]
    grid: Grid
    config: LocalizeConfig
    final_belief: np.ndarray
    findings: list[Finding] = field(default_factory=list)

    def to_json(self) -> dict:
        """``nlosloc-result/1``: the events, the session checks' ``warnings``, the config."""
        counts = {
            s: sum(e.verdict is not None and e.verdict.status == s for e in self.events)
            for s in ("ok", "uncertain", "abstain")
        }
        return {
            "format": RESULT_FORMAT,
            "method": self.config.method,
            "status": counts,
            "warnings": [f.to_json() for f in self.findings],
            "events": [e.to_json() for e in self.events],
            "config": config_to_dict(self.config),
        }

    def write(self, path) -> None:
        """Write ``nlosloc-result/1`` JSON (atomically: the old file or the new, never part)."""
        atomic_text(path, json.dumps(self.to_json(), indent=2, allow_nan=False))


def robust_log_likelihood(loglik: np.ndarray, outlier: float, weight: float = 1.0) -> np.ndarray:
    """A log-likelihood mixed with a uniform outlier component, then tempered.

    ``weight * log((1 - w) L / mean(L) + w)`` with ``L = exp(loglik - max)`` and
    ``w = outlier``: the mixture of the model's likelihood and one that does not
    depend on the position, the latter holding a share ``w`` of the integral
    over the grid whatever the model's scale (the mean of the mixture is 1).
    ``weight`` in (0, 1] tempers it (an event that repeats another's errors).

    Parameters
    ----------
    loglik : (ny, nx) array
        Nats, finite.
    outlier : float
        ``w`` in [0, 1).
    weight : float

    Returns
    -------
    numpy.ndarray
        ``(ny, nx)`` nats, up to a constant.
    """
    out = loglik - np.max(loglik)
    if outlier > 0:
        log_mean = float(np.log(np.mean(np.exp(out))))
        out = np.logaddexp(np.log1p(-outlier) + out - log_mean, np.log(outlier))
    return out * weight if weight != 1.0 else out


def seen_points(session) -> list[tuple[float, np.ndarray]]:
    """What the session saw, in time order: ``(t, points (N, 2))`` of poses and scan hits, m."""
    out = [(float(t), session.poses[i : i + 1, 1:3]) for i, t in enumerate(session.poses[:, 0])]
    for s in session.scans:
        pose = session.sensor_pose(s)
        r = np.where(np.isfinite(s.ranges), s.ranges, np.nan)
        ang = pose[2] + s.angle_min + s.angle_increment * np.arange(len(r))
        ok = np.isfinite(r)
        xy = np.column_stack([pose[0] + r[ok] * np.cos(ang[ok]), pose[1] + r[ok] * np.sin(ang[ok])])
        out.append((float(s.t), xy))
    out.sort(key=lambda x: x[0])
    return out


def session_grid(session, cfg: LocalizeConfig, seen=None) -> Grid:
    """A grid over everything the session saw (scans, robot path) plus a margin.

    At most ``cfg.max_extent`` a side, about the centre of what was seen
    (``seen``: :func:`seen_points` of the session, if already at hand).
    """
    seen = seen_points(session) if seen is None else seen
    p = np.vstack([xy for _, xy in seen])
    lo = p.min(axis=0) - cfg.margin
    hi = p.max(axis=0) + cfg.margin
    centre = 0.5 * (lo + hi)
    half = np.minimum(0.5 * (hi - lo), 0.5 * cfg.max_extent)
    return Grid.covering(np.array([centre - half, centre + half]), cfg.resolution, 0.0)


class _GrowingGrid:
    """The grid over what was seen up to a time plus the margin: a window that follows the robot.

    On the session grid's lattice, so that growing or sliding moves whole cells.
    While what was seen spans at most ``max_extent`` along an axis the grid covers
    it all; past that it is a window of ``max_extent`` that holds the robot and
    the margin about it, moved as little as that needs (a walk of any length).
    :meth:`cover` grows it further, about where a sound came round.
    """

    def __init__(self, session, cfg: LocalizeConfig):
        self.seen = seen_points(session)
        self.anchor = session_grid(session, cfg, self.seen).corner
        self.poses = session.poses
        self.margin = cfg.margin
        self.max_extent = cfg.max_extent
        self.resolution = cfg.resolution
        self.k = 0
        self.lo = np.full(2, np.inf)
        self.hi = np.full(2, -np.inf)
        self.base_lo = np.full(2, np.nan)  # the last window, before any reach
        self.base_hi = np.full(2, np.nan)
        self.reach_lo = np.full(2, np.inf)
        self.reach_hi = np.full(2, -np.inf)

    def at(self, t: float) -> Grid:
        """The grid at time ``t``: what was seen by then plus the margin, within the window."""
        while self.k < len(self.seen) and (self.seen[self.k][0] <= t or np.isinf(self.lo[0])):
            xy = self.seen[self.k][1]
            if len(xy):
                self.lo = np.minimum(self.lo, xy.min(axis=0))
                self.hi = np.maximum(self.hi, xy.max(axis=0))
            self.k += 1
        lo, hi = self.lo - self.margin, self.hi + self.margin
        tt = float(np.clip(t, self.poses[0, 0], self.poses[-1, 0]))
        robot = interpolate_pose(self.poses, tt)[:2]
        lo, hi = follow_window(lo, hi, robot, self.margin, self.base_lo, self.max_extent)
        self.base_lo, self.base_hi = lo, hi
        reach_lo, reach_hi = np.minimum(lo, self.reach_lo), np.maximum(hi, self.reach_hi)
        # a reach the window has moved away from is dropped
        far = reach_hi - reach_lo > self.max_extent + 1e-9
        self.reach_lo[far], self.reach_hi[far] = np.inf, -np.inf
        lo, hi = np.where(far, lo, reach_lo), np.where(far, hi, reach_hi)
        return Grid.covering((lo[0], hi[0], lo[1], hi[1]), self.resolution, 0.0, anchor=self.anchor)

    def cover(self, point, radius: float) -> None:
        """Make the grid cover the disc of ``radius`` (m) about ``point`` (2,) m from now on.

        Within ``max_extent`` along each axis (the disc is cut where it would pass it).
        """
        p = np.asarray(point, dtype=float)
        lo = np.minimum(self.reach_lo, p - radius)
        hi = np.maximum(self.reach_hi, p + radius)
        # the grid without the disc, as :meth:`at` last made it
        base_lo, base_hi = self.base_lo, self.base_hi
        for axis in (0, 1):
            if not np.isfinite(base_lo[axis]) or not np.isfinite(base_hi[axis]):
                continue
            span_lo, span_hi = min(lo[axis], base_lo[axis]), max(hi[axis], base_hi[axis])
            excess = span_hi - span_lo - self.max_extent
            if excess > 0:  # cut the disc's overhang, the far side first
                cut_hi = min(excess, max(hi[axis] - base_hi[axis], 0.0))
                hi[axis] -= cut_hi
                lo[axis] += excess - cut_hi
        self.reach_lo, self.reach_hi = lo, hi


def follow_window(lo, hi, robot, margin: float, prev_lo, size: float):
    """Per axis, ``[lo, hi]`` if it is at most ``size`` long, else a window of ``size`` inside it.

    The window holds ``robot +- margin`` and starts as near the previous
    window's start ``prev_lo`` as that allows (NaN: none yet), so that it
    slides with the robot and no further.

    Parameters
    ----------
    lo, hi : (2,) array
        What the grid would cover, m.
    robot : (2,) array
        The robot's position, m.
    margin, size : float
        m.
    prev_lo : (2,) array
        The previous window's low corner, m.

    Returns
    -------
    (lo, hi) : (2,) arrays
        m.
    """
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    for a in (0, 1):
        if not hi[a] - lo[a] > size:
            continue
        # from the previous window (the first: centred on the robot)
        w0 = prev_lo[a] if np.isfinite(prev_lo[a]) else robot[a] - 0.5 * size
        w0 = min(max(w0, robot[a] + margin - size), robot[a] - margin)  # the robot inside
        w0 = min(max(w0, lo[a]), hi[a] - size)  # and nothing but what was seen
        lo[a], hi[a] = w0, w0 + size
    return lo, hi


def free_of(occupied: np.ndarray, grid: Grid) -> np.ndarray:
    """Cells of ``grid`` holding none of the points ``occupied`` (K, 2), m: ``(ny, nx)`` bool."""
    mask = np.ones(grid.shape, dtype=bool)
    occupied = np.asarray(occupied, dtype=float).reshape(-1, 2)
    if len(occupied):
        inside = grid.contains(occupied)
        iy, ix = grid.index_of(occupied[inside])
        mask[iy, ix] = False
    return mask


def auditory_model(
    cfg: LocalizeConfig, speed_of_sound: float, calibration=None
) -> AuditoryModel | None:
    """The auditory model of ``cfg.method`` (None for ``visual-only``).

    ``calibration`` is the paper method's loss-to-angle map (default: the
    built-in one, :func:`nlosloc.likelihood.calibration.default_calibration`).
    """
    if cfg.method == "visual-only":
        return None
    if cfg.method == "direct-only":
        return DirectModel(cfg.sigma_direct, cfg.ray_range_scale)
    if cfg.method == "paper":
        if calibration is None:
            from nlosloc.likelihood.calibration import default_calibration

            calibration = default_calibration()
        return PaperModel(
            calibration,
            cfg.sigma_direct,
            cfg.sigma_reflection,
            cfg.sigma_diffraction,
            cfg.ray_range_scale,
        )
    return PhysicsModel(cfg.physics, speed_of_sound, cfg.sigma_direct, cfg.ray_range_scale)


def sensor_items(session, observations, camera: bool = True) -> list[Scan | EventObservation]:
    """The session's camera frames (with detections) and observed sound events, in time order.

    A frame and an event at the same time: the frame first. ``camera=False``
    leaves the frames out.
    """
    items: list[Scan | EventObservation] = [
        s for s in session.scans if camera and s.detections is not None
    ]
    items += list(observations)
    return sorted(items, key=lambda it: (it.t, isinstance(it, EventObservation)))


class Localizer:
    """The per-item step of the localizer: a camera frame or a sound event in, an estimate out.

    Holds the grid (which grows with what the robot saw), the filter, the map's
    free space and the auditory model's state; :meth:`step` does the paper's
    per-event work (Fig. 2), :func:`localize` is a loop over it.

    Parameters
    ----------
    session : nlosloc.io.Session
        The robot's poses and scans (for the grid, the pose of each frame and
        the camera's range); its audio is not read here (the events come in
        observed, :func:`nlosloc.observe.observe_session`).
    cfg : LocalizeConfig, optional
    calibration : Calibration, optional
        The paper method's loss-to-angle map.
    keep_beliefs : bool
        Keep each event's prior, likelihood and posterior (for figures).
    timer : nlosloc.timing.StageTimer, optional
    model : AuditoryModel, optional
        An auditory model of one's own, in place of ``cfg.method``'s.
    findings : sequence of Finding, optional
        The session checks' findings (:func:`nlosloc.checks.check_session`):
        each event they cover is not ``ok``.
    """

    def __init__(
        self,
        session,
        cfg: LocalizeConfig | None = None,
        calibration=None,
        keep_beliefs: bool = False,
        timer=None,
        model: AuditoryModel | None = None,
        findings=(),
    ):
        self.session = session
        self.cfg = cfg = cfg or LocalizeConfig()
        if model is not None and not isinstance(model, AuditoryModel):
            raise NlosError(f"model: expected an AuditoryModel, got {type(model).__name__}")
        self.model = model or auditory_model(cfg, session.speed_of_sound, calibration)
        self.model_state: object = None
        self.keep_beliefs = keep_beliefs
        self.timer = timer
        self.p_detect = session.p_detect if session.p_detect is not None else cfg.p_detect
        self.events: list[EventResult] = []
        self.findings = list(findings)
        self._viewpoints: list[np.ndarray] = []
        self._growing = _GrowingGrid(session, cfg)
        self._known = np.zeros((0, 2))
        self._started = False

    grid: Grid
    filter: GridFilter

    def _start(self, t: float) -> None:
        self._started = True
        with stage(self.timer, "mapping"):
            # the grid covers what was seen so far plus the margin; the free space is the
            # map as the robot knows it (nothing before the first sound event)
            self.grid = self._growing.at(t)
            free = free_of(self._known, self.grid)
            self.filter = GridFilter(self.grid, speed=self.cfg.speed, free=free)

    def step(self, item: Scan | EventObservation) -> EventResult:
        """Fuse one camera frame (eq. 4) or one sound event (eqs. 5-9) into the belief.

        Items must come in time order. Returns the estimate after the item
        (for a camera frame, ``kind`` is ``camera`` and only ``x``, ``y``,
        ``cov`` are filled in, with the belief's mean and covariance: the modes,
        which a sound event's estimate reports, cost some 20 ms on a 200 x 200
        grid, and a frame comes some ten times a second).
        """
        if not isinstance(item, Scan | EventObservation):
            raise NlosError(
                f"step: expected a camera frame (Scan) or a sound event (EventObservation), "
                f"got {type(item).__name__}"
            )
        if not self._started:
            self._start(item.t)
        if isinstance(item, EventObservation):
            # the grid grows with the map, and about the edge the sound came round; a sound
            # event brings the map as known then
            d = item.diffraction
            if self.cfg.edge_reach > 0 and d is not None and d.point is not None:
                self._growing.cover(d.point, self.cfg.edge_reach)
            free = self._follow_map(item.t, item.occupied)
            # eq. 1: the belief moves on to the event's time
            with stage(self.timer, "filter"):
                self.filter.predict(item.t, free=free)
            return self._sound(item)
        free = self._follow_map(item.t, None)
        with stage(self.timer, "camera predict"):
            self.filter.predict(item.t, free=free)
        return self._camera(item)

    def _follow_map(self, t: float, occupied) -> np.ndarray | None:
        """Grow the grid to time ``t``; the new free space if ``occupied`` changed it, else None."""
        with stage(self.timer, "mapping"):
            g = self._growing.at(t)
            if g.extent != self.grid.extent:
                self.filter.regrid(g, free=free_of(self._known, g), new_cells="typical")
                self.grid = g
            if occupied is None or np.array_equal(occupied, self._known):
                return None
            self._known = occupied
            free = free_of(occupied, self.grid)
            # the map changed; its cells on the grid may not have
            return None if np.array_equal(free, self.filter.free) else free

    def _camera(self, scan: Scan) -> EventResult:
        # eq. 4: detection / no-detection
        with stage(self.timer, "camera likelihood"):
            s = self.session
            loglik = log_camera(
                scan,
                s.sensor_pose(scan),
                s.max_range,
                self.p_detect,
                self.grid.xs,
                self.grid.ys,
                self.cfg.detection_sigma,
                fov=s.camera_fov,
                axis=float(s.camera_mount[5] - s.scan_mount[5]),
            )
        with stage(self.timer, "camera update"):
            if loglik is not None:
                self.filter.update_log(loglik)
        mean, cov = mean_cov(self.filter.belief, self.grid)
        return EventResult(
            t=scan.t,
            kind="camera",
            x=float(mean[0]),
            y=float(mean[1]),
            cov=cov,
            grid=self.grid,
            mean=mean,
        )

    def _sound(self, obs: EventObservation) -> EventResult:
        f = self.filter
        prior = f.belief.copy() if self.keep_beliefs else None
        # eq. 9 (or the physics model): the event's auditory likelihood
        with stage(self.timer, "auditory likelihood"):
            loglik = None
            if self.model is not None:
                loglik, self.model_state = self.model.log_likelihood(
                    obs, self.grid, self.model_state, f.belief
                )
            raw = loglik
            if loglik is not None:
                loglik = self._robust(loglik, obs.origin)
        # eq. 2: posterior = likelihood x prior, normalised; then the estimate
        with stage(self.timer, "filter"):
            report = f.update_log(loglik) if loglik is not None else None
            est = f.estimate()
        # how far to trust it: the belief's spread and credible regions, and the verdict
        with stage(self.timer, "verdict"):
            sigma = sigma_radius(est.point_cov)
            levels = tuple(self.cfg.credible_levels)
            areas = credible_areas(f.belief, self.grid, (*levels, 0.5))
            at = None
            if raw is not None and est.modes and self.grid.contains(est.point[None])[0]:
                iy, ix = self.grid.index_of(est.point[None])
                at = float(raw[iy[0], ix[0]])
            reasons = event_reasons(
                obs,
                est,
                sigma,
                raw,
                at_estimate=at,
                max_range=self.session.max_range,
                area50=areas[-1],
                findings=self.findings,
                downweighted=str(report.reason)
                if report is not None and report.downweighted
                else None,
                cfg=self.cfg.verdict,
            )
        res = EventResult(
            grid=self.grid,
            t=obs.t,
            kind=obs.kind,
            x=float(est.point[0]),
            y=float(est.point[1]),
            cov=est.point_cov,
            modes=list(est.modes),
            entropy=float(est.entropy),
            mean=np.asarray(est.mean, dtype=float),
            observation=obs,
            log_likelihood=loglik if self.keep_beliefs else None,
            prior=prior,
            posterior=f.belief.copy() if self.keep_beliefs else None,
            report=report,
            verdict=Verdict.of(reasons),
            sigma=sigma,
            credible=dict(zip(levels, areas[:-1], strict=True)),
            evidence=evidence(obs),
        )
        self.events.append(res)
        return res

    def _robust(self, loglik: np.ndarray, origin) -> np.ndarray:
        """The event's log-likelihood with the outlier component, discounted for its viewpoint.

        The k-th event within ``cfg.viewpoint_spacing`` of ``origin`` (this one
        counted) weighs ``cfg.temper * k^-cfg.repeat_discount``.
        """
        cfg = self.cfg
        o = np.asarray(origin, dtype=float)
        k = 1 + sum(np.hypot(*(o - v)) < cfg.viewpoint_spacing for v in self._viewpoints)
        self._viewpoints.append(o)
        w = cfg.temper * float(k) ** -cfg.repeat_discount
        return robust_log_likelihood(loglik, cfg.outlier, w)

    def result(self) -> LocalizeResult:
        """Every sound event's estimate so far, and the belief now.

        With ``keep_beliefs``, every kept field is put on the current grid (the
        grid grew with the map).
        """
        if not self._started:
            self._start(self.session.poses[0, 0])
        grid = self.grid
        if self.keep_beliefs:
            for e in self.events:
                was = e.grid if e.grid is not None else grid
                if was.extent != grid.extent:
                    e.prior = regrid(e.prior, was, grid)
                    e.posterior = regrid(e.posterior, was, grid)
                    if e.log_likelihood is not None:
                        ll = e.log_likelihood
                        e.log_likelihood = resample_nearest(ll, was, grid, fill=float(ll.min()))
                e.grid = grid
        return LocalizeResult(
            list(self.events), grid, self.cfg, self.filter.belief.copy(), list(self.findings)
        )


def localize(
    session,
    cfg: LocalizeConfig | None = None,
    calibration=None,
    keep_beliefs=False,
    progress=None,
    timer=None,
    observed=None,
    on_event=None,
    checks: bool = True,
    findings=None,
) -> LocalizeResult:
    """Localize the target through a session: :meth:`Localizer.step` over its frames and events.

    Parameters
    ----------
    session : nlosloc.io.Session
    cfg : LocalizeConfig, optional
    calibration : Calibration, optional
        Loss-to-angle map for the paper method (default: the built-in one).
    keep_beliefs : bool
        Keep each event's prior, likelihood and posterior (for figures).
    progress : callable, optional
        ``progress(done, total)`` per item.
    timer : nlosloc.timing.StageTimer, optional
        Adds the time of each stage: front end, perception, mapping, auditory
        likelihood and filter (predict, update, estimate) per sound event; camera
        predict, likelihood and update per camera frame.
    observed : list of EventObservation, optional
        What :func:`nlosloc.observe.observe_session` made of this session under
        ``cfg.observe``, to reuse: methods compared on one session share their
        front end and perception.
    on_event : callable, optional
        ``on_event(result, belief, grid)`` after each sound event, with its
        :class:`EventResult` and the posterior ``(ny, nx)`` on its grid (the
        bench scores the credible regions with it without keeping them all).
    checks : bool
        Run the session checks (:func:`nlosloc.checks.check_session`) and pass
        their findings to every event's verdict.
    findings : list of Finding, optional
        What the session checks found on this session, to reuse (methods
        compared on one session share them, as they share ``observed``).
        Otherwise the findings also hold what the reader read past and each
        event the front end dropped (:func:`nlosloc.checks.input_findings`).

    Returns
    -------
    LocalizeResult
    """
    cfg = cfg or LocalizeConfig()
    dropped: list = []
    if observed is None:
        observed = observe_session(session, cfg.observe, timer=timer, dropped=dropped)
    if findings is None:
        findings = []
        if checks:
            with stage(timer, "checks"):
                findings = check_session(session, [o.analysis for o in observed])
        findings = findings + input_findings(session, dropped, len(observed))
    loc = Localizer(
        session, cfg, calibration, keep_beliefs=keep_beliefs, timer=timer, findings=findings
    )
    items = sensor_items(session, observed, camera=cfg.method != "direct-only")
    for done, item in enumerate(items, start=1):
        r = loc.step(item)
        if on_event is not None and isinstance(item, EventObservation):
            on_event(r, loc.filter.belief, loc.grid)
        if progress:
            progress(done, len(items))
    return loc.result()
