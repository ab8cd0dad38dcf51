"""A ROS 2 bag (MCAP or sqlite3) as a session, read with ``rosbags`` (no ROS install).

What is read (topics found by type when not named, :class:`BagOptions`):

* audio: ``audio_common_msgs/AudioData`` (no header: the bag's receive times, the
  dropped chunks found from the sample count, :mod:`.chunks`) or
  ``AudioDataStamped`` (capture stamps), with ``AudioInfo`` (channels, rate,
  sample format; or given as options); interleaved PCM of any width (:mod:`.pcm`);
  the microphones picked out of the stream by the array's channel map;
* poses: the ``map -> ... -> base_link`` chain of ``/tf`` and ``/tf_static``
  (:mod:`.tf`), looked up at ``pose_rate``; or ``nav_msgs/Odometry``;
* scans: ``sensor_msgs/LaserScan`` (inf, NaN and returns outside
  ``[range_min, range_max]`` are no return) in its frame's static mount; or depth
  images (``sensor_msgs/Image`` 16UC1 millimetres or 32FC1 metres, with
  ``CameraInfo``) turned into the scan of the rows around the horizon (:mod:`.depth`);
* detections: ``vision_msgs/Detection3DArray`` or ``geometry_msgs/PoseArray`` in any
  frame, moved into the scan's frame at their stamp; each message is paired with the
  camera frame nearest in time: an empty message is "looked, saw none", a frame with
  none paired is "no verdict".

Times are the messages' header stamps (the receive time where a message has no
header), on the session clock: seconds since ``epoch`` (the whole second before the
first audio chunk), kept in the manifest's ``[import]`` table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nlosloc.errors import SessionError
from nlosloc.io import Scan, Session
from nlosloc.poses import invert_planar, mount_points, planar_points, rpy_matrix
from nlosloc.rigs.arrayspec import ArraySpec
from nlosloc.rigs.chunks import assemble
from nlosloc.rigs.depth import depth_to_scan, fill_invalid
from nlosloc.rigs.pcm import decode_pcm
from nlosloc.rigs.tf import TransformTree

_AUDIO = ("audio_common_msgs/msg/AudioData", "audio_common_msgs/msg/AudioDataStamped")


@dataclass
class BagOptions:
    """What to read from a bag and how (every topic found by its type when None).

    Attributes
    ----------
    audio_topic, audio_info_topic, scan_topic, depth_topic, camera_info_topic,
    detections_topic, odom_topic : str or None
    map_frame, base_frame : str
        REP-105's frames.
    array : ArraySpec
        The microphones: positions, channel map, mount.
    array_frame : str or None
        The array's frame in TF (its static mount on the base), if any.
    sample_rate, stream_channels, sample_format : optional
        The stream's format when the bag has no ``AudioInfo``.
    max_range : float or None
        Camera range, m (default: the scanner's ``range_max``, at most 100).
    pose_rate : float
        Hz at which TF poses are sampled.
    depth_rows : int
        Rows either side of the horizon per column of a depth image.
    camera_fov : float or None
        The camera's horizontal field of view, rad, when its view is narrower than
        the scan's (a laser beside the camera); None: the scan's span.
    pair_tolerance : float or None
        Largest gap, s, between a detection message and its camera frame
        (default: half the frames' median interval).
    """

    array: ArraySpec
    audio_topic: str | None = None
    audio_info_topic: str | None = None
    scan_topic: str | None = None
    depth_topic: str | None = None
    camera_info_topic: str | None = None
    detections_topic: str | None = None
    odom_topic: str | None = None
    map_frame: str = "map"
    base_frame: str = "base_link"
    array_frame: str | None = None
    sample_rate: float | None = None
    stream_channels: int | None = None
    sample_format: str | None = None
    max_range: float | None = None
    pose_rate: float = 50.0
    depth_rows: int = 4
    camera_fov: float | None = None
    pair_tolerance: float | None = None


@dataclass
class ImportReport:
    """What an import read and what it found wrong (one line each)."""

    topics: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _stamp(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def _pick(conns, types, given, what, where, required=True):
    """The topic of one of ``types``: ``given``, or the only one in the bag."""
    have = {c.topic: c.msgtype for c in conns}
    if given is not None:
        if given not in have:
            raise SessionError(f"{where}: no topic {given!r} ({what})")
        if have[given] not in types:
            raise SessionError(
                f"{where}: topic {given!r} is {have[given]}, expected {' or '.join(types)}"
            )
        return given
    found = sorted(t for t, m in have.items() if m in types)
    if len(found) == 1:
        return found[0]
    if not found:
        if required:
            raise SessionError(f"{where}: no {what} topic (of type {' or '.join(types)})")
        return None
    raise SessionError(f"{where}: several {what} topics ({', '.join(found)}): name one")


def read_bag(path, opts: BagOptions, progress=None) -> tuple[Session, ImportReport]:
    """Read a ROS 2 bag into a session (not yet written).

    Parameters
    ----------
    path : str or Path
        The bag's folder (or its single ``.mcap``/``.db3`` file).
    opts : BagOptions
    progress : callable, optional
        ``progress(done, total)`` over the messages.

    Raises
    ------
    SessionError
        One line naming the bag and what is missing or malformed.
    """
    from rosbags.highlevel import AnyReader

    from nlosloc.rigs.rostypes import typestore

    path = Path(path)
    where = str(path)
    if not path.exists():
        raise SessionError(f"{where}: no such bag")
    report = ImportReport()
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as e:  # rosbags raises its own errors for unreadable bags
        raise SessionError(f"{where}: not a readable ROS 2 bag ({type(e).__name__}: {e})") from None
    try:
        return _read(reader, opts, where, report, progress), report
    finally:
        reader.close()


def _read(reader, opts: BagOptions, where: str, report: ImportReport, progress) -> Session:
    conns = reader.connections
    topics = {
        "audio": _pick(conns, _AUDIO, opts.audio_topic, "audio", where),
        "audio_info": _pick(
            conns,
            ("audio_common_msgs/msg/AudioInfo",),
            opts.audio_info_topic,
            "audio info",
            where,
            required=False,
        ),
        "odom": _pick(
            conns, ("nav_msgs/msg/Odometry",), opts.odom_topic, "odometry", where, required=False
        )
        if opts.odom_topic
        else None,
        "scan": _pick(
            conns, ("sensor_msgs/msg/LaserScan",), opts.scan_topic, "scan", where, required=False
        ),
        "depth": None,
        "camera_info": None,
        "detections": _pick(
            conns,
            ("vision_msgs/msg/Detection3DArray", "geometry_msgs/msg/PoseArray"),
            opts.detections_topic,
            "detections",
            where,
            required=False,
        ),
    }
    if topics["scan"] is None or opts.depth_topic:
        topics["depth"] = _pick(
            conns, ("sensor_msgs/msg/Image",), opts.depth_topic, "depth image", where, False
        )
        if topics["depth"] is not None:
            topics["camera_info"] = _pick(
                conns,
                ("sensor_msgs/msg/CameraInfo",),
                opts.camera_info_topic,
                "camera info",
                where,
            )
            topics["scan"] = None if opts.depth_topic else topics["scan"]
    tf_topics = [c.topic for c in conns if c.msgtype == "tf2_msgs/msg/TFMessage"]
    report.topics = {k: v for k, v in topics.items() if v} | {"tf": tf_topics}
    wanted = set(tf_topics) | {v for v in topics.values() if v}
    use = [c for c in conns if c.topic in wanted]
    total = sum(c.msgcount for c in use)

    tree = TransformTree()
    chunks, ctimes, info, stamped = [], [], None, None
    cam_info = None
    # the messages kept whole, by topic: scans, depth images, detections, odometry
    kept: dict[str, list] = {
        topics[k]: [] for k in ("scan", "depth", "detections", "odom") if topics[k]
    }
    for k, (conn, t_ns, raw) in enumerate(reader.messages(connections=use)):
        msg = reader.deserialize(raw, conn.msgtype)
        top, t_recv = conn.topic, 1e-9 * t_ns
        if conn.msgtype == "tf2_msgs/msg/TFMessage":
            static = "static" in top
            for tr in msg.transforms:
                q = tr.transform.rotation
                v = tr.transform.translation
                tree.add(
                    tr.header.frame_id,
                    tr.child_frame_id,
                    _stamp(tr),
                    [v.x, v.y, v.z],
                    [q.x, q.y, q.z, q.w],
                    static,
                )
        elif top == topics["audio"]:
            if stamped is None:
                stamped = conn.msgtype.endswith("Stamped")
            data = msg.audio.data if stamped else msg.data
            chunks.append(bytes(np.asarray(data, dtype=np.uint8)))
            ctimes.append(_stamp(msg) if stamped else t_recv)
        elif top == topics["audio_info"] and info is None:
            info = msg
        elif top == topics["camera_info"] and cam_info is None:
            cam_info = msg
        elif top in kept:
            kept[top].append(msg)
        if progress and (k % 500 == 0 or k + 1 == total):
            progress(k + 1, total)
    scans_raw, depth_raw, dets_raw, odom = (
        kept.get(topics[k] or "", []) for k in ("scan", "depth", "detections", "odom")
    )
    report.counts = {
        "audio chunks": len(chunks),
        "scans": len(scans_raw) + len(depth_raw),
        "detection messages": len(dets_raw),
    }
    if not chunks:
        raise SessionError(f"{where}: topic {topics['audio']!r} holds no audio")

    fs, n_stream, fmt = _audio_format(info, opts, where)
    try:
        frames = [decode_pcm(c, n_stream, fmt) for c in chunks]
    except ValueError as e:
        raise SessionError(f"{where}: {topics['audio']}: {e}") from None
    epoch = math.floor(min(ctimes))
    try:
        audio, start, gaps = assemble(frames, np.asarray(ctimes) - epoch, fs, bool(stamped))
    except ValueError as e:
        raise SessionError(f"{where}: {topics['audio']}: {e}") from None
    for g in gaps:
        report.warnings.append(
            f"{where}: {topics['audio']}: {g.samples} samples ({g.samples / fs:.3g} s) dropped "
            f"at {g.time:.3f} s, filled with zeros"
        )
    if not stamped:
        report.warnings.append(
            f"{where}: {topics['audio']} has no header: the audio is timed by its receive "
            "times (late by the driver's least latency; AudioDataStamped gives capture times)"
        )
    positions, channels = opts.array.resolve(n_stream, where)
    audio = np.ascontiguousarray(audio[:, [c - 1 for c in channels]])
    mount = opts.array.mount
    if opts.array_frame:
        mount = _static(tree, opts.base_frame, opts.array_frame, where)
    array = mount_points(positions, mount)

    poses = _poses(tree, odom, opts, epoch, where)
    scans, scan_mount, max_range = _scans(
        tree, scans_raw, depth_raw, cam_info, opts, epoch, where, report
    )
    _attach_detections(tree, scans, dets_raw, opts, epoch, scan_mount, where, report)
    camera_mount = _camera_mount(tree, dets_raw, opts.base_frame, scan_mount)
    return Session(
        audio=audio,
        sample_rate=fs,
        start_time=start,
        array=array,
        poses=poses,
        scans=scans,
        max_range=max_range,
        speed_of_sound=343.0,
        meta={
            "import": {
                "source": where,
                "epoch": float(epoch),
                "audio_topic": topics["audio"],
                "dropped_samples": int(sum(g.samples for g in gaps)),
            }
        },
        source=where,
        scan_mount=scan_mount,
        camera_mount=camera_mount,
        camera_fov=opts.camera_fov,
    )


def _audio_format(info, opts: BagOptions, where: str):
    fs = opts.sample_rate or (float(info.sample_rate) if info is not None else None)
    n = opts.stream_channels or (int(info.channels) if info is not None else None)
    fmt = opts.sample_format or (str(info.sample_format) if info is not None else None)
    missing = [
        k
        for k, v in (("--sample-rate", fs), ("--stream-channels", n), ("--sample-format", fmt))
        if not v
    ]
    if missing or fs is None or n is None:
        raise SessionError(f"{where}: no AudioInfo topic: give the audio's {', '.join(missing)}")
    if info is not None and str(info.coding_format).lower() not in ("", "wave", "pcm", "raw"):
        raise SessionError(
            f"{where}: audio coding {info.coding_format!r}: only raw PCM (WAVE) is read"
        )
    return float(fs), int(n), str(fmt)


def _static(tree: TransformTree, base: str, frame: str, where: str) -> np.ndarray:
    try:
        lo, hi = tree.span(base, frame)
    except ValueError as e:
        raise SessionError(f"{where}: {e}") from None
    if np.isfinite(lo):
        raise SessionError(
            f"{where}: tf {base} -> {frame} moves: a sensor's frame must be fixed on the robot"
        )
    try:
        return tree.static_mount(base, frame)
    except ValueError as e:
        raise SessionError(f"{where}: {e}") from None


def _poses(tree, odom, opts: BagOptions, epoch: float, where: str) -> np.ndarray:
    if odom:
        rows = []
        for m in odom:
            p, q = m.pose.pose.position, m.pose.pose.orientation
            yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
            rows.append([_stamp(m) - epoch, p.x, p.y, yaw])
        P = np.array(sorted(rows))
        keep = np.concatenate([[True], np.diff(P[:, 0]) > 0])
        return P[keep]
    for f in (opts.map_frame, opts.base_frame):
        if f not in tree.frames:
            known = ", ".join(sorted(tree.frames)) or "none"
            raise SessionError(f"{where}: poses: no frame {f!r} in /tf (frames: {known})")
    try:
        lo, hi = tree.span(opts.map_frame, opts.base_frame)
        if not np.isfinite(lo):
            raise ValueError(f"tf: {opts.map_frame} -> {opts.base_frame} never moves or is absent")
        t = np.arange(lo, hi, 1.0 / opts.pose_rate)
        t = np.append(t, hi) if hi - t[-1] > 1e-9 else t
        xyyaw = tree.planar(opts.map_frame, opts.base_frame, t)
    except ValueError as e:
        raise SessionError(f"{where}: poses: {e}") from None
    return np.column_stack([t - epoch, xyyaw])


def _level_mount(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The level frame of a sensor: its position, the heading of its forward axis ``R[:, 0]``."""
    return np.array([p[0], p[1], p[2], 0.0, 0.0, math.atan2(R[1, 0], R[0, 0])])


def _scans(tree, scans_raw, depth_raw, cam_info, opts, epoch, where, report):
    out: list[Scan] = []
    if scans_raw:
        frame = scans_raw[0].header.frame_id
        m = _static(tree, opts.base_frame, frame, where)
        R = rpy_matrix(*m[3:])
        flip = R[2, 2] < 0  # mounted upside down: beams turn clockwise
        if abs(abs(R[2, 2]) - 1) > 1 - math.cos(0.1):
            raise SessionError(
                f"{where}: the scanner's frame {frame!r} is tilted "
                f"{math.degrees(math.acos(min(abs(R[2, 2]), 1))):.0f} deg: a scan must be level"
            )
        mount = _level_mount(R, m[:3])
        rmax = 0.0
        for s in scans_raw:
            raw = np.asarray(s.ranges, dtype=float)
            # REP-117: +inf no return, -inf too close, NaN invalid; outside the span: no
            # return beyond range_max, invalid below range_min
            with np.errstate(invalid="ignore"):
                close = np.isneginf(raw)
                invalid = np.isnan(raw) | (np.isfinite(raw) & (raw < s.range_min))
                r = np.where(
                    np.isfinite(raw) & (raw >= s.range_min) & (raw <= s.range_max), raw, np.nan
                )
            r = np.where(close, float(s.range_min), r)
            r = fill_invalid(r, invalid)
            amin, inc = float(s.angle_min), float(s.angle_increment)
            if flip:
                amin, inc, r = -(amin + inc * (len(r) - 1)), inc, r[::-1]
            rmax = max(rmax, float(s.range_max))
            out.append(Scan(_stamp(s) - epoch, amin, inc, r, None))
        max_range = opts.max_range or min(rmax, 100.0)
    elif depth_raw:
        frame = depth_raw[0].header.frame_id
        m = _static(tree, opts.base_frame, frame, where)
        R_base_opt = rpy_matrix(*m[3:])
        fwd = R_base_opt[:, 2]  # the optical axis
        yaw = math.atan2(fwd[1], fwd[0])
        mount = np.array([m[0], m[1], m[2], 0.0, 0.0, yaw])
        R_level_opt = rpy_matrix(0, 0, yaw).T @ R_base_opt
        K = np.asarray(cam_info.k, dtype=float).reshape(3, 3)
        if opts.max_range is None:
            raise SessionError(
                f"{where}: depth images carry no range limit: give the camera's --max-range (m)"
            )
        max_range = opts.max_range
        for img in depth_raw:
            d = _depth_array(img, where)
            try:
                amin, inc, r = depth_to_scan(d, K, R_level_opt, opts.depth_rows, max_range)
            except ValueError as e:
                raise SessionError(f"{where}: {e}") from None
            out.append(Scan(_stamp(img) - epoch, amin, inc, r, None))
    else:
        report.warnings.append(f"{where}: no scans: nothing is mapped, no camera likelihood")
        return out, np.zeros(6), opts.max_range or 6.0
    out.sort(key=lambda s: s.t)
    keep = [s for i, s in enumerate(out) if i == 0 or s.t > out[i - 1].t]
    return keep, mount, float(max_range)


def _depth_array(img, where: str) -> np.ndarray:
    enc = str(img.encoding).upper()
    buf = np.asarray(img.data, dtype=np.uint8).tobytes()
    order = ">" if img.is_bigendian else "<"
    if enc in ("16UC1", "MONO16"):
        d = np.frombuffer(buf, dtype=f"{order}u2").astype(float) * 1e-3
        width = 2
    elif enc == "32FC1":
        d = np.frombuffer(buf, dtype=f"{order}f4").astype(float)
        width = 4
    else:
        raise SessionError(
            f"{where}: depth image encoding {img.encoding!r}: expected 16UC1 or 32FC1"
        )
    step = int(img.step) // width
    return d.reshape(int(img.height), step)[:, : int(img.width)]


def _camera_mount(tree, dets_raw, base: str, scan_mount: np.ndarray) -> np.ndarray:
    """The level frame of the detector's camera on the base.

    Its position and the heading of its forward axis (x of a body frame, z of an
    optical one); the scan's mount when the detections' frame is not fixed on the base
    (e.g. ``map``).
    """
    if not dets_raw:
        return scan_mount.copy()
    frame = dets_raw[0].header.frame_id
    try:
        lo, _ = tree.span(base, frame)
        if np.isfinite(lo):
            return scan_mount.copy()
        m = tree.static_mount(base, frame)
    except ValueError:
        return scan_mount.copy()
    R = rpy_matrix(*m[3:])
    if abs(R[2, 2]) > 0.9:  # z up: a body frame, x forward
        fwd = R[:, 0]
    elif abs(R[2, 1]) > 0.9:  # y vertical: an optical frame, z forward
        fwd = R[:, 2]
    else:
        return scan_mount.copy()
    return np.array([m[0], m[1], m[2], 0.0, 0.0, math.atan2(fwd[1], fwd[0])])


def _attach_detections(tree, scans, dets_raw, opts, epoch, scan_mount, where, report):
    """Each detection message into the scan frame nearest in time (or a frame of its own)."""
    if not dets_raw:
        return
    base_in_scan = invert_planar(scan_mount[[0, 1, 5]])
    ft = np.array([sc.t for sc in scans])
    tol = opts.pair_tolerance
    if tol is None:
        tol = 0.5 * float(np.median(np.diff(ft))) if len(ft) > 1 else 0.05
    extra: list[Scan] = []
    for msg in dets_raw:
        t_abs = _stamp(msg)
        pts = _detection_points(msg)
        frame = msg.header.frame_id
        if len(pts):
            try:
                R, p = tree.lookup(opts.base_frame, frame, [t_abs])
            except ValueError as e:
                raise SessionError(f"{where}: detections: {e}") from None
            base = pts @ R[0].T + p[0]
            loc = planar_points(base_in_scan, base[:, :2])
        else:
            loc = np.zeros((0, 2))
        t = t_abs - epoch
        k = int(np.argmin(np.abs(ft - t))) if len(ft) else -1
        if k >= 0 and abs(ft[k] - t) <= tol:
            prev = scans[k].detections
            scans[k].detections = loc if prev is None else np.vstack([prev, loc])
        else:
            extra.append(Scan(t, 0.0, 0.01, np.zeros(0), loc))
    if extra:
        report.warnings.append(
            f"{where}: {len(extra)} detection messages had no camera frame within {tol:.3g} s: "
            "kept as frames of their own"
        )
        scans.extend(extra)
        scans.sort(key=lambda s_: s_.t)


def _detection_points(msg) -> np.ndarray:
    """``(D, 3)`` positions of a Detection3DArray (bbox centres) or a PoseArray."""
    if hasattr(msg, "detections"):
        out = []
        for d in msg.detections:
            p = d.bbox.center.position
            if p.x == p.y == p.z == 0 and d.results:
                p = d.results[0].pose.pose.position
            out.append([p.x, p.y, p.z])
        return np.array(out, dtype=float).reshape(-1, 3)
    return np.array([[q.position.x, q.position.y, q.position.z] for q in msg.poses]).reshape(-1, 3)
