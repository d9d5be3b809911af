"""One writer per output folder: an exclusive advisory lock on ``OUT/.sdm-lock`` (fcntl).

Two `sdm prepare` runs into one folder would race on the same cache files and manifest; the second run
is refused at once with a message naming the holder instead. The lock is released when the holder
exits, even on kill -9 (the kernel drops it with the file descriptor), so a crashed run never blocks
the next one.
"""

from __future__ import annotations

import contextlib
import os
from os import PathLike
from pathlib import Path

from ..exceptions import InvalidInputError

__all__ = ["LOCK_NAME", "FolderInUseError", "folder_lock"]

LOCK_NAME = ".sdm-lock"


class FolderInUseError(InvalidInputError):
    """Another process is writing into the output folder."""


@contextlib.contextmanager
def folder_lock(folder: str | PathLike, *, what: str):
    """Hold the lock of `folder` (created if needed) for the ``with`` block.

    Raises
    ------
    FolderInUseError
        If another process holds it; the message names the process and `what` it does.
    """
    import fcntl

    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    path = root / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            raise FolderInUseError(f"{str(root)!r} is in use ({holder}); wait for it to finish or write into "
                                   f"another folder (two runs into one folder would overwrite each other)") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{what}, process {os.getpid()}".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock
