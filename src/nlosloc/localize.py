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

from nlosloc.errors import NlosError
from nlosloc.filter import Grid, GridFilter, regrid, resample_nearest
from nlosloc.likelihood.paper import log_diffraction, log_direct, log_reflection
from nlosloc.likelihood.physics import PhysicsConfig, log_physics
from nlosloc.likelihood.visual import log_camera
from nlosloc.observe import EventObservation, ObserveConfig, observe_session
from nlosloc.timing import stage

RESULT_FORMAT = "nlosloc-result/1"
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
        Largest grid side, m.
    speed : float
        Typical target speed for the random-walk motion model, m/s.
    sigma_direct : float
        Direction uncertainty of a direct (LOS) arrival, rad.
    sigma_reflection : float
        Direction uncertainty of the mirrored reflection ray, rad.
    sigma_diffraction : float
        Least direction uncertainty of the diffraction ray (paper method), rad.
    range_scale : float
        Half-normal range prior along rays, m.
    detection_sigma : float
        Standard deviation of a camera detection, m.
    p_detect : float
        Probability of detection when the session does not give it.
    observe : ObserveConfig
    physics : PhysicsConfig
    """

    method: str = "physics"
    resolution: float = 0.05
    margin: float = 4.0
    max_extent: float = 24.0
    speed: float = 0.05
    sigma_direct: float = np.deg2rad(2.0)
    sigma_reflection: float = np.deg2rad(3.0)
    sigma_diffraction: float = np.deg2rad(6.0)
    range_scale: float = 5.0
    detection_sigma: float = 0.1
    p_detect: float = 0.9
    observe: ObserveConfig = field(default_factory=ObserveConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)

    def __post_init__(self):
        if self.method not in METHODS:
            raise NlosError(f"method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if not self.resolution > 0 or not self.speed >= 0:
            raise NlosError("resolution must be > 0 and speed >= 0")


@dataclass
class EventResult:
    """The estimate after one sound event (one entry of ``nlosloc-result/1``)."""

    t: float
    kind: str
    x: float
    y: float
    cov: np.ndarray
    modes: list = field(default_factory=list)
    entropy: float = float("nan")
    observation: EventObservation | None = None
    log_likelihood: np.ndarray | None = None
    prior: np.ndarray | None = None
    posterior: np.ndarray | None = None
    report: object = None
    grid: Grid | None = None

    def to_json(self) -> dict:
        """The spec's entry plus our extra keys (readers ignore those they do not know)."""
        out = {
            "t": float(self.t),
            "kind": self.kind,
            "x": float(self.x),
            "y": float(self.y),
            "cov": np.asarray(self.cov, dtype=float).tolist(),
            "entropy": float(self.entropy),
            "modes": [
                {"x": float(m.position[0]), "y": float(m.position[1]), "mass": float(m.mass)}
                for m in self.modes
            ],
        }
        if self.report is not None and getattr(self.report, "downweighted", False):
            out["downweighted"] = str(self.report.reason)
        return out


@dataclass
class LocalizeResult:
    """All estimates of a session, and the grid they live on."""

    events: list[EventResult]
    grid: Grid
    config: LocalizeConfig
    final_belief: np.ndarray

    def to_json(self) -> dict:
        """``nlosloc-result/1``."""
        return {
            "format": RESULT_FORMAT,
            "method": self.config.method,
            "events": [e.to_json() for e in self.events],
        }

    def write(self, path) -> None:
        """Write ``nlosloc-result/1`` JSON."""
        with open(path, "w") as fh:
            json.dump(self.to_json(), fh, indent=2)


def errors_against_truth(result: LocalizeResult, truth: np.ndarray, window: float = 0.1):
    """Distance of each event's estimate from the truth it belongs to, m.

    An event (timed at its first arrival) belongs to the last truth row
    emitted at most ``window`` s before it; an event with none gets NaN.
    """
    out = []
    for e in result.events:
        i = np.flatnonzero((truth[:, 0] <= e.t) & (truth[:, 0] >= e.t - window))
        out.append(
            float(np.hypot(e.x - truth[i[-1], 1], e.y - truth[i[-1], 2]))
            if len(i)
            else float("nan")
        )
    return out


