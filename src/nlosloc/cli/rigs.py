"""``nlosloc import rosbag|files`` and ``nlosloc arrays``: real rigs in."""

from __future__ import annotations

import sys

import numpy as np

from nlosloc.errors import NlosError


def _channels(text):
    if text is None:
        return None
    try:
        return [int(c) for c in str(text).replace(" ", "").split(",") if c]
    except ValueError:
        raise NlosError(f"--channels: expected numbers like 2,3,4,5, got {text!r}") from None


def _pose(text):
    if text is None:
        return None
    try:
        vals = [float(v) for v in str(text).replace(",", " ").split()]
    except ValueError:
        vals = []
    if len(vals) != 6 or not all(np.isfinite(vals)) or max(map(abs, vals)) > 10:
        raise NlosError(f"--array-pose: expected six numbers x y z roll pitch yaw, got {text!r}")
    return np.array(vals)


def _fov(deg):
    if deg is None:
        return None
    if not 0 < deg <= 360:
        raise NlosError(f"--camera-fov-deg: expected a number in (0, 360], got {deg:g}")
    return float(np.deg2rad(deg))


def _write(session, args, warnings) -> int:
    import shutil
    import tempfile
    from pathlib import Path

    from nlosloc.errors import SessionError
    from nlosloc.io import read_session, write_session
    from nlosloc.io.files import replace_folder
    from nlosloc.io.write import is_session_folder

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.import-", dir=out.parent))
    try:
        write_session(session, tmp / "s")
        try:  # what a localization will read: valid, or nothing is left behind
            s = read_session(tmp / "s")
        except SessionError as e:
            raise SessionError(f"{session.source}: {str(e).split(': ', 1)[-1]}") from None
        replace_folder(tmp / "s", out, is_session_folder, args.force)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    s.source = str(out)
    for w in warnings:
        print(f"nlosloc: warning: {w}", file=sys.stderr)
    print(
        f"{args.out}: {s.duration:.1f} s of {s.audio.shape[1]} microphones at "
        f"{s.sample_rate:g} Hz, {len(s.poses)} poses, {len(s.scans)} camera frames "
        f"({sum(x.detections is not None for x in s.scans)} with a detector's verdict)"
    )
    return 0


def cmd_import(args) -> int:
    """``nlosloc import rosbag BAG`` / ``nlosloc import files ...``."""
    from nlosloc.io.files import check_replaceable
    from nlosloc.io.write import is_session_folder
    from nlosloc.rigs.arrayspec import array_spec

    check_replaceable(args.out, is_session_folder, args.force)  # fail before the work
    if getattr(args, "array_frame", None) and args.array_pose is not None:
        raise NlosError("--array-pose and --array-frame both place the array: give one")
    spec = array_spec(args.array, _channels(args.channels), _pose(args.array_pose))
    if args.source == "files":
        from nlosloc.rigs.files import import_files

        s = import_files(
            args.audio,
            args.audio_start,
            args.poses,
            spec,
            args.pose_format,
            args.pose_times,
            args.camera_to_base,
            args.scans,
            args.max_range,
        )
        return _write(s, args, [])
    from rich.progress import Progress

    from nlosloc.rigs.rosbag import BagOptions, read_bag

    opts = BagOptions(
        array=spec,
        audio_topic=args.audio_topic,
        audio_info_topic=args.audio_info_topic,
        scan_topic=args.scan_topic,
        depth_topic=args.depth_topic,
        camera_info_topic=args.camera_info_topic,
        detections_topic=args.detections_topic,
        odom_topic=args.odom_topic,
        map_frame=args.map_frame,
        base_frame=args.base_frame,
        array_frame=args.array_frame,
        sample_rate=args.sample_rate,
        stream_channels=args.stream_channels,
        sample_format=args.sample_format,
        max_range=args.max_range,
        pose_rate=args.pose_rate,
        camera_fov=_fov(args.camera_fov_deg),
    )
    with Progress(transient=True, disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task(f"reading {args.bag}", total=None)
        session, report = read_bag(
            args.bag, opts, progress=lambda k, n: bar.update(task, completed=k, total=n)
        )
    return _write(session, args, report.warnings)


def cmd_arrays(args) -> int:
    """``nlosloc arrays [NAME] [--to toml|odas|pyroomacoustics]``."""
    from nlosloc.boards import array_table, boards, to_odas, to_pyroomacoustics

    if args.name is None:
        from rich.console import Console
        from rich.table import Table

        t = Table(title="microphone boards (nlosloc arrays NAME prints one's \\[array] table)")
        for col in ("name", "board", "mics", "stream", "channels", "aperture (mm)"):
            t.add_column(col)
        for b in boards().values():
            t.add_row(
                b.name,
                b.title,
                str(len(b.positions)),
                f"{b.file_channels} ch, {b.sample_rate:g} Hz",
                ",".join(map(str, b.channels)),
                f"{b.aperture * 1e3:.0f}",
            )
        Console().print(t)
        return 0
    from nlosloc.rigs.arrayspec import array_spec

    spec = array_spec(args.name)
    if args.to == "pyroomacoustics":
        R = to_pyroomacoustics(spec.positions)
        if args.out is not None:
            from nlosloc.io.files import atomic_write

            def save(path):
                with open(path, "wb") as fh:  # a handle: np.save adds no suffix to it
                    np.save(fh, R)

            atomic_write(args.out, save)
            return 0
        text = np.array2string(R, separator=", ", precision=6, max_line_width=120) + "\n"
    elif args.to == "odas":
        text = to_odas(spec.positions, spec.channels, spec.file_channels)
    else:
        head = f"# {args.name}" + (
            f": {boards()[args.name].title}; source: {boards()[args.name].source}"
            if args.name in boards()
            else ""
        )
        text = (
            head + "\n# (channels: session format 2)\n" + array_table(spec.positions, spec.channels)
        )
    if args.out is not None:
        from nlosloc.io.files import atomic_text

        atomic_text(args.out, text)
    else:
        sys.stdout.write(text)
    return 0
