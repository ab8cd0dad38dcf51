"""Figures. Every function takes ``ax=None`` and returns the axes it drew on.

matplotlib is imported lazily, so the numeric core never pulls it in.
"""

from __future__ import annotations

import numpy as np

from nlosloc.io.files import atomic_write

_KIND_STYLE = {
    "direct": ("tab:green", "-"),
    "reflection": ("tab:blue", "-"),
    "diffraction": ("tab:red", "-"),
    "reflection-diffraction": ("tab:purple", "--"),
    "diffraction-reflection": ("tab:orange", "--"),
}


def _axes(ax, **fig_kw):
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(**fig_kw)
    return ax


def plot_scene(sim, ax=None, event: int = 0, max_paths: int = 8):
    """Plan view of a simulation: walls, edges, robot, array, camera view, targets, paths.

    Parameters
    ----------
    sim : nlosloc.sim.simulate.Simulation
    ax : matplotlib axes, optional
    event : int
        Whose paths (to the array centre) are drawn.
    max_paths : int
        Draw at most this many paths, earliest first.

    Returns
    -------
    matplotlib axes
    """
    from matplotlib.patches import Polygon, Wedge

    ax = _axes(ax, figsize=(7, 6))
    scene = sim.scene
    world = scene.world()
    for wall in scene.walls:
        out = wall.outline()
        if wall.thickness == 0:
            ax.plot(out[:, 0], out[:, 1], color="0.2", lw=3, solid_capstyle="butt")
        else:
            ax.add_patch(Polygon(out, closed=True, fc="0.75", ec="0.2", lw=1))
    apex = np.array([e.apex for e in world.edges]).reshape(-1, 2)
    ax.plot(apex[:, 0], apex[:, 1], "k^", ms=6, label="diffracting edges")

    traj = sim.true_poses
    ax.plot(traj[:, 0], traj[:, 1], color="0.5", lw=1, ls=":", label="robot path")
    rec = sim.events[event]
    x, y, yaw = rec.pose
    cam = scene.camera
    a0 = np.degrees(yaw + cam.yaw - 0.5 * cam.fov)
    ax.add_patch(
        Wedge((x, y), cam.max_range, a0, a0 + np.degrees(cam.fov), fc="gold", alpha=0.12, ec="none")
    )
    ax.plot(rec.mics[:, 0], rec.mics[:, 1], "o", color="k", ms=2)
    ax.annotate(
        "",
        xy=(x + 0.4 * np.cos(yaw), y + 0.4 * np.sin(yaw)),
        xytext=(x, y),
        arrowprops={"arrowstyle": "->", "color": "k"},
    )
    if len(scene.positions):
        for i, p in enumerate(scene.positions, start=1):
            ax.plot(*p, "o", mfc="none", mec="0.4", ms=7)
            ax.annotate(
                str(i), p, textcoords="offset points", xytext=(5, 3), fontsize=8, color="0.3"
            )
    ev = np.array([e.position[:2] for e in scene.events])
    ax.plot(ev[:, 0], ev[:, 1], "*", color="tab:red", ms=12, label="target")

    c = scene.speed_of_sound
    seen = set()
    for p in sorted(rec.centre_paths, key=lambda p: p.length)[:max_paths]:
        if p.vertical != "none":
            continue
        color, ls = _KIND_STYLE.get(p.kind, ("0.5", "-"))
        label = p.kind if p.kind not in seen else None
        seen.add(p.kind)
        ax.plot(p.points[:, 0], p.points[:, 1], color=color, ls=ls, lw=1, alpha=0.8, label=label)
        ax.annotate(
            f"{p.delay(c) * 1e3:.1f} ms",
            p.points[-2],
            fontsize=7,
            color=color,
            textcoords="offset points",
            xytext=(3, -8),
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{scene.name}: event {event} at t = {rec.t:.2f} s")
    ax.legend(loc="best", fontsize=7)
    return ax


def plot_signals(sim, ax=None, event: int = 0, channels=None, window: float = 0.03):
    """Microphone signals around one event, each path's arrival marked.

    Parameters
    ----------
    sim : nlosloc.sim.simulate.Simulation
    ax : matplotlib axes, optional
    event : int
    channels : list of int, optional
        Default: all.
    window : float
        Seconds shown after the first arrival.

    Returns
    -------
    matplotlib axes
    """
    ax = _axes(ax, figsize=(8, 6))
    s = sim.session
    rec = sim.events[event]
    c = sim.scene.speed_of_sound
    channels = range(s.audio.shape[1]) if channels is None else channels
    first = min(p.length for ps in rec.paths for p in ps) / c + rec.t
    t0 = first - 0.002
    n0 = int(max(t0 * s.sample_rate, 0))
    n1 = int(min((first + window) * s.sample_rate, len(s.audio)))
    t = np.arange(n0, n1) / s.sample_rate
    seg = s.audio[n0:n1]
    scale = 1.2 * np.max(np.abs(seg)) if seg.size and np.max(np.abs(seg)) > 0 else 1.0
    seen = set()
    for row, m in enumerate(channels):
        ax.plot((t - rec.t) * 1e3, seg[:, m] / scale + row, color="k", lw=0.6)
        for p in rec.paths[m]:
            ta = rec.t + p.delay(c)
            if t0 <= ta <= t[-1] and p.vertical == "none":
                color, ls = _KIND_STYLE.get(p.kind, ("0.5", "-"))
                label = p.kind if p.kind not in seen else None
                seen.add(p.kind)
                ax.plot(
                    [(ta - rec.t) * 1e3] * 2,
                    [row - 0.45, row + 0.45],
                    color=color,
                    ls=ls,
                    lw=1,
                    label=label,
                )
    ax.set_yticks(range(len(list(channels))), [f"mic {m}" for m in channels])
    ax.set_xlabel("time after emission (ms)")
    ax.set_title(f"{sim.scene.name}: event {event}, signals with path arrivals")
    ax.legend(loc="upper right", fontsize=7)
    return ax


def save_simulation_figure(sim, path, event: int = 0):
    """Write the scene and the signals of one event side by side to an image file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1, 1.1]})
    plot_scene(sim, ax=a1, event=event)
    plot_signals(sim, ax=a2, event=event)
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)
    return path


def plot_event_signals(session, analysis, ax=None, channels=None, before=0.002, after=0.02):
    """Microphone signals of one detected event with its arrivals marked (the paper's Fig. 10).

    Parameters
    ----------
    session : nlosloc.io.Session
    analysis : nlosloc.audio.frontend.EventAnalysis
    ax : matplotlib axes, optional
    channels : list of int, optional
        Default: all.
    before, after : float
        Seconds shown before the first arrival and after the last.

    Returns
    -------
    matplotlib axes
    """
    ax = _axes(ax, figsize=(8, 6))
    fs = session.sample_rate
    arrs = analysis.arrivals
    t_first = analysis.t
    t_last = arrs[-1].onset if arrs else t_first
    n0 = int(max((t_first - before - session.start_time) * fs, 0))
    n1 = int(min((t_last + after - session.start_time) * fs, len(session.audio)))
    seg = np.asarray(session.audio[n0:n1], dtype=float)
    t = (np.arange(n0, n1) / fs + session.start_time - t_first) * 1e3
    channels = list(range(seg.shape[1])) if channels is None else list(channels)
    scale = 1.2 * (np.max(np.abs(seg)) or 1.0)
    for row, m in enumerate(channels):
        ax.plot(t, seg[:, m] / scale + row, color="k", lw=0.6)
    colors = ["tab:red", "tab:blue", "tab:orange", "tab:purple", "tab:green", "tab:brown"]
    for i, a in enumerate(arrs):
        x = (a.onset - t_first) * 1e3
        col = colors[i % len(colors)]
        ax.axvline(x, color=col, lw=1, ls="--")
        ax.annotate(
            f"{i + 1}: {np.degrees(a.azimuth):+.1f}°",
            (x, len(channels) - 0.4),
            color=col,
            fontsize=7,
            rotation=90,
            va="top",
            ha="right",
        )
    ax.set_yticks(range(len(channels)), [f"mic {m}" for m in channels])
    ax.set_xlabel("time after the first arrival (ms)")
    kind = analysis.published_nlos_test()
    verdict = {True: "NLOS (first weaker)", False: "LOS (first strongest)", None: "one arrival"}[
        kind
    ]
    ax.set_title(f"event at {t_first:.3f} s: {len(arrs)} arrivals, {verdict}")
    return ax


def plot_direction_map(analysis, ax=None):
    """Short-time SRP-PHAT direction map of one event: direction against time, power in colour.

    Parameters
    ----------
    analysis : nlosloc.audio.frontend.EventAnalysis
    ax : matplotlib axes, optional

    Returns
    -------
    matplotlib axes
    """
    ax = _axes(ax, figsize=(8, 4))
    times, grid, srp, power = analysis.direction_map
    # SRP-PHAT of each window relative to its own peak; windows within 6 dB of the noise
    # are blanked
    loud = power > 4.0 * analysis.noise_power
    rel = srp / np.maximum(srp.max(axis=1, keepdims=True), 1e-30)
    img = np.where(loud[:, None], rel**4, np.nan)
    az = np.degrees(np.angle(np.exp(1j * grid)))
    order = np.argsort(az)
    t = (times - analysis.t) * 1e3
    mesh = ax.pcolormesh(
        t, az[order], img[:, order].T, shading="nearest", cmap="magma", vmin=0, vmax=1
    )
    for a in analysis.arrivals:
        ax.plot((a.onset - analysis.t) * 1e3, np.degrees(a.azimuth), "o", mfc="none", mec="cyan")
    ax.figure.colorbar(mesh, ax=ax, label="(SRP / window's peak)^4")
    ax.set_xlabel("time after the first arrival (ms)")
    ax.set_ylabel("azimuth, robot frame (deg)")
    ax.set_title("direction map (SRP-PHAT, 1 ms windows)")
    return ax


def plot_observation(obs, ax=None, truth=None, ray_length: float = 6.0):
    """Plan view of one event as perceived (the paper's Fig. 4).

    The latest scan's points, the walls and occluding edges known then, the
    array, the arrival rays (first in red, later ones in blue), the
    diffraction and reflection points and, with ``truth``, the target.

    Parameters
    ----------
    obs : nlosloc.observe.EventObservation
    ax : matplotlib axes, optional
    truth : (2,) array, optional
        True target position (only for display).
    ray_length : float
        Metres drawn along each arrival's direction.

    Returns
    -------
    matplotlib axes
    """
    ax = _axes(ax, figsize=(7, 6))
    if len(obs.scan_points):
        ax.plot(obs.scan_points[:, 0], obs.scan_points[:, 1], ".", color="0.6", ms=2, label="scan")
    for i, w in enumerate(obs.walls):
        ax.plot(
            [w.p0[0], w.p1[0]],
            [w.p0[1], w.p1[1]],
            color="k",
            lw=2,
            label="walls" if i == 0 else None,
        )
    if obs.edges:
        e = np.array([x.point for x in obs.edges])
        ax.plot(e[:, 0], e[:, 1], "k^", ms=7, mfc="none", label="occluding edges")
    o = obs.origin
    ax.plot(*o, "ko", ms=5)
    for i, a in enumerate(obs.analysis.arrivals):
        d = np.array([np.cos(a.azimuth_map), np.sin(a.azimuth_map)])
        col = "tab:red" if i == 0 else "tab:blue"
        ax.plot(
            [o[0], o[0] + ray_length * d[0]],
            [o[1], o[1] + ray_length * d[1]],
            color=col,
            lw=0.8,
            ls="-" if i == 0 else "--",
            label="first arrival" if i == 0 else ("later arrivals" if i == 1 else None),
        )
    if obs.diffraction is not None and obs.diffraction.matched:
        ax.plot(*obs.diffraction.point, "s", color="tab:red", ms=8, label="diffraction point")
    pts = [r.point for r in obs.reflections if r.matched]
    if pts:
        p = np.array(pts)
        ax.plot(p[:, 0], p[:, 1], "D", color="tab:blue", ms=7, label="reflection points")
    if len(obs.detections):
        ax.plot(obs.detections[:, 0], obs.detections[:, 1], "g+", ms=10, label="detections")
    if truth is not None:
        ax.plot(*truth, "*", color="tab:green", ms=14, label="target (truth)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    loss = "" if obs.loss_db is None else f", L_d = {obs.loss_db:.1f} dB"
    ax.set_title(f"event at {obs.t:.3f} s: {obs.kind.upper()}{loss}")
    ax.legend(loc="best", fontsize=7)
    return ax


def save_inspection_figure(session, obs, path, truth=None):
    """Signals, direction map and plan view of one event side by side, to an image file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(20, 6.5), gridspec_kw={"width_ratios": [1, 1.1, 1]})
    plot_event_signals(session, obs.analysis, ax=axes[0])
    plot_direction_map(obs.analysis, ax=axes[1])
    axes[1].set_xlim(-2, None)
    plot_observation(obs, ax=axes[2], truth=truth)
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=100))
    plt.close(fig)
    return path


