"""The one executor seam of the bulk work (prepare, import, refine_many, the set metrics, bulk generation).

Each of them accepts any ``concurrent.futures.Executor`` or a ``dask.distributed.Client`` (an existing
cluster) and sends its work out in chunks through :func:`run_tasks`: a task whose future fails (a lost
worker, a killed process) is submitted once more, and a second failure is reported for that chunk
alone, never losing the others. What a task takes and returns should be compact (arrays, bytes): a dask
Client serializes the objects of a task argument with one frame per numpy array, which cost more than
the work for thousands of small boxes (``refine_many``'s packing).
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, Executor, wait

from .exceptions import InvalidInputError

__all__ = ["as_executor", "is_dask_client", "progress_bar", "run_tasks"]


def is_dask_client(executor) -> bool:
    return hasattr(executor, "get_executor") and hasattr(executor, "run") and not isinstance(executor, Executor)


def as_executor(executor, *, on_each_worker=None):
    """`executor` as something with ``submit`` returning concurrent futures: an Executor as it is, a dask
    Client's executor (after running `on_each_worker` on every worker of its cluster, e.g. to set thread
    counts). Anything else raises InvalidInputError naming its type."""
    if is_dask_client(executor):
        if on_each_worker is not None:
            executor.run(on_each_worker)
        # pure=False: a retried task is a new task (dask would hand back the failed future of the same key)
        return executor.get_executor(pure=False)
    if not hasattr(executor, "submit"):
        raise InvalidInputError(f"`executor` must be a concurrent.futures.Executor or a dask Client; got "
                                f"{type(executor).__name__}")
    return executor


def run_tasks(executor, function, payloads, *args, done=None) -> list[tuple[bool, object]]:
    """``function(payload, *args)`` for every payload on `executor`, in any order; per payload, in
    order: ``(True, result)``, or ``(False, reason)`` when its task failed twice (it is retried once).
    `payloads` may be a generator: each is submitted as it is made, so the workers start on the first
    while the others are being packed. ``done(k, ok, value)`` is called as each task finishes (a
    progress bar, say)."""
    kept, futures, out = [], {}, {}

    def finish(k: int, ok: bool, value) -> None:
        out[k] = (ok, value)
        if done is not None:
            done(k, ok, value)

    def submit(k: int, tries: int) -> None:
        try:
            futures[executor.submit(function, kept[k], *args)] = (k, tries)
        except Exception as err:  # noqa: BLE001 - e.g. a process pool broken by a killed worker: no more tasks
            finish(k, False, f"its task could not be submitted ({type(err).__name__}: {err})")

    for k, payload in enumerate(payloads):
        kept.append(payload)  # for its retry
        submit(k, 0)
    while futures:
        finished, _ = wait(list(futures), return_when=FIRST_COMPLETED)
        for future in finished:
            k, tries = futures.pop(future)
            try:
                value = future.result()
            except Exception as err:  # noqa: BLE001 - a task's failure is reported per chunk, never raised
                if tries == 0:
                    submit(k, 1)
                else:
                    finish(k, False, f"its task failed twice ({type(err).__name__}: {err})")
                continue
            finish(k, True, value)
    return [out[k] for k in range(len(kept))]


class _NoBar:
    """What :func:`progress_bar` gives without progress: the bar's calls, doing nothing."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(enabled: bool, total: int, *, desc: str, unit: str):
    """A tqdm bar over `total` items when `enabled` and tqdm is installed (it comes with the geometry
    extra; refinement and the metrics need none), else one that does nothing. A context manager, with
    ``update`` and ``close``."""
    if enabled:
        try:
            from tqdm.auto import tqdm
        except ImportError:
            return _NoBar()
        return tqdm(total=total, desc=desc, unit=unit)
    return _NoBar()
