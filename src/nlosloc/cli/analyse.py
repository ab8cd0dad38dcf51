"""``nlosloc localize``, ``inspect`` and ``calibrate``: the estimator on a session."""

from __future__ import annotations

import sys

from nlosloc.errors import NlosError
from nlosloc.io.files import atomic_text, atomic_write, refuse_overwriting


def localize_config(args):
    """The effective :class:`LocalizeConfig`: ``--config`` (or the defaults), then the flags."""
    import dataclasses

    from nlosloc.localizer import LocalizeConfig

    cfg = LocalizeConfig() if args.config is None else LocalizeConfig.from_toml(args.config)
    flags = {k: getattr(args, k) for k in ("method", "speed", "resolution")}
    flags = {k: v for k, v in flags.items() if v is not None}
    if "resolution" in flags and not flags["resolution"] > 0:
        raise NlosError(f"--resolution: expected a cell size > 0 m, got {flags['resolution']:g}")
    if "speed" in flags and not flags["speed"] >= 0:
        raise NlosError(f"--speed: expected a speed >= 0 m/s, got {flags['speed']:g}")
    return dataclasses.replace(cfg, **flags) if flags else cfg


def cmd_localize(args) -> int:
    """``nlosloc localize SESSION --out F``: a ``nlosloc-result/1`` file, and figures."""
    import numpy as np
    from rich.console import Console
    from rich.progress import Progress

    from nlosloc.io import read_session
    from nlosloc.localizer import localize

    cfg = localize_config(args)
    if args.print_config:
        print(cfg.to_toml(), end="")
        return 0
    session = read_session(args.session, _limits(args))
    refuse_overwriting([args.out, args.belief], session.files)
    calib = None
    if args.calibration is not None:
        from nlosloc.likelihood.calibration import Calibration

        calib = Calibration.from_json(args.calibration)
    console = Console(stderr=True)
    keep = args.plot is not None or args.belief is not None
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("localizing", total=None)
        res = localize(
            session,
            cfg,
            calibration=calib,
            keep_beliefs=keep,
            progress=lambda d, t: bar.update(task, completed=d, total=t),
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    res.write(args.out)
    print(f"wrote {args.out} ({len(res.events)} events, method {cfg.method})")
    warned = _warn(res)
    if args.belief is not None:
        posteriors: list[np.ndarray] = []
        for e in res.events:
            assert e.posterior is not None  # kept: --belief turns keep_beliefs on
            posteriors.append(e.posterior)
        arrays = {
            "xs": res.grid.xs,
            "ys": res.grid.ys,
            "final": res.final_belief,
            "t": np.array([e.t for e in res.events]),
            "posteriors": np.stack(posteriors) if res.events else np.zeros(0),
        }
        atomic_write(args.belief, lambda p: _savez(p, arrays))
        print(f"wrote {args.belief}")
    if args.plot is not None:
        from nlosloc.viz import save_localization_figures

        paths = save_localization_figures(res, args.plot, truth=session.truth, fmt=args.format)
        print(f"wrote {len(paths)} figures to {args.plot}/")
    sure = [f for f in res.findings if f.sure]
    if sure:
        print(f"nlosloc: error: {sure[0].message}", file=sys.stderr)
        return 2
    if args.strict and warned:
        print(f"nlosloc: error: --strict: {warned} warnings (see above)", file=sys.stderr)
        return 2
    return 0


def _savez(path, arrays: dict) -> None:
    """``np.savez_compressed`` to exactly ``path`` (it appends ``.npz`` to a bare name)."""
    import numpy as np

    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def _limits(args):
    """The reader's limits: the defaults, the speed of sound's span widened by ``--force``."""
    from nlosloc.io import ReadLimits

    return ReadLimits(speed_of_sound=(1.0, 1e5)) if getattr(args, "force", False) else None


def _warn(res) -> int:
    """One stderr line per session finding and per event that is not ``ok``; their count."""
    n = 0
    for f in res.findings:
        print(f"nlosloc: warning: {f.code}: {f.message}", file=sys.stderr)
        n += 1
    for k, e in enumerate(res.events):
        if e.verdict is not None and e.verdict.status != "ok":
            print(
                f"nlosloc: warning: event {k} (t = {e.t:.3f} s): {e.verdict.line()}",
                file=sys.stderr,
            )
            n += 1
    return n


def cmd_evaluate(args) -> int:
    """``nlosloc evaluate RESULT SESSION``: each event's error against the truth."""
    import json

    from rich.console import Console
    from rich.table import Table

    from nlosloc.evaluate import errors_against_truth, read_result, summary
    from nlosloc.io import read_session, read_truth

    if not args.window > 0:
        raise NlosError(f"--window: expected a time > 0 s, got {args.window:g}")
    estimates = read_result(args.result)
    session = read_session(args.session)
    refuse_overwriting([args.json], [*session.files, args.result])
    truth_file = args.session / "truth.csv"
    if not truth_file.is_file():
        raise NlosError(f"{truth_file}: no truth to evaluate against")
    session.truth = read_truth(truth_file)  # strictly: evaluation needs it whole
    errors = errors_against_truth(estimates, session.truth, args.window)
    table = Table(title=f"{args.result} against {args.session}/truth.csv")
    for col in ("event", "t (s)", "kind", "status", "x (m)", "y (m)", "error (m)"):
        table.add_column(col, justify="right")
    for k, (e, err) in enumerate(zip(estimates, errors, strict=True)):
        shown = "no truth" if err != err else f"{err:.3f}"
        st = e.status or "-"
        table.add_row(str(k), f"{e.t:.4f}", e.kind, st, f"{e.x:.3f}", f"{e.y:.3f}", shown)
    console = Console(width=max(Console().width, 90))
    console.print(table)
    s = summary(errors)
    if s["n"]:
        console.print(
            f"{s['n']} events: median {s['median']:.3f} m, mean {s['mean']:.3f} m, "
            f"p90 {s['p90']:.3f} m, last {errors[-1]:.3f} m"
            + (f"; {s['unmatched']} without truth" if s["unmatched"] else "")
        )
        ok = summary([err for e, err in zip(estimates, errors, strict=True) if e.status == "ok"])
        if ok["n"]:
            console.print(
                f"{ok['n']} events ok: median {ok['median']:.3f} m, p90 {ok['p90']:.3f} m"
            )
    else:
        console.print(f"no event has a truth row within {args.window:g} s before it")
    if args.json is not None:
        rows = [None if err != err else err for err in errors]
        ok_rows = [e.status == "ok" for e in estimates]
        atomic_text(args.json, json.dumps({"errors": rows, "ok": ok_rows, "summary": s}, indent=2))
        console.print(f"wrote {args.json}")
    return 0


def cmd_calibrate_array(args) -> int:
    """``nlosloc calibrate-array SESSION``: the positions the first arrivals imply."""
    import json

    from rich.console import Console
    from rich.table import Table

    from nlosloc.audio.frontend import analyse_audio
    from nlosloc.checks.geometry import calibrate_array
    from nlosloc.io import read_session

    session = read_session(args.session)
    refuse_overwriting([args.out], session.files)
    fit = calibrate_array(session, analyse_audio(session))
    if fit is None:
        raise NlosError(
            f"{args.session}: fewer than 3 first arrivals 15 dB over the noise: nothing to fit"
        )
    if fit.n_events < 8 or fit.spread < 0.3:
        raise NlosError(
            f"{args.session}: {fit.n_events} first arrivals spanning a direction spread of "
            f"{fit.spread:.2f} (need 8 and 0.3): record claps from around the array"
        )
    console = Console(width=max(Console().width, 90))
    table = Table(title=f"{args.session}: microphone positions from {fit.n_events} first arrivals")
    for col in ("mic", "declared x, y (m)", "fitted x, y (m)", "shift (mm)"):
        table.add_column(col, justify="right")
    for k, (d, p, sh) in enumerate(zip(fit.declared, fit.positions, fit.shift, strict=True)):
        table.add_row(
            str(k), f"{d[0]:+.4f}, {d[1]:+.4f}", f"{p[0]:+.4f}, {p[1]:+.4f}", f"{sh * 1e3:.1f}"
        )
    console.print(table)
    console.print(
        f"TDOA misfit {fit.misfit_declared * 1e6:.2f} us with the declared positions, "
        f"{fit.misfit_fitted * 1e6:.2f} us fitted; direction spread {fit.spread:.2f}"
    )
    if list(fit.order) != list(range(len(fit.order))):
        console.print(
            f"channel k sits where the manifest puts microphone order[k]: {fit.order.tolist()}"
        )
    rows = [[round(float(v), 6) for v in p] for p in fit.positions]
    console.print("session.toml: [array] positions = " + json.dumps(rows), markup=False)
    if args.out is not None:
        doc = {
            "session": str(args.session),
            "positions": rows,
            "declared": fit.declared.tolist(),
            "shift_m": fit.shift.tolist(),
            "order": fit.order.tolist(),
            "misfit_declared_s": fit.misfit_declared,
            "misfit_fitted_s": fit.misfit_fitted,
            "events": fit.n_events,
            "spread": fit.spread,
        }
        atomic_text(args.out, json.dumps(doc, indent=2))
        console.print(f"wrote {args.out}")
    return 0


def cmd_inspect(args) -> int:
    """``nlosloc inspect SESSION``: the events, arrivals, edges and walls found."""
    import json

    import numpy as np
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from nlosloc.io import read_session
    from nlosloc.observe import observe_session

    session = read_session(args.session)
    refuse_overwriting([args.json], session.files)
    console = Console(width=max(Console().width, 120))
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("inspecting events", total=None)
        obs = observe_session(session, progress=lambda d, t: bar.update(task, completed=d, total=t))
    table = Table(title=f"{args.session}: {len(obs)} sound events")
    for col in (
        "t (s)",
        "kind",
        "arrivals (map deg)",
        "diffraction point",
        "reflection points",
        "L_d (dB)",
    ):
        table.add_column(col)
    rows = []
    for o in obs:
        az = ", ".join(f"{np.degrees(a.azimuth_map):.1f}" for a in o.analysis.arrivals)
        dp = o.diffraction
        dtxt = (
            f"({dp.point[0]:.2f}, {dp.point[1]:.2f})"
            if dp is not None and dp.matched
            else (dp.reason if dp is not None else "-")
        )
        rtxt = "; ".join(
            f"({r.point[0]:.2f}, {r.point[1]:.2f})" if r.matched else "none" for r in o.reflections
        )
        table.add_row(
            f"{o.t:.4f}",
            o.kind,
            az,
            dtxt,
            rtxt or "-",
            "-" if o.loss_db is None else f"{o.loss_db:.1f}",
        )
        rows.append(
            {
                "t": o.t,
                "kind": o.kind,
                "reasons": o.reasons,
                "arrivals": [
                    {
                        "onset": a.onset,
                        "azimuth_robot": a.azimuth,
                        "azimuth_map": a.azimuth_map,
                        "peak": a.peak,
                        "snr_db": a.snr_db,
                    }
                    for a in o.analysis.arrivals
                ],
                "diffraction_point": None if dp is None or not dp.matched else dp.point.tolist(),
                "reflection_points": [
                    None if not r.matched else r.point.tolist() for r in o.reflections
                ],
                "loss_db": o.loss_db,
                "loss_db_hz": o.loss_db_hz,
                "spreading_max_db": o.spreading_max_db,
            }
        )
    console.print(table)
    if args.json:
        atomic_text(args.json, json.dumps({"session": str(args.session), "events": rows}, indent=2))
        console.print(f"wrote {args.json}")
    if args.out:
        from nlosloc.viz import save_inspection_figure

        args.out.mkdir(parents=True, exist_ok=True)
        truth = session.truth
        for k, o in enumerate(obs):
            tr = None
            if truth is not None and len(truth):
                tr = truth[int(np.argmin(np.abs(truth[:, 0] - o.t)))][1:3]
            save_inspection_figure(session, o, args.out / f"event-{k:02d}.{args.format}", truth=tr)
        console.print(f"wrote {len(obs)} figures to {args.out}/")
    return 0


def cmd_calibrate(args) -> int:
    """``nlosloc calibrate --out F``: the BTM loss-to-angle fit for the paper method."""
    import numpy as np

    from nlosloc.likelihood.calibfit import calibrate

    if args.r_receiver <= 0 or args.r_source <= 0 or not 180.0 < args.wedge_angle_deg <= 360.0:
        raise NlosError("--r-receiver and --r-source must be > 0, --wedge-angle-deg in (180, 360]")
    if not 0 < args.band[0] < args.band[1]:
        raise NlosError(f"--band: expected 0 < LO < HI, got {args.band[0]:g} {args.band[1]:g}")
    cal = calibrate(
        wedge_angle=np.deg2rad(args.wedge_angle_deg),
        r_receiver=args.r_receiver,
        r_source=args.r_source,
        band=tuple(args.band),
        degree=args.degree,
    )
    cal.to_json(args.out)
    print(f"wrote {args.out}")
    return 0
