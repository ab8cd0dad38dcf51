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
        help="the main job: simulate the built-in chamber experiment and draw it",
        description="Simulate the chamber experiment (all nine target positions), write each "
        "session and a picture of it, and print a summary table.",
    )
    d.add_argument("--out", type=Path, default=Path("nlosloc-demo"), help="output folder")
    d.add_argument("--positions", default="1-9", help="positions to run, e.g. 1-9 or 2,5,9")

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
        help="measure speed and accuracy (simulator, front end, direction finders)",
        description="simulate: time the built-in chamber session (8 mics, 3 clicks, 2 s at "
        "48 kHz) and how it grows with the reflection order and the number of microphones. "
        "frontend: direction and onset errors of the first two arrivals on the chamber at the "
        "scene's SNR, 20 dB and 10 dB, beside the Cramér-Rao bound. doa: our SRP-PHAT against "
        "pyroomacoustics' SRP and NormMUSIC on the same arrival windows.",
        epilog="example: nlosloc bench --only frontend,doa --json bench.json",
    )
    b.add_argument(
        "--only",
        default="simulate",
        help="comma-separated: simulate, frontend, doa (default: simulate)",
    )
    b.add_argument("--repeat", type=int, default=3, help="runs per configuration (best kept)")
    b.add_argument("--scene", default="chamber", help="scene to time (default: chamber)")
    b.add_argument(
        "--json", type=Path, default=None, help="also write the figures to this JSON file"
    )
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
    except NlosError as e:
        print(f"nlosloc: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"nlosloc: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 2
    return 0


def _cmd_scenes() -> int:
    from nlosloc.scene import builtin_scene_names, describe_builtin

    for name in builtin_scene_names():
        print(f"{name:10s} {describe_builtin(name)}")
    return 0


def _simulate_to(scene_spec: str, out: Path, plot: bool, seed=None, quiet=False):
    import dataclasses

    from nlosloc.io import write_session
    from nlosloc.scene import load_scene
    from nlosloc.simulate import simulate, truth_paths_jsonl

    scene = load_scene(scene_spec)
    if seed is not None:
        if seed < 0:
            raise NlosError(f"--seed: expected a non-negative integer, got {seed}")
        scene = dataclasses.replace(scene, seed=seed)
    sim = simulate(scene)
    write_session(sim.session, out, extra_files={"truth_paths.jsonl": truth_paths_jsonl(sim)})
    fig = None
    if plot:
        from nlosloc.plot import save_simulation_figure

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

    from nlosloc.propagation.btm import btm_transfer_function
    from nlosloc.world import nlos_angle

    positions = _parse_positions(args.positions)
    console = Console(width=max(Console().width, 120))
    table = Table(
        title="nlosloc demo: the chamber experiment (simulated, paths to the array centre)"
    )
    for col in (
        "pos",
        "NLOS angle",
        "first arrival",
        "at (ms)",
        "1st reflection (ms)",
        "edge loss 1 / 4 kHz (dB)",
        "session",
    ):
        table.add_column(col, justify="right")
    for k in track(positions, description="simulating chamber positions", console=console):
        out = args.out / f"chamber-{k}"
        sim = _simulate_to(f"chamber:{k}", out, plot=True, quiet=True)
        c = sim.scene.speed_of_sound
        world = sim.scene.world()
        # the occluding wall's free end is the diffraction edge of the experiment
        main = int(np.argmin([np.hypot(*(e.apex - np.array([2.0, 0.5]))) for e in world.edges]))
        rec = sim.events[0]
        ang = np.degrees(nlos_angle(world.edges[main], rec.pose[:2], rec.source[:2]))
        first = min(rec.centre_paths, key=lambda p: p.length)
        refl = [p for p in rec.centre_paths if p.kind == "reflection" and len(p.faces) == 1]
        diff = [p for p in rec.centre_paths if p.kind == "diffraction" and p.edge == main]
        loss = "-"
        if diff:
            # diffracted level relative to free field over the same path length
            h = btm_transfer_function(diff[0].wedge, [1000.0, 4000.0], c)
            lv = -20 * np.log10(np.abs(h) * diff[0].length)
            loss = f"{lv[0]:.1f} / {lv[1]:.1f}"
        table.add_row(
            str(k),
            f"{ang:+.0f} deg",
            first.kind,
            f"{first.delay(c) * 1e3:.2f}",
            f"{min(p.delay(c) for p in refl) * 1e3:.2f}" if refl else "-",
            loss,
            out.name,
        )
    console.print(table)
    console.print(f"sessions and figures (scene.png in each) are in {args.out}/")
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
        from nlosloc.plot import save_inspection_figure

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
    from rich.progress import Progress

    from nlosloc import bench

    if args.repeat < 1:
        raise NlosError(f"--repeat: expected a positive integer, got {args.repeat}")
    parts = [p.strip() for p in args.only.split(",") if p.strip()]
    unknown = set(parts) - {"simulate", "frontend", "doa"}
    if not parts or unknown:
        raise NlosError(f"--only: expected simulate, frontend or doa, got {args.only!r}")
    console = Console(width=max(Console().width, 110))
    results = {}
    for part in parts:
        with Progress(console=console, transient=True) as bar:
            task = bar.add_task(f"bench {part}", total=None)

            def tick(d, t, task=task, bar=bar):
                bar.update(task, completed=d, total=t)

            if part == "simulate":
                results[part] = bench.bench_simulate(args.scene, repeat=args.repeat, progress=tick)
            elif part == "frontend":
                results[part] = bench.bench_frontend(progress=tick)
            else:
                results[part] = bench.bench_doa(progress=tick)
        for table in bench.tables(part, results[part]):
            console.print(table)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str))
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
