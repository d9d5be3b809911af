"""Training on several ranks: ``torch.distributed`` with DistributedDataParallel.

What every rank does in one step of :func:`~sdm_core.nets.training.train_vae`:

1. it draws the whole batch's indices, and its reparametrization noise, from the run's seeded
   generator, as one process would: every rank holds the same generator state, so the batches and
   the noise are those of a one-process run whatever the number of ranks;
2. it computes the loss on its contiguous share of the batch (:func:`shard`), weighted by the share's
   size, and DDP averages the gradients: the step is that of one process on the whole batch, to
   float rounding (tested with 2 gloo ranks against one process);
3. the loss terms are summed over the ranks (weighted by the shares), so the history, the divergence
   check and the progress bar are the whole batch's, alike on every rank.

Rank 0 alone reads and writes checkpoints (atomically, as without ranks) and broadcasts what it
read; the output folder need not be shared between machines, the dataset must be on each. A checkpoint
holds nothing that depends on the number of ranks, so a run resumes with any number.

``sdm train --nproc N`` starts N ranks on this machine (:func:`launch`: gloo on CPU, nccl with
``--device cuda``, one GPU per rank). Under ``torchrun`` (which sets ``RANK``, ``WORLD_SIZE``,
``MASTER_ADDR`` ...) ``sdm train`` joins the group it describes (:func:`init_from_environment`)::

    torchrun --nnodes 2 --nproc-per-node 4 --rdzv-backend c10d --rdzv-endpoint HOST:29400 \\
        -m sdm_core.cli.main train DATA -o MODEL --device cuda

The end-to-end model follows steps 2 and 3 too: its PartVAE and chain terms are means over each part
type's parts, so a rank weights its parts of a type by their share of the batch's parts of that type
(every rank sees the whole batch's index) and divides by its share of the shapes, by which its terms
are weighted; the ranks' sum is the whole batch's term, uneven part counts included (tested).
"""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path

import torch
import torch.distributed as dist

from ..exceptions import InvalidInputError, SdmError

__all__ = ["broadcast", "barrier", "init_from_environment", "is_main", "launch", "on_main", "rank", "reduce_sum",
           "shard", "world_size"]


def world_size() -> int:
    """The number of ranks of the initialized process group (1 without one)."""
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def rank() -> int:
    """This process's rank (0 without a process group)."""
    return dist.get_rank() if dist.is_available() and dist.is_initialized() else 0


def is_main() -> bool:
    """Whether this process writes files and shows progress (rank 0)."""
    return rank() == 0


def shard(n: int, which: int | None = None, size: int | None = None) -> tuple[int, int]:
    """The contiguous rows ``[lo, hi)`` of a batch of `n` that rank `which` of `size` computes (this
    process's by default); the shares differ by at most one row."""
    which = rank() if which is None else which
    size = world_size() if size is None else size
    return n * which // size, n * (which + 1) // size


