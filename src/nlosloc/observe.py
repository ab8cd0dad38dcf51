"""What each sound event tells, in the map: arrivals tied to edges and walls, and LOS or NLOS.

For every event found by the auditory front end this module brings in what
the depth camera saw up to that moment (the map accumulated from every scan
so far, and the latest scan's own walls and occluding edges), and

* ties the first arrival to the occluding edge it points at (the diffraction
  point) and every later arrival to the wall its ray meets (the reflection
  point and the wall's orientation), saying so when nothing matches;
* decides LOS or NLOS: the published test (the first arrival is weaker than
  a later one, because diffraction loses more than a specular reflection)
  combined with geometry (the first arrival points at an occluding edge) and
  the camera (a detection in the first arrival's direction means LOS);
* measures the diffraction loss (eq. 5) between the diffracted and the
  strongest reflected arrival.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from nlosloc.angles import wrap_angle
from nlosloc.audio.arrivals import Arrival
from nlosloc.audio.frontend import EventAnalysis, FrontEndConfig, analyse_audio
from nlosloc.audio.spectra import diffraction_loss
from nlosloc.configfile import ConfigError, require_finite, require_positive
from nlosloc.perception import (
    Association,
    OccupancyGrid,
    associate_diffraction,
    associate_reflection,
    occluding_edges,
    perceive,
    robot_to_map,
    scan_segments,
)
from nlosloc.perception.unseen import wall_extensions
from nlosloc.perception.wedge import Wedge
from nlosloc.timing import stage


@dataclass(frozen=True)
class ObserveConfig:
    """Settings of the per-event observation.

    Attributes
    ----------
    frontend : FrontEndConfig
    range_noise : float
        Depth noise assumed by the wall extraction, m.
    edge_tolerance : float
        Largest bearing difference between an arrival and its edge, rad.
    detection_tolerance : float
        A detection this close in bearing to the first arrival makes it LOS, rad.
    detection_window : float
        Camera frames up to this long before the event count, s (none after it:
        the decision uses what the camera had seen when the sound came).
    resolution : float
        Occupancy grid cell, m.
    remap_distance, remap_angle : float
        The map's walls and edges are re-extracted when the robot has moved this
        far (m) or turned this much (rad) since they last were.
    extension_reach : float
        Longest continuation of a wall through space not seen free, m (0: none;
        :func:`~nlosloc.perception.unseen.wall_extensions`).
    """

    frontend: FrontEndConfig = field(default_factory=FrontEndConfig)
    range_noise: float = 0.01
    edge_tolerance: float = np.deg2rad(5.0)
    detection_tolerance: float = np.deg2rad(5.0)
    detection_window: float = 0.5
    resolution: float = 0.05
    remap_distance: float = 0.2
    remap_angle: float = np.deg2rad(10.0)
    extension_reach: float = 12.0

    def __post_init__(self):
        require_positive(self, "range_noise", "edge_tolerance", "detection_tolerance")
        require_positive(self, "resolution", "remap_distance", "remap_angle")
        require_finite(self, "detection_window", "extension_reach")
        if self.extension_reach < 0:
            raise ConfigError(f"extension_reach: must be >= 0, got {self.extension_reach!r}")


@dataclass
class EventObservation:
    """One sound event seen in the map.

    Attributes
    ----------
    analysis : EventAnalysis
        The front end's result (arrivals with robot- and map-frame directions).
    origin : (2,) array
        Array centre in the map frame at the first onset, metres.
    kind : str
        ``los`` or ``nlos``.
    reasons : list of str
        Why (each test's verdict).
    diffraction : Association or None
        The first arrival tied to an edge (NLOS events).
    reflections : list of Association
        Each later arrival tied to a wall, in arrival order.
    walls : list
        Walls known at the event (map and latest scan), map frame.
    edges : list
        Edges known at the event (latest scan's occluding edges, then the map's).
    scan_points : (N, 2) array
        The latest scan's points in the map frame.
    loss_db_hz : float or None
        Diffraction loss of eq. 5 between the first arrival and the strongest
        later one, dB·Hz (no spreading correction).
    loss_db : float or None
        The same as a band average, dB.
    spreading_max_db : float or None
        The largest spherical-spreading difference the geometry allows,
        20 log10((d + c dt) / d) with d the distance to the diffraction point
        and dt the arrival-time difference (the target at the edge); the true
        correction lies between 0 and this.
    detections : (D, 2) array
        Camera detections near the event, map frame.
    occupied : (K, 2) array
        Centres of the cells the map holds occupied when the event is heard (from
        the scans up to it: what the robot knows then), map frame, metres.
    edge : Wedge or None
        The diffraction edge the first arrival is tied to, as seen from
        ``origin`` (None when it is tied to none, or the edge ends no segment).
    seen : bool
        Whether the camera saw a target in the first arrival's direction (in the
        frames up to the event).
    extensions : list of Segment
        The walls' lines continued through space the map has not seen free when
        the event is heard (:func:`~nlosloc.perception.unseen.wall_extensions`):
        where a wall may go on beyond the camera's view.
    """

    analysis: EventAnalysis
    origin: np.ndarray
    kind: str
    reasons: list[str]
    diffraction: Association | None
    reflections: list[Association]
    walls: list
    edges: list
    scan_points: np.ndarray
    loss_db_hz: float | None
    loss_db: float | None
    spreading_max_db: float | None
    detections: np.ndarray
    occupied: np.ndarray
    edge: Wedge | None
    seen: bool = False
    extensions: list = field(default_factory=list)

    @property
    def t(self) -> float:
        """Session time of the first arrival, s."""
        return self.analysis.t


def array_centre(session, pose) -> np.ndarray:
    """Map-frame position of the array centre for a robot pose ``[x, y, yaw]``."""
    return robot_to_map(np.mean(session.array[:, :2], axis=0)[None, :], pose)[0]


def observe_session(
    session,
    cfg: ObserveConfig | None = None,
    progress=None,
    occupancy=None,
    timer=None,
    dropped=None,
):
    """Run the front end and tie every event to the perceived map.

    Parameters
    ----------
    session : nlosloc.io.Session
    cfg : ObserveConfig, optional
    progress : callable, optional
        ``progress(done, total)`` per event.
    occupancy : OccupancyGrid, optional
        A map to accumulate the scans into; given, it ends holding every scan
        of the session (so the caller need not build it again).
    timer : nlosloc.timing.StageTimer, optional
        Adds the time of the front end's stages and of perception.
    dropped : list, optional
        Gets ``(t, reason)`` of every detected event without arrivals
        (:func:`~nlosloc.audio.frontend.analyse_audio`).

    Returns
    -------
    list of EventObservation
    """
    cfg = cfg or ObserveConfig()
    analyses = analyse_audio(session, cfg.frontend, timer=timer, dropped=dropped)
    grid = OccupancyGrid(resolution=cfg.resolution) if occupancy is None else occupancy
    scans = sorted(session.scans, key=lambda s: s.t)
    t_lo, t_hi = session.poses[0, 0], session.poses[-1, 0]
    scans = [s for s in scans if t_lo <= s.t <= t_hi]
    # the scans with a depth profile to map and perceive (a frame may carry detections alone)
    depth = [s for s in scans if len(s.ranges) >= 2]
    nxt = 0
    out = []
    # the map's walls and edges are re-extracted only once the robot has moved or turned
    # (a static robot's map does not change between events)
    perceived, perceived_at = None, None
    for k, an in enumerate(analyses):
        with stage(timer, "mapping"):
            # every scan up to the event goes into the map (a per-frame cost)
            while nxt < len(depth) and depth[nxt].t <= an.t:
                grid.update(depth[nxt], session.sensor_pose(depth[nxt]), session.max_range)
                nxt += 1
        with stage(timer, "perception"):
            latest = depth[nxt - 1] if nxt > 0 else (depth[0] if depth else None)
            if latest is not None and (
                perceived is None or _moved(perceived_at, session.sensor_pose(latest), cfg)
            ):
                perceived = perceive(grid, range_noise=cfg.range_noise)
                perceived_at = session.sensor_pose(latest)
            occupied = grid.occupied_points(0.7)
            ob = _observe_event(session, an, perceived, latest, scans, occupied, cfg)
            if ob.walls and cfg.extension_reach > 0:
                ext = wall_extensions(ob.walls, grid, cfg.extension_reach)
                ob = dataclasses.replace(ob, extensions=ext)
        out.append(ob)
        if progress:
            progress(k + 1, len(analyses))
    if occupancy is not None:
        with stage(timer, "mapping"):
            for sc in depth[nxt:]:
                grid.update(sc, session.sensor_pose(sc), session.max_range)
    return out


def _moved(before, now, cfg: ObserveConfig) -> bool:
    """Whether the robot moved or turned enough since ``before`` to re-read the map."""
    step = float(np.hypot(*(np.asarray(now[:2]) - before[:2])))
    turn = abs(float(wrap_angle(now[2] - before[2])))
    return step > cfg.remap_distance or turn > cfg.remap_angle


def _observe_event(
    session, an: EventAnalysis, perceived, latest, scans, occupied, cfg: ObserveConfig
) -> EventObservation:
    origin = array_centre(session, an.pose)
    walls, edges, pts = [], [], np.zeros((0, 2))
    if latest is not None:
        map_walls, map_edges = perceived.walls, perceived.edges
        pose_s = session.sensor_pose(latest)
        sp, segs = scan_segments(latest, pose_s, range_noise=cfg.range_noise)
        pts = sp.map
        scan_edges = occluding_edges(
            latest, pose_s, segs, max_range=session.max_range, range_noise=cfg.range_noise
        )
        # the scan's segments (first: its edges index them), and the map's walls that the
        # scan does not hold or holds only in part (the map keeps the parts of a wall seen
        # before, which still block and reflect)
        walls = list(segs) + [
            w
            for w in map_walls
            if not any(_held(w, [s]) and w.length <= s.length + 0.05 for s in segs)
        ]
        edges = list(scan_edges) + list(map_edges)
    dets = _detections_near(session, scans, an.t, cfg.detection_window)

    first = an.first
    diffraction = None
    reasons = []
    if first is not None:
        diffraction = associate_diffraction(
            origin, first.azimuth_map, edges, tolerance=cfg.edge_tolerance
        )
    reflections = [associate_reflection(origin, a.azimuth_map, walls) for a in an.arrivals[1:]]

    seen = _seen_in_direction(origin, first, dets, cfg.detection_tolerance)
    published = an.published_nlos_test()
    edge = diffraction is not None and diffraction.matched
    reasons.append(
        {
            True: "first arrival weaker than a later one",
            False: "first arrival strongest",
            None: "a single arrival",
        }[published]
    )
    reasons.append(
        "first arrival points at an occluding edge"
        if edge
        else (diffraction.reason if diffraction is not None else "no arrival")
    )
    if seen:
        reasons.append("the camera sees a target in the first arrival's direction")
        kind = "los"
    elif edge or published:
        kind = "nlos"
    else:
        kind = "los"

    wedge = None
    if diffraction is not None and diffraction.index is not None and diffraction.matched:
        wedge = edges[diffraction.index].wedge(origin, walls)
    loss = loss_mean = spread = None
    later = an.strongest_later()
    if kind == "nlos" and first is not None and later is not None:
        loss = diffraction_loss(first, later)
        loss_mean = diffraction_loss(first, later, mean=True)
        if diffraction is not None and diffraction.point is not None:
            d = float(np.hypot(*(diffraction.point - origin)))
            dt = later.onset - first.onset
            spread = float(20 * np.log10((d + session.speed_of_sound * dt) / d))
    return EventObservation(
        analysis=an,
        origin=origin,
        kind=kind,
        reasons=reasons,
        diffraction=diffraction,
        reflections=reflections,
        walls=walls,
        edges=edges,
        scan_points=pts,
        loss_db_hz=loss,
        loss_db=loss_mean,
        spreading_max_db=spread,
        detections=dets,
        occupied=occupied,
        edge=wedge,
        seen=bool(seen),
    )


def _held(wall, segments, tol: float = 0.05) -> bool:
    """Whether ``wall`` lies along one of ``segments`` (same line within ``tol`` m, overlapping)."""
    for s in segments:
        if (
            abs(float(s.normal @ (wall.p0 - s.p0))) > tol
            or abs(float(s.normal @ (wall.p1 - s.p0))) > tol
        ):
            continue
        u0 = float((wall.p0 - s.p0) @ s.direction)
        u1 = float((wall.p1 - s.p0) @ s.direction)
        if max(u0, u1) > 0 and min(u0, u1) < s.length:
            return True
    return False


def _detections_near(session, scans, t: float, window: float) -> np.ndarray:
    """Camera detections of the frames in ``[t - window, t]``, in the map frame ``(D, 2)``."""
    out = []
    for s in scans:
        if t - window <= s.t <= t and s.detections is not None and len(s.detections):
            out.append(robot_to_map(s.detections, session.sensor_pose(s)))
    return np.vstack(out) if out else np.zeros((0, 2))


def _seen_in_direction(origin, first: Arrival | None, dets: np.ndarray, tol: float) -> bool:
    """Whether a detection lies within ``tol`` of the first arrival's bearing."""
    if first is None or len(dets) == 0:
        return False
    v = dets - origin
    bearing = np.arctan2(v[:, 1], v[:, 0])
    return bool(np.any(np.abs(wrap_angle(bearing - first.azimuth_map)) <= tol))
