"""Generation in bulk: many shapes from a model, written as shape folders, in one process, a pool of
local processes, or on any executor (a dask cluster).

The latents are drawn in the caller from the seed (the same as :meth:`SDMNet.generate` draws) and go
out in chunks, as arrays; each task loads the model once per process (kept while its ``model.json``
is unchanged), decodes its chunk, writes its shape folders and sends back one small row per shape
(status, message, refinement status). On a cluster the model folder and the output folder must be on
a file system every worker sees. A task that fails is retried once, then its shapes are reported as
failed with the cause; the others are kept.
"""

from __future__ import annotations

import os
from os import PathLike
from pathlib import Path

from .._executors import as_executor, run_tasks
from ..exceptions import InvalidInputError

__all__ = ["generate_many", "shape_name"]

_MODELS: dict = {}  # (model folder, device) -> (model.json's and posterior.npz's mtimes, SDMNet), per worker process


def shape_name(k: int) -> str:
    """The folder name of shape `k` (``shape_000``, ...)."""
    return f"shape_{k:03d}"


def _model(path: str, device: str):
    from .model import SDMNet

    # a rewritten model.json or posterior.npz (write_posterior: the posterior sampler's and the calibration's
    # data) loads the model again
    posterior = Path(path, "posterior.npz")
    stamp = (os.stat(Path(path, "model.json")).st_mtime_ns, posterior.stat().st_mtime_ns if posterior.is_file() else None)
    key = (path, device)
    if key not in _MODELS or _MODELS[key][0] != stamp:
        net = SDMNet.load(path, device=device)
        while len(_MODELS) >= 2:  # a long-lived worker keeps the models it was last asked for
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = (stamp, net)
    return _MODELS[key][1]


def _generate_chunk(payload: tuple, model: str, out: str, options: dict) -> list[dict]:
    """Decode the latents of `payload` ``(first index, (m, d) latents)`` and write their shape folders;
    one row per shape."""
    from ..io.shape_folder import write_shape_folder

    start, z = payload
    threads = options.get("threads")
    if threads:
        import torch

        torch.set_num_threads(threads)
    net = _model(model, options["device"])
    rows = []
    shapes = net.decode(z, refine=options["refine"], depths=options.get("depths", True),
                        calibration=options.get("calibration"))
    for k, shape in enumerate(shapes, start=start):
        row = {"index": k, "name": shape_name(k), "status": shape.status.value, "message": shape.message,
               "refinement": shape.refinement.status.value if shape.refinement is not None else None}
        if shape.status.value == "ok":
            write_shape_folder(Path(out, shape_name(k)), shape.layout, shape.parts, refinement=shape.refinement,
                               preview=options["preview"], watertight=options["watertight"])
        rows.append(row)
    return rows


def generate_many(model_dir: str | PathLike, n: int, out_dir: str | PathLike, *, seed: int = 0,
                  sampler: str = "prior", refine: bool = True, watertight: bool = False, preview: bool = True, device: str = "cpu",
                  workers: int = 1, executor=None, chunksize: int = 16, progress: bool = False,
                  depths: bool = True, calibrate: bool = True) -> list[dict]:
    """`n` shapes of the model in `model_dir` from latents drawn with `seed` by `sampler` (``prior``:
    N(0, I); ``posterior``: the training shapes' aggregate posterior, :meth:`SDMNet.sample_latents
    <sdm_core.nets.model.SDMNet.sample_latents>`), each written to
    ``out_dir/shape_<k>/`` (:func:`~sdm_core.io.shape_folder.write_shape_folder`) as it is made.

    ``workers > 1`` runs that many local processes (spawned: each loads the model once, one thread
    each); `executor` (a ``concurrent.futures.Executor`` or a dask Client) runs the chunks there. Returns
    one row per shape, in order: ``index``, ``name``, ``status`` (a
    :class:`~sdm_core.nets.model.GenerationStatus` value, or ``"failed"`` when its task failed twice),
    ``message`` and ``refinement`` (the refinement's status). Shapes whose status is a GenerationStatus
    other than ``ok`` have no folder; a ``failed`` chunk may have written some of its folders before its
    task was lost (a re-run into the same folder writes them again). `depths` refines each shape with
    its training shapes' support depth ranges (:meth:`SDMNet.decode_vectors
    <sdm_core.nets.model.SDMNet.decode_vectors>`; ``sdm generate --no-depths`` turns it off). `calibrate`
    maps the decoded part latents onto the training parts' moments, as :meth:`SDMNet.generate
    <sdm_core.nets.model.SDMNet.generate>` does (``sdm generate --no-calibration`` decodes as the paper).
    """
    from .._extras import require

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"`n` must be an integer >= 1; got {n!r}")
    for name, value in (("workers", workers), ("chunksize", chunksize)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InvalidInputError(f"`{name}` must be an integer >= 1; got {value!r}")
    if workers > 1 and executor is not None:
        raise InvalidInputError("`workers` and `executor` exclude each other: give one")
    model = str(Path(model_dir).resolve())
    if not Path(model, "model.json").is_file():
        raise InvalidInputError(f"{str(model_dir)!r} is not a model directory (no model.json); train one with "
                                "`sdm train`")
    net = _model(model, device)  # a broken model fails here, once, by name
    z = net.sample_latents(n, seed=seed, sampler=sampler).numpy()
    if calibrate:
        net.latent_calibration(sampler)  # a damaged posterior file too
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    chunks = [(lo, z[lo:lo + chunksize]) for lo in range(0, n, chunksize)]
    options = {"device": device, "refine": refine, "preview": preview, "watertight": watertight, "depths": depths,
               "calibration": sampler if calibrate else None}
    tqdm = require("tqdm.auto").tqdm
    bar = tqdm(total=n, desc="generate", unit="shape", disable=not progress)
    try:
        if executor is None and workers == 1:
            outcomes = []
            for chunk in chunks:
                outcomes.append((True, _generate_chunk(chunk, model, str(out), options)))
                bar.update(len(chunk[1]))
        else:
            import contextlib

            with contextlib.ExitStack() as stack:
                if executor is None:
                    import multiprocessing
                    from concurrent.futures import ProcessPoolExecutor

                    options["threads"] = max(1, (os.cpu_count() or 1) // workers)
                    pool = stack.enter_context(ProcessPoolExecutor(
                        workers, mp_context=multiprocessing.get_context("spawn")))
                else:
                    pool = as_executor(executor)
                outcomes = run_tasks(pool, _generate_chunk, chunks, model, str(out), options,
                                     done=lambda k, ok, value: bar.update(len(chunks[k][1])))
    finally:
        bar.close()
    rows = []
    for (start, latents), (ok, value) in zip(chunks, outcomes):
        rows += value if ok else [{"index": k, "name": shape_name(k), "status": "failed", "message": value,
                                   "refinement": None} for k in range(start, start + len(latents))]
    return rows
