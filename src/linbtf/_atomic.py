"""Atomic file writes: an interrupted run never leaves a file that reads as valid.

Written files and folders get the permissions any other tool would give them:
``0666`` and ``0777`` less the process umask (``0644``/``0755`` under the usual
umask 022). The temporary files :mod:`tempfile` creates are private (0600,
0700) until they are renamed into place, so they are opened up just before
the rename.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_write", "atomic_directory", "umask_mode", "announce_temporaries"]

#: Where each temporary file or folder is announced as it is made (None: nowhere).
_ledger_fd: int | None = None


def announce_temporaries(fd: int | None) -> None:
    """Write the path of every temporary this process makes to ``fd``, one ``temporary<TAB>PATH`` line each.

    A process that supervises this one (the command line's, :mod:`linbtf.cli._supervise`) can then remove
    them after killing it: a process killed inside a native call runs none of the ``except`` clauses
    below. ``None`` stops the announcements.
    """
    global _ledger_fd
    _ledger_fd = fd


def announce(kind: str, path=None) -> None:
    """One ``KIND<TAB>PATH`` line to the ledger of :func:`announce_temporaries` (nothing without one)."""
    if _ledger_fd is not None:
        where = "" if path is None else os.path.abspath(path)
        os.write(_ledger_fd, f"{kind}\t{where}\n".encode("utf-8", "surrogateescape"))


def _umask() -> int:
    """The process umask, read without changing it where the system allows (Linux /proc)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    # Elsewhere the only portable query sets it; set it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def umask_mode(base: int = 0o666) -> int:
    """``base`` less the process umask: the mode :func:`open` would give a new file (0o777: a folder)."""
    return base & ~_umask()


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path``; rename it over ``path`` on success.

    The temporary file lives in the same directory so that the final
    :func:`os.replace` is a rename within one file system, which POSIX makes
    atomic. On any exception the temporary file is removed and ``path`` is left
    as it was. The file ends with mode ``0666 & ~umask``.

    Parameters
    ----------
    path : path-like
        Final destination.
    mode : {"wb", "w"}
        Binary or text mode.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    announce("temporary", tmp)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fchmod(fh.fileno(), umask_mode(0o666))
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _open_up(root: Path) -> None:
    """Give a staged tree the modes a plain ``mkdir``/``open`` would have given it."""
    dmode, fmode = umask_mode(0o777), umask_mode(0o666)
    os.chmod(root, dmode)
    for folder, dirs, files in os.walk(root):
        for d in dirs:
            os.chmod(os.path.join(folder, d), dmode)
        for f in files:
            os.chmod(os.path.join(folder, f), fmode)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """A hidden sibling directory to write into; renamed over ``path`` on success, removed on failure.

    A directory cannot be renamed over a non-empty one, so an existing one is
    first moved aside and deleted only after the new one is in place: an
    interruption leaves the old directory, or the new one, or (between the two
    renames) the old one under its hidden name -- never a partial one under
    ``path`` (readers of stores also require their ``complete`` mark). The
    tree ends with the umask's modes (0755 folders, 0644 files under 022).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent))
    announce("temporary", tmp)
    try:
        yield tmp
        _open_up(tmp)
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.rename(path, old)
        os.rename(tmp, path)
        if old is not None and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
        elif old is not None:
            old.unlink()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
