"""A transform tree (``/tf`` and ``/tf_static``) looked up at any time, as tf2 does.

Each edge is a child frame's pose in its parent over time (or for all time when
static): translations interpolated linearly, rotations by spherical linear
interpolation (``scipy.spatial.transform.Slerp``), no extrapolation. A lookup
composes the edges from each frame up to their common root (REP-105's
``map -> odom -> base_link`` and the sensors' static frames under ``base_link``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


@dataclass
class _Edge:
    parent: str
    static: bool
    t: list = field(default_factory=list)
    xyz: list = field(default_factory=list)
    quat: list = field(default_factory=list)  # x, y, z, w (ROS order, scipy's too)
    _ready: tuple | None = None

    def at(self, t: np.ndarray, child: str) -> tuple[np.ndarray, np.ndarray]:
        """``(R (N, 3, 3), p (N, 3))`` of the child in the parent at times ``t``."""
        if self._ready is None:
            order = np.argsort(np.asarray(self.t, dtype=float), kind="stable")
            tt = np.asarray(self.t, dtype=float)[order]
            keep = np.concatenate([[True], np.diff(tt) > 0])  # one sample per stamp
            rot = Rotation.from_quat(np.asarray(self.quat, dtype=float)[order][keep])
            self._ready = (tt[keep], np.asarray(self.xyz, dtype=float)[order][keep], rot)
        tt, xyz, rot = self._ready
        if self.static:
            return np.repeat(rot[-1].as_matrix()[None], len(t), axis=0), np.repeat(
                xyz[-1:], len(t), axis=0
            )
        lo, hi = tt[0], tt[-1]
        bad = (t < lo - 1e-9) | (t > hi + 1e-9)
        if np.any(bad):
            raise ValueError(
                f"tf {self.parent} -> {child}: time {t[bad][0]:.6f} s is outside the "
                f"transforms' span [{lo:.6f}, {hi:.6f}] s (no extrapolation)"
            )
        tq = np.clip(t, lo, hi)
        if len(tt) == 1:
            return np.repeat(rot.as_matrix()[None], len(t), axis=0), np.repeat(xyz, len(t), 0)
        p = np.column_stack([np.interp(tq, tt, xyz[:, i]) for i in range(3)])
        return Slerp(tt, rot)(tq).as_matrix(), p


class TransformTree:
    """Frames and their poses over time; :meth:`lookup` one frame in another."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}

    def add(self, parent: str, child: str, t: float, xyz, quat, static: bool) -> None:
        """One transform: ``child``'s pose in ``parent`` at time ``t`` (s).

        ``xyz`` metres, ``quat`` ``[x, y, z, w]``. A child has one parent (a tree);
        a second parent is a ValueError naming both.
        """
        parent, child = parent.lstrip("/"), child.lstrip("/")
        e = self._edges.get(child)
        if e is None:
            e = self._edges[child] = _Edge(parent, static)
        elif e.parent != parent:
            raise ValueError(f"tf: frame {child!r} has two parents, {e.parent!r} and {parent!r}")
        e.static = e.static and static
        e.t.append(float(t))
        e.xyz.append([float(v) for v in xyz])
        e.quat.append([float(v) for v in quat])
        e._ready = None

    @property
    def frames(self) -> set[str]:
        """Every frame named."""
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def _up(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
            if len(chain) > 64:
                raise ValueError(f"tf: a loop above frame {frame!r}")
        return chain

    def span(self, target: str, source: str) -> tuple[float, float]:
        """Times, s, at which every moving edge between the two frames is known."""
        lo, hi = -np.inf, np.inf
        for f in set(self._up(target.lstrip("/"))) ^ set(self._up(source.lstrip("/"))):
            e = self._edges.get(f)
            if e is not None and not e.static:
                lo, hi = max(lo, min(e.t)), min(hi, max(e.t))
        return float(lo), float(hi)

    def _in(self, chain: list[str], stop: str, t: np.ndarray):
        R = np.repeat(np.eye(3)[None], len(t), axis=0)
        p = np.zeros((len(t), 3))
        for f in chain:
            if f == stop:
                break
            Re, pe = self._edges[f].at(t, f)
            # pose of the chain's first frame in f's parent: T_parent_f T_f_first
            p = np.einsum("nij,nj->ni", Re, p) + pe
            R = Re @ R
        return R, p

    def lookup(self, target: str, source: str, t) -> tuple[np.ndarray, np.ndarray]:
        """Pose of frame ``source`` in frame ``target`` at times ``t``.

        Returns
        -------
        R : (N, 3, 3) array
            Rotation: a vector in ``source`` times it is the vector in ``target``.
        p : (N, 3) array
            ``source``'s origin in ``target``, m.

        Raises
        ------
        ValueError
            When the frames are not connected or a time is outside a moving edge's span.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a, b = self._up(target.lstrip("/")), self._up(source.lstrip("/"))
        common = next((f for f in b if f in a), None)
        if common is None:
            raise ValueError(
                f"tf: no transform between {target!r} and {source!r} "
                f"(frames known: {', '.join(sorted(self.frames)) or 'none'})"
            )
        Rs, ps = self._in(b, common, t)  # source in common
        Rt, pt = self._in(a, common, t)  # target in common
        RtT = np.transpose(Rt, (0, 2, 1))
        return RtT @ Rs, np.einsum("nij,nj->ni", RtT, ps - pt)

    def planar(self, target: str, source: str, t) -> np.ndarray:
        """``[x, y, yaw]`` ``(N, 3)`` of ``source`` in ``target`` (yaw of its x axis)."""
        R, p = self.lookup(target, source, t)
        return np.column_stack([p[:, 0], p[:, 1], np.arctan2(R[:, 1, 0], R[:, 0, 0])])

    def static_mount(self, base: str, frame: str) -> np.ndarray:
        """``[x, y, z, roll, pitch, yaw]`` of a frame fixed on ``base`` (URDF's rpy)."""
        R, p = self.lookup(base, frame, [self._any_time(base, frame)])
        rpy = Rotation.from_matrix(R[0]).as_euler("xyz")  # extrinsic x-y-z: Rz Ry Rx
        return np.concatenate([p[0], rpy])

    def _any_time(self, a: str, b: str) -> float:
        lo, hi = self.span(a, b)
        return 0.0 if not np.isfinite(lo) else 0.5 * (lo + hi)