def _extent(grid):
    r = grid.resolution
    return (grid.xs[0] - r / 2, grid.xs[-1] + r / 2, grid.ys[0] - r / 2, grid.ys[-1] + r / 2)


def plot_grid_field(
    field,
    grid,
    ax=None,
    title="",
    log=False,
    truth=None,
    estimate=None,
    walls=None,
    cmap="viridis",
    robot=None,
    label=None,
):
    """A field over the grid (a belief or a likelihood), with walls, truth and estimate.

    Parameters
    ----------
    field : (ny, nx) array
        Values (or log values with ``log=True``, shown relative to their maximum).
    grid : nlosloc.filter.Grid
    ax : matplotlib axes, optional
    title : str
    log : bool
    truth, estimate : (2,) arrays, optional
    walls : list of Segment, optional
    robot : (2,) array, optional
        The array centre (drawn as the robot), m.
    label : str, optional
        Colour bar label (default: what the values are, relative to their maximum).

    Returns
    -------
    matplotlib axes
    """
    ax = _axes(ax, figsize=(6, 5))
    img = np.exp(field - np.max(field)) if log else field / max(float(np.max(field)), 1e-300)
    im = ax.imshow(
        img,
        origin="lower",
        extent=_extent(grid),
        cmap=cmap,
        vmin=0,
        vmax=1,
        interpolation="nearest",
    )
    default = "likelihood / its maximum" if log else "value / its maximum"
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=label or default)
    for w in walls or []:
        ax.plot([w.p0[0], w.p1[0]], [w.p0[1], w.p1[1]], color="w", lw=1.5)
    if robot is not None:
        ax.plot(*robot, marker="s", ms=8, mfc="tab:orange", mec="k", ls="none", label="array")
    if truth is not None:
        ax.plot(*truth, "o", mfc="none", mec="tab:cyan", ms=10, mew=2, label="truth")
    if estimate is not None:
        ax.plot(*estimate, "o", mfc="none", mec="tab:red", ms=10, mew=2, label="estimate")
    if truth is not None or estimate is not None or robot is not None:
        ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def save_localization_figures(result, folder, truth=None, fmt: str = "png"):
    """The paper's figures for every event of a localization, into ``folder``.

    ``likelihood-NN``: the event's auditory likelihood (Fig. 7, joint);
    ``update-NN``: the belief before and after the event (Fig. 2);
    ``final``: the final belief with the estimate and the truth (Fig. 11).
    Each with a colour bar, the walls, the array, the truth and the estimate;
    ``fmt`` is ``png``, or ``svg`` / ``pdf`` for vector figures. Returns the
    paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    grid = result.grid
    paths = []
    for k, ev in enumerate(result.events):
        tr = None
        if truth is not None and len(truth):
            tr = truth[int(np.argmin(np.abs(truth[:, 0] - ev.t)))][1:3]
        walls = ev.observation.walls if ev.observation is not None else None
        robot = ev.observation.origin if ev.observation is not None else None
        if ev.log_likelihood is not None:
            fig, ax = plt.subplots(figsize=(6, 5))
            plot_grid_field(
                ev.log_likelihood,
                grid,
                ax=ax,
                log=True,
                truth=tr,
                walls=walls,
                title=f"event {k} ({ev.kind}): auditory likelihood",
                cmap="magma",
                robot=robot,
            )
            p = folder / f"likelihood-{k:02d}.{fmt}"
            paths.append(_save(fig, p))
        if ev.prior is not None and ev.posterior is not None:
            fig, (a, b) = plt.subplots(1, 2, figsize=(11, 5))
            plot_grid_field(
                ev.prior,
                grid,
                ax=a,
                truth=tr,
                walls=walls,
                title=f"event {k}: belief before",
                robot=robot,
                label="belief / its maximum",
            )
            plot_grid_field(
                ev.posterior,
                grid,
                ax=b,
                truth=tr,
                estimate=(ev.x, ev.y),
                walls=walls,
                title=f"after (error {_err(ev, tr)})",
                robot=robot,
                label="belief / its maximum",
            )
            p = folder / f"update-{k:02d}.{fmt}"
            paths.append(_save(fig, p))
    if result.events:
        ev = result.events[-1]
        tr = None if truth is None or not len(truth) else truth[-1][1:3]
        fig, ax = plt.subplots(figsize=(6, 5))
        plot_grid_field(
            result.final_belief,
            grid,
            ax=ax,
            truth=tr,
            estimate=(ev.x, ev.y),
            walls=ev.observation.walls if ev.observation else None,
            title=f"final belief ({result.config.method}), error {_err(ev, tr)}",
            robot=ev.observation.origin if ev.observation else None,
            label="belief / its maximum",
        )
        p = folder / f"final.{fmt}"
        paths.append(_save(fig, p))
    return paths


def _save(fig, path, dpi: int = 90):
    """Lay out, write and close a figure; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=dpi))
    plt.close(fig)
    return path


def _err(ev, tr):
    return "-" if tr is None else f"{np.hypot(ev.x - tr[0], ev.y - tr[1]):.2f} m"
