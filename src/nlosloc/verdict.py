"""Per event, a verdict on the estimate: ``ok``, ``uncertain`` or ``abstain``, and why.

A confident wrong answer is worse than "I can't tell" (issue 14). Each test
below looks at what the event's estimate stands on - the arrivals, the map the
robot had perceived, the belief after the update, the session's checks - and
names what is missing or contradicted. Any reason makes the event
``uncertain``; a reason that leaves the estimate standing on nothing the sensors
measured (no scan, no arrival, the corner beyond the camera's range, a belief
spread over metres, an input the checks are sure is wrong) makes it
``abstain``: the point is still reported, but is not to be acted on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nlosloc.angles import wrap_angle
from nlosloc.configfile import ConfigError
from nlosloc.sim.geometry import ray_cast

STATUSES = ("ok", "uncertain", "abstain")


@dataclass(frozen=True)
class VerdictConfig:
    """Thresholds of the verdict.

    Attributes
    ----------
    min_mode_mass : float
        The heaviest mode holding less of the belief than this: several modes.
    uncertain_sigma : float
        1-sigma radius (:func:`nlosloc.filter.sigma_radius`) above which the
        event is uncertain, m.
    abstain_radius : float
        The event abstains when the belief's 50 % HPD region is as large as a
        disc of this radius, m (its area over pi, square-rooted): even the
        denser half of the belief holds no place in particular. (Not the
        1-sigma radius nor the 90 % region: the outlier component and the
        unseen ground far away hold some 10 % of the belief, which makes those
        large while the belief's core is tight.)
    flat_likelihood : float
        The auditory log-likelihood's spread (its maximum minus its median over
        the grid) below which it tells nothing of where the target is, nats.
    detection_conflict : float
        The camera reports targets near the event, the nearest this far off the
        first arrival's bearing, rad: the detection is false, or of someone
        else, and the caller is out of view (a detection of the caller lies
        along its direct sound; the observation calls it seen within 5 deg).
    direct_conflict : float
        A line-of-sight event whose estimate lies this far off the direct
        sound's bearing, rad: the belief follows something the sound
        contradicts (another detection).
    unheard : float
        The event's own auditory log-likelihood at the estimate this far below
        its best over the grid, nats (log 100: under 1 %): the belief rests on
        earlier evidence the sound contradicts.
    detection_spread : float
        The camera's detections near the event lying this far apart, m: more
        than one target in view (a moving caller covers under 1 m in the 0.5 s
        window), and the sound's direction alone may not tell which called.
    """

    min_mode_mass: float = 0.7
    uncertain_sigma: float = 1.0
    abstain_radius: float = 2.0
    flat_likelihood: float = 1.0
    detection_conflict: float = float(np.deg2rad(7.0))
    direct_conflict: float = float(np.deg2rad(6.0))
    detection_spread: float = 1.0
    unheard: float = float(np.log(100.0))

    def __post_init__(self):
        if not 0 < self.min_mode_mass <= 1:
            raise ConfigError(f"min_mode_mass: expected (0, 1], got {self.min_mode_mass!r}")
        if not 0 < self.uncertain_sigma < np.inf or not 0 < self.abstain_radius < np.inf:
            raise ConfigError("uncertain_sigma and abstain_radius: expected finite, > 0 m")
        if not 0 <= self.flat_likelihood < np.inf:
            raise ConfigError(f"flat_likelihood: expected >= 0, got {self.flat_likelihood!r}")
        for name in ("detection_conflict", "direct_conflict"):
            v = getattr(self, name)
            if not 0 < v <= np.pi:
                raise ConfigError(f"{name}: expected (0, pi] rad, got {v!r}")
        if not 0 < self.unheard < np.inf:
            raise ConfigError(f"unheard: expected > 0 nats, got {self.unheard!r}")
        if not 0 < self.detection_spread < np.inf:
            raise ConfigError(f"detection_spread: expected > 0 m, got {self.detection_spread!r}")


@dataclass(frozen=True)
class Reason:
    """One reason of a verdict: a stable ``code``, a line for a person, and its weight."""

    code: str
    text: str
    abstain: bool = False

    def to_json(self) -> dict:
        """``{"code", "text"}``."""
        return {"code": self.code, "text": self.text}


@dataclass(frozen=True)
class Verdict:
    """``status`` (one of :data:`STATUSES`) and the ``reasons`` behind it."""

    status: str
    reasons: tuple[Reason, ...] = ()

    @classmethod
    def of(cls, reasons) -> Verdict:
        """``abstain`` if a reason says so, else ``uncertain`` if there is one, else ``ok``."""
        reasons = tuple(reasons)
        status = "abstain" if any(r.abstain for r in reasons) else "uncertain" if reasons else "ok"
        return cls(status, reasons)

    def line(self) -> str:
        """The verdict in one line: ``uncertain: multimodal (...); no-edge (...)``."""
        if not self.reasons:
            return self.status
        return f"{self.status}: " + "; ".join(f"{r.code} ({r.text})" for r in self.reasons)


def ray_hit(origin, bearing: float, walls) -> float:
    """Distance along the ray ``origin + t (cos b, sin b)`` to the first wall, m (inf: none).

    Either face counts (a wall blocks the camera's view from both sides):
    :func:`nlosloc.sim.geometry.ray_cast` over the walls' ends.
    """
    if not walls:
        return float("inf")
    a = np.array([np.asarray(w.p0, float) for w in walls])
    b = np.array([np.asarray(w.p1, float) for w in walls])
    return float(ray_cast(np.asarray(origin, float), [bearing], a, b)[0])


def event_reasons(
    obs,
    estimate,
    sigma: float,
    loglik,
    *,
    max_range: float,
    area50: float = 0.0,
    findings=(),
    downweighted: str | None = None,
    cfg: VerdictConfig | None = None,
    at_estimate: float | None = None,
) -> list[Reason]:
    """Every reason to doubt one event's estimate.

    Parameters
    ----------
    obs : EventObservation
    estimate : nlosloc.filter.Estimate
        The belief's estimates after the event.
    sigma : float
        Its 1-sigma radius, m.
    loglik : (ny, nx) array or None
        The event's auditory log-likelihood (None: the model gave none).
    max_range : float
        The depth camera's range, m.
    area50 : float
        Area of the belief's 50 % HPD region, m^2.
    findings : sequence of nlosloc.checks.Finding
        The session checks' findings (those covering the event's time count).
    downweighted : str, optional
        Why the filter down-weighted the event's likelihood, if it did.
    cfg : VerdictConfig, optional
    at_estimate : float, optional
        ``loglik`` at the estimate's cell, nats.
    """
    cfg = cfg or VerdictConfig()
    out = []
    an = obs.analysis
    first = an.first
    depth = len(obs.scan_points) > 0 or bool(obs.walls)
    if first is None:
        out.append(Reason("no-arrival", "the front end found no first arrival", True))
    if not depth:
        out.append(
            Reason(
                "no-scan",
                "no depth scan before the event: no wall or edge to explain the arrivals",
                not obs.seen,
            )
        )
    tied = obs.diffraction is not None and obs.diffraction.matched
    if first is not None and depth and not obs.seen and not tied:
        hit = ray_hit(obs.origin, first.azimuth_map, obs.walls)
        if hit > max_range:
            out.append(
                Reason(
                    "edge-beyond-range",
                    f"the first arrival ({np.rad2deg(first.azimuth_map):.0f} deg) points at no "
                    f"edge and no wall within the camera's {max_range:g} m",
                    True,
                )
            )
        elif not obs.edges:
            out.append(Reason("no-edge", "no occluding edge perceived"))
        elif obs.kind != "los":
            # a wall in view and edges perceived, yet the first arrival is tied to none: it
            # came by no path the map shows (a mirrored array, a second source, a map error)
            out.append(
                Reason(
                    "untied-first",
                    f"the first arrival ({np.rad2deg(first.azimuth_map):.0f} deg) meets a wall "
                    f"in view {hit:.1f} m off and passes no perceived edge",
                )
            )
    dets = np.asarray(obs.detections, dtype=float).reshape(-1, 2)
    if first is not None and len(dets) and not obs.seen:
        v = dets - np.asarray(obs.origin, dtype=float)
        off = np.abs(wrap_angle(np.arctan2(v[:, 1], v[:, 0]) - first.azimuth_map))
        k = int(np.argmin(off))
        if off[k] > cfg.detection_conflict:
            out.append(
                Reason(
                    "detection-elsewhere",
                    f"the camera reports a target at ({dets[k, 0]:.1f}, {dets[k, 1]:.1f}) m, "
                    f"{np.rad2deg(off[k]):.0f} deg off the sound's first arrival: a false "
                    "detection or someone else; the caller is out of view",
                )
            )
    if len(dets) > 1:
        apart = float(np.max(np.linalg.norm(dets[:, None] - dets[None], axis=-1)))
        if apart > cfg.detection_spread:
            out.append(
                Reason(
                    "several-detections",
                    f"the camera reports targets {apart:.1f} m apart near the event: more than "
                    "one in view, which called the sound's direction may not tell",
                )
            )
    if first is not None and obs.kind == "los" and estimate.modes:
        v = np.asarray(estimate.modes[0].estimate, dtype=float) - np.asarray(obs.origin, float)
        off = abs(float(wrap_angle(np.arctan2(v[1], v[0]) - first.azimuth_map)))
        if off > cfg.direct_conflict and np.hypot(*v) > 0.3:
            out.append(
                Reason(
                    "estimate-off-sound",
                    f"a line-of-sight event whose estimate lies {np.rad2deg(off):.0f} deg off "
                    "its direct sound: the belief follows something the sound contradicts",
                )
            )
    if obs.seen and an.published_nlos_test():
        out.append(
            Reason(
                "los-nlos-disagree",
                "the camera sees the target in the first arrival's direction, yet a later "
                "arrival is stronger",
            )
        )
    if obs.kind == "nlos" and len(an.arrivals) < 2:
        out.append(Reason("few-arrivals", "an NLOS event with a single arrival: no loss measured"))
    if loglik is not None and first is not None:
        spread = float(np.max(loglik) - np.median(loglik))
        if spread < cfg.flat_likelihood:
            out.append(
                Reason(
                    "unexplained-first",
                    f"no hypothesis explains the arrivals (likelihood spread {spread:.2f} nats)",
                )
            )
    if loglik is not None and at_estimate is not None:
        gap = float(np.max(loglik)) - at_estimate
        if gap > cfg.unheard:
            out.append(
                Reason(
                    "unheard",
                    f"the event's own sound puts the estimate {gap:.1f} nats below its best "
                    "place: the belief rests on earlier evidence the sound contradicts",
                )
            )
    if downweighted:
        out.append(Reason("downweighted", f"the filter down-weighted the event: {downweighted}"))
    modes = estimate.modes
    if modes and modes[0].mass < cfg.min_mode_mass:
        out.append(
            Reason(
                "multimodal",
                f"{len(modes)} modes, the heaviest holds {modes[0].mass:.2f} of the belief",
            )
        )
    r50 = float(np.sqrt(area50 / np.pi))
    if sigma > cfg.uncertain_sigma or r50 > cfg.abstain_radius:
        out.append(
            Reason(
                "broad",
                f"1-sigma radius {sigma:.2f} m, 50 % region as large as a disc of {r50:.2f} m",
                r50 > cfg.abstain_radius,
            )
        )
    for f in findings:
        if f.covers(obs.t):
            out.append(Reason(f.code, f.message, f.sure))
    return out


def _deg(a: float) -> float:
    return float(np.rad2deg(a))


def evidence(obs) -> dict:
    """What an event's estimate stands on, for ``result.json``.

    ``first_arrival`` (onset s, map-frame azimuth deg, SNR dB, ``path``:
    ``direct`` / ``diffraction`` / ``unknown``), ``diffraction_point`` (m, map
    frame, or None), ``reflections`` (per later arrival: onset, azimuth, the
    point on the wall it mirrors off and the wall's ends, or None), the NLOS
    tests' verdicts and the measured loss (dB).
    """
    an = obs.analysis
    first = an.first
    tied = obs.diffraction is not None and obs.diffraction.matched
    path = "direct" if obs.kind == "los" else "diffraction" if tied else "unknown"
    out: dict = {
        "first_arrival": None
        if first is None
        else {
            "onset": float(first.onset),
            "azimuth_deg": _deg(first.azimuth_map),
            "snr_db": float(first.snr_db),
            "path": path,
        },
        "diffraction_point": obs.diffraction.point.tolist() if tied else None,
        "reflections": [],
        "tests": {
            "level": an.published_nlos_test(),
            "edge": bool(tied),
            "camera": bool(obs.seen),
        },
        "loss_db": None if obs.loss_db is None else float(obs.loss_db),
    }
    for a, r in zip(an.arrivals[1:], obs.reflections, strict=True):
        wall = None
        if r.matched and r.index is not None:
            w = obs.walls[r.index]
            wall = [np.asarray(w.p0, float).tolist(), np.asarray(w.p1, float).tolist()]
        out["reflections"].append(
            {
                "onset": float(a.onset),
                "azimuth_deg": _deg(a.azimuth_map),
                "point": r.point.tolist() if r.matched else None,
                "wall": wall,
            }
        )
    return out
