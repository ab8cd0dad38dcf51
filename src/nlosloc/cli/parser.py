"""The ``nlosloc`` argument parser: every command, its options and their defaults."""

from __future__ import annotations

import argparse
from pathlib import Path

from nlosloc import __version__
from nlosloc.localizer import METHODS, LocalizeConfig

# the localizer's defaults, shown in --help
_D = LocalizeConfig()

# vector formats for papers, PNG to look at
FIGURE_FORMATS = ("png", "svg", "pdf")


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Examples kept as written, and every option's default shown (unless none, or said)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text:
            return text
        if action.option_strings or action.nargs in ("?", "*"):
            return text + " (default: %(default)s)"
        return text


def build_parser() -> argparse.ArgumentParser:
    """The parser of every ``nlosloc`` command."""
    p = argparse.ArgumentParser(
        prog="nlosloc",
        description="Find a sound source around the corner (simulate, inspect, localize).",
        epilog="examples:\n  nlosloc scenes\n  nlosloc simulate chamber:4 --out out/ch4 --plot\n"
        "  nlosloc demo --out nlosloc-demo",
        formatter_class=_Formatter,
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
        formatter_class=_Formatter,
    )
    s.add_argument("scene", help="built-in scene name, NAME:K, or a scene TOML file")
    s.add_argument("--out", required=True, type=Path, help="session folder to write")
    s.add_argument("--plot", action="store_true", help="also draw scene.png (scene and signals)")
    s.add_argument("--seed", type=int, default=None, help="override the scene's random seed")
    s.add_argument(
        "--force",
        action="store_true",
        help="replace the session folder --out if it holds one (the whole folder, stale "
        "results included); without it a non-empty --out is refused",
    )

    d = sub.add_parser(
        "demo",
        formatter_class=_Formatter,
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
        formatter_class=_Formatter,
    )
    lo.add_argument("session", type=Path, help="session folder (nlosloc-session/1)")
    lo.add_argument("--out", type=Path, required=True, help="result JSON to write")
    lo.add_argument(
        "--config",
        type=Path,
        default=None,
        help="localizer settings, TOML: the keys it changes (see --print-config for all)",
    )
    lo.add_argument(
        "--print-config",
        action="store_true",
        help="print the effective settings as TOML and exit (a template for --config)",
    )
    lo.add_argument(
        "--method",
        choices=METHODS,
        default=None,
        help=f"overrides the config (default: {_D.method})",
    )
    lo.add_argument(
        "--speed", type=float, default=None, help=f"target speed, m/s (default: {_D.speed})"
    )
    lo.add_argument(
        "--resolution", type=float, default=None, help=f"grid cell, m (default: {_D.resolution})"
    )
    lo.add_argument(
        "--strict",
        action="store_true",
        help="exit 2 on any warning (an event not ok, a session check's finding); the result "
        "is written first",
    )
    lo.add_argument(
        "--force",
        action="store_true",
        help="accept a speed of sound outside 300-400 m/s",
    )
    lo.add_argument("--belief", type=Path, default=None, help="save the belief grids (.npz)")
    lo.add_argument("--plot", type=Path, default=None, help="folder for the figures")
    lo.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="figure file format")
    lo.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="loss-to-angle calibration for --method paper (default: the built-in one)",
    )

    ev = sub.add_parser(
        "evaluate",
        help="errors of a result against a session's truth",
        description="Read a nlosloc-result/1 file and the session's truth.csv and print the "
        "distance of each event's estimate from the true position, with the median, mean and "
        "90th percentile.",
        epilog="example:\n  nlosloc localize s7 --out r.json && nlosloc evaluate r.json s7",
        formatter_class=_Formatter,
    )
    ev.add_argument("result", type=Path, help="result JSON (nlosloc-result/1)")
    ev.add_argument("session", type=Path, help="session folder with truth.csv")
    ev.add_argument(
        "--window",
        type=float,
        default=0.1,
        help="an event's truth is emitted at most this early, s",
    )
    ev.add_argument("--json", type=Path, default=None, help="also write the errors as JSON")

    ca = sub.add_parser(
        "calibrate",
        formatter_class=_Formatter,
        help="fit the diffraction-loss to NLOS-angle polynomial from the BTM model",
        description="Compute the band-averaged diffraction loss that BTM predicts over NLOS "
        "angles for a wedge and distances, fit angle = poly(loss) and save it (the paper's "
        "theta_d = f(L_d), eq. 6, for --method paper).",
    )
    ca.add_argument("--out", type=Path, required=True, help="calibration JSON to write")
    ca.add_argument(
        "--wedge-angle-deg",
        type=float,
        default=360.0,
        help="open wedge angle, degrees (360 a thin screen, 270 a right-angle corner)",
    )
    ca.add_argument("--r-receiver", type=float, default=2.0, help="array to edge, m")
    ca.add_argument("--r-source", type=float, default=1.5, help="edge to target, m")
    ca.add_argument(
        "--band",
        type=float,
        nargs=2,
        default=(500.0, 8000.0),
        metavar=("LO", "HI"),
        help="band the loss is averaged over, Hz",
    )
    ca.add_argument("--degree", type=int, default=5, help="degree of the fitted polynomial")
    ca.add_argument(
        "--receiver-angle-deg",
        type=float,
        default=45.0,
        help="the array's angle from the wall face on its side, degrees",
    )

    cal = sub.add_parser(
        "calibrate-array",
        help="estimate the microphones' positions and channel order from a recording",
        description="Fit the microphones' horizontal positions to the first arrivals' time "
        "differences (GCC-PHAT, plane waves, alternating least squares from the declared "
        "positions). The recording needs sounds from around the array (claps or clicks from "
        "several directions); the data fix the positions up to an affine map of the plane, "
        "so the fit keeps the declared array's frame and finds the rest of the error. Prints "
        "each microphone's shift and the channel order the fit implies.",
        epilog="example:\n  nlosloc calibrate-array claps --out array.json",
        formatter_class=_Formatter,
    )
    cal.add_argument("session", type=Path, help="session folder (nlosloc-session/1)")
    cal.add_argument("--out", type=Path, default=None, help="write the fitted positions as JSON")

    i = sub.add_parser(
        "inspect",
        help="show what the front end and the depth perception found in a session",
        description="Find the sound events of a session, their arrivals, and the edges and "
        "walls they came by; print a table and draw one figure per event (signals with the "
        "arrivals marked, the direction map, and the plan view with the diffraction and "
        "reflection points).",
        epilog="example:\n  nlosloc simulate chamber:7 --out s7\n"
        "  nlosloc inspect s7 --out s7/figures",
        formatter_class=_Formatter,
    )
    i.add_argument("session", type=Path, help="session folder (nlosloc-session/1)")
    i.add_argument("--out", type=Path, default=None, help="folder for the figures (default: none)")
    i.add_argument("--json", type=Path, default=None, help="also write the findings as JSON")
    i.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="figure file format")

    _add_rig_commands(sub)

    b = sub.add_parser(
        "bench",
        help="measure accuracy and speed against baselines and peers",
        description="suites: localization error per sound event of physics, paper, "
        "direct-only and visual-only on the same sessions (chamber, corridor, noisy, los, "
        "rooms, sources, arrays, pra-reverb, fullwave), LOS/NLOS decisions, direction of "
        "arrival beside the Cramér-Rao bound and "
        "pyroomacoustics' SRP / NormMUSIC, time per stage. speed: time per stage per sound "
        "event and camera frame as the grid (8-24 m) and the array (4-16 mics) grow, with "
        "peak memory. crosscheck: our image sources against pyroomacoustics' ISM. simulate: "
        "the simulator's time. frontend: direction and onset errors of the first two arrivals "
        "at the scene's SNR, 20 dB and 10 dB. doa: direction finders on the same windows. "
        "faults: real-world faults (DC offsets, channel order, microphone positions, noise, "
        "SLAM errors, false detections, a second source, a truncated file) and whether an "
        "event they make worse is still called ok. "
        "For the speed targets, run on one core: taskset -c 0 nlosloc bench ...",
        epilog="examples:\n  nlosloc bench --json bench.json --markdown bench.md --plots figs\n"
        "  nlosloc bench --only suites --suites chamber,rooms --jobs 2\n"
        "  nlosloc bench --only suites --dask tcp://scheduler:8786\n"
        "  nlosloc bench --only suites --suites fullwave --data ../shared/fullwave",
        formatter_class=_Formatter,
    )
    b.add_argument(
        "--only",
        default="suites,speed,crosscheck,simulate,frontend,doa,faults",
        help="comma-separated parts (default: all): suites, speed, crosscheck, simulate, "
        "frontend, doa, faults",
    )
    b.add_argument(
        "--suites",
        default=None,
        help="comma-separated suites for the suites part (default: all)",
    )
    b.add_argument(
        "--data",
        type=Path,
        default=None,
        help="folder of recorded sessions with truth for the fullwave suite "
        "(e.g. ../shared/fullwave); the suite is skipped without it",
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


def _add_rig_commands(sub) -> None:
    """``nlosloc import rosbag|files`` and ``nlosloc arrays``."""
    im = sub.add_parser(
        "import",
        help="turn a real rig's recording (a ROS 2 bag, or a WAV and a trajectory) into a session",
        description="Write a session (format 2: sensor mounts, base-frame array) from a "
        "robot's recording. See docs/real-data.md for frames, clocks and channel orders.",
        formatter_class=_Formatter,
    )
    isub = im.add_subparsers(dest="source", metavar="SOURCE", required=True)
    rb = isub.add_parser(
        "rosbag",
        help="a ROS 2 bag (MCAP or sqlite3): audio, /tf or odometry, scans or depth, detections",
        description="Topics are found by type when not named (one of each). Audio: "
        "audio_common_msgs/AudioData (receive times; dropped chunks found from the sample "
        "count and filled with zeros) or AudioDataStamped, with AudioInfo. Poses: map -> "
        "base_link through /tf and /tf_static, or nav_msgs/Odometry. Scans: "
        "sensor_msgs/LaserScan, or depth images (16UC1/32FC1 + CameraInfo). Detections: "
        "vision_msgs/Detection3DArray or geometry_msgs/PoseArray, in any frame.",
        epilog="examples:\n  nlosloc import rosbag run1 --out s1 --array respeaker-usb "
        "--array-frame respeaker_base\n"
        "  nlosloc import rosbag run2.mcap --out s2 --array mic.cfg --depth-topic "
        "/camera/depth/image_rect_raw --max-range 5",
        formatter_class=_Formatter,
    )
    rb.add_argument("bag", type=Path, help="the bag's folder (or its .mcap / .db3 file)")
    rb.add_argument("--out", type=Path, required=True, help="session folder to write")
    rb.add_argument("--force", action="store_true", help="replace an existing session folder")
    _array_options(rb)
    rb.add_argument(
        "--array-frame", default=None, help="the array's TF frame (its mount on the base)"
    )
    for name, what in (
        ("audio-topic", "AudioData or AudioDataStamped"),
        ("audio-info-topic", "AudioInfo"),
        ("scan-topic", "LaserScan"),
        ("depth-topic", "depth Image (used instead of a LaserScan)"),
        ("camera-info-topic", "the depth camera's CameraInfo"),
        ("detections-topic", "Detection3DArray or PoseArray"),
        ("odom-topic", "Odometry, instead of /tf"),
    ):
        rb.add_argument(f"--{name}", default=None, help=f"topic of the {what}")
    rb.add_argument("--map-frame", default="map", help="REP-105's map frame")
    rb.add_argument("--base-frame", default="base_link", help="the robot's base frame")
    rb.add_argument("--sample-rate", type=float, default=None, help="Hz, without AudioInfo")
    rb.add_argument(
        "--stream-channels",
        type=int,
        default=None,
        help="channels in the stream, without AudioInfo",
    )
    rb.add_argument(
        "--sample-format", default=None, help="e.g. S16LE, S32LE, F32LE, without AudioInfo"
    )
    rb.add_argument("--max-range", type=float, default=None, help="camera range, m")
    rb.add_argument(
        "--camera-fov-deg",
        type=float,
        default=None,
        help="the camera's horizontal field of view, when narrower than the scan's",
    )
    rb.add_argument("--pose-rate", type=float, default=50.0, help="Hz of the poses from /tf")

    fi = isub.add_parser(
        "files",
        help="a WAV (e.g. arecord's), a SLAM trajectory (TUM, KITTI, CSV) and optional scans",
        description="The trajectory's frame is the robot's base unless --camera-to-base says "
        "otherwise: visual SLAM writes its camera's optical frame (z forward), which read as "
        "the robot's is tilted 90 degrees; --camera-to-base optical re-expresses it as the "
        "base's, with the map the base's first pose.",
        epilog="example:\n  arecord -D hw:2 -c 6 -r 16000 -f S16_LE rec.wav\n"
        "  nlosloc import files --audio rec.wav --audio-start 1734000000.2 --poses "
        "orb.tum --camera-to-base optical --array respeaker-usb --out s1",
        formatter_class=_Formatter,
    )
    fi.add_argument("--audio", type=Path, required=True, help="multichannel WAV (or FLAC)")
    fi.add_argument(
        "--audio-start",
        required=True,
        help="time of the first sample on the trajectory's clock, s; or 'poses': the "
        "trajectory's first time",
    )
    fi.add_argument("--poses", type=Path, required=True, help="the trajectory")
    fi.add_argument(
        "--pose-format", choices=("tum", "kitti", "csv"), default="tum", help="its format"
    )
    fi.add_argument("--pose-times", type=Path, default=None, help="KITTI: one time per pose")
    fi.add_argument(
        "--camera-to-base",
        default=None,
        help="the trajectory's frame on the robot: 'optical', or 'x y z roll pitch yaw' "
        "(default: the base itself)",
    )
    fi.add_argument("--scans", type=Path, default=None, help="scans.jsonl (session format)")
    fi.add_argument("--max-range", type=float, default=6.0, help="camera range, m")
    fi.add_argument("--out", type=Path, required=True, help="session folder to write")
    fi.add_argument("--force", action="store_true", help="replace an existing session folder")
    _array_options(fi)

    ar = sub.add_parser(
        "arrays",
        help="list the microphone boards nlosloc knows, or print one's geometry",
        description="Without NAME: the boards, their microphones and channels. With NAME (a "
        "board, an ODAS .cfg or a pyroomacoustics .npy): its [array] table for a session, or "
        "its ODAS blocks, or its pyroomacoustics matrix.",
        epilog="examples:\n  nlosloc arrays\n  nlosloc arrays respeaker-usb\n"
        "  nlosloc arrays uma16 --to odas > uma16.cfg\n"
        "  nlosloc arrays my_odas.cfg --to toml",
        formatter_class=_Formatter,
    )
    ar.add_argument("name", nargs="?", default=None, help="a board's name or a file")
    ar.add_argument(
        "--to",
        choices=("toml", "odas", "pyroomacoustics"),
        default="toml",
        help="what to print",
    )
    ar.add_argument(
        "--out", type=Path, default=None, help="write there (a .npy for pyroomacoustics)"
    )


def _array_options(p) -> None:
    p.add_argument(
        "--array",
        required=True,
        help="a board (nlosloc arrays lists them) or a file: [array] TOML, ODAS .cfg, "
        "pyroomacoustics .npy",
    )
    p.add_argument(
        "--channels",
        default=None,
        help="the stream's channel (1-based) of each microphone, e.g. 2,3,4,5 "
        "(default: the board's map)",
    )
    p.add_argument(
        "--array-pose",
        default=None,
        help="the array's frame on the robot: 'x y z roll pitch yaw' (m, rad; default: at "
        "the base's origin, or the --array file's pose)",
    )
