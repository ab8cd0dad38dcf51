"""``nlosloc bench``: accuracy and speed (needs the ``[bench]`` extra)."""

from __future__ import annotations

from typing import Any

from nlosloc.errors import NlosError
from nlosloc.io.files import atomic_text


def cmd_bench(args) -> int:
    """``nlosloc bench``: run the parts asked for, print and write their tables."""
    import json

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from nlosloc.bench import frontend as bench
    from nlosloc.bench import run as benchrun
    from nlosloc.bench.parallel import JobError
    from nlosloc.bench.report import markdown_table, plot_suites
    from nlosloc.bench.suites import suite_names

    parts_all = ("suites", "speed", "crosscheck", "simulate", "frontend", "doa", "faults")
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
    results: dict[str, Any] = {}
    md = ["# nlosloc bench", ""]
    for part in parts:
        columns = (*Progress.get_default_columns()[:1], BarColumn(), MofNCompleteColumn())
        with Progress(*columns, TimeElapsedColumn(), console=console, transient=True) as bar:
            task = bar.add_task(f"bench {part}", total=None)

            def tick(d, t, task=task, bar=bar):
                bar.update(task, completed=d, total=t)

            r: dict | list[dict]
            if part == "suites":
                try:
                    r = benchrun.bench_suites(
                        suites,
                        args.quick,
                        jobs=args.jobs,
                        dask=args.dask,
                        progress=tick,
                        data=args.data,
                    )
                except JobError as e:
                    if isinstance(e.__cause__, NlosError):
                        label = getattr(e.item, "name", repr(e.item))
                        raise NlosError(f"bench case {label}: {e.__cause__}") from e
                    raise
            elif part == "speed":
                r = benchrun.bench_speed(progress=tick)
            elif part == "crosscheck":
                r = benchrun.bench_crosscheck(progress=tick)
            elif part == "simulate":
                r = bench.bench_simulate(args.scene, repeat=args.repeat, progress=tick)
            elif part == "frontend":
                r = bench.bench_frontend(progress=tick)
            elif part == "faults":
                from nlosloc.bench.faults import bench_faults

                r = bench_faults(progress=tick)
            else:
                r = bench.bench_doa(progress=tick)
        results[part] = r
        for line in r.get("skipped", []) if isinstance(r, dict) else []:
            console.print(line)
            md += [f"_{line}_", ""]
        if part == "faults":
            from nlosloc.bench.faults import fault_tables

            assert isinstance(r, dict)
            made = fault_tables(r)
        elif part in ("suites", "speed", "crosscheck"):
            made = benchrun.tables(part, r)
        else:
            made = bench.tables(part, r)
        md += [f"## {part}", ""]
        for title, cols, rows in made:
            if not rows:
                continue  # a table of a suite not run
            console.print(bench.rich_table(title, cols, rows))
            md += [f"**{title}**", "", markdown_table(cols, rows), ""]
    if args.plots and "suites" in results:
        suites_res = results["suites"]
        for p in plot_suites(suites_res["results"], suites_res["summary"], args.plots):
            console.print(f"wrote {p}")
    if args.markdown:
        atomic_text(args.markdown, "\n".join(md))
        console.print(f"wrote {args.markdown}")
    if args.json:
        atomic_text(args.json, json.dumps(results, indent=2, default=str))
        console.print(f"wrote {args.json}")
    return 0
