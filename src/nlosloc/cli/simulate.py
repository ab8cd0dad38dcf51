"""``nlosloc scenes``, ``simulate`` and ``demo``: sessions made by the simulator."""

from __future__ import annotations

from pathlib import Path

from nlosloc.errors import NlosError


def cmd_scenes(args) -> int:
    """``nlosloc scenes``: the built-in scenes, one line each."""
    from nlosloc.sim.scene import builtin_scene_names, describe_builtin

    for name in builtin_scene_names():
        print(f"{name:10s} {describe_builtin(name)}")
    return 0


def simulate_to(
    scene_spec: str, out: Path, plot: bool, seed=None, quiet=False, force: bool = False
):
    """Simulate ``scene_spec`` into the session folder ``out`` (and ``scene.png``).

    ``out`` must be missing or empty, or (with ``force``) a session folder,
    which is replaced whole (:func:`nlosloc.io.write_session`).
    """
    import dataclasses

    from nlosloc.bench.catalog import resolve_scene
    from nlosloc.io import write_session
    from nlosloc.io.files import check_replaceable
    from nlosloc.io.write import is_session_folder
    from nlosloc.sim.simulate import simulate, truth_paths_jsonl

    check_replaceable(out, is_session_folder, force)  # before the work
    scene = resolve_scene(scene_spec)
    if seed is not None:
        if seed < 0:
            raise NlosError(f"--seed: expected a non-negative integer, got {seed}")
        scene = dataclasses.replace(scene, seed=seed)
    sim = simulate(scene)
    paths = {"truth_paths.jsonl": truth_paths_jsonl(sim)}
    write_session(sim.session, out, extra_files=paths, force=force)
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


def cmd_simulate(args) -> int:
    """``nlosloc simulate SCENE --out DIR``."""
    simulate_to(args.scene, args.out, args.plot, args.seed, force=args.force)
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


def cmd_demo(args) -> int:
    """``nlosloc demo``: the chamber experiment, simulated and localized."""
    import numpy as np
    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from nlosloc.evaluate import errors_against_truth
    from nlosloc.localizer import LocalizeConfig, localize
    from nlosloc.sim.world import nlos_angle
    from nlosloc.viz import save_localization_figures

    positions = _parse_positions(args.positions)
    console = Console(width=max(Console().width, 120))
    table = Table(title="nlosloc demo: the chamber experiment (simulated), error after each click")
    for col in ("pos", "NLOS angle", "decisions", "physics (m)", "paper (m)", "figures"):
        table.add_column(col, justify="right")
    finals: dict[str, list[float]] = {"physics": [], "paper": []}
    for k in track(positions, description="simulating and localizing", console=console):
        out = args.out / f"chamber-{k}"
        sim = simulate_to(f"chamber:{k}", out, plot=True, quiet=True, force=True)
        world = sim.scene.world()
        main_edge = min(world.edges, key=lambda e: np.hypot(*(e.apex - np.array([2.0, 0.5]))))
        rec = sim.events[0]
        ang = np.degrees(nlos_angle(main_edge, rec.pose[:2], rec.source[:2]))
        truth = sim.session.truth
        errs = {}
        kinds = ""
        for method in ("physics", "paper"):
            res = localize(sim.session, LocalizeConfig(method=method), keep_beliefs=True)
            e = errors_against_truth(res.events, truth)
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