def seen_points(session) -> list[tuple[float, np.ndarray]]:
    """What the session saw, in time order: ``(t, points (N, 2))`` of poses and scan hits, m."""
    out = [(float(t), session.poses[i : i + 1, 1:3]) for i, t in enumerate(session.poses[:, 0])]
    for s in session.scans:
        pose = session.pose_at(s.t)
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
    """The grid over what was seen up to a time plus the margin, within the session's grid.

    On the session grid's lattice, so that growing moves whole cells.
    """

    def __init__(self, session, cfg: LocalizeConfig):
        self.seen = seen_points(session)
        self.full = session_grid(session, cfg, self.seen)
        self.margin = cfg.margin
        self.resolution = cfg.resolution
        self.k = 0
        self.lo = np.full(2, np.inf)
        self.hi = np.full(2, -np.inf)

    def at(self, t: float) -> Grid:
        """The grid at time ``t`` (never smaller than at an earlier time)."""
        while self.k < len(self.seen) and (self.seen[self.k][0] <= t or np.isinf(self.lo[0])):
            xy = self.seen[self.k][1]
            if len(xy):
                self.lo = np.minimum(self.lo, xy.min(axis=0))
                self.hi = np.maximum(self.hi, xy.max(axis=0))
            self.k += 1
        x0, x1, y0, y1 = self.full.extent
        lo = np.maximum(self.lo - self.margin, [x0, y0])
        hi = np.minimum(self.hi + self.margin, [x1, y1])
        return Grid.covering(
            (lo[0], hi[0], lo[1], hi[1]), self.resolution, 0.0, anchor=self.full.corner
        )


def free_of(occupied: np.ndarray, grid: Grid) -> np.ndarray:
    """Cells of ``grid`` holding none of the points ``occupied`` (K, 2), m: ``(ny, nx)`` bool."""
    mask = np.ones(grid.shape, dtype=bool)
    occupied = np.asarray(occupied, dtype=float).reshape(-1, 2)
    if len(occupied):
        inside = grid.contains(occupied)
        iy, ix = grid.index_of(occupied[inside])
        mask[iy, ix] = False
    return mask


def _corner_weight(w: float, each: dict, prior: np.ndarray, cfg: LocalizeConfig) -> float:
    """The corner hypothesis' weight after an event: Bayes' rule on each one's evidence.

    The evidence of a hypothesis is the prior belief's mean of its likelihood
    (with the floor); the weight is kept within [0.05, 0.95], so that an early
    event cannot settle what the edge is for good.
    """
    floor = cfg.physics.floor
    ev = {k: float((prior * (floor + (1.0 - floor) * v)).sum()) for k, v in each.items()}
    thin, corner = ev[round(2 * np.pi, 6)], ev[round(1.5 * np.pi, 6)]
    den = w * corner + (1.0 - w) * thin
    return float(np.clip(w * corner / den, 0.05, 0.95)) if den > 0 else w


def auditory_log_likelihood(
    obs: EventObservation,
    grid: Grid,
    calibration,
    c: float,
    cfg: LocalizeConfig,
    corner_weight: float = 0.5,
    parts: list | None = None,
) -> np.ndarray | None:
    """The event's auditory log-likelihood over the grid (eq. 9 or the physics model).

    Returns None when the event gives nothing to locate with (no arrival; an
    NLOS event whose edge was not perceived). For the physics model,
    ``corner_weight`` is the weight of the corner hypothesis of an edge seen
    from one side, and the likelihood under each hypothesis alone is appended
    to ``parts`` (a dict, see :func:`nlosloc.likelihood.physics.log_physics`).
    """
    an = obs.analysis
    if an.first is None:
        return None
    xs, ys = grid.xs, grid.ys
    if obs.kind == "los" or cfg.method == "direct-only":
        return log_direct(
            xs, ys, obs.origin, an.first.azimuth_map, cfg.sigma_direct, cfg.range_scale
        )
    edge = obs.edge
    if edge is None:
        return None
    if cfg.method == "physics":
        first = max(an.first.peak, 1e-30)
        later = [
            (a.onset, a.azimuth_map, 20 * np.log10(max(a.peak, 1e-30) / first))
            for a in an.arrivals[1:]
        ]
        loglik, each = log_physics(
            xs,
            ys,
            obs.origin,
            edge,
            obs.walls,
            an.first.onset,
            later,
            obs.loss_db,
            an.band,
            c,
            cfg.physics,
            corner_weight=corner_weight,
            parts=True,
        )
        if parts is not None:
            parts.append(each)
        return loglik
    # the published method: eq. 9 = diffraction (eqs. 5-6) x reflection (eqs. 7-8)
    total = np.zeros(grid.shape)
    if obs.loss_db is not None:
        nlos = float(calibration.angle(obs.loss_db))
        sigma = max(cfg.sigma_diffraction, float(calibration.angle_std(obs.loss_db, 3.0)))
        total += log_diffraction(
            xs, ys, obs.origin, edge.point, edge.side, nlos, sigma, cfg.range_scale
        )
    later = an.strongest_later()
    if later is not None:
        i = an.arrivals.index(later) - 1
        r = obs.reflections[i]
        if r.matched:
            total += log_reflection(
                xs,
                ys,
                obs.origin,
                r.point,
                r.wall_orientation,
                cfg.sigma_reflection,
                cfg.range_scale,
            )
    return total


