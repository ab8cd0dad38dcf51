"""Write a simulated session as a real robot's ROS 2 bag (for the importer's tests).

As the drivers write theirs: respeaker_ros (``audio_common_msgs/AudioData`` chunks of
1024 frames, no header, S16LE, an ``AudioInfo``), a laser driver
(``sensor_msgs/LaserScan`` in its frame, inf for no return), a SLAM node (``/tf``:
``map -> odom`` at 1 Hz, ``odom -> base_link`` at 50 Hz; ``/tf_static`` for the
sensors), a depth camera (``16UC1`` images and ``CameraInfo`` in its optical frame)
and a detector (``vision_msgs/Detection3DArray`` in the camera's optical frame, an
empty message when it looked and saw none).
"""

from __future__ import annotations

import math

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from scipy.spatial.transform import Rotation

from nlosloc.poses import compose_planar, invert_planar, rpy_matrix
from nlosloc.rigs.pcm import encode_pcm
from nlosloc.rigs.rostypes import typestore

T0 = 1_734_000_000.25  # the bag's clock: a Unix time
OPTICAL = (-math.pi / 2, 0.0, -math.pi / 2)


def _time(ts, t):
    sec = math.floor(t)
    return ts.types["builtin_interfaces/msg/Time"](
        sec=int(sec), nanosec=int(round((t - sec) * 1e9))
    )


def _header(ts, t, frame):
    return ts.types["std_msgs/msg/Header"](stamp=_time(ts, t), frame_id=frame)


