"""Training throughput of the PartVAE and the SP-VAE on this CPU (the `paper` configuration's batch).

Times one Adam step (forward, loss, backward, update) on random normalized inputs of the right shapes:
the PartVAE at each template resolution, the SP-VAE at the chair category's input size; median of a few
steps after a warm-up, with the process's peak resident memory. From them, the paper schedule's wall time
(20,000 steps per PartVAE x the chair's 10 part types, 120,000 SP-VAE steps) is estimated.

Writes the section "Training throughput" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/training.py [--steps 3]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time

import torch
from refine_solvers import write_section

from sdm_core.categories import get_category
from sdm_core.geometry import get_template
from sdm_core.nets import DEMO, PAPER, SPVAE, PartVAE, PartVAEConfig, SPVAEConfig


def step_time(model, data, steps: int, *, fused: bool = True) -> float:
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=fused)  # train_vae uses the fused kernel
    times = []
    for k in range(steps + 1):
        start = time.perf_counter()
        opt.zero_grad()
        model.loss(data)["total"].backward()
        opt.step()
        if k:  # the first step warms up
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--batch", type=int, default=PAPER.batch_size)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    started = time.time()
    rows = ["| network | input | batch | s per step | steps/s | unfused Adam s per step | fused speed-up | "
            "peak MiB (process) |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    per_step = {}
    for res in ("4.8k", "19.2k"):
        tpl = get_template(res)
        model = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors)
        data = torch.rand(args.batch, tpl.n_vertices, 9) * 1.9 - 0.95
        seconds = step_time(model, data, args.steps)
        plain = step_time(model, data, args.steps, fused=False)
        per_step[res] = seconds
        rows.append(f"| PartVAE | {tpl.name} template ({tpl.n_vertices} x 9) | {args.batch} | {seconds:.3f} | "
                    f"{1 / seconds:.2f} | {plain:.3f} | {plain / seconds:.2f}x | {peak_mib():.0f} |")
        print(rows[-1], flush=True)
    spec = get_category("chair")
    dim = spec.n_slots * (2 * spec.n_slots + 9 + 64)
    sp = SPVAE(SPVAEConfig(input_dim=dim))
    for batch in (args.batch, DEMO.batch_size):  # the optimizer's share grows as the batch shrinks
        sp_data = torch.rand(batch, dim)
        seconds = step_time(sp, sp_data, max(args.steps, 20))
        sp_plain = step_time(sp, sp_data, max(args.steps, 20), fused=False)
        rows.append(f"| SP-VAE | chair, {spec.n_slots} slots ({dim} numbers) | {batch} | {seconds:.4f} | "
                    f"{1 / seconds:.1f} | {sp_plain:.4f} | {sp_plain / seconds:.2f}x | {peak_mib():.0f} |")
        print(rows[-1], flush=True)
        if batch == args.batch:
            sp_seconds = seconds
    labels = len(spec.labels)
    estimate = {res: (PAPER.partvae_steps * labels * t + PAPER.spvae_steps * sp_seconds) / 3600
                for res, t in per_step.items()}
    body = (f"`benchmarks/training.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, torch {torch.__version__}, "
            f"one Adam step on random inputs of the paper's batch size, median of {args.steps} steps after a "
            "warm-up.\n\n" + "\n".join(rows) +
            f"\n\nThe `paper` schedule for chairs ({PAPER.partvae_steps} steps x {labels} PartVAEs + "
            f"{PAPER.spvae_steps} SP-VAE steps) would take about {estimate['4.8k']:.0f} h at 4.8K and "
            f"{estimate['19.2k']:.0f} h at 19.2K on this CPU (the paper: about 5 h on a GTX 1080Ti); the `demo` "
            "schedule (batches of 16, 500 PartVAE and 2500 SP-VAE steps) is what fits a CPU.\n\n"
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Training throughput", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
