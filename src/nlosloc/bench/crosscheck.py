"""Cross-check of our image sources and renderer against pyroomacoustics' ISM.

A convex 2-D room has no edge exposed to a source inside it, so with
diffraction off both simulators should produce the same specular field. Our
room is one thin screen per side of the polygon (only the inner face of each
screen is reachable from inside a closed room); pyroomacoustics gets the same
polygon (``ShoeBox`` for the rectangle, whose lattice of images is found by a
different algorithm than ours, ``Room.from_corners`` otherwise).

Conventions, both read from the code and checked here: our path amplitude is
``gain / length`` (1/d, unit pressure at 1 m); pyroomacoustics 0.10.1 builds
its RIR from ``damping / dist`` (``simulation/ism.py::compute_ism_rir``), also
1/d. Levels are therefore compared **absolutely**, not relative to the direct
path. A pressure reflection coefficient R is an energy absorption 1 - R**2.

pyroomacoustics is an optional (test) dependency and is imported lazily.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment, minimize_scalar
from scipy.signal import firwin2

from nlosloc.sim.geometry import GeometryError, as_points, point_in_polygon
from nlosloc.sim.propagation.paths import PathConfig, find_paths
from nlosloc.sim.propagation.render import RenderConfig, render_paths
from nlosloc.sim.world import build_world


def room_corners(room: str) -> np.ndarray:
    """Corners of a named test room, counter-clockwise, ``(V, 2)`` metres.

    ``shoebox`` is a 6.0 m x 4.3 m rectangle, ``polygon`` a convex pentagon.
    """
    if room == "shoebox":
        return np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 4.3], [0.0, 4.3]])
    if room == "polygon":
        return np.array([[0.0, 0.0], [6.0, 0.0], [7.0, 3.0], [4.5, 5.0], [0.0, 4.0]])
    raise ValueError(f"room: expected 'shoebox' or 'polygon', got {room!r}")


def _default_placement(room: str) -> tuple[np.ndarray, np.ndarray]:
    """Source and receiver in general position (no path grazes a corner), metres."""
    receiver = [4.7, 2.9] if room == "shoebox" else [4.7, 2.6]
    return np.array([1.3, 1.1]), np.array(receiver)


def _as_inside(p, corners: np.ndarray, name: str) -> np.ndarray:
    """Validate a plan point strictly inside the room, ``(2,)`` metres."""
    q = as_points(p, name)
    if len(q) != 1 or not point_in_polygon(q[0], corners):
        raise GeometryError(f"{name}: expected one point inside the room, got {np.asarray(p)}")
    return q[0]


@dataclass(frozen=True)
class Arrivals:
    """One simulator's arrivals and rendered response.

    Attributes
    ----------
    delays : (N,) array
        Arrival times, samples from emission.
    amplitudes : (N,) array
        Pressure amplitudes at unit source amplitude at 1 m, 1/m.
    orders : (N,) int array
        Reflection orders.
    rir_start : int
        Sample index (from emission) of ``rir[0]``.
    rir : (L,) array
        Rendered impulse response, 1/m.
    t_paths, t_render : float
        Wall times of finding the arrivals and of rendering, seconds.
    """

    delays: np.ndarray
    amplitudes: np.ndarray
    orders: np.ndarray
    rir_start: int
    rir: np.ndarray
    t_paths: float
    t_render: float


def _timed(fn, repeat: int):
    """Result of ``fn()`` and its fastest wall time over ``repeat`` calls, seconds."""
    best, result = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return result, best


def ours_arrivals(corners, source, receiver, fs, c, order, reflection, render, repeat=1):
    """Our image sources (``find_paths``, diffraction off) and ``render_paths``.

    Parameters
    ----------
    corners : (V, 2) array
        Room polygon, metres; each side becomes a thin screen.
    source, receiver : (2,) arrays
        Plan positions, metres (placed at height 0, no floor or ceiling).
    fs : float
        Sample rate, Hz.
    c : float
        Speed of sound, m/s.
    order : int
        Highest reflection order.
    reflection : float
        Pressure reflection coefficient of every wall.
    render : RenderConfig
    repeat : int
        Runs; the times are the fastest.

    Returns
    -------
    Arrivals
        Amplitudes ``gain / length``.
    """
    sides = [np.array([corners[i], corners[(i + 1) % len(corners)]]) for i in range(len(corners))]
    world = build_world(sides, [reflection] * len(sides))
    cfg = PathConfig(reflection_order=order, diffraction=False, combined=False)
    s3, r3 = np.r_[source, 0.0], np.r_[receiver, 0.0]
    paths, t_paths = _timed(lambda: find_paths(world, s3, r3, cfg), repeat)
    (n0, ir), t_render = _timed(lambda: render_paths(paths, fs, c, render), repeat)
    return Arrivals(
        delays=np.array([p.delay(c) for p in paths]) * fs,
        amplitudes=np.array([p.gain / p.length for p in paths]),
        orders=np.array([p.order for p in paths], dtype=int),
        rir_start=n0,
        rir=ir,
        t_paths=t_paths,
        t_render=t_render,
    )


def pra_arrivals(room, corners, source, receiver, fs, c, order, reflection, repeat=1):
    """Visible image sources and RIR of pyroomacoustics for the same room.

    Same arguments as :func:`ours_arrivals` (``room`` picks ``ShoeBox`` or
    ``from_corners``); a fresh room per run, its construction not timed.
    Amplitude ``damping / dist`` as in ``compute_ism_rir``; the RIR starts
    ``frac_delay_length // 2`` samples before emission. Returns :class:`Arrivals`.
    """
    import pyroomacoustics as pra

    kw = dict(
        fs=int(fs),  # its RIR builder takes an integer rate
        max_order=order,
        materials=pra.Material(1.0 - reflection**2),  # energy absorption = 1 - R^2
        ray_tracing=False,
        air_absorption=False,
    )
    t_ism, t_rir = np.inf, np.inf
    for _ in range(repeat):
        if room == "shoebox":
            r = pra.ShoeBox(corners.max(axis=0), **kw)
        else:
            r = pra.Room.from_corners(corners.T, **kw)
        r.set_sound_speed(c)
        r.add_source(source)
        r.add_microphone(receiver)
        t0 = time.perf_counter()
        r.image_source_model()
        t1 = time.perf_counter()
        r.compute_rir()
        t_ism, t_rir = min(t_ism, t1 - t0), min(t_rir, time.perf_counter() - t1)
    img = r.sources[0]
    vis = np.asarray(r.visibility[0][0], bool)
    dist = np.linalg.norm(img.images[:, vis].astype(float) - receiver[:, None], axis=0)
    return Arrivals(
        delays=dist / c * fs,
        amplitudes=img.damping[0, vis].astype(float) / dist,
        orders=np.asarray(img.orders)[vis].astype(int),
        rir_start=-(pra.constants.get("frac_delay_length") // 2),
        rir=np.asarray(r.rir[0][0], float),
        t_paths=t_ism,
        t_render=t_rir,
    )


def match_arrivals(d_a, d_b, o_a, o_b, tol: float) -> np.ndarray:
    """One-to-one matching of two arrival lists by delay, within each reflection order.

    Parameters
    ----------
    d_a, d_b : (N,), (M,) arrays
        Delays, samples.
    o_a, o_b : (N,), (M,) int arrays
        Reflection orders.
    tol : float
        Largest accepted |delay difference|, samples; farther pairs stay unmatched.

    Returns
    -------
    (K, 2) int array
        Index pairs (into a, into b), K <= min(N, M).
    """
    d_a, d_b = np.asarray(d_a, float), np.asarray(d_b, float)
    o_a, o_b = np.asarray(o_a, int), np.asarray(o_b, int)
    pairs = []
    for k in np.union1d(o_a, o_b):
        i, j = np.flatnonzero(o_a == k), np.flatnonzero(o_b == k)
        cost = np.abs(d_a[i][:, None] - d_b[j][None, :])
        ri, ci = linear_sum_assignment(cost)
        keep = cost[ri, ci] <= tol
        pairs += list(zip(i[ri[keep]], j[ci[keep]], strict=True))
    return np.array(pairs, dtype=int).reshape(-1, 2)


def _peak(x: np.ndarray, i0: int, half: int) -> tuple[float, float]:
    """Sub-sample peak of a band-limited signal by sinc interpolation.

    Maximises x(t) = sum_n x[n] sinc(t - n) over ``|t - i0| <= 1`` using the
    samples within ``half`` of ``i0``. Returns (t in samples, x(t)).
    """
    n = np.arange(max(i0 - half, 0), min(i0 + half + 1, len(x)))
    res = minimize_scalar(
        lambda t: -float(x[n] @ np.sinc(t - n)),
        bounds=(i0 - 1.0, i0 + 1.0),
        method="bounded",
        options={"xatol": 1e-7},
    )
    return float(res.x), -float(res.fun)


def rir_arrivals(ir, start: int, delays, fs: float, band=(0.02, 0.8), taps: int = 129):
    """Arrival times and levels read off a rendered impulse response.

    The two renderers differ near Nyquist (our Kaiser-windowed sinc, their
    Hann-windowed sinc) and near DC (pyroomacoustics high-passes its RIR at
    10 Hz by default, which tilts the baseline under late arrivals by up to
    0.2 dB), so the response is first band-passed with a common zero-phase
    FIR h whose gain, a sin^2 bump over ``band``, is zero where they differ.
    Each arrival is then A h(t - tau): band-limited, so sinc interpolation of
    its samples is exact, with its peak at tau and height A h(0). The smooth
    gain keeps h short (|h| < 0.5 % of h(0) beyond 8 samples), so neighbours
    more than ~8 samples away bias the readings by under 0.01 sample.

    Parameters
    ----------
    ir : (N,) array
        Impulse response, pressure per unit source amplitude at 1 m.
    start : int
        Sample index (from emission) of ``ir[0]``.
    delays : (K,) array
        Expected arrival times, seconds (each peak is sought within a sample).
    fs : float
        Sample rate, Hz.
    band : (2,) tuple of float
        Where h's gain is nonzero, fractions of Nyquist.
    taps : int
        Odd FIR length.

    Returns
    -------
    times : (K,) array
        Peak times, samples from emission.
    amplitudes : (K,) array
        Peak height / h(0): the arrival's amplitude, 1/m.
    """
    lo_f, hi_f = band
    f = np.linspace(0.0, 1.0, 513)
    # H(f) = sin^2(pi (f - lo) / (hi - lo)) on the band, 0 elsewhere
    gain = np.where((f > lo_f) & (f < hi_f), np.sin(np.pi * (f - lo_f) / (hi_f - lo_f)) ** 2, 0.0)
    h = firwin2(taps, f, gain, window=("kaiser", 8.0))
    half = taps // 2
    # pad so windows at either end stay inside; y[i] is sample (i + lo)
    lo = start - 2 * half
    x = np.concatenate([np.zeros(2 * half), np.asarray(ir, float), np.zeros(2 * half)])
    y = np.convolve(x, h)[half : half + len(x)]
    out = [_peak(y, int(round(d * fs)) - lo, half) for d in np.asarray(delays, float)]
    t, a = np.array(out, dtype=float).reshape(-1, 2).T
    return t + lo, a / h[half]


def _isolated(delays, others, gap: float) -> np.ndarray:
    """Mask of ``delays`` (samples) with no entry of ``others`` within ``gap`` but themselves."""
    dd = np.abs(np.asarray(delays)[:, None] - np.asarray(others)[None, :])
    return np.sum(dd < gap, axis=1) <= 1


def _db(x):
    """20 log10 |x|."""
    return 20.0 * np.log10(np.abs(x))


def _max(x) -> float:
    """Largest |x|, 0 for an empty array."""
    return float(np.max(np.abs(x))) if len(x) else 0.0


def compare_paths(ours: Arrivals, pra: Arrivals, pairs: np.ndarray, order: int) -> dict:
    """Counts and the largest delay (samples) and level (dB) differences of matched pairs.

    Differences are ours - pra; also per reflection order 0..``order``.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    dt = ours.delays[i] - pra.delays[j]
    dl = _db(ours.amplitudes[i]) - _db(pra.amplitudes[j])
    out = {
        "n_ours": len(ours.delays),
        "n_pra": len(pra.delays),
        "n_matched": len(pairs),
        "n_unmatched_ours": len(ours.delays) - len(pairs),
        "n_unmatched_pra": len(pra.delays) - len(pairs),
        "paths_max_dt_samples": _max(dt),
        "paths_max_dlevel_db": _max(dl),
    }
    for k in range(order + 1):
        sel = ours.orders[i] == k
        out[f"n_matched_order{k}"] = int(sel.sum())
        out[f"paths_max_dt_samples_order{k}"] = _max(dt[sel])
        out[f"paths_max_dlevel_db_order{k}"] = _max(dl[sel])
    return out