def _tf(ts, t, parent, child, xyz, rpy):
    M = ts.types
    q = Rotation.from_matrix(rpy_matrix(*rpy)).as_quat()
    return M["geometry_msgs/msg/TransformStamped"](
        header=_header(ts, t, parent),
        child_frame_id=child,
        transform=M["geometry_msgs/msg/Transform"](
            translation=M["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=M["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def rig_session(duration: float | None = None, waypoints=None, speed: float = 0.3):
    """The chamber as a small robot records it: a ReSpeaker USB at 16 kHz, the camera
    (and laser) 0.12 m ahead of and 0.05 m right of the base's origin; with
    ``waypoints``, the robot drives them at ``speed`` (m/s) facing as in the chamber."""
    from nlosloc._toml import tomllib
    from nlosloc.sim.scene import builtin_scene_text, scene_from_dict
    from nlosloc.sim.simulate import simulate

    d = tomllib.loads(builtin_scene_text("chamber"))
    d["camera"]["position"] = [0.12, -0.05]
    d["array"] = {"layout": "preset", "preset": "respeaker-usb", "height": 1.0}
    d["simulation"]["sample_rate"] = 16000
    if duration is not None:
        d["simulation"]["duration"] = duration
    if waypoints is not None:
        d["robot"] = {"waypoints": waypoints, "speed": speed, "yaw_deg": 25.0}
    return simulate(scene_from_dict(d, "chamber-rig", position=5)).session


def write_bag(
    session,
    path,
    *,
    storage: str = "mcap",
    array_board_positions=None,
    array_height: float = 1.0,
    stream: str = "raw",
    gain: float = 1.0,
    drop_chunks=(),
    depth: bool = False,
    chunk: int = 1024,
    seed: int = 0,
):
    """Write ``session`` as a bag at ``path``.

    ``stream``: ``raw`` - respeaker_ros's ``/audio_raw`` (the microphones alone, S16LE,
    receive times); ``usb6`` - the ReSpeaker USB's 6-channel stream (processed, 4 mics,
    playback) as ``AudioDataStamped`` F32LE. ``drop_chunks``: chunk indices never
    written (a driver's overrun). ``depth``: depth images instead of laser scans.
    """
    ts = typestore()
    M = ts.types
    rng = np.random.default_rng(seed)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    ser = ts.serialize_cdr
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = {}

        def add(topic, msgtype):
            conn[topic] = w.add_connection(topic, msgtype, typestore=ts)

        def put(topic, t, msg):
            w.write(conn[topic], int(round(t * 1e9)), ser(msg, conn[topic].msgtype))

        add("/tf", "tf2_msgs/msg/TFMessage")
        add("/tf_static", "tf2_msgs/msg/TFMessage")
        fs = session.sample_rate
        audio = np.asarray(session.audio, dtype=float) * gain
        if stream == "raw":
            add("/audio_raw", "audio_common_msgs/msg/AudioData")
            add("/audio_info_raw", "audio_common_msgs/msg/AudioInfo")
            fmt, data = "S16LE", audio
        else:
            add("/audio", "audio_common_msgs/msg/AudioDataStamped")
            add("/audio_info", "audio_common_msgs/msg/AudioInfo")
            proc = audio.mean(axis=1, keepdims=True)
            play = rng.normal(0, 0.05, (len(audio), 1))
            fmt, data = "F32LE", np.hstack([proc, audio, play])
        info_topic = "/audio_info_raw" if stream == "raw" else "/audio_info"
        put(
            info_topic,
            T0 + session.start_time,
            M["audio_common_msgs/msg/AudioInfo"](
                channels=data.shape[1],
                sample_rate=int(fs),
                sample_format=fmt,
                bitrate=0,
                coding_format="WAVE",
            ),
        )
        # static mounts: the array's board frame, the scanner (or the camera's optical frame)
        cam = np.asarray(session.scan_mount, dtype=float)
        statics = [_tf(ts, T0, "base_link", "respeaker_base", [0, 0, array_height], [0, 0, 0])]
        if depth:
            statics.append(
                _tf(
                    ts,
                    T0,
                    "base_link",
                    "camera_depth_optical_frame",
                    [cam[0], cam[1], 0.5],
                    OPTICAL,
                )
            )
        else:
            statics.append(_tf(ts, T0, "base_link", "laser", [cam[0], cam[1], 0.3], [0, 0, cam[5]]))
        statics.append(
            _tf(ts, T0, "base_link", "camera_color_optical_frame", [cam[0], cam[1], 0.5], OPTICAL)
        )
        put("/tf_static", T0, M["tf2_msgs/msg/TFMessage"](transforms=statics))
        # SLAM: map -> odom drifts slowly, odom -> base_link at 50 Hz
        p0, p1 = session.poses[0, 0], session.poses[-1, 0]
        for t in np.arange(p0, p1 + 1e-9, 0.02):
            mo = np.array([0.5 + 0.01 * t, -0.2, 0.3 + 0.002 * t])
            ob = compose_planar(invert_planar(mo), session.pose_at(t))
            tfs = [_tf(ts, T0 + t, "odom", "base_link", [ob[0], ob[1], 0], [0, 0, ob[2]])]
            if abs(t / 1.0 - round(t / 1.0)) < 1e-6 or t + 0.02 > p1:
                tfs.append(_tf(ts, T0 + t, "map", "odom", [mo[0], mo[1], 0], [0, 0, mo[2]]))
            put("/tf", T0 + t, M["tf2_msgs/msg/TFMessage"](transforms=tfs))
        # audio chunks
        for k, a in enumerate(range(0, len(data), chunk)):
            if k in drop_chunks:
                continue
            block = data[a : a + chunk]
            payload = np.frombuffer(encode_pcm(block, fmt), dtype=np.uint8)
            t_cap = T0 + session.start_time + a / fs
            if stream == "raw":
                t_recv = t_cap + len(block) / fs + 0.003 + rng.exponential(0.004)
                put("/audio_raw", t_recv, M["audio_common_msgs/msg/AudioData"](data=payload))
            else:
                msg = M["audio_common_msgs/msg/AudioDataStamped"](
                    header=_header(ts, t_cap, "respeaker_base"),
                    audio=M["audio_common_msgs/msg/AudioData"](data=payload),
                )
                put("/audio", t_cap + len(block) / fs + 0.002, msg)
        # scans or depth images, and detections
        if depth:
            add("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image")
            add("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo")
        else:
            add("/scan", "sensor_msgs/msg/LaserScan")
        add("/detections", "vision_msgs/msg/Detection3DArray")
        for s in session.scans:
            t = T0 + s.t
            if depth:
                img, info = _depth_image(ts, s, t)
                put("/camera/depth/camera_info", t, info)
                put("/camera/depth/image_rect_raw", t, img)
            else:
                r = np.where(np.isfinite(s.ranges), s.ranges, np.inf)
                put(
                    "/scan",
                    t + 0.01,
                    M["sensor_msgs/msg/LaserScan"](
                        header=_header(ts, t, "laser"),
                        angle_min=s.angle_min - cam[5],
                        angle_max=s.angle_min - cam[5] + s.angle_increment * (len(r) - 1),
                        angle_increment=s.angle_increment,
                        time_increment=0.0,
                        scan_time=0.1,
                        range_min=0.05,
                        range_max=session.max_range,
                        ranges=r.astype(np.float32),
                        intensities=np.zeros(0, dtype=np.float32),
                    ),
                )
            if s.detections is None:
                continue
            dets = []
            for x, y in np.asarray(s.detections, dtype=float):
                # the scan's level frame -> the camera's optical frame (x right, y down, z ahead)
                pose = M["geometry_msgs/msg/Pose"](
                    position=M["geometry_msgs/msg/Point"](x=-y, y=0.4, z=x),
                    orientation=M["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                )
                dets.append(
                    M["vision_msgs/msg/Detection3D"](
                        header=_header(ts, t, "camera_color_optical_frame"),
                        results=[],
                        bbox=M["vision_msgs/msg/BoundingBox3D"](
                            center=pose, size=M["geometry_msgs/msg/Vector3"](x=0.5, y=1.7, z=0.3)
                        ),
                        id="person",
                    )
                )
            put(
                "/detections",
                t + 0.03,
                M["vision_msgs/msg/Detection3DArray"](
                    header=_header(ts, t, "camera_color_optical_frame"), detections=dets
                ),
            )
    return path


def _depth_image(ts, scan, t, width=320, height=24):
    """A level depth camera's image of vertical walls: a column's depth is the range of
    the scan's beam nearest its bearing times cos(bearing), on every row."""
    M = ts.types
    ang = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
    half = 0.5 * (ang[-1] - ang[0])
    fx = 0.5 * width / math.tan(half)
    cx, cy = 0.5 * (width - 1), 0.5 * (height - 1)
    u = np.arange(width)
    bearing = np.arctan(-(u - cx) / fx)
    centre = 0.5 * (ang[0] + ang[-1])
    # each column sees what the scan's nearest beam saw (0: nothing within range)
    k = np.clip(np.rint((bearing + centre - ang[0]) / scan.angle_increment), 0, len(ang) - 1)
    r = np.asarray(scan.ranges, dtype=float)[k.astype(int)]
    z = np.where(np.isfinite(r), r * np.cos(bearing), 0.0)
    mm = np.repeat(np.round(z * 1000).astype("<u2")[None, :], height, axis=0)
    header = _header(ts, t, "camera_depth_optical_frame")
    img = M["sensor_msgs/msg/Image"](
        header=header,
        height=height,
        width=width,
        encoding="16UC1",
        is_bigendian=0,
        step=2 * width,
        data=np.frombuffer(mm.tobytes(), dtype=np.uint8),
    )
    K = np.array([fx, 0, cx, 0, fx, cy, 0, 0, 1], dtype=float)
    info = M["sensor_msgs/msg/CameraInfo"](
        header=header,
        height=height,
        width=width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=K,
        r=np.eye(3).ravel(),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=M["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )
    return img, info
