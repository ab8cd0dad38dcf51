"""Depth perception: scans to walls, occluding edges, an occupancy map and the camera's view.

Pure numeric functions on the session's scans and poses (issue 3, "Depth
perception and the map"):

* :func:`scan_points` - a scan to map-frame points through the pose;
* :func:`extract_segments` - wall segments by split-and-merge with TLS lines;
* :func:`occluding_edges` - segment ends beside a depth discontinuity, the
  candidate diffraction points;
* :class:`OccupancyGrid` and :func:`build_map` - scans accumulated in a
  log-odds grid, walls and edges re-extracted from it;
* :func:`detectable_region` / :func:`detectable_mask` - where the camera
  could have seen the target in a frame;
* :func:`associate_diffraction` / :func:`associate_reflection` - an arrival's
  direction to its diffraction or reflection point.
"""

from nlosloc.perception._validate import PerceptionError
from nlosloc.perception.associate import (
    Association,
    associate_diffraction,
    associate_reflection,
)
from nlosloc.perception.edges import OccludingEdge, occluding_edges
from nlosloc.perception.mapfeatures import (
    MapEdge,
    PerceivedMap,
    build_map,
    map_edges,
    map_walls,
    perceive,
)
from nlosloc.perception.occupancy import OccupancyGrid, SensorModel, trace_beams
from nlosloc.perception.scan import (
    ScanPoints,
    beam_angles,
    map_to_robot,
    pose_to_matrix,
    robot_to_map,
    scan_points,
)
from nlosloc.perception.segments import (
    Segment,
    SplitMergeThresholds,
    extract_segments,
    fit_line,
    scan_segments,
    split_merge_thresholds,
)
from nlosloc.perception.visibility import detectable_mask, detectable_region
from nlosloc.poses import interpolate_pose

__all__ = [
    "Association",
    "MapEdge",
    "OccludingEdge",
    "OccupancyGrid",
    "PerceivedMap",
    "PerceptionError",
    "ScanPoints",
    "Segment",
    "SensorModel",
    "SplitMergeThresholds",
    "associate_diffraction",
    "associate_reflection",
    "beam_angles",
    "build_map",
    "detectable_mask",
    "detectable_region",
    "extract_segments",
    "fit_line",
    "interpolate_pose",
    "map_edges",
    "map_to_robot",
    "map_walls",
    "occluding_edges",
    "perceive",
    "pose_to_matrix",
    "robot_to_map",
    "scan_points",
    "scan_segments",
    "split_merge_thresholds",
    "trace_beams",
]
