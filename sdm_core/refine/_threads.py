"""One BLAS thread while refining: the matrices are small, and a threaded BLAS on a busy machine is slower.

Measured on 2 busy cores (another process computing): the pivoted QR of a 30-part stack's equalities took
272 ms with OpenBLAS's 2 threads and 1 ms with one, and every node QP ran 3x slower beside the spinning
threads. :func:`single_blas_thread` limits every loaded BLAS (numpy's, scipy's, torch's) to one thread
for the duration of a call and restores the user's setting after it; the controller is built once
(about 1 ms), entering the limit costs about 10 us.
"""

from __future__ import annotations

import contextlib

_CONTROLLER = None
_SEEN = -1


def single_blas_thread():
    """A context manager: BLAS limited to one thread inside it."""
    global _CONTROLLER, _SEEN
    import sys

    from threadpoolctl import ThreadpoolController

    loaded = len(sys.modules)  # a library imported since (e.g. scipy.linalg's own BLAS) needs a new look
    if _CONTROLLER is None or loaded != _SEEN:
        _CONTROLLER, _SEEN = ThreadpoolController(), loaded
    if not _CONTROLLER.select(user_api="blas").lib_controllers:
        return contextlib.nullcontext()
    return _CONTROLLER.limit(limits=1, user_api="blas")
