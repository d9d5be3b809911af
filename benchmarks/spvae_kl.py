"""The SP-VAE's KL weight, measured: what it does to held-out structure and to generated shapes.

On each category's demo-schedule data and PartVAEs (``benchmarks/generation_quality.py``'s, trained if
missing), the SP-VAE is trained again from the same seed for each KL weight of `--weights` (demo
schedule, everything else equal) and measured:

- the training and **held-out** shapes reconstructed with exactly their parts (the held-out split of
  the data is the selection criterion: it is never trained on and is not the reference set);
- the KL term at the end of training (nats per shape the latent carries);
- the mean norm of the PartVAE latents decoded from prior samples against that of the training
  latents (a decoder that regresses to the mean decodes parts between the PartVAE's training points);
- validity, COV, 1-NNA and JSD of 64 generated shapes against the reference of
  ``generation_quality.py`` (procedural shapes from seeds no training set uses).

Writes the section "SP-VAE KL weight" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/spvae_kl.py [--weights 0.5 1 2 4 8] [--categories chair table]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from ablation_common import PLURAL, shape_clouds
from generation_quality import ROOT, data_of, reference_clouds
from refine_solvers import write_section

from sdm_core.metrics import evaluate_sets
from sdm_core.nets.evaluation import reconstruction_errors
from sdm_core.nets.model import SDMNet
from sdm_core.nets.separate import spvae_inputs, train_separate
from sdm_core.nets.spvae import SPVAE, SPVAEConfig
from sdm_core.nets.training import DEMO, train_vae
from sdm_core.support.validity import structure_violations


def training_inputs(net, dataset) -> torch.Tensor:
    """The SP-VAE's training inputs: structure and PartVAE latent means, as `train_separate` builds them."""
    train, n = dataset.train, net.spec.n_slots
    latents = np.zeros((len(train), n, net.partvaes[next(iter(net.partvaes))].config.latent), np.float32)
    for label, vae in net.partvaes.items():
        if label in train.features:
            with torch.no_grad():
                mu, _ = vae.encode(torch.as_tensor(train.features[label]))
            owners = train.owners[label]
            latents[owners[:, 0], owners[:, 1]] = mu.numpy()
    return torch.as_tensor(spvae_inputs(train.structure, latents))


def exact_share(net, dataset, split: str) -> float:
    rows = reconstruction_errors(net, dataset, split=split, refine=False)
    return sum(r["status"] == "ok" and r["parts_in"] == r["parts_out"] for r in rows) / len(rows)


def latent_norm(reps, n: int) -> float:
    """Mean norm of the PartVAE latents of the slots that exist in decoded vectors (B, n, width)."""
    return float(np.mean([np.linalg.norm(reps[b, s, 2 * n + 9:]) for b in range(len(reps)) for s in range(n)
                          if reps[b, s, 0] > 0.5]))


def run(category: str, args, reference) -> list:
    dataset = data_of(Path(args.root), category, "demo")
    net = SDMNet.load(train_separate(dataset, Path(args.root) / "models" / category / "demo", DEMO, resume=True,
                                     workers=2))
    x = training_inputs(net, dataset)
    n = net.spec.n_slots
    truth = latent_norm(x.numpy().reshape(len(x), n, -1), n)
    z = torch.randn(args.shapes, net.latent_dim, generator=torch.Generator().manual_seed(args.seed))
    rows = []
    for weight in args.weights:
        t = time.perf_counter()
        torch.manual_seed(DEMO.seed)  # the SP-VAE of train_separate: same seed, same batches
        spvae = SPVAE(replace(SPVAEConfig(input_dim=x.shape[1]), kl_weight=weight))
        history = train_vae(spvae, x, DEMO.spvae_steps, DEMO)
        net.spvae = spvae.eval()
        with torch.no_grad():
            reps = net.spvae.decode(z).numpy().reshape(len(z), n, -1)
        shapes = net.decode(z)
        ok = [s for s in shapes if s.status == "ok"]
        valid = sum(not structure_violations(s.layout, net.spec) for s in ok) / len(shapes)
        clouds = shape_clouds(ok, args.points)
        metrics = evaluate_sets(clouds, reference[category], emd="none", points=args.points, seed=args.seed)
        rows.append({"category": category, "kl_weight": weight, "kl": history[-1]["kl"],
                     "exact_train": exact_share(net, dataset, "train"), "exact_held_out": exact_share(net, dataset, "test"),
                     "prior_norm": latent_norm(reps, n), "train_norm": truth, "validity": valid,
                     **{k: metrics[k] for k in ("cov_cd", "1nna_cd", "jsd")}, "seconds": time.perf_counter() - t})
        print(rows[-1], flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(ROOT))
    parser.add_argument("--categories", nargs="+", default=["chair", "table"], choices=["chair", "table"])
    parser.add_argument("--weights", nargs="+", type=float, default=[0.5, 1.0, 2.0, 4.0, 8.0])
    parser.add_argument("--shapes", type=int, default=64)
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    started = time.time()
    reference = {c: reference_clouds(c, 64, args.points)[0] for c in args.categories}
    rows = []
    for category in args.categories:
        rows += run(category, args, reference)
    table = ["| category | KL weight | KL at the end (nats) | exact parts, train | exact parts, held out | "
             "decoded latent norm, prior / training | validity | COV-CD | 1-NNA-CD | JSD |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        table.append(f"| {PLURAL[r['category']]} | {r['kl_weight']:g} | {r['kl']:.1f} | {r['exact_train']:.2f} | "
                     f"{r['exact_held_out']:.2f} | {r['prior_norm']:.1f} / {r['train_norm']:.1f} | "
                     f"{r['validity']:.2f} | {r['cov_cd']:.3f} | {r['1nna_cd']:.3f} | {r['jsd']:.3f} |")
    body = (f"`benchmarks/spvae_kl.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores: the SP-VAE of each category's "
            f"demo-schedule model trained again (same seed, {DEMO.spvae_steps} steps, batches of {DEMO.batch_size}) "
            f"for each KL weight, the PartVAEs unchanged; {args.shapes} shapes generated from one latent seed "
            f"({args.seed}); set metrics against the 64-shape reference of `generation_quality.py`, "
            f"{args.points} points.\n\n" + "\n".join(table) + f"\n\nTotal {time.time() - started:.0f} s.\n")
    write_section("SP-VAE KL weight", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
