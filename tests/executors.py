"""A fake executor for the executor seam's tests: a thread pool that loses submissions (a killed worker)."""

from concurrent.futures import Future, ThreadPoolExecutor


class Lossy(ThreadPoolExecutor):
    """Loses the first `fail` submissions for which ``when(args)`` holds (every submission by default):
    their futures fail with "worker lost"; the others run. ``calls`` counts every submission."""

    def __init__(self, fail: int, *, workers: int = 2, when=None):
        super().__init__(workers)
        self.fail, self.when, self.calls, self.lost = fail, when, 0, 0

    def submit(self, fn, *args, **kwargs):
        self.calls += 1
        if self.lost < self.fail and (self.when is None or self.when(args)):
            self.lost += 1
            future = Future()
            future.set_exception(RuntimeError("worker lost"))
            return future
        return super().submit(fn, *args, **kwargs)
