"""Silence solver output at both levels: file descriptors 1 and 2 (C/C++ code writing to stdout/stderr)
and Python's ``sys.stdout``/``sys.stderr`` (CasADi routes its C++ messages through Python's streams)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

__all__ = ["silenced"]


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no libc symbol table
        pass


@contextlib.contextmanager
def silenced():
    """Point fds 1 and 2 at /dev/null for the block; C stdio is flushed before they are restored."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError):
            pass
    _flush_c_stdio()
    saved = []
    devnull = os.open(os.devnull, os.O_WRONLY)
    sink = open(os.devnull, "w")  # noqa: SIM115 - closed below
    try:
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(devnull, fd)
            except OSError:  # pragma: no cover - fd closed
                pass
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            yield
    finally:
        sink.close()
        _flush_c_stdio()
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
