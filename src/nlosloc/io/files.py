"""Safe file handling: outputs written atomically, inputs confined to their folder.

Every file nlosloc writes goes through :func:`atomic_write`: the content is
written to a hidden temporary file beside the target and renamed over it
(``os.replace``, atomic on POSIX), so that an interrupt leaves the old file or
the new one, never a partial one. Every file it reads from a session folder
goes through :func:`input_file`: a regular file (not a FIFO or a device, which
would block or never end) inside the folder once symlinks are resolved.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
from collections.abc import Callable, Iterable
from pathlib import Path

from nlosloc.errors import NlosError, SessionError


class OutputError(NlosError, ValueError):
    """An output path that would overwrite an input or cannot be written."""


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` through a temporary file renamed over it.

    Parameters
    ----------
    path : str or Path
        The target; its folder is created if missing.
    write : callable
        ``write(tmp)`` writes the whole content to the path ``tmp`` (which has
        the target's suffix, so that format-by-suffix writers work).

    Returns
    -------
    Path
        ``path``.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.stem}.partial-{os.getpid()}{target.suffix}")
    try:
        write(tmp)
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return target


def atomic_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`atomic_write`."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def input_file(root: Path, name: str, what: str, required: bool = True) -> Path | None:
    """The path of session file ``name``, checked to be a regular file inside ``root``.

    Parameters
    ----------
    root : Path
        The session folder.
    name : str
        The file's name as the manifest gives it (relative to ``root``).
    what : str
        What the file is, for the message (``audio file``).
    required : bool
        When False, a missing file gives None rather than an error.

    Raises
    ------
    SessionError
        The file is missing (and required), is not a regular file, or lies
        outside ``root`` (an absolute path, ``..`` or a symlink leading out).
    """
    path = root / name
    base = root.resolve()
    try:
        real = path.resolve(strict=False)
    except (OSError, RuntimeError):  # a symlink loop
        raise SessionError(f"{path}: unresolvable path (a symlink loop?)") from None
    if real != base and base not in real.parents:
        raise SessionError(f"{path}: the {what} must lie inside the session folder {root}")
    try:
        mode = os.stat(real).st_mode
    except FileNotFoundError:
        if required:
            raise SessionError(f"{path}: missing {what}") from None
        return None
    except OSError as e:
        raise SessionError(f"{path}: unreadable {what}: {e.strerror or e}") from None
    if not stat.S_ISREG(mode):
        raise SessionError(f"{path}: the {what} is not a regular file")
    return path


def refuse_overwriting(outputs: Iterable[str | Path | None], inputs: Iterable[Path]) -> None:
    """Raise :class:`OutputError` when an output path is one of the input files.

    Parameters
    ----------
    outputs : iterable of path or None
        The paths a command will write (None entries are skipped).
    inputs : iterable of Path
        The files it reads (a session's own files).
    """
    keep = {Path(p).resolve() for p in inputs}
    for out in outputs:
        if out is not None and Path(out).resolve() in keep:
            raise OutputError(f"{out}: is an input of this command; refusing to overwrite it")


def check_replaceable(target: Path, owned: Callable[[Path], bool], force: bool) -> bool:
    """Whether ``target`` holds content to replace; raise when it may not be replaced.

    Parameters
    ----------
    target : Path
        Missing or empty (returns False); not empty, only with ``force`` and
        only when ``owned(target)`` (a folder this program wrote; returns True).
    owned : callable
        ``owned(folder) -> bool``.
    force : bool

    Raises
    ------
    OutputError
        ``target`` is a file; or it is not empty and ``force`` is off, or it is
        not ``owned``.
    """
    if target.exists() and not target.is_dir():
        raise OutputError(f"{target}: exists and is not a folder")
    if not (target.is_dir() and any(target.iterdir())):
        return False
    if not force:
        raise OutputError(f"{target}: folder is not empty (use --force to replace it)")
    if not owned(target):
        raise OutputError(f"{target}: is not a session folder; refusing to replace it")
    return True


def replace_folder(tmp: Path, target: Path, owned: Callable[[Path], bool], force: bool) -> Path:
    """Move the finished folder ``tmp`` to ``target``, replacing it only when allowed.

    A ``target`` that :func:`check_replaceable` allows to replace goes as a
    whole, so that no stale file of it survives beside the new content.

    Parameters
    ----------
    tmp : Path
        A complete folder, written beside ``target``.
    target : Path
    owned, force
        As :func:`check_replaceable`.
    """
    if check_replaceable(target, owned, force):
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.replace(target, old)
        os.replace(tmp, target)
        shutil.rmtree(old, ignore_errors=True)
        return target
    if target.is_dir():
        target.rmdir()
    os.replace(tmp, target)
    return target
