"""The acoustic world in plan: walls as reflecting faces and diffracting edges.

Walls are infinite in height (the world is 2-D in plan), so a wall is fully
described by its outline: a thin screen (a segment with two faces, one on each
side) or a thick wall (a polygon). Faces reflect specularly from their front
side; convex corners (open wedge angle > pi) diffract. Concave corners are left
out: for a wedge of open angle pi/n the image sources are exact and the
edge term vanishes, and for the mitred joints of our polylines the image
sources carry the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nlosloc.sim.geometry import (
    cross2,
    point_in_polygon,
    point_segment_distance,
    polygon_signed_area,
    segment_blocked,
    wrap_angle,
)


@dataclass(frozen=True)
class Edge:
    """A vertical diffracting edge (an infinite wedge seen in plan).

    Attributes
    ----------
    apex : (2,) array
        Plan position of the edge, metres.
    face0 : (2,) array
        Unit vector along the reference face, pointing away from the apex.
    orientation : int
        +1 when the open region is swept counter-clockwise from ``face0``,
        -1 when clockwise.
    wedge_angle : float
        Open (exterior) wedge angle theta_W, radians: 2 pi for a thin screen,
        3 pi / 2 for the right-angled corner of a thick wall.
    wall : int
        Index of the wall the edge belongs to.
    faces : tuple of int
        Indices (into :attr:`World.faces_a`) of the two faces that meet here.
    """

    apex: np.ndarray
    face0: np.ndarray
    orientation: int
    wedge_angle: float
    wall: int
    faces: tuple[int, int]

    def theta(self, points) -> np.ndarray:
        """Angle of ``points`` about the edge, from ``face0`` into the open region.

        Parameters
        ----------
        points : (N, 2) array
            Plan points, metres.

        Returns
        -------
        numpy.ndarray
            ``(N,)`` angles in ``[0, 2 pi)``, radians; a point is in the open
            region when ``0 < theta < wedge_angle``.
        """
        v = np.asarray(points, dtype=float).reshape(-1, 2) - self.apex
        ang = np.arctan2(v[:, 1], v[:, 0]) - np.arctan2(self.face0[1], self.face0[0])
        th = np.mod(self.orientation * ang, 2.0 * np.pi)
        return np.where(th >= 2.0 * np.pi, 0.0, th)  # mod can round -tiny up to 2 pi

    @property
    def face1(self) -> np.ndarray:
        """Unit vector along the second face: ``face0`` turned by the open angle."""
        a = self.orientation * self.wedge_angle
        c, s = np.cos(a), np.sin(a)
        return np.array(
            [c * self.face0[0] - s * self.face0[1], s * self.face0[0] + c * self.face0[1]]
        )

    @property
    def solid_direction(self) -> np.ndarray:
        """Unit vector from the apex into the solid wedge (its bisector)."""
        d = self.face0 + self.face1
        n = np.hypot(*d)
        return self.face0 if n < 1e-12 else d / n

    def radius(self, points) -> np.ndarray:
        """Plan distance of ``points`` from the edge, metres ``(N,)``."""
        v = np.asarray(points, dtype=float).reshape(-1, 2) - self.apex
        return np.hypot(v[:, 0], v[:, 1])


@dataclass(frozen=True)
class World:
    """All reflecting faces and diffracting edges of a scene.

    Attributes
    ----------
    faces_a, faces_b : (F, 2) arrays
        Face end points, metres. A face reflects from the side its normal
        points to.
    normals : (F, 2) array
        Unit outward normals.
    reflection : (F,) array
        Pressure reflection coefficient of each face (frequency independent).
    face_wall : (F,) int array
        Wall index of each face.
    edges : list of Edge
        Diffracting edges.
    polygons : list of (V, 2) arrays or None
        Outline of each thick wall (None for a thin screen), for inside tests.
    """

    faces_a: np.ndarray
    faces_b: np.ndarray
    normals: np.ndarray
    reflection: np.ndarray
    face_wall: np.ndarray
    edges: list[Edge] = field(default_factory=list)
    polygons: list = field(default_factory=list)

    @property
    def n_faces(self) -> int:
        """Number of faces."""
        return len(self.faces_a)

    def blocked(self, p, q) -> bool:
        """Whether a straight leg ``p -> q`` crosses any face (ends excluded)."""
        return segment_blocked(p, q, self.faces_a, self.faces_b)

    def inside_wall(self, p, tol: float = 1e-6) -> int | None:
        """Index of the wall that contains plan point ``p`` (or touches it), else None."""
        p = np.asarray(p, dtype=float)
        for w, poly in enumerate(self.polygons):
            if poly is not None and point_in_polygon(p, poly):
                return w
        d = point_segment_distance(p, self.faces_a, self.faces_b)
        if len(d) and d.min() <= tol:
            return int(self.face_wall[int(np.argmin(d))])
        return None


def build_world(outlines, reflection) -> World:
    """Build the faces and edges of a set of walls.

    Parameters
    ----------
    outlines : list of (V, 2) arrays
        Per wall, either a ``(2, 2)`` segment with ``thin=True`` semantics (a
        screen of zero thickness) or a closed polygon ``(V >= 3, 2)``.
        A ``(2, 2)`` array is always taken as a thin screen.
    reflection : list of float
        Pressure reflection coefficient per wall.

    Returns
    -------
    World
    """
    fa: list[np.ndarray] = []
    fb: list[np.ndarray] = []
    nn: list[np.ndarray] = []
    rr: list[float] = []
    fw: list[int] = []
    polys: list[np.ndarray | None] = []
    edges: list[Edge] = []
    for w, (outline, coef) in enumerate(zip(outlines, reflection, strict=True)):
        pts = np.asarray(outline, dtype=float)
        if len(pts) == 2:
            a, b = pts
            t = (b - a) / np.hypot(*(b - a))
            n = np.array([-t[1], t[0]])
            i0 = len(fa)
            # two faces on one segment, front sides opposite
            fa += [a, b]
            fb += [b, a]
            nn += [n, -n]
            rr += [coef, coef]
            fw += [w, w]
            polys.append(None)
            edges.append(Edge(a, t, +1, 2.0 * np.pi, w, (i0, i0 + 1)))
            edges.append(Edge(b, -t, +1, 2.0 * np.pi, w, (i0, i0 + 1)))
            continue
        if polygon_signed_area(pts) < 0:
            pts = pts[::-1]
        polys.append(pts)
        i0 = len(fa)
        nv = len(pts)
        for i in range(nv):
            a, b = pts[i], pts[(i + 1) % nv]
            t = (b - a) / np.hypot(*(b - a))
            # counter-clockwise polygon: interior on the left, outward normal on the right
            fa.append(a)
            fb.append(b)
            nn.append(np.array([t[1], -t[0]]))
            rr.append(coef)
            fw.append(w)
        for i in range(nv):
            prev_, cur, nxt = pts[i - 1], pts[i], pts[(i + 1) % nv]
            d_next = (nxt - cur) / np.hypot(*(nxt - cur))
            d_prev = (prev_ - cur) / np.hypot(*(prev_ - cur))
            # interior angle, measured counter-clockwise from d_next to d_prev
            interior = float(np.mod(np.arctan2(cross2(d_next, d_prev), d_next @ d_prev), 2 * np.pi))
            open_angle = 2.0 * np.pi - interior
            if open_angle > np.pi + 1e-9:
                face_next = i0 + i
                face_prev = i0 + (i - 1) % nv
                edges.append(Edge(cur, d_next, -1, open_angle, w, (face_next, face_prev)))
    return World(
        faces_a=np.array(fa, dtype=float).reshape(-1, 2),
        faces_b=np.array(fb, dtype=float).reshape(-1, 2),
        normals=np.array(nn, dtype=float).reshape(-1, 2),
        reflection=np.array(rr, dtype=float),
        face_wall=np.array(fw, dtype=int),
        edges=edges,
        polygons=polys,
    )


def nlos_angle(edge: Edge, viewer, target) -> float:
    """Angle of ``target`` behind ``edge`` into the shadow seen from ``viewer``.

    The shadow boundary is the continuation of the ray viewer -> apex; the angle
    is positive on the side of it turned toward the wedge (into the shadow)
    and negative on the lit side. Radians.
    """
    apex = edge.apex
    b = np.arctan2(*(apex - np.asarray(viewer, float))[::-1])
    t = np.arctan2(*(np.asarray(target, float) - apex)[::-1])
    ang = float(wrap_angle(t - b))
    # positive toward the side of the boundary on which the solid wedge lies
    side = float(np.sign(cross2(np.array([np.cos(b), np.sin(b)]), edge.solid_direction)))
    return ang * side if side != 0 else abs(ang)
