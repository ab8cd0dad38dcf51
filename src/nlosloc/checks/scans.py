"""Poses against scans: the poses' motion between two frames should carry one scan onto the other.

Two depth scans some ``gap`` seconds apart see the same walls. The relative
pose the session gives, ``T = P_a^-1 P_b`` (robot frame b into robot frame a),
should carry scan b's points onto scan a's up to the depth noise. Where it
does not, but a rigid transform found by scan matching does, the poses
contradict the scans: a wrong frame (a camera-optical pose read as the robot's),
a yaw of the wrong sign, a clock offset. Scan matching is trimmed ICP
(point to point, Besl & McKay, IEEE PAMI 14(2), 1992; each step's rotation by
SVD, Arun, Huang & Blostein, IEEE PAMI 9(5), 1987; the worst correspondences
dropped, Chetverikov et al., ICPR 2002).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nlosloc.angles import wrap_angle
from nlosloc.checks.finding import Finding
from nlosloc.perception.scan import beam_angles, map_to_robot, robot_to_map


def relative_pose(pa, pb) -> np.ndarray:
    """Pose ``b`` in the robot frame of pose ``a``: ``[dx, dy, dyaw]`` (m, rad).

    ``p_a = R(dyaw) p_b + [dx, dy]`` maps a point from frame b to frame a
    (:func:`~nlosloc.perception.scan.robot_to_map` with this pose does it).
    """
    d = map_to_robot(np.asarray(pb[:2], float)[None, :], pa)[0]
    return np.array([d[0], d[1], float(wrap_angle(pb[2] - pa[2]))])


def residual(T, src: np.ndarray, tree: cKDTree, keep: float = 0.9) -> float:
    """Mean of the ``keep`` share of least nearest-neighbour distances of ``T src``, m."""
    d, _ = tree.query(robot_to_map(src, T))
    n = max(int(keep * len(d)), 1)
    return float(np.mean(np.partition(d, n - 1)[:n]))


def icp(src: np.ndarray, dst: np.ndarray, init, iterations: int = 40, keep: float = 0.9):
    """Trimmed point-to-point ICP: the rigid ``T`` that carries ``src`` onto ``dst``.

    Parameters
    ----------
    src, dst : (N, 2), (M, 2) arrays
        Points, metres.
    init : (3,) array_like
        Starting ``[dx, dy, dyaw]``.
    iterations : int
    keep : float
        Share of the correspondences kept each step (the nearest).

    Returns
    -------
    T : numpy.ndarray
        ``(3,)`` m, m, rad.
    err : float
        :func:`residual` at ``T``, m.
    """
    tree = cKDTree(dst)
    T = np.asarray(init, dtype=float).copy()
    n = max(int(keep * len(src)), 3)
    for _ in range(iterations):
        moved = robot_to_map(src, T)
        d, j = tree.query(moved)
        sel = np.argpartition(d, n - 1)[:n]
        a, b = src[sel], dst[j[sel]]
        ma, mb = a.mean(axis=0), b.mean(axis=0)
        # R = argmin sum |R (a - ma) - (b - mb)|^2: the angle of the cross-covariance (Arun 1987)
        h = (a - ma).T @ (b - mb)
        yaw = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
        c, s = np.cos(yaw), np.sin(yaw)
        t = mb - np.array([c * ma[0] - s * ma[1], s * ma[0] + c * ma[1]])
        step = np.array([t[0], t[1], yaw])
        if np.allclose(step, T, atol=1e-6):
            T = step
            break
        T = step
    return T, residual(T, src, tree, keep)


def robot_points(scan, max_range: float, most: int = 300) -> np.ndarray:
    """A scan's returns short of ``max_range``, robot frame ``(N, 2)`` m (at most ``most``)."""
    r = np.asarray(scan.ranges, dtype=float)
    ang = beam_angles(scan)
    ok = np.isfinite(r) & (r < max_range) & (r > 0)
    p = np.column_stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok])])
    if len(p) > most:
        p = p[np.linspace(0, len(p) - 1, most).astype(int)]
    return p


