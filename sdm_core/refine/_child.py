"""Run a solver in a forked child process, so that a solver which ignores its time limit can be stopped.

C solvers do not always return at their limit (Bonmin ran 15.9 s for a 2 s limit on a 400-part stack;
SCIP was reported to stay in its propagation minutes past it). :func:`run_in_child` forks (``os.fork``,
so that it also works inside `refine_many`'s daemonic pool workers), runs ``work(send)`` in the child
with fds 1 and 2 on /dev/null, and reads back through a pipe what the child sends: any number of
intermediate payloads (``send(payload)``: e.g. each new incumbent) and the final one (what ``work``
returns), or the exception it raised. Past `kill_at` the child is killed. Payloads must be picklable
numbers and arrays; do the linear algebra in the parent (Linux only: fork without exec is unsafe on
macOS and Windows has none; elsewhere ``work`` runs in this process with the solver's own limit).
"""

from __future__ import annotations

import ctypes
import faulthandler
import os
import pickle
import select
import signal
import struct
import sys
import time
from dataclasses import dataclass
from typing import Any

from ._silence import silenced

__all__ = ["ChildOutcome", "run_in_child", "USE_CHILD"]

USE_CHILD = sys.platform.startswith("linux")
_HEADER = struct.Struct("<Q")


@dataclass
class ChildOutcome:
    """``kind``: ``"ok"`` (``value`` is what ``work`` returned), ``"error"`` (``value`` the message,
    ``error_type`` the exception's class name), ``"killed"`` (stopped at `kill_at`) or ``"crashed"``
    (ended without an answer; ``value`` says how: "ended without a result (signal SIGSEGV)"). ``last`` is the last payload sent, or None."""

    kind: str
    value: Any = None
    last: Any = None
    error_type: str = ""


def _write_message(fd: int, kind: str, payload) -> None:
    data = pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _child(fd: int, parent: int, work) -> None:
    """Runs in the forked child (fds 1 and 2 already /dev/null); never returns."""
    code = 0
    try:
        faulthandler.disable()  # a crash is reported by the parent; the handler may write to a copy of stderr
        try:
            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: die with the parent
        except (OSError, AttributeError):  # pragma: no cover - not glibc
            pass
        if os.getppid() != parent:  # the parent died before prctl
            os._exit(1)
        try:
            message = ("final", work(lambda payload: _write_message(fd, "sent", payload)))
        except BaseException as err:  # noqa: BLE001 - solvers raise bare Exceptions on numerical trouble
            message = ("error", (type(err).__name__, str(err) or type(err).__name__))
        _write_message(fd, *message)
    except BaseException:  # noqa: BLE001 - nothing may escape a forked child into the caller's code
        code = 1
    finally:
        os._exit(code)  # no cleanup: the solver's memory goes with the process


def run_in_child(work, *, kill_at: float) -> ChildOutcome:
    """``work(send)`` in a forked child, killed at `kill_at` (a ``time.perf_counter()`` value)."""
    if not USE_CHILD:
        return _run_here(work)
    read_fd, write_fd = os.pipe()
    parent = os.getpid()
    try:
        with silenced():  # flushes every stream, then fds 1 and 2 are /dev/null: the child inherits them
            pid = os.fork()
            if pid == 0:
                os.close(read_fd)
                _child(write_fd, parent, work)
    except OSError:  # no fork (out of memory or processes): run here, with the solver's own limit only
        os.close(read_fd)
        os.close(write_fd)
        return _run_here(work)
    os.close(write_fd)
    final = last = None
    killed = ended = False
    buffer = b""
    poller = select.poll()  # not select.select: no limit on the descriptor's number
    poller.register(read_fd, select.POLLIN)
    try:
        while final is None:
            remaining = kill_at - time.perf_counter()
            if remaining <= 0:
                killed = True
                break
            if not poller.poll(max(int(remaining * 1e3) + 1, 1)):
                continue
            chunk = os.read(read_fd, 1 << 16)
            if not chunk:  # the child ended without a final message
                ended = True
                break
            buffer += chunk
            while len(buffer) >= _HEADER.size:
                (size,) = _HEADER.unpack_from(buffer)
                if len(buffer) < _HEADER.size + size:
                    break
                kind, payload = pickle.loads(buffer[_HEADER.size:_HEADER.size + size])
                buffer = buffer[_HEADER.size + size:]
                if kind == "sent":
                    last = payload
                else:
                    final = (kind, payload)
    finally:
        wait_status = _reap(pid, kill=not ended)
        os.close(read_fd)
    if killed:
        return ChildOutcome("killed", last=last)
    if final is None:
        return ChildOutcome("crashed", f"ended without a result ({_describe_exit(wait_status)})", last)
    if final[0] == "error":
        return ChildOutcome("error", final[1][1], last, final[1][0])
    return ChildOutcome("ok", final[1], last)


def _reap(pid: int, *, kill: bool) -> int:
    """Collect the child, killed first (if `kill`) unless it has already ended; its wait status."""
    try:
        if kill:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return status
            os.kill(pid, signal.SIGKILL)  # done or over time: nothing of the child is needed any more
        return os.waitpid(pid, 0)[1]
    except ChildProcessError:  # the caller ignores SIGCHLD: the system reaped it
        return 0


def _describe_exit(wait_status: int) -> str:
    if os.WIFSIGNALED(wait_status):
        return f"signal {signal.Signals(os.WTERMSIG(wait_status)).name}"
    return f"exit code {os.WEXITSTATUS(wait_status)}"


def _run_here(work) -> ChildOutcome:
    """`work` in this process (no fork): the solver's own time limit only."""
    with silenced():
        try:
            return ChildOutcome("ok", work(lambda payload: None))
        except Exception as err:  # noqa: BLE001 - solvers raise bare Exceptions on numerical trouble
            return ChildOutcome("error", str(err) or type(err).__name__, None, type(err).__name__)
