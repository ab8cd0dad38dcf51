"""Real rigs in: recordings of robots and wearables turned into sessions.

* :mod:`.rosbag` - a ROS 2 bag (MCAP or sqlite3, read with ``rosbags``, no ROS
  install): audio, TF or odometry, laser scans or depth images, detections;
* :mod:`.files` - a WAV, a SLAM trajectory (:mod:`.trajectories`: TUM, KITTI, CSV)
  and optional scans;
* their parts: :mod:`.pcm` (interleaved PCM), :mod:`.chunks` (audio chunks on one
  clock, dropped chunks found from the sample count), :mod:`.tf` (a transform tree
  looked up at any time), :mod:`.depth` (a depth image's rows around the horizon as
  a scan).

Every importer writes a session of format 2 (``docs/session-format.md``) through
:func:`nlosloc.io.write_session`; ``docs/real-data.md`` says what a rig must provide.
"""