def broadcast(value):
    """Rank 0's `value` on every rank (pickled through the process group)."""
    if world_size() == 1:
        return value
    box = [value if is_main() else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def barrier() -> None:
    if world_size() > 1:
        dist.barrier()


def on_main(function, *args, **kwargs):
    """``function(*args, **kwargs)`` run on rank 0 and its result broadcast; an exception it raises is
    raised on every rank (the others never wait for a result that will not come)."""
    if world_size() == 1:
        return function(*args, **kwargs)
    outcome = None
    if is_main():
        try:
            outcome = ("value", function(*args, **kwargs))
        except Exception as error:  # noqa: BLE001 - re-raised on every rank just below
            outcome = ("error", error)
    kind, value = broadcast(outcome)
    if kind == "error":
        raise value
    return value


def reduce_sum(values: torch.Tensor) -> torch.Tensor:
    """`values` summed over the ranks (a copy; the input is left alone)."""
    total = values.detach().clone()
    if world_size() > 1:
        dist.all_reduce(total, op=dist.ReduceOp.SUM)
    return total


def init_from_environment(device: str = "cpu") -> bool:
    """Join the process group ``torchrun`` describes (``WORLD_SIZE`` > 1 in the environment): gloo on
    CPU, nccl on CUDA. Returns whether a group of several ranks is initialized."""
    size = int(os.environ.get("WORLD_SIZE", "1") or 1)
    if size <= 1 or (dist.is_available() and dist.is_initialized()):
        return world_size() > 1
    missing = [name for name in ("RANK", "MASTER_ADDR", "MASTER_PORT") if not os.environ.get(name)]
    if missing:
        raise InvalidInputError(f"WORLD_SIZE={size} is set but {', '.join(missing)} is not: start the ranks with "
                                "torchrun (which sets them all), or unset WORLD_SIZE")
    if device.startswith("cuda"):  # each rank its own GPU before the group exists (NCCL's collectives use it)
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    dist.init_process_group("nccl" if device.startswith("cuda") else "gloo", init_method="env://")
    return True


def rank_device(device: str) -> str:
    """The device of this rank: its own GPU (``cuda:LOCAL_RANK``) for CUDA, else `device`."""
    if not device.startswith("cuda") or world_size() == 1:
        return device
    return f"cuda:{int(os.environ.get('LOCAL_RANK', rank()))}"


def _rank_main(index: int, function, args: tuple, nproc: int, backend: str, store: str, threads: int,
               errors: str) -> None:
    """One spawned rank: join the group, run `function`, leave an exception it raised where the
    launcher finds it."""
    torch.set_num_threads(threads)
    os.environ["LOCAL_RANK"] = str(index)
    if backend == "nccl":  # each rank its own GPU before the group exists (NCCL's collectives use it)
        torch.cuda.set_device(index)
    dist.init_process_group(backend, init_method=f"file://{store}", rank=index, world_size=nproc)
    try:
        function(*args)
    except BaseException as error:
        try:
            Path(errors, f"rank{index}.pickle").write_bytes(pickle.dumps(error))
        except Exception:  # noqa: BLE001 - an exception that does not pickle: its text
            Path(errors, f"rank{index}.pickle").write_bytes(pickle.dumps(RuntimeError(f"{type(error).__name__}: "
                                                                                      f"{error}")))
        raise
    finally:
        dist.destroy_process_group()


def launch(function, nproc: int, *args, device: str = "cpu") -> None:
    """Run ``function(*args)`` on `nproc` ranks of this machine: spawned processes in one gloo group (nccl
    with a CUDA `device`, one GPU per rank), each with its share of the CPU threads. `function` and
    `args` are pickled to them. If a rank fails, the others are stopped and the first error of the
    library's own (a :class:`~sdm_core.exceptions.SdmError`, e.g. a diverged run, lowest rank first) is
    raised here, else the failing rank's."""
    if isinstance(nproc, bool) or not isinstance(nproc, int) or nproc < 1:
        raise InvalidInputError(f"`nproc` must be an integer >= 1; got {nproc!r}")
    backend = "nccl" if device.startswith("cuda") else "gloo"
    if backend == "nccl" and nproc > torch.cuda.device_count():
        raise InvalidInputError(f"--nproc {nproc} ranks on CUDA need {nproc} GPUs; this machine has "
                                f"{torch.cuda.device_count()}")
    threads = max(1, (os.cpu_count() or 1) // nproc) if backend == "gloo" else 1
    import torch.multiprocessing as tmp
    from torch.multiprocessing.spawn import ProcessException

    with tempfile.TemporaryDirectory(prefix="sdm-ranks-") as work:
        try:
            tmp.start_processes(_rank_main, args=(function, args, nproc, backend, str(Path(work, "store")), threads,
                                                  work), nprocs=nproc, start_method="spawn", join=True)
        except ProcessException as failure:
            raised = []
            for index in range(nproc):
                file = Path(work, f"rank{index}.pickle")
                if file.exists():
                    try:
                        raised.append(pickle.loads(file.read_bytes()))
                    except Exception:  # noqa: BLE001 - unreadable: fall back to torch's report
                        pass
            own = [error for error in raised if isinstance(error, SdmError)]
            if own:
                raise own[0] from None
            if raised:
                raise raised[0] from None
            raise SdmError(f"a training rank failed: {str(failure).splitlines()[0] if str(failure) else failure}") from None
