"""The SP-VAE's structure weight, measured over seeds: held-out structures first, then generated shapes.

Each slot of the SP-VAE's input holds its structure numbers (existence, relations, box) beside the
PartVAE latent of its part, which is about ten times their scale; ``SPVAEConfig.structure_weight``
weights the structure numbers in the squared error. On each category's data and PartVAEs of
``benchmarks/generation_quality.py`` (trained if missing, shared by every run), the SP-VAE is trained
again for each weight of `--weights` and each training seed of `--seeds` (`--bench-weights` and
`--bench-seeds` at the bench schedule, whose runs take 3x longer; the schedule's steps and batches,
everything else equal), and measured:

- the training and **held-out** shapes reconstructed with exactly their parts, and the held-out
  shapes' median Chamfer distance after encode and decode (the held-out split is the selection
  criterion: it is never trained on and is not the reference set);
- validity, MMD, COV, 1-NNA and JSD of `--shapes` generated shapes (one latent seed) against the
  reference of ``generation_quality.py`` (procedural shapes from seeds no training set uses).

Each run's figures are cached as JSON under ``--root``/spvae_structure, so an interrupted study
resumes where it stopped. Writes the section "SP-VAE structure weight" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/spvae_structure.py [--schedules demo bench] [--weights 1 32 128]
        [--bench-weights 1 32] [--seeds 0 1 2] [--bench-seeds 0 1] [--categories chair table]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from ablation_common import PLURAL, shape_clouds
from generation_quality import ROOT, data_of, reference_clouds, schedule_of
from refine_solvers import write_section
from spvae_kl import training_inputs

from sdm_core.metrics import evaluate_sets
from sdm_core.nets.evaluation import reconstruction_errors
from sdm_core.nets.model import SDMNet
from sdm_core.nets.separate import train_separate
from sdm_core.nets.spvae import SPVAE, SPVAEConfig
from sdm_core.nets.training import train_vae
from sdm_core.support.validity import structure_violations

CHOICE_NOTE = """\
The choice (2026-12-20), on the held-out split: **32**, the default (`STRUCTURE_WEIGHT`). Against 1 it
reconstructs more held-out shapes with exactly their parts at both schedules and in both categories
(bench: chairs 0.60 -> 0.87, tables 0.88 -> 0.98; demo: chairs 0.50 -> 0.73, tables 0.87 -> 1.00) and
brings them back closer (held-out Chamfer about half). 128 ties 32 on exact part sets at the demo
schedule and reconstructs closer still (chairs 0.0018 against 0.0033); it was not run at the bench
schedule (each bench run takes 4-7 minutes here), so 32, measured at both schedules, is the default and
128 at the bench schedule is the next measurement. The generated shapes' set metrics move less: chairs
are better at 32 on every one (bench MMD 0.00219 -> 0.00163, COV 0.273 -> 0.375, JSD 0.143 -> 0.118);
tables are even on MMD and COV, and their 1-NNA (0.859 -> 0.879) lies within the seeds' range at 32
(0.859-0.898). The train times follow the machine's load (tests ran beside some runs), not the weight.
"""

FIGURES = ("exact_train", "exact_held_out", "chamfer_held_out", "validity", "mmd_cd", "cov_cd", "1nna_cd", "jsd")


def exact(rows: list) -> float:
    return sum(r["status"] == "ok" and r["parts_in"] == r["parts_out"] for r in rows) / len(rows)


def one_run(net, dataset, x, weight: float, seed: int, schedule, z, reference, args) -> dict:
    """Train the SP-VAE at `weight` from `seed` into `net` and measure it."""
    t = time.perf_counter()
    n = net.spec.n_slots
    config = replace(schedule, seed=seed)
    torch.manual_seed(seed)  # as train_separate: the seed decides the initial weights and the batches
    spvae = SPVAE(SPVAEConfig(input_dim=x.shape[1], slots=n, structure_width=dataset.train.structure.shape[2],
                              structure_weight=weight))
    train_vae(spvae, x, schedule.spvae_steps, config)
    net.spvae = spvae.eval()
    train_s = time.perf_counter() - t
    shapes = net.decode(z)
    ok = [s for s in shapes if s.status == "ok"]
    valid = sum(not structure_violations(s.layout, net.spec) for s in ok) / len(shapes)
    clouds = shape_clouds(ok, args.points)
    metrics = evaluate_sets(clouds, reference, emd="none", points=args.points, seed=args.latent_seed)
    held_out = reconstruction_errors(net, dataset, split="test", refine=False)
    chamfer = [r["chamfer"] for r in held_out if r["status"] == "ok" and r.get("chamfer") is not None]
    return {"weight": weight, "seed": seed, "exact_train": exact(reconstruction_errors(net, dataset, split="train",
                                                                                       refine=False)),
            "exact_held_out": exact(held_out), "chamfer_held_out": float(np.median(chamfer)) if chamfer else None,
            "validity": valid, **{k: float(metrics[k]) for k in ("mmd_cd", "cov_cd", "1nna_cd", "jsd")},
            "train_seconds": train_s, "seconds": time.perf_counter() - t}


def study(category: str, schedule_name: str, args, reference) -> list:
    root = Path(args.root)
    cache = root / "spvae_structure"
    cache.mkdir(parents=True, exist_ok=True)
    schedule = schedule_of(schedule_name)
    dataset = data_of(root, category, schedule_name)
    net = SDMNet.load(train_separate(dataset, root / "models" / category / schedule_name, schedule, resume=True,
                                     workers=2))
    x = training_inputs(net, dataset)
    z = torch.randn(args.shapes, net.latent_dim, generator=torch.Generator().manual_seed(args.latent_seed))
    rows = []
    demo = schedule_name == "demo"
    for weight in args.weights if demo else args.bench_weights:
        for seed in args.seeds if demo else args.bench_seeds:
            path = cache / f"{category}_{schedule_name}_w{weight:g}_s{seed}_{args.shapes}x{args.points}.json"
            if path.exists():
                row = json.loads(path.read_text())
            else:
                row = one_run(net, dataset, x, weight, seed, schedule, z, reference, args)
                tmp = path.with_suffix(".tmp")
                tmp.write_text(json.dumps(row))
                tmp.replace(path)
            rows.append({"category": category, "schedule": schedule_name, **row})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def _cell(values: list, fmt: str) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "-"
    if len(values) == 1:
        return format(values[0], fmt)
    return f"{format(float(np.mean(values)), fmt)} ({format(min(values), fmt)}-{format(max(values), fmt)})"


def table(rows: list) -> list:
    lines = ["| category | schedule | weight | seeds | exact parts, train | exact parts, held out | "
             "held-out Chamfer (median) | validity | MMD-CD | COV-CD | 1-NNA-CD | JSD | train s (median) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    formats = {"exact_train": ".2f", "exact_held_out": ".2f", "chamfer_held_out": ".5f", "validity": ".2f",
               "mmd_cd": ".5f", "cov_cd": ".3f", "1nna_cd": ".3f", "jsd": ".3f"}
    keys = sorted({(r["category"], r["schedule"], r["weight"]) for r in rows},
                  key=lambda k: (k[0], ["demo", "bench"].index(k[1]), k[2]))
    for category, schedule, weight in keys:
        group = [r for r in rows if (r["category"], r["schedule"], r["weight"]) == (category, schedule, weight)]
        cells = [_cell([r[k] for r in group], formats[k]) for k in FIGURES]
        lines.append(f"| {PLURAL[category]} | {schedule} | {weight:g} | {len(group)} | " + " | ".join(cells)
                     + f" | {float(np.median([r['train_seconds'] for r in group])):.0f} |")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(ROOT), help="data, models and runs (cached)")
    parser.add_argument("--schedules", nargs="+", default=["demo", "bench"], choices=["demo", "bench"])
    parser.add_argument("--categories", nargs="+", default=["chair", "table"], choices=["chair", "table"])
    parser.add_argument("--weights", nargs="+", type=float, default=[1.0, 32.0, 128.0])
    parser.add_argument("--bench-weights", nargs="+", type=float, default=[1.0, 32.0],
                        help="weights at the bench schedule (a run there trains 3x longer)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="SP-VAE training seeds")
    parser.add_argument("--bench-seeds", nargs="+", type=int, default=[0, 1], help="training seeds at the bench schedule")
    parser.add_argument("--shapes", type=int, default=64)
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--latent-seed", type=int, default=7, help="seed of the generated shapes' latents")
    args = parser.parse_args(argv)
    started = time.time()
    reference = {c: reference_clouds(c, 64, args.points)[0] for c in args.categories}
    rows = []
    for schedule in args.schedules:
        for category in args.categories:
            rows += study(category, schedule, args, reference[category])
    body = (f"`benchmarks/spvae_structure.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores: on each category's data "
            f"and PartVAEs of `generation_quality.py`, the SP-VAE trained again for each structure weight and each "
            f"training seed (demo {', '.join(map(str, args.seeds))}; bench {', '.join(map(str, args.bench_seeds))}), "
            f"the schedule's steps and batches; cells are the mean "
            f"over the seeds with the range in brackets. Held out: the data's held-out split (never trained on, "
            f"encode and decode, no refinement), the criterion for the choice. Generated: {args.shapes} shapes from "
            f"one latent seed ({args.latent_seed}) against the 64-shape reference of `generation_quality.py`, "
            f"{args.points} points.\n\n" + "\n".join(table(rows)) + f"\n\nThe {len(rows)} runs took "
            f"{sum(r['seconds'] for r in rows) / 60:.0f} min in all; this invocation {time.time() - started:.0f} s "
            "(cached runs are read back).\n\n" + CHOICE_NOTE)
    write_section("SP-VAE structure weight", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
