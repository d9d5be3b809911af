"""Atomic file writes: a temporary file beside the target, then one rename."""

from __future__ import annotations

import errno
import os
import tempfile
from os import PathLike
from pathlib import Path

__all__ = ["atomic_write_text", "atomic_write_bytes", "inside"]


def inside(root: str | PathLike, *relative: str) -> Path:
    """``root / relative...``, refused unless it resolves to a place inside `root` (symbolic links and
    ``..`` followed): every file a command writes for a part goes through this.

    >>> inside("/out", "parts", "seat.obj").as_posix()
    '/out/parts/seat.obj'
    >>> inside("/out", "parts", "../../x.obj")
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: '/out/parts/../../x.obj' lies outside the folder '/out' (a name leads out \
of it: it resolves to '/x.obj'); nothing is read or written there
    """
    from ..exceptions import InvalidInputError

    base = Path(root)
    target = base.joinpath(*relative)
    resolved = target.resolve()
    if not resolved.is_relative_to(base.resolve()):
        why = "a symbolic link leads out of it" if ".." not in Path(*relative).parts else "a name leads out of it"
        raise InvalidInputError(f"{str(target)!r} lies outside the folder {str(base)!r} ({why}: it resolves to "
                                f"{str(resolved)!r}); nothing is read or written there")
    return target


def atomic_write_bytes(path: str | PathLike, data: bytes) -> Path:
    """Write `data` to `path` so that readers see either the old file or the whole new one.

    The parent folder is created if needed. On any error the temporary file is removed and the old
    file (if any) is left untouched.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder; give a file name to write", str(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:  # name the file the caller asked for, not the temporary one
        raise type(err)(err.errno, f"cannot write here: {err.strerror or err}", str(path)) from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give the file normal permissions
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(err, OSError):  # a full disk, a quota: name the target; the old file is untouched
            raise type(err)(err.errno, f"cannot write: {err.strerror or err} (the previous file, if any, is "
                            "kept)", str(path)) from None
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | PathLike, text: str) -> Path:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))
