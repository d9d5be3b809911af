"""One BLAS thread while refining: the matrices are small, and a threaded BLAS on a busy machine is slower.

Measured on 2 busy cores (another process computing): the pivoted QR of a 30-part stack's equalities took
272 ms with OpenBLAS's 2 threads and 1 ms with one, and every node QP ran 3x slower beside the spinning
threads. :func:`single_blas_thread` limits every loaded BLAS (numpy's, scipy's, torch's) to one thread
for the duration of a call and restores the user's setting after it. The BLAS libraries are looked up
once (about 1 ms, again when a module has been imported since); entering the limit then costs a few
microseconds (threadpoolctl's own ``limit`` re-selects the libraries every time: 20-70 us).
"""

from __future__ import annotations

import sys

_LIBS: list = []
_SEEN = -1


class _OneThread:
    __slots__ = ("libs", "saved")

    def __init__(self, libs):
        self.libs, self.saved = libs, []

    def __enter__(self):
        for lib in self.libs:
            n = lib.get_num_threads()
            if n != 1:
                lib.set_num_threads(1)
                self.saved.append((lib, n))
        return self

    def __exit__(self, *exc):
        for lib, n in reversed(self.saved):
            lib.set_num_threads(n)
        self.saved = []
        return False


def single_blas_thread() -> _OneThread:
    """A context manager: BLAS limited to one thread inside it (the previous counts restored after)."""
    global _LIBS, _SEEN
    loaded = len(sys.modules)  # a library imported since (e.g. scipy.linalg's own BLAS) needs a new look
    if loaded != _SEEN:
        from threadpoolctl import ThreadpoolController

        _LIBS, _SEEN = ThreadpoolController().select(user_api="blas").lib_controllers, loaded
    return _OneThread(_LIBS)
