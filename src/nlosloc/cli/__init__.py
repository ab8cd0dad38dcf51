"""Command line: ``nlosloc``.

Examples
--------
    nlosloc scenes
    nlosloc simulate chamber:4 --out sessions/chamber4 --plot
    nlosloc localize sessions/chamber4 --out result.json --config my.toml
    nlosloc evaluate result.json sessions/chamber4
    nlosloc demo
    nlosloc import rosbag run1 --out s1 --array respeaker-usb --array-frame respeaker_base
    nlosloc arrays

Exit status: 0 on success, 2 on bad input (a one-line message names the file
and the problem), 1 on an unexpected internal error. The parser is in
:mod:`.parser`, each command in the module of its kind.
"""

from __future__ import annotations

import sys
from types import ModuleType

from nlosloc.cli.parser import build_parser
from nlosloc.errors import NlosError

# optional libraries and the extra that installs each (pyproject.toml)
_EXTRAS = {
    "matplotlib": "plot",
    "distributed": "bench",
    "threadpoolctl": "bench",
    "pyroomacoustics": "bench",
    "rosbags": "ros",
}


def _command(name: str):
    """The function that runs command ``name`` (its module imported only now)."""
    mod: ModuleType
    if name in ("scenes", "simulate", "demo"):
        from nlosloc.cli import simulate as mod
    elif name == "bench":
        from nlosloc.cli import bench as mod
    elif name in ("import", "arrays"):
        from nlosloc.cli import rigs as mod
    else:
        from nlosloc.cli import analyse as mod
    return getattr(mod, f"cmd_{name.replace('-', '_')}")


def main(argv=None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return _command(args.command)(args)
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
    except KeyboardInterrupt:
        print("nlosloc: interrupted", file=sys.stderr)
        return 130
