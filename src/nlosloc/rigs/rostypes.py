"""The ROS 2 message types an importer reads, in one ``rosbags`` typestore.

ROS 2 Humble's standard types come with ``rosbags``; ``audio_common_msgs`` and
``vision_msgs`` do not, and a bag recorded before rosbag2 stored message
definitions cannot tell them: they are registered here from their ``.msg``
definitions (audio_common's ROS 2 port; vision_msgs 4, Humble's).
"""

from __future__ import annotations

from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def typestore():
    """ROS 2 Humble's types plus audio_common_msgs and vision_msgs."""
    defs = {
        "audio_common_msgs/msg/AudioData": "uint8[] data",
        "audio_common_msgs/msg/AudioDataStamped": (
            "std_msgs/Header header\naudio_common_msgs/AudioData audio"
        ),
        "audio_common_msgs/msg/AudioInfo": (
            "uint8 channels\nuint32 sample_rate\nstring sample_format\nuint32 bitrate\n"
            "string coding_format"
        ),
        "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score",
        "vision_msgs/msg/ObjectHypothesisWithPose": (
            "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose"
        ),
        "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size",
        "vision_msgs/msg/Detection3D": (
            "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
            "vision_msgs/BoundingBox3D bbox\nstring id"
        ),
        "vision_msgs/msg/Detection3DArray": (
            "std_msgs/Header header\nvision_msgs/Detection3D[] detections"
        ),
    }
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in defs.items():
        ts.register(get_types_from_msg(text, name))
    return ts
