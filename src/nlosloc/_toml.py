"""``tomllib`` on Python 3.11+, its backport ``tomli`` on 3.10 (Ubuntu 22.04, ROS 2 Humble)."""

import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised by CI's oldest interpreter
    import tomli as tomllib

__all__ = ["tomllib"]
