"""Exception types raised at nlosloc's public boundaries.

Each carries a one-line message that names the file (or source), the key and
what was expected; the CLI prints it and exits with status 2.
"""


class NlosError(Exception):
    """Base of all nlosloc input errors."""


class SceneError(NlosError, ValueError):
    """A scene file or built-in scene name is invalid."""


class SessionError(NlosError, ValueError):
    """A session folder or one of its files is invalid."""