def localize(
    session,
    cfg: LocalizeConfig | None = None,
    calibration=None,
    keep_beliefs=False,
    progress=None,
    timer=None,
    observed=None,
) -> LocalizeResult:
    """Localize the target through a session.

    Parameters
    ----------
    session : nlosloc.io.Session
    cfg : LocalizeConfig, optional
    calibration : Calibration, optional
        Loss-to-angle map for the paper method (default: the built-in one).
    keep_beliefs : bool
        Keep each event's prior, likelihood and posterior (for figures).
    progress : callable, optional
    timer : nlosloc.timing.StageTimer, optional
        Adds the time of each stage: front end, perception, mapping, auditory
        likelihood and filter (predict, update, estimate) per sound event; camera
        predict, likelihood and update per camera frame.
    observed : list of EventObservation, optional
        What :func:`nlosloc.observe.observe_session` made of this session under
        ``cfg.observe``, to reuse: methods compared on one session share their
        front end and perception.

    Returns
    -------
    LocalizeResult
    """
    cfg = cfg or LocalizeConfig()
    if calibration is None and cfg.method == "paper":
        from nlosloc.likelihood.calibration import default_calibration

        calibration = default_calibration()
    # each event keeps what the map held occupied then (the free space the filter uses from
    # that event on)
    if observed is None:
        observations = observe_session(session, cfg.observe, timer=timer)
    else:
        observations = observed
    camera = cfg.method != "direct-only"
    items = [(s.t, 0, s) for s in session.scans if camera and s.detections is not None]
    items += [(o.t, 1, o) for o in observations]
    items.sort(key=lambda x: (x[0], x[1]))
    with stage(timer, "mapping"):
        # the grid covers what was seen so far plus the margin, and grows with the map
        growing = _GrowingGrid(session, cfg)
        grid = growing.at(items[0][0] if items else session.poses[0, 0])
        # the free space is the map as the robot knows it: what the scans up to the latest
        # sound event hold occupied (nothing before the first)
        known = np.zeros((0, 2))
        filt = GridFilter(grid, speed=cfg.speed, free=free_of(known, grid))
    p_detect = session.p_detect if session.p_detect is not None else cfg.p_detect
    # per edge (on a 25 cm lattice): the weight of its being a corner rather than a thin end
    corner = {}
    results = []
    for done, (t, kind, item) in enumerate(items, start=1):
        with stage(timer, "mapping"):
            g = growing.at(t)
            if g.extent != grid.extent:
                filt.regrid(g, free=free_of(known, g), new_cells="typical")
                grid = g
            free = None
            if kind == 1 and not np.array_equal(item.occupied, known):
                known = item.occupied
                free = free_of(known, grid)
                if np.array_equal(free, filt.free):
                    free = None  # the map changed, its cells on the grid did not
        # eq. 1: the belief moves on to the observation's time
        with stage(timer, "filter" if kind == 1 else "camera predict"):
            filt.predict(t, free=free)
        if kind == 0:
            # eq. 4: detection / no-detection
            with stage(timer, "camera likelihood"):
                loglik = log_camera(
                    item,
                    session.pose_at(t),
                    session.max_range,
                    p_detect,
                    grid.xs,
                    grid.ys,
                    cfg.detection_sigma,
                )
            with stage(timer, "camera update"):
                if loglik is not None:
                    filt.update_log(loglik)
            continue
        prior = filt.belief.copy() if keep_beliefs else None
        # eq. 9 (or the physics model): the event's auditory likelihood
        with stage(timer, "auditory likelihood"):
            d = item.diffraction
            key = tuple(np.round(d.point / 0.25).astype(int)) if d and d.matched else None
            each = []
            loglik = (
                None
                if cfg.method == "visual-only"
                else auditory_log_likelihood(
                    item,
                    grid,
                    calibration,
                    session.speed_of_sound,
                    cfg,
                    corner_weight=corner.get(key, 0.5),
                    parts=each,
                )
            )
            if each and len(each[0]) == 2:
                corner[key] = _corner_weight(corner.get(key, 0.5), each[0], filt.belief, cfg)
        with stage(timer, "filter"):
            report = filt.update_log(loglik) if loglik is not None else None
            est = filt.estimate()
        results.append(
            EventResult(
                grid=grid,
                t=item.t,
                kind=item.kind,
                x=float(est.mean[0]),
                y=float(est.mean[1]),
                cov=est.cov,
                modes=list(est.modes),
                entropy=float(est.entropy),
                observation=item,
                log_likelihood=loglik if keep_beliefs else None,
                prior=prior,
                posterior=filt.belief.copy() if keep_beliefs else None,
                report=report,
            )
        )
        if progress:
            progress(done, len(items))
    if keep_beliefs:
        # every kept field on the final grid (the grid grew with the map)
        for e in results:
            if e.grid.extent != grid.extent:
                e.prior = regrid(e.prior, e.grid, grid)
                e.posterior = regrid(e.posterior, e.grid, grid)
                if e.log_likelihood is not None:
                    ll = e.log_likelihood
                    e.log_likelihood = resample_nearest(ll, e.grid, grid, fill=float(ll.min()))
            e.grid = grid
    return LocalizeResult(results, grid, cfg, filt.belief.copy())
