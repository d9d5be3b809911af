"""single_blas_thread: one BLAS thread inside, the user's setting back after, also with entries from
several threads that overlap (counted: the last one out restores)."""

import threading

from threadpoolctl import threadpool_info, threadpool_limits

from sdm_core._threads import _OneThread, single_blas_thread


class _FakeBlas:
    """A library controller that records its setting (OpenBLAS's own setting is not reliably per process
    when set from several threads, so the counting is tested on this)."""

    def __init__(self, n):
        self.n, self.calls = n, []

    def get_num_threads(self):
        return self.n

    def set_num_threads(self, n):
        self.n = n
        self.calls.append(n)


def test_overlapping_entries_from_two_threads_keep_the_limit_until_the_last_one_leaves():
    blas = _FakeBlas(4)
    first_in, second_in, first_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def first():
        with _OneThread([blas]):
            first_in.set()
            second_in.wait(10)
        first_out.set()

    def second():
        first_in.wait(10)
        with _OneThread([blas]):
            second_in.set()
            first_out.wait(10)
            seen["after the first left"] = blas.n

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(20)
    assert seen["after the first left"] == 1
    assert blas.n == 4 and blas.calls == [1, 4]  # set once by the first in, restored once by the last out


def test_the_real_blas_runs_on_one_thread_inside_and_comes_back():
    def blas_threads():
        return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    with threadpool_limits(2, user_api="blas"):
        with single_blas_thread():
            assert blas_threads() == {1}
            with single_blas_thread():  # nested
                assert blas_threads() == {1}
            assert blas_threads() == {1}
        assert blas_threads() == {2}
