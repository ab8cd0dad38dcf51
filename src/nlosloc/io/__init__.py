"""Session files (``nlosloc-session/1``): the session in memory, its reader and writer.

The format is defined in ``shared/spec/session-format.md`` (mirrored in
``docs/session-format.md``). :mod:`.read` validates every number and names the
file of every error; :mod:`.write` writes a session whole or not at all;
:mod:`.files` writes every output atomically and confines every input to its folder.
"""

from nlosloc.io.read import ReadLimits, read_scans, read_session, read_truth
from nlosloc.io.session import SESSION_FORMAT, Scan, Session, interpolate_pose
from nlosloc.io.write import write_session

__all__ = [
    "SESSION_FORMAT",
    "ReadLimits",
    "Scan",
    "Session",
    "interpolate_pose",
    "read_scans",
    "read_session",
    "read_truth",
    "write_session",
]