def compare_rirs(ours: Arrivals, pra: Arrivals, pairs: np.ndarray, fs, isolation) -> dict:
    """Peak times (samples) and levels (dB) of isolated arrivals in both RIRs.

    An arrival is isolated when no other (of ours, or of pra's unmatched) lies
    within ``isolation`` samples. Reports ours against pra and each RIR
    against its own arrival list.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    others = np.concatenate([ours.delays, np.delete(pra.delays, j)])
    keep = _isolated(ours.delays[i], others, isolation)
    i, j = i[keep], j[keep]
    tau = ours.delays[i] / fs
    t_o, a_o = rir_arrivals(ours.rir, ours.rir_start, tau, fs)
    t_p, a_p = rir_arrivals(pra.rir, pra.rir_start, tau, fs)
    return {
        "n_rir_compared": len(i),
        "rir_max_dt_samples": _max(t_o - t_p),
        "rir_max_dlevel_db": _max(_db(a_o) - _db(a_p)),
        "rir_ours_max_dt_samples": _max(t_o - ours.delays[i]),
        "rir_ours_max_dlevel_db": _max(_db(a_o) - _db(ours.amplitudes[i])),
        "rir_pra_max_dt_samples": _max(t_p - pra.delays[j]),
        "rir_pra_max_dlevel_db": _max(_db(a_p) - _db(pra.amplitudes[j])),
    }


def crosscheck_ism(
    room: str = "shoebox",
    order: int = 3,
    fs: float = 48000.0,
    c: float = 343.0,
    reflection: float = 0.8,
    source=None,
    receiver=None,
    match_tol: float = 0.5,
    isolation: float = 8.0,
    render: RenderConfig | None = None,
    repeat: int = 1,
) -> dict:
    """Compare our image sources and RIR with pyroomacoustics' ISM in a convex 2-D room.

    Parameters
    ----------
    room : str
        ``shoebox`` or ``polygon`` (see :func:`room_corners`).
    order : int
        Highest reflection order, both simulators.
    fs : float
        Sample rate, a whole number of Hz (pyroomacoustics takes an integer).
    c : float
        Speed of sound, m/s.
    reflection : float
        Pressure reflection coefficient of every wall, in (0, 1].
    source, receiver : (2,) arrays or None
        Plan positions inside the room, metres (None: a default placement).
    match_tol : float
        Largest |delay difference| of a matched pair, samples.
    isolation : float
        An arrival enters the RIR comparison when no other lies within this, samples.
    render : RenderConfig or None
        Our renderer's settings (None: defaults).
    repeat : int
        Runs of each simulator; times are the fastest.

    Returns
    -------
    dict
        JSON-serialisable; differences are ours - pra. The configuration;
        counts ``n_ours``, ``n_pra`` (images visible at the receiver),
        ``n_matched``, ``n_unmatched_ours``, ``n_unmatched_pra`` (nonzero is a
        failure); path lists ``paths_max_dt_samples``, ``paths_max_dlevel_db``
        and, per order k, ``n_matched_order{k}``, ``paths_max_dt_samples_order{k}``,
        ``paths_max_dlevel_db_order{k}``; rendered RIRs ``n_rir_compared``,
        ``rir_max_dt_samples``, ``rir_max_dlevel_db`` (ours against pra) and
        ``rir_{ours,pra}_max_dt_samples``, ``rir_{ours,pra}_max_dlevel_db``
        (each RIR against its own arrivals); wall times, seconds,
        ``time_ours_paths_s`` (find_paths), ``time_ours_render_s``,
        ``time_ours_s``, ``time_pra_ism_s`` (image_source_model),
        ``time_pra_rir_s`` (compute_rir), ``time_pra_s``.
    """
    corners = room_corners(room)
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        raise ValueError(f"order: expected an integer >= 0, got {order!r}")
    if not (fs > 0 and float(fs).is_integer()):
        raise ValueError(f"fs: expected a positive whole number of Hz, got {fs!r}")
    if not 0.0 < reflection <= 1.0:
        raise ValueError(f"reflection: expected a value in (0, 1], got {reflection!r}")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise ValueError(f"repeat: expected an integer >= 1, got {repeat!r}")
    s_def, r_def = _default_placement(room)
    src = _as_inside(s_def if source is None else source, corners, "source")
    rec = _as_inside(r_def if receiver is None else receiver, corners, "receiver")
    args = (src, rec, fs, c, order, reflection)

    # both simulators on the same walls, absorption, order and speed of sound
    ours = ours_arrivals(corners, *args, render or RenderConfig(), repeat)
    pra = pra_arrivals(room, corners, *args, repeat)
    # one-to-one by delay within each order; unmatched arrivals are counted
    pairs = match_arrivals(ours.delays, pra.delays, ours.orders, pra.orders, match_tol)
    out = {
        "room": room, "order": order, "fs": float(fs), "c": float(c),
        "reflection": float(reflection), "source": src.tolist(), "receiver": rec.tolist(),
    }  # fmt: skip
    out |= compare_paths(ours, pra, pairs, order)
    out |= compare_rirs(ours, pra, pairs, fs, isolation)
    out |= {
        "time_ours_paths_s": ours.t_paths,
        "time_ours_render_s": ours.t_render,
        "time_ours_s": ours.t_paths + ours.t_render,
        "time_pra_ism_s": pra.t_paths,
        "time_pra_rir_s": pra.t_render,
        "time_pra_s": pra.t_paths + pra.t_render,
    }
    return out
