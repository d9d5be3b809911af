"""One BLAS thread while refining or reconstructing: the matrices are small, and a threaded BLAS is slower.

Measured on 2 busy cores (another process computing): the pivoted QR of a 30-part stack's equalities took
272 ms with OpenBLAS's 2 threads and 1 ms with one, and every node QP ran 3x slower beside the spinning
threads. :func:`single_blas_thread` limits every loaded BLAS (numpy's, scipy's, torch's) to one thread
for the duration of a call and restores the user's setting after it. The BLAS libraries are looked up
once (about 1 ms, again when a module has been imported since); entering the limit then costs a few
microseconds (threadpoolctl's own ``limit`` re-selects the libraries every time: 20-70 us).

The limit is process-wide (the BLAS libraries have one setting): while any thread is inside, every
thread's BLAS runs on one thread. Entries from several threads are counted, so the first one in sets the
limit and the last one out restores it.
"""

from __future__ import annotations

import sys
import threading

__all__ = ["single_blas_thread"]

_LIBS: list = []
_SEEN = -1
_LOCK = threading.Lock()
_INSIDE = 0  # threads inside a limit now
_SAVED: list = []  # (library, its thread count) to restore when the last one leaves


class _OneThread:
    __slots__ = ("libs",)

    def __init__(self, libs):
        self.libs = libs

    def __enter__(self):
        global _INSIDE
        with _LOCK:
            if _INSIDE == 0:
                for lib in self.libs:
                    n = lib.get_num_threads()
                    if n != 1:
                        lib.set_num_threads(1)
                        _SAVED.append((lib, n))
            _INSIDE += 1
        return self

    def __exit__(self, *exc):
        global _INSIDE
        with _LOCK:
            _INSIDE -= 1
            if _INSIDE == 0:
                for lib, n in reversed(_SAVED):
                    lib.set_num_threads(n)
                _SAVED.clear()
        return False


def single_blas_thread() -> _OneThread:
    """A context manager: BLAS limited to one thread inside it (the previous counts restored after)."""
    global _LIBS, _SEEN
    loaded = len(sys.modules)  # a library imported since (e.g. scipy.linalg's own BLAS) needs a new look
    if loaded != _SEEN:
        from threadpoolctl import ThreadpoolController

        _LIBS, _SEEN = ThreadpoolController().select(user_api="blas").lib_controllers, loaded
    return _OneThread(_LIBS)
