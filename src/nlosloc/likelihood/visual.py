"""The camera's likelihood (the paper's eq. 4).

l_c(x) = p(z | x)            when the camera reports a detection z
       = 1 - P_d(x)          when it reports none: P_d inside the frame's
                             detectable region (field of view ∩ visible ∩
                             in range), 0 elsewhere
"""

from __future__ import annotations

import numpy as np

from nlosloc.likelihood.rays import log_gaussian
from nlosloc.perception import detectable_mask, robot_to_map


def log_camera(
    scan,
    pose,
    max_range: float,
    p_detect: float,
    xs,
    ys,
    detection_sigma: float = 0.1,
    fov: float | None = None,
    axis: float | None = None,
) -> np.ndarray | None:
    """Log-likelihood of one camera frame over the grid.

    Parameters
    ----------
    scan : nlosloc.io.Scan
        With ``detections`` (robot frame) or None (no verdict).
    pose : (3,) array
        Robot pose ``[x, y, yaw]`` at the frame.
    max_range : float
        m.
    p_detect : float
        Probability of detecting a visible target in range.
    xs, ys : arrays
        Grid cell centres, m.
    detection_sigma : float
        Standard deviation of a detected position, m (per axis).
    fov, axis : float, optional
        The camera's field of view and optical axis in the scan's frame, rad, when
        the scan is wider than the camera's view (a scanner beside the camera);
        default the scan's span (:func:`~nlosloc.perception.detectable_mask`).

    Returns
    -------
    (ny, nx) array or None
        None when the frame carries no verdict (no detections reported, or
        none reported without a depth profile to say where it looked).
    """
    if scan.detections is None:
        return None
    if len(scan.detections):
        pts = robot_to_map(scan.detections, pose)
        cov = np.eye(2) * detection_sigma**2
        # several detections: any of them may be the target (a mixture)
        logs = np.stack([log_gaussian(xs, ys, p, cov) for p in pts])
        return np.logaddexp.reduce(logs, axis=0) - np.log(len(pts))
    if len(scan.ranges) < 2:
        # no depth profile: no region the frame can be said to have seen empty
        return None
    mask = detectable_mask(scan, pose, max_range, xs, ys, fov=fov, axis=axis)
    return np.where(mask, np.log(max(1.0 - p_detect, 1e-6)), 0.0)
