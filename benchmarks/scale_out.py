"""Scale-out, measured side by side in one run: the bulk work with 1 and 2 worker processes and on a dask
LocalCluster of 2 worker processes (what an existing cluster does through ``--scheduler``).

- ``prepare``: procedural chairs at 4.8K, fresh output folders (no cache);
- ``refine_many``: 1000 perturbed chairs (paper formulation), the forked pool and the dask cluster;
- the Chamfer matrix of ``chamfer_set_metrics`` (64 generated against 64 reference clouds of 2048 points),
  1 and 2 query threads; every pair of the Chamfer matrix and of the approximate EMD matrix in one
  process, 2 processes and in blocks on the dask cluster;
- one training step (a PartVAE at 4.8K, an SP-VAE of chairs) on 1 process and on 2 gloo ranks sharing
  each batch (``torch.distributed``);
- the overhead of one task (a no-op round trip) on a process pool and on the dask cluster, and what the
  machine gives two processes at this moment (the same numpy work alone and side by side): a speed-up
  over 1 is bounded by it.

Writes the section "Scale-out" of benchmarks/RESULTS.md with the per-item cost and a projection for 30,000
PartNet chairs on N machines. Run: ``.venv/bin/python benchmarks/scale_out.py [--shapes 8]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from geometry import timing  # the sibling scripts (benchmarks/ is on sys.path when run)
from refine_solvers import write_section

RESULTS = Path(__file__).with_name("RESULTS.md")


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _noop(x):
    return x


def _numpy_work(_=None) -> float:
    """A fixed amount of small dense algebra (what the refiner's QPs are made of); its seconds."""
    a = np.random.default_rng(0).random((60, 60))
    start = time.perf_counter()
    for _ in range(3000):
        np.linalg.qr(a @ a)
    return time.perf_counter() - start


def _python_work(_=None) -> float:
    """A fixed amount of interpreter work (what the refiner's bookkeeping is made of); its seconds."""
    start = time.perf_counter()
    total = 0
    for i in range(4_000_000):
        total += i * i
    return time.perf_counter() - start


def _capacity(work, pool, repeats: int = 5) -> float:
    """What this machine gives two processes doing `work` (2 x alone / side by side), median of `repeats`."""
    ratios = []
    for _ in range(repeats):
        alone = work()
        ratios.append(2 * alone / max(pool.map(work, [0, 1], chunksize=1)))
    return statistics.median(ratios)


def _train_steps(which: str, steps: int, batch: int, out: str) -> None:
    """Train `which` for 3 warm-up steps, then time `steps` more (on each rank when in a process group);
    rank 0 writes the seconds per step to `out`."""
    import json

    import torch

    from sdm_core.geometry import get_template
    from sdm_core.nets import SPVAE, PartVAE, PartVAEConfig, SPVAEConfig
    from sdm_core.nets import distributed as ranks
    from sdm_core.nets.training import TrainConfig, train_vae

    torch.manual_seed(0)
    if which == "partvae":
        tpl = get_template("4.8k")
        model = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors)
        data = torch.rand(256, tpl.n_vertices, 9) * 1.9 - 0.95
    else:
        model = SPVAE(SPVAEConfig(input_dim=1287))
        data = torch.rand(2048, 1287)
    config = TrainConfig(batch_size=batch, checkpoint_every=10 ** 6)
    train_vae(model, data, 3, config)
    ranks.barrier()
    start = time.perf_counter()
    train_vae(model, data, steps, config)
    seconds = (time.perf_counter() - start) / steps
    if ranks.is_main():
        Path(out).write_text(json.dumps(seconds))


