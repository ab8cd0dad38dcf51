"""Sound paths from a point source to a receiver in a world of vertical walls.

Paths are found in plan and lifted to 3-D: walls are infinite and vertical, so
a path unfolded about its wall reflections is a straight line whose length is
sqrt(L_plan^2 + dz^2). Floor and ceiling reflections are vertical image
sources (z -> -z, z -> 2H - z) that multiply every plan path.

Kinds of path (each leg checked against every face for occlusion):

- ``direct``: unobstructed line of sight, amplitude 1/R;
- ``reflection``: specular image sources up to a given order, each
  reflection point inside its face, amplitude prod(R_f)/R;
- ``diffraction``: first-order edge diffraction at every exposed convex edge
  (rendered with BTM, see :mod:`nlosloc.sim.propagation.btm`);
- ``reflection-diffraction`` and ``diffraction-reflection``: a wall then an
  edge, or an edge then a wall (total order 2);
- ``diffraction-diffraction``: edge i then edge j (second-order, edge-to-edge
  BTM, see :mod:`nlosloc.sim.propagation.btm2`), e.g. around both corners of a
  thick wall's end, where the middle leg runs along the shared face;
- ``reflection-diffraction-diffraction`` and ``diffraction-diffraction-reflection``:
  a wall before or after the edge pair (total order 3).

``kind == "diffraction"`` always means first order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nlosloc.sim.geometry import cross2, mirror_point
from nlosloc.sim.propagation.btm import WedgeGeometry
from nlosloc.sim.propagation.btm2 import EdgePairGeometry
from nlosloc.sim.world import Edge, World


@dataclass(frozen=True)
class PathConfig:
    """Which paths to look for.

    Attributes
    ----------
    reflection_order : int
        Highest order of pure specular reflection (0 = none).
    diffraction : bool
        First-order edge diffraction.
    combined : bool
        Edge-then-wall and wall-then-edge paths (order 2), and with
        ``second_order_diffraction`` a wall before or after an edge pair (order 3).
    second_order_diffraction : bool
        Edge-to-edge (second-order) diffraction, when ``diffraction`` is on.
    floor_reflection : float or None
        Pressure reflection coefficient of the floor (z = 0), None for no floor.
    ceiling_height : float or None
        Height of the ceiling, metres, None for no ceiling.
    ceiling_reflection : float
        Pressure reflection coefficient of the ceiling.
    """

    reflection_order: int = 2
    diffraction: bool = True
    combined: bool = True
    second_order_diffraction: bool = True
    floor_reflection: float | None = None
    ceiling_height: float | None = None
    ceiling_reflection: float = 0.0


@dataclass(frozen=True)
class Path:
    """One sound path from source to receiver.

    Attributes
    ----------
    kind : str
        ``direct``, ``reflection``, ``diffraction`` (first order),
        ``reflection-diffraction``, ``diffraction-reflection``,
        ``diffraction-diffraction``, ``reflection-diffraction-diffraction`` or
        ``diffraction-diffraction-reflection``.
    points : (K, 2) array
        Plan polyline from source to receiver through every reflection and
        diffraction point, metres.
    length : float
        3-D length of the path (for diffraction, the shortest path over the
        edge or edges: the onset), metres.
    gain : float
        Product of the reflection coefficients met (walls, floor, ceiling).
    vertical : str
        ``none``, ``floor`` or ``ceiling``.
    elevation : float
        Elevation of the arrival at the receiver, radians (negative from below).
    faces : tuple of int
        Faces reflected from, in order.
    edge : int or None
        Index of the diffracting edge in :attr:`World.edges` (the first one of
        an edge pair).
    wedge : WedgeGeometry or None
        First-order paths: source and receiver about the edge (sources mirrored
        in the walls met before it, receivers in the walls met after it).
    edge2 : int or None
        Second-order paths: index of the second edge.
    pair : EdgePairGeometry or None
        Second-order paths: source, both edges and receiver (mirrored likewise).
    """

    kind: str
    points: np.ndarray
    length: float
    gain: float
    vertical: str = "none"
    elevation: float = 0.0
    faces: tuple[int, ...] = field(default_factory=tuple)
    edge: int | None = None
    wedge: WedgeGeometry | None = None
    edge2: int | None = None
    pair: EdgePairGeometry | None = None

    @property
    def order(self) -> int:
        """Number of wall reflections and edge diffractions (floor and ceiling excluded)."""
        return len(self.faces) + (self.edge is not None) + (self.edge2 is not None)

    def delay(self, c: float) -> float:
        """Propagation time along the path, seconds."""
        return self.length / c

    def azimuth(self) -> float:
        """Plan direction the sound arrives from, as seen at the receiver, radians."""
        d = self.points[-2] - self.points[-1]
        return float(np.arctan2(d[1], d[0]))


def _front(world: World, f: int, p) -> float:
    """Signed distance of plan point ``p`` in front of face ``f``, metres."""
    return float((np.asarray(p, float) - world.faces_a[f]) @ world.normals[f])


def _same_line(world: World, f: int, g: int) -> bool:
    """Whether faces ``f`` and ``g`` lie on one line (the same face, or a thin screen's two sides).

    Two reflections in a row off one line would let a path through a thin screen.
    """
    if f == g:
        return True
    nf, ng = world.normals[f], world.normals[g]
    return abs(float(nf @ ng)) > 1 - 1e-12 and abs(_front(world, f, world.faces_a[g])) < 1e-9


def _cross_face(world: World, f: int, p, q):
    """Point where segment ``p -> q`` crosses face ``f`` (inside its extent), else None."""
    a, b = world.faces_a[f], world.faces_b[f]
    d, e = q - p, b - a
    den = cross2(d, e)
    if abs(den) < 1e-15:
        return None
    w = a - p
    s = cross2(w, e) / den
    u = cross2(w, d) / den
    if not (0.0 < s < 1.0 and -1e-12 <= u <= 1.0 + 1e-12):
        return None
    return p + s * d


def _at_corner(world: World, f: int, p, tol: float = 1e-9) -> bool:
    """Whether ``p`` is an end of face ``f`` (a reflection point in a concave corner).

    A path into a concave corner reflects off both faces at the corner itself
    (a corner reflector): its second reflection point lies on the first face's
    line, yet the path is real.
    """
    p = np.asarray(p, float)
    ends = (world.faces_a[f], world.faces_b[f])
    return any(float(np.hypot(*(p - e))) < tol for e in ends)


def _legs_clear(world: World, points) -> bool:
    """Whether every leg of a plan polyline is unobstructed."""
    return not any(world.blocked(points[i], points[i + 1]) for i in range(len(points) - 1))


def _trace_images(world: World, images, faces, receiver):
    """Back-trace an image-source chain to its reflection points.

    Returns the plan polyline source -> reflection points -> receiver, or None
    when a reflection point falls off its face or the receiver is behind it.
    """
    pts = [receiver]
    target = receiver
    prev = None
    for img, f in zip(images[:0:-1], faces[::-1], strict=True):
        if _front(world, f, target) <= 1e-9:
            # into a concave corner both reflections happen at the corner; the two orders
            # of its faces are one path, kept once
            if prev is None or f < prev or not _at_corner(world, f, target):
                return None
            pts.append(target)
            prev = f
            continue
        prev = f
        hit = _cross_face(world, f, target, img)
        if hit is None:
            return None
        pts.append(hit)
        target = hit
    pts.append(images[0])
    return np.array(pts[::-1])


def plan_image_paths(world: World, source, receiver, order: int):
    """Direct and specular plan paths by image sources.

    Parameters
    ----------
    world : World
    source, receiver : (2,) arrays
        Plan positions, metres.
    order : int
        Highest reflection order.

    Returns
    -------
    list of (points, plan_length, gain, faces)
    """
    source = np.asarray(source, float)
    receiver = np.asarray(receiver, float)
    out: list[tuple[np.ndarray, float, float, tuple[int, ...]]] = []
    if not world.blocked(source, receiver):
        out.append((np.array([source, receiver]), float(np.hypot(*(receiver - source))), 1.0, ()))
    frontier: list[tuple[list[np.ndarray], tuple[int, ...]]] = [([source], ())]
    for _ in range(order):
        nxt: list[tuple[list[np.ndarray], tuple[int, ...]]] = []
        for images, faces in frontier:
            for f in range(world.n_faces):
                if faces and _same_line(world, faces[-1], f):
                    continue
                if _front(world, f, images[-1]) <= 0:
                    continue
                img = mirror_point(images[-1], world.faces_a[f], world.faces_b[f])
                chain = (images + [img], faces + (f,))
                nxt.append(chain)
                pts = _trace_images(world, chain[0], chain[1], receiver)
                if pts is None or not _legs_clear(world, pts):
                    continue
                gain = float(np.prod(world.reflection[list(chain[1])]))
                out.append((pts, float(np.hypot(*(receiver - img))), gain, chain[1]))
        frontier = nxt
    return out


def _wedge_coords(edge: Edge, s_eff, r_eff, dz):
    """WedgeGeometry for (possibly mirrored) source and receiver points, or None."""
    th = edge.theta(np.array([s_eff, r_eff]))
    rad = edge.radius(np.array([s_eff, r_eff]))
    tol = 1e-9
    if np.any(rad < 1e-6) or np.any(th <= tol) or np.any(th >= edge.wedge_angle - tol):
        return None
    return WedgeGeometry(
        float(rad[0]), float(th[0]), float(rad[1]), float(th[1]), dz, edge.wedge_angle
    )


def _via_face(world: World, edge: Edge, f: int, point):
    """Mirror of ``point`` in face ``f`` and where the leg apex -> mirror crosses the face.

    None when ``point`` is behind the face or the crossing falls off its extent.
    """
    if _front(world, f, point) <= 0:
        return None
    img = mirror_point(point, world.faces_a[f], world.faces_b[f])
    hit = _cross_face(world, f, edge.apex, img)
    return None if hit is None else (img, hit)


def plan_diffraction_paths(world: World, source, receiver, combined: bool, reflections: bool):
    """First-order edge paths, and edge/wall combinations of order 2.

    Parameters
    ----------
    world : World
    source, receiver : (2,) arrays
        Plan positions, metres.
    combined : bool
        Also wall-then-edge and edge-then-wall paths.
    reflections : bool
        Whether walls reflect at all (combinations need it).

    Returns
    -------
    list of (kind, points, edge_index, faces, s_eff, r_eff)
        ``s_eff``/``r_eff`` are the (mirrored) plan source and receiver seen by the edge.
    """
    source = np.asarray(source, float)
    receiver = np.asarray(receiver, float)
    out: list[tuple[str, np.ndarray, int, tuple[int, ...], np.ndarray, np.ndarray]] = []
    for ei, edge in enumerate(world.edges):
        apex = edge.apex
        pts = np.array([source, apex, receiver])
        if _wedge_coords(edge, source, receiver, 0.0) is not None and _legs_clear(world, pts):
            out.append(("diffraction", pts, ei, (), source, receiver))
        if not (combined and reflections):
            continue
        for f in range(world.n_faces):
            if f in edge.faces or _front(world, f, apex) <= 1e-9:
                continue
            # wall then edge: the source mirrored in the face
            via = _via_face(world, edge, f, source)
            if via and _wedge_coords(edge, via[0], receiver, 0.0) is not None:
                p = np.array([source, via[1], apex, receiver])
                if _legs_clear(world, p):
                    out.append(("reflection-diffraction", p, ei, (f,), via[0], receiver))
            # edge then wall: the receiver mirrored in the face
            via = _via_face(world, edge, f, receiver)
            if via and _wedge_coords(edge, source, via[0], 0.0) is not None:
                p = np.array([source, apex, via[1], receiver])
                if _legs_clear(world, p):
                    out.append(("diffraction-reflection", p, ei, (f,), source, via[0]))
    return out


def _closed_angle(edge: Edge, point, tol: float = 1e-9) -> float | None:
    """Angle of ``point`` about ``edge`` in the closed open wedge ``[0, theta_W]``.

    Within ``tol`` radians of a face the angle is snapped onto it (a point on a
    face, such as the other corner of the same wall, is exactly on it); None when
    the point is inside the solid wedge.
    """
    th = float(edge.theta(np.asarray(point, float))[0])
    w = edge.wedge_angle
    if th <= tol or th >= 2.0 * np.pi - tol:
        return 0.0
    if abs(th - w) <= tol:
        return w
    return th if th < w else None


def _edge_link(world: World, i: int, j: int):
    """Whether edge ``i`` diffracts toward edge ``j``: (theta_ji, theta_ij, along_plane) or None.

    Each apex must lie in the other's closed open wedge (on a face allowed: the
    adjacent corners of a thick wall see each other along the shared face, which
    then is ``along_plane``) and the leg between them must be clear. The two ends
    of one thin screen are left out:
    the leg between them runs along both faces at once, which the two-wedge model
    does not describe.
    """
    ei, ej = world.edges[i], world.edges[j]
    dist = float(np.hypot(*(ej.apex - ei.apex)))
    if dist < 1e-6:
        return None
    if ei.wall == ej.wall and ei.wedge_angle >= 2.0 * np.pi - 1e-9:
        return None
    th_ji = _closed_angle(ei, ej.apex)
    th_ij = _closed_angle(ej, ei.apex)
    if th_ji is None or th_ij is None or world.blocked(ei.apex, ej.apex):
        return None
    on_face_i = th_ji in (0.0, ei.wedge_angle)
    on_face_j = th_ij in (0.0, ej.wedge_angle)
    # a leg grazing along a face must end where the face does (at the other corner), not
    # run on past the face's end along its line
    for edge, th, on in ((ei, th_ji, on_face_i), (ej, th_ij, on_face_j)):
        if on:
            f = edge.faces[0] if th == 0.0 else edge.faces[1]
            if dist > float(np.hypot(*(world.faces_b[f] - world.faces_a[f]))) + 1e-9:
                return None
    return th_ji, th_ij, bool(on_face_i and on_face_j)


def _strictly_inside(edge: Edge, point, tol: float = 1e-9) -> bool:
    """Whether ``point`` is off the edge and strictly inside its open wedge."""
    p = np.asarray(point, float)
    th = float(edge.theta(p)[0])
    return float(edge.radius(p)[0]) >= 1e-6 and tol < th < edge.wedge_angle - tol


def _pair_coords(world: World, i: int, j: int, s_eff, r_eff, dz: float, link):
    """EdgePairGeometry for edge ``i`` then edge ``j``, (mirrored) source and receiver."""
    ei, ej = world.edges[i], world.edges[j]
    th_ji, th_ij, along = link
    return EdgePairGeometry(
        r_s=float(ei.radius(s_eff)[0]),
        theta_s=float(ei.theta(s_eff)[0]),
        r_12=float(np.hypot(*(ej.apex - ei.apex))),
        theta_21=th_ji,
        theta_12=th_ij,
        r_r=float(ej.radius(r_eff)[0]),
        theta_r=float(ej.theta(r_eff)[0]),
        dz=dz,
        wedge_angle_1=ei.wedge_angle,
        wedge_angle_2=ej.wedge_angle,
        along_plane=along,
    )


def plan_edge_pair_paths(world: World, source, receiver, combined: bool, reflections: bool):
    """Second-order (edge-to-edge) paths, and with one wall before or after (order 3).

    Edge i must see the (mirrored) source strictly inside its open wedge, edge j the
    (mirrored) receiver, the two edges each other (:func:`_edge_link`), and every
    leg must be clear.

    Parameters
    ----------
    world : World
    source, receiver : (2,) arrays
        Plan positions, metres.
    combined : bool
        Also wall-edge-edge and edge-edge-wall paths.
    reflections : bool
        Whether walls reflect at all (combinations need it).

    Returns
    -------
    list of (kind, points, i, j, faces, s_eff, r_eff, link)
        ``s_eff``/``r_eff`` are the (mirrored) plan source seen by edge i and
        receiver seen by edge j; ``link`` is the :func:`_edge_link` tuple.
    """
    source = np.asarray(source, float)
    receiver = np.asarray(receiver, float)
    with_walls = combined and reflections
    # (faces, s_eff, points before the apex, edge) and (faces, r_eff, points after it, edge)
    heads: list[tuple[tuple[int, ...], np.ndarray, list[np.ndarray], int]] = []
    tails: list[tuple[tuple[int, ...], np.ndarray, list[np.ndarray], int]] = []
    for ei, edge in enumerate(world.edges):
        apex = edge.apex
        if _strictly_inside(edge, source) and not world.blocked(source, apex):
            heads.append(((), source, [source], ei))
        if _strictly_inside(edge, receiver) and not world.blocked(apex, receiver):
            tails.append(((), receiver, [receiver], ei))
        if not with_walls:
            continue
        for f in range(world.n_faces):
            if f in edge.faces or _front(world, f, apex) <= 1e-9:
                continue
            via = _via_face(world, edge, f, source)
            if via and _strictly_inside(edge, via[0]):
                if _legs_clear(world, [source, via[1], apex]):
                    heads.append(((f,), via[0], [source, via[1]], ei))
            via = _via_face(world, edge, f, receiver)
            if via and _strictly_inside(edge, via[0]):
                if _legs_clear(world, [apex, via[1], receiver]):
                    tails.append(((f,), via[0], [via[1], receiver], ei))
    links: dict[tuple[int, int], tuple[float, float, bool] | None] = {}
    out = []
    for fa, s_eff, pre, i in heads:
        for fb, r_eff, post, j in tails:
            if i == j or (fa and fb):
                continue
            if (i, j) not in links:
                links[(i, j)] = _edge_link(world, i, j)
            link = links[(i, j)]
            if link is None:
                continue
            kind = "diffraction-diffraction"
            if fa:
                kind = "reflection-" + kind
            elif fb:
                kind = kind + "-reflection"
            pts = np.array(pre + [world.edges[i].apex, world.edges[j].apex] + post)
            out.append((kind, pts, i, j, fa + fb, s_eff, r_eff, link))
    return out


def _vertical_images(z_s: float, cfg: PathConfig):
    """Vertical image sources: (z of the image, gain, label)."""
    out = [(z_s, 1.0, "none")]
    if cfg.floor_reflection is not None:
        out.append((-z_s, float(cfg.floor_reflection), "floor"))
    if cfg.ceiling_height is not None:
        out.append((2.0 * cfg.ceiling_height - z_s, float(cfg.ceiling_reflection), "ceiling"))
    return out


def find_paths(world: World, source, receiver, cfg: PathConfig) -> list[Path]:
    """All valid paths from a source to a receiver.

    Parameters
    ----------
    world : World
    source, receiver : (3,) arrays
        Positions ``[x, y, z]`` in the map frame, metres.
    cfg : PathConfig

    Returns
    -------
    list of Path
        In no particular order; use ``Path.length`` to sort by arrival.
    """
    source = np.asarray(source, float)
    receiver = np.asarray(receiver, float)
    s2, r2 = source[:2], receiver[:2]
    z_r = float(receiver[2])
    specular = plan_image_paths(world, s2, r2, cfg.reflection_order)
    edges = (
        plan_diffraction_paths(world, s2, r2, cfg.combined, cfg.reflection_order > 0)
        if cfg.diffraction
        else []
    )
    pairs = (
        plan_edge_pair_paths(world, s2, r2, cfg.combined, cfg.reflection_order > 0)
        if cfg.diffraction and cfg.second_order_diffraction
        else []
    )
    paths: list[Path] = []
    for z_img, vgain, vlabel in _vertical_images(float(source[2]), cfg):
        dz = z_r - z_img
        for pts, plan_len, gain, faces in specular:
            kind = "direct" if not faces else "reflection"
            paths.append(
                Path(
                    kind=kind,
                    points=pts,
                    length=float(np.hypot(plan_len, dz)),
                    gain=gain * vgain,
                    vertical=vlabel,
                    elevation=float(np.arctan2(-dz, plan_len)),
                    faces=faces,
                )
            )
        for kind, pts, ei, faces, s_eff, r_eff in edges:
            wedge = _wedge_coords(world.edges[ei], s_eff, r_eff, dz)
            gain = float(np.prod(world.reflection[list(faces)])) if faces else 1.0
            plan_len = wedge.r_s + wedge.r_r
            paths.append(
                Path(
                    kind=kind,
                    points=pts,
                    length=wedge.onset_distance(),
                    gain=gain * vgain,
                    vertical=vlabel,
                    elevation=float(np.arctan2(-dz, plan_len)),
                    faces=faces,
                    edge=ei,
                    wedge=wedge,
                )
            )
        for kind, pts, i, j, faces, s_eff, r_eff, link in pairs:
            pair = _pair_coords(world, i, j, s_eff, r_eff, dz, link)
            gain = float(np.prod(world.reflection[list(faces)])) if faces else 1.0
            paths.append(
                Path(
                    kind=kind,
                    points=pts,
                    length=pair.onset_distance(),
                    gain=gain * vgain,
                    vertical=vlabel,
                    elevation=float(np.arctan2(-dz, pair.plan_length)),
                    faces=faces,
                    edge=i,
                    edge2=j,
                    pair=pair,
                )
            )
    return paths