def check_scans_against_poses(
    session,
    *,
    gap: float = 1.0,
    tolerance: float = 0.05,
    min_motion: float = 0.1,
    min_turn: float = np.deg2rad(5.0),
    share: float = 0.3,
) -> list[Finding]:
    """Scan matching between frames ``gap`` s apart against the session's relative poses.

    A pair disagrees when the poses' relative transform leaves the scans
    apart by more than ``tolerance`` m (the mean of the nearest 90 % of the
    point distances: what one frame sees and the other does not is left out)
    while scan matching brings them within ``tolerance`` and half that, and
    finds a transform off the poses' by ``min_motion`` m or ``min_turn`` rad.
    Pairs where neither the poses nor the scans show motion tell nothing.

    Returns
    -------
    list of Finding
        ``yaw-convention`` when 80 % of the disagreeing pairs fit (within
        ``tolerance`` and half the poses' misfit) with the yaw negated,
        else ``poses-contradict-scans``, when at least ``share`` of the
        informative pairs (and two) disagree; sure when 80 % of at least five do.
    """
    t_lo, t_hi = float(session.poses[0, 0]), float(session.poses[-1, 0])
    depth = sorted(
        (s for s in session.scans if len(s.ranges) >= 2 and t_lo <= s.t <= t_hi), key=lambda s: s.t
    )
    pts = {id(s): robot_points(s, session.max_range) for s in depth}
    depth = [s for s in depth if len(pts[id(s)]) >= 20]
    pairs, i = [], 0
    while i < len(depth):
        j = next((k for k in range(i + 1, len(depth)) if depth[k].t >= depth[i].t + gap), None)
        if j is None:
            break
        pairs.append((depth[i], depth[j]))
        i = j
    informative, bad, flipped, gaps = 0, [], 0, []
    for a, b in pairs:
        pa, pb = session.sensor_pose(a), session.sensor_pose(b)
        odo = relative_pose(pa, pb)
        flip = relative_pose(pa * [1, 1, -1], pb * [1, 1, -1])
        src, dst = pts[id(b)], pts[id(a)]
        tree = cKDTree(dst)
        r_odo = residual(odo, src, tree)
        fits = [icp(src, dst, init) for init in (odo, np.zeros(3), flip)]
        T, r_icp = min(fits, key=lambda f: f[1])
        off = np.hypot(*(T[:2] - odo[:2])), abs(float(wrap_angle(T[2] - odo[2])))
        moving = (
            max(np.hypot(*odo[:2]), np.hypot(*T[:2])) >= min_motion
            or max(abs(odo[2]), abs(T[2])) >= min_turn
        )
        if not moving:
            continue
        informative += 1
        # (a match only counts where scan matching found one: not across a sharp turn)
        if (
            r_odo > tolerance
            and r_icp <= min(tolerance, 0.5 * r_odo)
            and (off[0] >= min_motion or off[1] >= min_turn)
        ):
            bad.append((a.t, b.t))
            gaps.append(off)
            flipped += residual(flip, src, tree) < min(tolerance, 0.5 * r_odo)
    if len(bad) < 2 or len(bad) < share * informative:
        return []
    d = np.median([g[0] for g in gaps])
    turn = np.rad2deg(np.median([g[1] for g in gaps]))
    sure = informative >= 5 and len(bad) >= 0.8 * informative
    src_name = getattr(session, "source", "session")
    # (a wrong frame or convention is the whole session's: the finding covers every event)
    if flipped >= 0.8 * len(bad):
        return [
            Finding(
                "yaw-convention",
                f"{src_name}/poses.csv: the scans fit the poses with yaw negated in {flipped} of "
                f"{informative} frame pairs (yaw must be counter-clockwise from the map's x axis)",
                bool(sure),
            )
        ]
    return [
        Finding(
            "poses-contradict-scans",
            f"{src_name}/poses.csv: in {len(bad)} of {informative} frame pairs the poses' motion "
            f"does not carry one scan onto the next (scan matching differs by {d:.2f} m, "
            f"{turn:.1f} deg); the poses may be in another frame (camera optical?)",
            bool(sure),
        )
    ]
