"""Run a solver in a forked child process, so that a solver which ignores its time limit can be stopped.

C solvers do not always return at their limit (Bonmin ran 15.9 s for a 2 s limit on a 400-part stack;
SCIP stayed in its propagation for minutes). :func:`run_in_child` forks, runs the function there with the
process's output silenced, and sends back its (picklable, array-sized) result; past `timeout` seconds
the child is killed. Fork shares the parent's memory copy-on-write, so the problem is not pickled;
where fork does not exist the function runs in this process (no hard stop).
"""

from __future__ import annotations

import multiprocessing as mp
import os

__all__ = ["run_in_child", "CHILD_KILLED"]

CHILD_KILLED = "killed"


def _target(conn, fn, args) -> None:
    from ._silence import silenced

    try:
        with silenced():
            value = fn(*args)
        conn.send(("ok", value))
    except BaseException as err:  # noqa: BLE001 - everything goes back to the parent as a message
        try:
            conn.send(("error", f"{type(err).__name__}: {err}"))
        except Exception:  # noqa: BLE001 - an unpicklable error still ends the child cleanly
            pass
    finally:
        conn.close()
        os._exit(0)  # no atexit handlers, no flushing of the parent's buffers from the copy


def run_in_child(fn, args: tuple, *, timeout: float) -> tuple[str, object]:
    """``("ok", fn(*args))``, ``("error", message)`` or ``(CHILD_KILLED, None)`` after `timeout` seconds."""
    if "fork" not in mp.get_all_start_methods():
        try:
            return "ok", fn(*args)
        except Exception as err:  # noqa: BLE001
            return "error", f"{type(err).__name__}: {err}"
    context = mp.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_target, args=(send, fn, args), daemon=True)
    child.start()
    send.close()
    try:
        if receive.poll(timeout):
            try:
                return receive.recv()
            except EOFError:
                child.join(1.0)
                return "error", f"the solver process ended without an answer (exit code {child.exitcode})"
        return CHILD_KILLED, None
    finally:
        receive.close()
        if child.is_alive():
            child.kill()
        child.join(5.0)