def _training_rows(rows: list) -> None:
    import json

    import torch

    from sdm_core.nets import distributed as ranks

    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "seconds.json")
        for which, size, batch, steps in (("partvae", "PartVAE step at 4.8K", 32, 8),
                                          ("spvae", "SP-VAE step (chairs)", 512, 30)):
            # torch's default is a thread per core; dask's nannies set OMP_NUM_THREADS=1 in this process's
            # environment before torch was imported, so it is set here
            threads = os.cpu_count() or 1
            torch.set_num_threads(1)
            try:
                _train_steps(which, steps, batch, out)
            finally:
                torch.set_num_threads(threads)
            rows.append((f"training ({which})", f"{size}, batch {batch}", "1 process (1 thread)",
                         json.loads(Path(out).read_text()), 1))
            torch.set_num_threads(threads)
            _train_steps(which, steps, batch, out)
            rows.append((f"training ({which})", f"{size}, batch {batch}", f"one process ({threads} threads)",
                         json.loads(Path(out).read_text()), 1))
            ranks.launch(_train_steps, 2, which, steps, batch, out)
            rows.append((f"training ({which})", f"{size}, batch {batch}", "2 gloo ranks (1 thread each)",
                         json.loads(Path(out).read_text()), 1))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shapes", type=int, default=8, help="chairs to prepare per run")
    parser.add_argument("--layouts", type=int, default=1000, help="layouts for refine_many")
    args = parser.parse_args(argv)
    import distributed

    from sdm_core.datasets import make_chair_layout, perturb
    from sdm_core.datasets.preparation import PrepareConfig, prepare, procedural_sources
    from sdm_core.metrics import chamfer_set_metrics
    from sdm_core.refine import refine_many

    started = time.time()
    rows = []
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=50)
    client = distributed.Client(cluster)
    try:
        from sdm_core.geometry import get_template

        # the workers' imports and template out of the timings (the parent has them): a cold worker spent
        # seconds on them, which made dask look slower than it is on a handful of shapes
        client.run(lambda: get_template("4.8k"))
        # prepare
        sources = procedural_sources("chair", args.shapes, seed=0)
        config = PrepareConfig(resolution="4.8k")
        with tempfile.TemporaryDirectory() as tmp:
            for label, kw in (("1 process", {"workers": 1}), ("2 processes", {"workers": 2}),
                              ("dask, 2 worker processes", {"executor": client})):
                out = Path(tmp) / label.replace(" ", "_").replace(",", "")
                seconds = timing(lambda out=out, kw=kw: prepare(sources, out, config=config, progress=False, **kw), 1)
                rows.append(("prepare", f"{args.shapes} chairs at 4.8K", label, seconds, args.shapes))
        # refine_many
        batch = [perturb(make_chair_layout(s), s) for s in range(args.layouts)]
        refine_many(batch[:50], workers=2, formulation="paper")  # the pool path warm
        refine_many(batch[:50], executor=client, formulation="paper")  # the workers' imports done
        # interleaved, so that each ratio compares runs of one moment (this machine's speed drifts)
        runs: dict = {}
        for _ in range(5):
            for label, kw in (("1 process", {"workers": 1}), ("2 processes", {"workers": 2}),
                              ("dask, 2 worker processes", {"executor": client})):
                runs.setdefault(label, []).append(timing(lambda kw=kw: refine_many(batch, formulation="paper", **kw),
                                                         1))
        refine_ratio = statistics.median(a / b for a, b in zip(runs["1 process"], runs["2 processes"]))
        for label, times in runs.items():
            rows.append(("refine_many", f"{args.layouts} perturbed chairs", label, statistics.median(times),
                         args.layouts))
        # what one task costs, and what this machine gives two processes right now
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(2) as pool:
            pool.submit(_noop, 0).result()
            overhead_pool = timing(lambda: pool.submit(_noop, 0).result(), 50)
        dask_exec = client.get_executor()
        dask_exec.submit(_noop, 0).result()
        overhead_dask = timing(lambda: dask_exec.submit(_noop, 0).result(), 50)
        with ProcessPoolExecutor(2) as pool:
            capacity = {"numpy": _capacity(_numpy_work, pool), "python": _capacity(_python_work, pool)}
        # the Chamfer matrix of the set metrics
        rng = np.random.default_rng(0)
        generated = rng.normal(size=(64, 2048, 3)) * [0.4, 0.5, 0.3]
        reference = rng.normal(size=(64, 2048, 3)) * [0.4, 0.5, 0.3]
        for label, workers in (("1 thread", 1), ("2 threads", 2)):
            seconds = timing(lambda w=workers: chamfer_set_metrics(generated, reference, workers=w), 3)
            rows.append(("Chamfer set metrics", "64 x 64 clouds of 2048 points", label, seconds, 128))
        from sdm_core.metrics.pointclouds import pairwise_chamfer, pairwise_emd

        small_gen, small_ref = generated[:32], reference[:32]
        for label, kw in (("1 process", {"workers": 1}), ("dask, 2 worker processes", {"executor": client})):
            seconds = timing(lambda kw=kw: pairwise_chamfer(generated, reference, **kw), 1)
            rows.append(("Chamfer matrix, every pair", "64 x 64 clouds of 2048 points", label, seconds, 64 * 64))
        for label, kw in (("1 process", {"workers": 1}), ("2 processes", {"workers": 2}),
                          ("dask, 2 worker processes", {"executor": client})):
            seconds = timing(lambda kw=kw: pairwise_emd(small_gen, small_ref, method="approx", **kw), 1)
            rows.append(("EMD matrix (512-point approx)", "32 x 32 clouds", label, seconds, 32 * 32))
    finally:
        client.close()
        cluster.close()
    _training_rows(rows)
    base = {task: seconds for task, _, label, seconds, _ in rows if label.startswith("1 ")}
    lines = ["| work | size | run | seconds | per item ms | speed-up over 1 |", "|---|---|---|---:|---:|---:|"]
    for task, size, label, seconds, items in rows:
        lines.append(f"| {task} | {size} | {label} | {seconds:.2f} | {1e3 * seconds / items:.2f} | "
                     f"{base[task] / seconds:.2f}x |")
    per_chair = next(s for t, _, label, s, n in rows if t == "prepare" and label == "1 process") / args.shapes
    refine_per = next(s for t, _, label, s, n in rows if t == "refine_many" and label == "1 process") / args.layouts
    projection = "\n".join(
        f"| {n} | {n * 2} | {30000 * per_chair / (n * 2 * 0.9) / 3600:.1f} h | {30000 * refine_per / (n * 2 * 0.9):.0f} s |"
        for n in (1, 4, 16, 64))
    body = (f"`benchmarks/scale_out.py`, {time.strftime('%Y-%m-%d')}, 2 cores; medians (prepare once per run, the "
            f"others of 3); each run in its own fresh output folder. Wall time {time.time() - started:.0f} s, peak "
            f"{peak_mib():.0f} MiB (this process).\n\n" + "\n".join(lines) + "\n\n"
            f"Projection for 30,000 PartNet chairs from the measured per-item costs (prepare {per_chair:.1f} s per "
            f"chair at 4.8K, refine {1e3 * refine_per:.2f} ms per layout, one process each), on N machines of 2 "
            "cores, assuming 90 % of linear scaling (the speed-ups measured above are bounded by what this "
            "machine gave two processes, below); a PartNet chair has more parts than these "
            "(registration is per part), and at 19.2K each part costs about 4x more:\n\n"
            "| machines | worker processes | prepare (4.8K) | refine |\n|---:|---:|---:|---:|\n" + projection + "\n\n"
            f"One task's overhead (a no-op round trip, median of 50): {1e3 * overhead_pool:.2f} ms on a process "
            f"pool, {1e3 * overhead_dask:.2f} ms on the dask cluster.\n\n"
            "What this machine gives two processes (2 x the time of a fixed piece of work alone over its time "
            "when two copies run side by side, median of 5): "
            f"{capacity['numpy']:.2f}x for small dense algebra (60 x 60 QR), {capacity['python']:.2f}x for "
            "interpreter work (a Python loop). The refiner's time is both (problem assembly and branch and "
            "bound bookkeeping in Python, small factorizations in LAPACK), so its speed-up is bounded by "
            f"them: the median of 5 interleaved ratios of refine_many is {refine_ratio:.2f}x. The training rows are "
            "seconds per step (the per item column is the same); 2 ranks each compute half of every batch and "
            "average their gradients (gloo), a step of the same arithmetic as one process's."
            + " On these 2 cores, 2 gloo ranks are slower than one process on 2 threads: every step all-reduces the gradients (4.1M numbers, 16 MB, for the PartVAE at 4.8K; 4M for the SP-VAE) between the ranks, and gloo's threads compete with the computation for the same two cores. Ranks pay off where each has its own cores or GPU (machines of a cluster, nccl); within one CPU, threads are the faster way.")
    write_section("Scale-out", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
