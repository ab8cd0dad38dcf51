"""Command line: ``nlosloc``.

Examples
--------
    nlosloc scenes
    nlosloc simulate chamber:4 --out sessions/chamber4 --plot
    nlosloc simulate my_room.toml --out sessions/room
    nlosloc demo

Exit status: 0 on success, 2 on bad input (a one-line message names the file
and the problem), 1 on an unexpected internal error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nlosloc import __version__
from nlosloc.errors import NlosError
from nlosloc.localize import METHODS


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nlosloc",
        description="Find a sound source around the corner (simulate, inspect, localize).",
        epilog="examples:\n  nlosloc scenes\n  nlosloc simulate chamber:4 --out out/ch4 --plot\n"
        "  nlosloc demo --out nlosloc-demo",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"nlosloc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    sub.add_parser("scenes", help="list the built-in scenes, one line each")

    s = sub.add_parser(
        "simulate",
        help="simulate a session from a scene",
        description="Simulate a session (audio, SLAM poses, depth scans, detections) from a "
        "scene: a built-in name (see `nlosloc scenes`; NAME:K picks target position K) "
        "or a TOML file.",
        epilog="example: nlosloc simulate chamber:9 --out out/ch9 --plot",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("scene", help="built-in scene name, NAME:K, or a scene TOML file")
    s.add_argument("--out", required=True, type=Path, help="session folder to write")
    s.add_argument("--plot", action="store_true", help="also draw scene.png (scene and signals)")
    s.add_argument("--seed", type=int, default=None, help="override the scene's random seed")

    d = sub.add_parser(
        "demo",
        help="the main job: the chamber experiment, simulated and localized",
        description="Simulate the chamber experiment at all nine target positions, localize "
        "each with the physics and the published method, print the error after each click and "
        "write the sessions and figures.",
    )
    d.add_argument("--out", type=Path, default=Path("nlosloc-demo"), help="output folder")
    d.add_argument("--positions", default="1-9", help="positions to run, e.g. 1-9 or 2,5,9")

    lo = sub.add_parser(
        "localize",
        help="localize the target through a session (nlosloc-result/1)",
        description="Run the front end, the depth perception, the likelihoods and the grid "
        "Bayesian filter over a session and write one estimate per sound event.",
        epilog="example:\n  nlosloc simulate chamber:7 --out s7\n"
        "  nlosloc localize s7 --out s7/result.json --plot s7/figures",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    lo.add_argument("session", type=Path, help="session folder (nlosloc-session/1)")
    lo.add_argument("--out", type=Path, required=True, help="result JSON to write")
    lo.add_argument("--method", choices=METHODS, default="physics")
    lo.add_argument("--belief", type=Path, default=None, help="save the belief grids (.npz)")
    lo.add_argument("--plot", type=Path, default=None, help="folder for the figures")
    lo.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="loss-to-angle calibration for --method paper (default: built in)",
    )
    lo.add_argument("--speed", type=float, default=0.05, help="target speed, m/s (motion model)")
    lo.add_argument("--resolution", type=float, default=0.05, help="grid cell, m")

    ca = sub.add_parser(
        "calibrate",
        help="fit the diffraction-loss to NLOS-angle polynomial from the BTM model",
        description="Compute the band-averaged diffraction loss that BTM predicts over NLOS "
        "angles for a wedge and distances, fit angle = poly(loss) and save it (the paper's "
        "theta_d = f(L_d), eq. 6, for --method paper).",
    )
    ca.add_argument("--out", type=Path, required=True, help="calibration JSON to write")
    ca.add_argument("--wedge-angle-deg", type=float, default=360.0)
    ca.add_argument("--r-receiver", type=float, default=2.0, help="array to edge, m")
    ca.add_argument("--r-source", type=float, default=1.5, help="edge to target, m")
    ca.add_argument("--band", type=float, nargs=2, default=(500.0, 8000.0), metavar=("LO", "HI"))
    ca.add_argument("--degree", type=int, default=5)
    ca.add_argument(
        "--receiver-angle-deg",
        type=float,
        default=45.0,
        help="the array's angle from the wall face on its side, degrees",
    )

    i = sub.add_parser(
        "inspect",
        help="show what the front end and the depth perception found in a session",
        description="Find the sound events of a session, their arrivals, and the edges and "
        "walls they came by; print a table and draw one figure per event (signals with the "
        "arrivals marked, the direction map, and the plan view with the diffraction and "
        "reflection points).",
        epilog="example:\n  nlosloc simulate chamber:7 --out s7\n"
        "  nlosloc inspect s7 --out s7/figures",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    i.add_argument("session", type=Path, help="session folder (nlosloc-session/1)")
    i.add_argument("--out", type=Path, default=None, help="folder for the figures (default: none)")
    i.add_argument("--json", type=Path, default=None, help="also write the findings as JSON")

    b = sub.add_parser(
        "bench",
        help="measure accuracy and speed against baselines and peers",
        description="suites: localization error per sound event of physics, paper, "
        "direct-only and visual-only on the same simulated sessions (chamber, corridor, noisy, "
        "los, rooms), LOS/NLOS decisions, direction of arrival beside the Cramér-Rao bound and "
        "pyroomacoustics' SRP / NormMUSIC, time per stage. speed: time per stage per sound "
        "event and camera frame as the grid (8-24 m) and the array (4-16 mics) grow, with "
        "peak memory. crosscheck: our image sources against pyroomacoustics' ISM. simulate: "
        "the simulator's time. frontend: direction and onset errors of the first two arrivals "
        "at the scene's SNR, 20 dB and 10 dB. doa: direction finders on the same windows. "
        "For the speed targets, run on one core: taskset -c 0 nlosloc bench ...",
        epilog="examples:\n  nlosloc bench --json bench.json --markdown bench.md --plots figs\n"
        "  nlosloc bench --only suites --suites chamber,rooms --jobs 2\n"
        "  nlosloc bench --only suites --dask tcp://scheduler:8786",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    b.add_argument(
        "--only",
        default="suites,speed,crosscheck,simulate,frontend,doa",
        help="comma-separated parts (default: all): suites, speed, crosscheck, simulate, "
        "frontend, doa",
    )
    b.add_argument(
        "--suites",
        default=None,
        help="comma-separated suites for the suites part (default: all)",
    )
    b.add_argument("--quick", action="store_true", help="a small subset of every suite")
    b.add_argument("--jobs", type=int, default=1, help="cases run in parallel (default 1)")
    b.add_argument("--dask", default=None, help="run the cases on this Dask scheduler address")
    b.add_argument("--repeat", type=int, default=3, help="runs per configuration (best kept)")
    b.add_argument("--scene", default="chamber", help="scene the simulate part times")
    b.add_argument("--json", type=Path, default=None, help="write every figure to this JSON file")
    b.add_argument("--markdown", type=Path, default=None, help="write the tables as Markdown")
    b.add_argument("--plots", type=Path, default=None, help="folder for the figures")
    return p


def main(argv=None) -> int:
    """Entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return 0
    try:
        if args.command == "scenes":
            return _cmd_scenes()
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "demo":
            return _cmd_demo(args)
        if args.command == "bench":
            return _cmd_bench(args)
        if args.command == "inspect":
            return _cmd_inspect(args)
        if args.command == "localize":
            return _cmd_localize(args)
        if args.command == "calibrate":
            return _cmd_calibrate(args)
    except NlosError as e:
        print(f"nlosloc: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"nlosloc: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        top = (e.name or "").partition(".")[0]
        if top not in _EXTRAS:
            raise
        print(
            f"nlosloc: error: {args.command} needs {top}, which is not installed: "
            f"pip install 'nlosloc[{_EXTRAS[top]}]'",
            file=sys.stderr,
        )
        return 2
    return 0


# optional libraries and the extra that installs each (pyproject.toml)
_EXTRAS = {
    "matplotlib": "plot",
    "distributed": "bench",
    "threadpoolctl": "bench",
    "pyroomacoustics": "bench",
}


def _cmd_scenes() -> int:
    from nlosloc.sim.scene import builtin_scene_names, describe_builtin

    for name in builtin_scene_names():
        print(f"{name:10s} {describe_builtin(name)}")
    return 0


def _simulate_to(scene_spec: str, out: Path, plot: bool, seed=None, quiet=False):
    import dataclasses

    from nlosloc.bench.catalog import resolve_scene
    from nlosloc.io import write_session
    from nlosloc.sim.simulate import simulate, truth_paths_jsonl

    scene = resolve_scene(scene_spec)
    if seed is not None:
        if seed < 0:
            raise NlosError(f"--seed: expected a non-negative integer, got {seed}")
        scene = dataclasses.replace(scene, seed=seed)
    sim = simulate(scene)
    write_session(sim.session, out, extra_files={"truth_paths.jsonl": truth_paths_jsonl(sim)})
    fig = None
    if plot:
        from nlosloc.viz import save_simulation_figure

        fig = save_simulation_figure(sim, out / "scene.png")
    if not quiet:
        print(
            f"wrote session {out} ({len(scene.events)} events, {sim.session.audio.shape[1]} mics, "
            f"{sim.session.audio.shape[0] / scene.sample_rate:.2f} s)"
        )
        if fig:
            print(f"wrote figure {fig}")
    return sim


def _cmd_simulate(args) -> int:
    _simulate_to(args.scene, args.out, args.plot, args.seed)
    return 0


def _parse_positions(text: str) -> list[int]:
    out = []
    try:
        for part in text.split(","):
            a, _, b = part.partition("-")
            out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    except ValueError:
        raise NlosError(f"--positions: expected e.g. 1-9 or 2,5,9, got {text!r}") from None
    if not out or min(out) < 1 or max(out) > 9:
        raise NlosError(f"--positions: expected numbers in 1..9, got {text!r}")
    return out


def _cmd_demo(args) -> int:
    import numpy as np
    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from nlosloc.localize import LocalizeConfig, errors_against_truth, localize
    from nlosloc.sim.world import nlos_angle
    from nlosloc.viz import save_localization_figures

    positions = _parse_positions(args.positions)
    console = Console(width=max(Console().width, 120))
    table = Table(title="nlosloc demo: the chamber experiment (simulated), error after each click")
    for col in ("pos", "NLOS angle", "decisions", "physics (m)", "paper (m)", "figures"):
        table.add_column(col, justify="right")
    finals = {"physics": [], "paper": []}
    for k in track(positions, description="simulating and localizing", console=console):
        out = args.out / f"chamber-{k}"
        sim = _simulate_to(f"chamber:{k}", out, plot=True, quiet=True)
        world = sim.scene.world()
        main_edge = min(world.edges, key=lambda e: np.hypot(*(e.apex - np.array([2.0, 0.5]))))
        rec = sim.events[0]
        ang = np.degrees(nlos_angle(main_edge, rec.pose[:2], rec.source[:2]))
        truth = sim.session.truth
        errs = {}
        kinds = ""
        for method in ("physics", "paper"):
            res = localize(sim.session, LocalizeConfig(method=method), keep_beliefs=True)
            e = errors_against_truth(res, truth)
            errs[method] = e
            finals[method].append(e[-1] if e else np.nan)
            kinds = " ".join(r.kind for r in res.events)
            save_localization_figures(res, out / f"figures-{method}", truth=truth)
        table.add_row(
            str(k),
            f"{ang:+.0f} deg",
            kinds,
            " / ".join(f"{x:.2f}" for x in errs["physics"]),
            " / ".join(f"{x:.2f}" for x in errs["paper"]),
            f"{out.name}/figures-*",
        )
    console.print(table)
    nlos = [i for i, k in enumerate(positions) if k > 1]
    for m in ("physics", "paper"):
        f = np.array(finals[m])
        if nlos:
            console.print(
                f"{m}: median error after the last click over the NLOS positions "
                f"{np.nanmedian(f[nlos]):.2f} m"
            )
    console.print(f"sessions and figures are in {args.out}/")
    return 0


def _cmd_localize(args) -> int:
    import numpy as np
    from rich.console import Console
    from rich.progress import Progress

    from nlosloc.io import read_session
    from nlosloc.localize import LocalizeConfig, localize

    session = read_session(args.session)
    if args.resolution <= 0 or args.speed < 0:
        raise NlosError("--resolution must be > 0 and --speed >= 0")
    calib = None
    if args.calibration is not None:
        from nlosloc.likelihood.calibration import Calibration

        calib = Calibration.from_json(args.calibration)
    cfg = LocalizeConfig(method=args.method, speed=args.speed, resolution=args.resolution)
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
    print(f"wrote {args.out} ({len(res.events)} events, method {args.method})")
    if args.belief is not None:
        np.savez_compressed(
            args.belief,
            xs=res.grid.xs,
            ys=res.grid.ys,
            final=res.final_belief,
            t=np.array([e.t for e in res.events]),
            posteriors=np.stack([e.posterior for e in res.events]) if res.events else np.zeros(0),
        )
        print(f"wrote {args.belief}")
    if args.plot is not None:
        from nlosloc.viz import save_localization_figures

        paths = save_localization_figures(res, args.plot, truth=session.truth)
        print(f"wrote {len(paths)} figures to {args.plot}/")
    return 0


def _cmd_calibrate(args) -> int:
    import numpy as np

    from nlosloc.likelihood.calibration import calibrate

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


def _cmd_inspect(args) -> int:
    import json

    import numpy as np
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from nlosloc.io import read_session
    from nlosloc.observe import observe_session

    session = read_session(args.session)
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
        args.json.write_text(json.dumps({"session": str(args.session), "events": rows}, indent=2))
        console.print(f"wrote {args.json}")
    if args.out:
        from nlosloc.viz import save_inspection_figure

        args.out.mkdir(parents=True, exist_ok=True)
        truth = session.truth
        for k, o in enumerate(obs):
            tr = None
            if truth is not None and len(truth):
                tr = truth[int(np.argmin(np.abs(truth[:, 0] - o.t)))][1:3]
            save_inspection_figure(session, o, args.out / f"event-{k:02d}.png", truth=tr)
        console.print(f"wrote {len(obs)} figures to {args.out}/")
    return 0


def _cmd_bench(args) -> int:
    import json

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from nlosloc.bench import frontend as bench
    from nlosloc.bench import run as benchrun
    from nlosloc.bench.parallel import JobError
    from nlosloc.bench.report import markdown_table, plot_suites
    from nlosloc.bench.suites import suite_names

    parts_all = ("suites", "speed", "crosscheck", "simulate", "frontend", "doa")
    if args.repeat < 1:
        raise NlosError(f"--repeat: expected a positive integer, got {args.repeat}")
    if args.jobs < 1:
        raise NlosError(f"--jobs: expected a positive integer, got {args.jobs}")
    parts = [p.strip() for p in args.only.split(",") if p.strip()]
    if not parts or set(parts) - set(parts_all):
        raise NlosError(f"--only: expected some of {', '.join(parts_all)}, got {args.only!r}")
    requested = ",".join(suite_names()) if args.suites is None else args.suites
    suites = [x.strip() for x in requested.split(",") if x.strip()]
    if not suites or set(suites) - set(suite_names()):
        raise NlosError(
            f"--suites: expected some of {', '.join(suite_names())}, got {args.suites!r}"
        )
    # outputs are checked before minutes of work, not after
    for f in (args.json, args.markdown):
        if f is not None and not f.parent.is_dir():
            raise NlosError(f"{f}: no such folder {f.parent}")
    if args.plots is not None and args.plots.exists() and not args.plots.is_dir():
        raise NlosError(f"{args.plots}: not a folder")
    console = Console(width=max(Console().width, 110))
    results, md = {}, ["# nlosloc bench", ""]
    for part in parts:
        columns = (*Progress.get_default_columns()[:1], BarColumn(), MofNCompleteColumn())
        with Progress(*columns, TimeElapsedColumn(), console=console, transient=True) as bar:
            task = bar.add_task(f"bench {part}", total=None)

            def tick(d, t, task=task, bar=bar):
                bar.update(task, completed=d, total=t)

            if part == "suites":
                try:
                    r = benchrun.bench_suites(
                        suites, args.quick, jobs=args.jobs, dask=args.dask, progress=tick
                    )
                except JobError as e:
                    if isinstance(e.__cause__, NlosError):
                        raise NlosError(f"bench case {e.item!r}: {e.__cause__}") from e
                    raise
            elif part == "speed":
                r = benchrun.bench_speed(progress=tick)
            elif part == "crosscheck":
                r = benchrun.bench_crosscheck(progress=tick)
            elif part == "simulate":
                r = bench.bench_simulate(args.scene, repeat=args.repeat, progress=tick)
            elif part == "frontend":
                r = bench.bench_frontend(progress=tick)
            else:
                r = bench.bench_doa(progress=tick)
        results[part] = r
        made = (
            benchrun.tables(part, r)
            if part in ("suites", "speed", "crosscheck")
            else (bench.tables(part, r))
        )
        md += [f"## {part}", ""]
        for title, cols, rows in made:
            console.print(bench.rich_table(title, cols, rows))
            md += [f"**{title}**", "", markdown_table(cols, rows), ""]
    if args.plots and "suites" in results:
        r = results["suites"]
        for p in plot_suites(r["results"], r["summary"], args.plots):
            console.print(f"wrote {p}")
    if args.markdown:
        args.markdown.write_text("\n".join(md))
        console.print(f"wrote {args.markdown}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str))
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
