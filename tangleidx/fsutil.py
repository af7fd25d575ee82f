"""Replacing a file atomically.

In: the path of a file to (re)write. Out: a temporary path beside it to write to, which on
success is fsynced and moved over the target with ``os.replace`` (so a reader, or a crash,
only ever sees the old file or the complete new one), and the temporary files that killed
writers left behind. Used by the index, the motion graph and the build.
"""

from __future__ import annotations

import os
import re
import secrets
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (where directories can be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:      # e.g. Windows: directories cannot be opened
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def temp_name(path: Path) -> Path:
    """A fresh temporary file name beside ``path``.

    Parameters
    ----------
    path : pathlib.Path
        The file to be replaced.

    Returns
    -------
    pathlib.Path
        ``.NAME.PID-RANDOM.tmp`` in the same folder, hence on the same file system.
    """
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


@contextmanager
def replaced_atomically(path: Path) -> Iterator[Path]:
    """Write to the yielded temporary path; on success it is synced and replaces ``path``.

    Parameters
    ----------
    path : pathlib.Path
        The file to (re)write.

    Yields
    ------
    pathlib.Path
        The temporary file to write; it must exist when the block ends.

    Notes
    -----
    On any exception (Ctrl-C included) the temporary file is removed and ``path`` is left
    exactly as it was, so a reader never sees a half-written file.
    """
    path = Path(path)
    tmp = temp_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def stale_temp_files(path: Path) -> list[Path]:
    """Temporary files left beside ``path`` by writers that were killed.

    Parameters
    ----------
    path : pathlib.Path
        The target file.

    Returns
    -------
    list of pathlib.Path
        The files named as :func:`temp_name` names them, sorted.
    """
    path = Path(path)
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.\d+-[0-9a-f]{{8}}\.tmp$")
    try:
        return sorted(p for p in path.parent.iterdir() if pattern.match(p.name))
    except OSError:
        return []
