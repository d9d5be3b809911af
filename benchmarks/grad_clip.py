"""The SP-VAE of the real-data tables trained with and without gradient clipping, side by side.

Uses the table dataset and PartVAEs that `benchmarks/real_data.py` left under ``--root`` (run it first):
the SP-VAE is trained from the same seed on the same latents for the demo schedule, unclipped and with
``TrainConfig.grad_clip`` (default 100), and the loss trajectory is summarized. Writes RESULTS.md
section "Training: gradient clipping". Run:
    .venv/bin/python benchmarks/grad_clip.py
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from refine_solvers import write_section

from sdm_core.datasets import load
from sdm_core.nets.model import SDMNet
from sdm_core.nets.separate import spvae_inputs
from sdm_core.nets.spvae import SPVAE, SPVAEConfig
from sdm_core.nets.training import DEMO, train_vae


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default="/tmp/sdm_real", help="where real_data.py left its data and models")
    parser.add_argument("--category", default="table")
    parser.add_argument("--clip", type=float, default=DEMO.grad_clip)
    args = parser.parse_args(argv)
    root = Path(args.root) / args.category
    dataset, net = load(root / "data"), SDMNet.load(root / "model")
    train, n = dataset.train, len(dataset.slots)
    latents = np.zeros((len(train), n, 64), np.float32)
    for label, features in train.features.items():
        with torch.no_grad():
            mu, _ = net.partvaes[label].encode(torch.as_tensor(features))
        owners = train.owners[label]
        latents[owners[:, 0], owners[:, 1]] = mu.numpy()
    inputs = torch.as_tensor(spvae_inputs(train.structure, latents))
    rows = ["| gradient clip | loss at step 800 | worst loss after step 100 | final loss | final recon | final KL "
            "| seconds | peak KiB |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for clip in (None, args.clip):
        torch.manual_seed(DEMO.seed)
        vae = SPVAE(SPVAEConfig(input_dim=inputs.shape[1]))
        tracemalloc.start()
        started = time.perf_counter()
        history = train_vae(vae, inputs, DEMO.spvae_steps, replace(DEMO, grad_clip=clip))
        seconds = time.perf_counter() - started
        peak = tracemalloc.get_traced_memory()[1] / 1024
        tracemalloc.stop()
        last = history[-1]
        rows.append(f"| {'none' if clip is None else f'{clip:g}'} | {history[799]['total']:.4g} | "
                    f"{max(h['total'] for h in history[100:]):.4g} | {last['total']:.4g} | {last['recon']:.4g} | "
                    f"{last['kl']:.4g} | {seconds:.0f} | {peak:.0f} |")
        print(rows[-1], flush=True)
    body = (f"`benchmarks/grad_clip.py`, {time.strftime('%Y-%m-%d')}: the {args.category} SP-VAE of "
            f"`benchmarks/real_data.py` ({n} slots, input {inputs.shape[1]} numbers, {len(train)} training shapes), "
            f"the demo schedule ({DEMO.spvae_steps} steps) from one seed, unclipped and clipped, one run each.\n\n"
            + "\n".join(rows) + "\n")
    write_section("Training: gradient clipping", body)
    print(body)


if __name__ == "__main__":
    main()
