"""Plane geometry: points, segments, rays, mirrors and polygons.

Everything here is pure numpy on plan coordinates (metres, map frame unless a
function says otherwise). Segments are given as start points ``a`` and end
points ``b``, each an ``(N, 2)`` array. Angles are radians, counter-clockwise
from the x axis (ROS REP-103).
"""

from __future__ import annotations

import numpy as np

from nlosloc.angles import wrap_angle  # noqa: F401  (re-exported: the one wrap)


class GeometryError(ValueError):
    """Raised for malformed geometric input (wrong shape, NaN, degenerate)."""


def as_points(x, name: str = "points") -> np.ndarray:
    """Validate and return an ``(N, 2)`` float array of finite plan points.

    Parameters
    ----------
    x : array_like
        One point ``(2,)`` or many ``(N, 2)``, metres.
    name : str
        Name used in the error message.

    Returns
    -------
    numpy.ndarray
        ``(N, 2)`` float64 array (a single point becomes ``(1, 2)``).
    """
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise GeometryError(f"{name}: expected (N, 2) points, got shape {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"{name}: expected finite coordinates, got NaN or inf")
    return arr


def cross2(u, v):
    """Z component of the cross product of plan vectors, ``(..., 2)`` -> ``(...)``."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segment_hits(p, q, a, b, *, end_tol: float = 1e-9):
    """Where segment ``p -> q`` crosses each of the segments ``a_i -> b_i``.

    Solves ``p + s (q - p) = a + u (b - a)``. Parallel (including collinear)
    pairs never count as crossing: a path grazing along a face is not blocked
    by it.

    Parameters
    ----------
    p, q : (2,) array
        The probing segment, metres.
    a, b : (N, 2) arrays
        The segments it is tested against, metres.
    end_tol : float
        Metres; hits within this distance of ``p`` or ``q`` do not count, so a
        path that starts or ends on a surface (a reflection or diffraction
        point) is not blocked by that surface.

    Returns
    -------
    hit : (N,) bool
        True where the crossing lies strictly inside ``p -> q`` and on
        ``a_i -> b_i`` (its end points included).
    s : (N,) float
        Fraction along ``p -> q`` of the crossing (NaN where parallel).
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    d = q - p
    e = b - a
    length = float(np.hypot(*d))
    denom = cross2(d[None, :], e)
    w = a - p[None, :]
    scale = np.maximum(length * np.hypot(e[:, 0], e[:, 1]), 1e-300)
    parallel = np.abs(denom) <= 1e-12 * scale
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s = np.where(parallel, np.nan, cross2(w, e) / denom)
        u = np.where(parallel, np.nan, cross2(w, d[None, :]) / denom)
    tol_s = end_tol / max(length, 1e-300)
    tol_u = 1e-12
    hit = (~parallel) & (s > tol_s) & (s < 1.0 - tol_s) & (u >= -tol_u) & (u <= 1.0 + tol_u)
    return hit, s


def segment_blocked(p, q, a, b, *, end_tol: float = 1e-9) -> bool:
    """Whether any segment ``a_i -> b_i`` blocks the open segment ``p -> q``.

    See :func:`segment_hits` for the treatment of end points and grazing.
    """
    if len(np.asarray(a).reshape(-1, 2)) == 0:
        return False
    hit, _ = segment_hits(p, q, a, b, end_tol=end_tol)
    return bool(hit.any())


def ray_cast(origin, angles, a, b, *, max_range: float = np.inf) -> np.ndarray:
    """Distance from ``origin`` along each ray to the first segment it meets.

    Parameters
    ----------
    origin : (2,) array
        Ray origin, metres.
    angles : (M,) array
        Ray directions, radians in the same frame as the segments.
    a, b : (N, 2) arrays
        Segment end points, metres.
    max_range : float
        Metres; rays that meet nothing closer return ``inf``.

    Returns
    -------
    numpy.ndarray
        ``(M,)`` ranges in metres, ``inf`` where nothing is hit within range.
        A ray that passes exactly through a segment end point hits it; a ray
        collinear with a segment does not.
    """
    o = np.asarray(origin, dtype=float)
    ang = np.atleast_1d(np.asarray(angles, dtype=float))
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if len(a) == 0:
        return np.full(ang.shape, np.inf)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (M, 2)
    e = b - a  # (N, 2)
    w = a - o[None, :]  # (N, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (M, N)
    elen = np.hypot(e[:, 0], e[:, 1])[None, :]
    parallel = np.abs(denom) <= 1e-12 * np.maximum(elen, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / denom
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / denom
    ok = (~parallel) & (t > 1e-12) & (u >= -1e-12) & (u <= 1.0 + 1e-12)
    t = np.where(ok, t, np.inf)
    r = t.min(axis=1)
    return np.where(r <= max_range, r, np.inf)


def mirror_point(p, a, b) -> np.ndarray:
    """Mirror point(s) ``p`` in the infinite line through ``a`` and ``b``.

    Parameters
    ----------
    p : (2,) or (N, 2) array
        Points, metres.
    a, b : (2,) arrays
        Two distinct points of the mirror line, metres.

    Returns
    -------
    numpy.ndarray
        Mirrored points, same shape as ``p``.
    """
    p = np.asarray(p, dtype=float)
    a = np.asarray(a, dtype=float)
    t = np.asarray(b, dtype=float) - a
    t = t / np.hypot(*t)
    v = p - a
    along = (v @ t)[..., None] * t
    return a + 2.0 * along - v


def point_segment_distance(p, a, b) -> np.ndarray:
    """Distance from point ``p`` to each segment ``a_i -> b_i``, metres ``(N,)``."""
    p = np.asarray(p, dtype=float)
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    e = b - a
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    u = np.clip(np.einsum("ij,ij->i", p[None, :] - a, e) / ee, 0.0, 1.0)
    c = a + u[:, None] * e
    return np.hypot(*(p[None, :] - c).T)


def point_in_polygon(p, polygon) -> bool:
    """Even-odd test of whether ``p`` lies strictly inside a simple polygon.

    Parameters
    ----------
    p : (2,) array
        Point, metres.
    polygon : (V, 2) array
        Vertices in order (either orientation), not repeating the first.
    """
    return bool(points_in_polygon(float(p[0]), float(p[1]), polygon))


def points_in_polygon(x, y, polygon) -> np.ndarray:
    """:func:`point_in_polygon` for many points: ``x``, ``y`` arrays of one shape, m; bool.

    The even-odd rule, edge by edge (vectorised over the points).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    poly = np.asarray(polygon, dtype=float)
    inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
    for (xi, yi), (xj, yj) in zip(poly, np.roll(poly, 1, axis=0), strict=True):
        if yi == yj:
            continue  # (a horizontal edge crosses no horizontal ray)
        crosses = (yi > y) != (yj > y)
        inside ^= crosses & (x < (xj - xi) * (y - yi) / (yj - yi) + xi)
    return inside


def polygon_signed_area(polygon) -> float:
    """Signed area of a polygon, m²; positive when counter-clockwise."""
    poly = np.asarray(polygon, dtype=float)
    return 0.5 * float(np.sum(cross2(poly, np.roll(poly, -1, axis=0))))


def offset_polyline(points, thickness: float) -> np.ndarray:
    """Outline of a polyline thickened symmetrically, with mitred joints.

    Parameters
    ----------
    points : (V, 2) array
        Centre line, metres; consecutive points distinct.
    thickness : float
        Total thickness, metres (> 0).

    Returns
    -------
    numpy.ndarray
        ``(2V, 2)`` polygon, counter-clockwise (the left offset and the right
        offset, joined at both ends).
    """
    pts = np.asarray(points, dtype=float)
    h = 0.5 * thickness
    seg = np.diff(pts, axis=0)
    tang = seg / np.hypot(seg[:, 0], seg[:, 1])[:, None]
    nrm = np.stack([-tang[:, 1], tang[:, 0]], axis=1)  # left normals
    left, right = [], []
    for i in range(len(pts)):
        if i == 0:
            n = nrm[0]
            k = 1.0
        elif i == len(pts) - 1:
            n = nrm[-1]
            k = 1.0
        else:
            n = nrm[i - 1] + nrm[i]
            n = n / np.hypot(*n)
            # miter length: h / cos(half the turning angle)
            k = 1.0 / max(float(n @ nrm[i]), 1e-6)
        left.append(pts[i] + h * k * n)
        right.append(pts[i] - h * k * n)
    poly = np.array(left + right[::-1])
    if polygon_signed_area(poly) < 0:
        poly = poly[::-1]
    return poly
