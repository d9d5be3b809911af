"""Ablation: separate vs end-to-end training (the paper's "Separate vs. end-to-end training").

On the ablations' data (40 procedural chairs and 40 tables at 4.8K, 30 training / 10 held out; the
demo's data for chairs; prepared here if missing, cached), two models per category are trained from the
same seed: separate (the `demo` schedule: 500 steps per PartVAE, then 2500 SP-VAE steps) and end-to-end
(`--e2e-steps` joint steps, batches of 16 shapes, every PartVAE and the SP-VAE updated at each step).
Both are measured by the per-part and whole-shape Chamfer distance of their reconstructions of the
held-out and the training shapes against the input meshes (`sdm_core.nets.evaluation`), and drawn side
by side in `benchmarks/ablation_training_<category>.png`.

Writes the section "Ablation: separate vs end-to-end training" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/ablation_training.py [--categories chair table] [--e2e-steps 500]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

from ablation_common import (
    PLURAL,
    ablation_dataset,
    add_arguments,
    held_out_sheet,
    model_dir,
    run_categories,
    separate_model,
)
from refine_solvers import write_section

from sdm_core.nets.end_to_end import train_end_to_end
from sdm_core.nets.evaluation import reconstruction_errors, summarize_reconstruction
from sdm_core.nets.model import SDMNet
from sdm_core.nets.training import DEMO

HERE = Path(__file__).parent


def run(category: str, args) -> tuple[list, str, Path]:
    dataset = ablation_dataset(args.root, category)
    timings, nets = {}, {}
    t = time.perf_counter()
    nets["separate"] = separate_model(args.root, dataset)
    timings["separate"] = time.perf_counter() - t
    t = time.perf_counter()
    schedule = replace(DEMO, end_to_end_steps=args.e2e_steps)
    nets["end-to-end"] = SDMNet.load(train_end_to_end(dataset, model_dir(args.root, category, "end_to_end"),
                                                      schedule, resume=True))
    timings["end-to-end"] = time.perf_counter() - t
    rows, summaries = [], {}
    for name, net in nets.items():
        steps = (f"{DEMO.partvae_steps} per PartVAE + {DEMO.spvae_steps} SP-VAE" if name == "separate"
                 else f"{args.e2e_steps} joint")
        for split in ("test", "train"):
            s = summarize_reconstruction(reconstruction_errors(net, dataset, split=split))
            summaries[(name, split)] = s
            rows.append(f"| {category} | {name} | {steps} | {timings[name]:.0f} | {split} | {s['decoded']} of "
                        f"{s['shapes']} | {s['same_parts']} | {s['part_chamfer']['median']:.5f} | "
                        f"{s['part_chamfer']['mean']:.5f} | {s['chamfer']['median']:.5f} | "
                        f"{s['registration_chamfer']['median']:.5f} |")
    png = held_out_sheet(dataset, nets, HERE / f"ablation_training_{category}.png")
    sep, e2e = summaries[("separate", "test")], summaries[("end-to-end", "test")]
    ratio = e2e["part_chamfer"]["median"] / sep["part_chamfer"]["median"]
    verdict = ("agrees with the paper (separate training reconstructs parts more faithfully)" if ratio > 1 else
               "disagrees with the paper, which finds separate training clearly better")
    text = (f"{PLURAL[category].capitalize()}: held-out per-part Chamfer, end-to-end / separate {ratio:.2f}x; this "
            f"{verdict} (the paper, x1e-3: {PAPER_TABLE[category]}). Exactly the input's parts for end-to-end "
            f"{e2e['same_parts']} of {e2e['shapes']} held-out {PLURAL[category]}, separate {sep['same_parts']}.")
    return rows, text, png


PAPER_TABLE = {"chair": "3.89 separate vs 6.73 end-to-end, 1.73x", "table": "1.85 vs 4.86, 2.63x"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    parser.add_argument("--e2e-steps", type=int, default=500)
    args = parser.parse_args(argv)
    started = time.time()
    rows = ["| category | training | steps | train s (0: reused) | split | shapes decoded | same parts | part Chamfer "
            "median | part Chamfer mean | shape Chamfer median | registration floor |",
            "|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    rows, texts, pngs, _ = run_categories(run, args, rows)
    structure = ("Where end-to-end decodes the part structure better, a likely reason: in separate training the "
                 "SP-VAE's input is dominated by the fixed 64-number PartVAE latents of every slot (832 of 1287 "
                 "numbers for chairs), and with the squared error summed per shape the existence numbers weigh "
                 "little; end-to-end training adapts those latents to the SP-VAE. The paper compares geometry only.")
    body = (f"`benchmarks/ablation_training.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, 30 training and 10 "
            f"held-out procedural shapes per category at 4.8K, batches of {DEMO.batch_size}, seed {DEMO.seed}.\n\n"
            + "\n".join(rows) + "\n\n" + " ".join(texts) + " The paper's Chamfer is on ShapeNet parts after "
            "20,000/120,000 steps, ours after the demo schedule on procedural parts, so only the direction and "
            "rough ratio compare. " + structure + " Chamfer: the sum of the two mean squared nearest-point "
            "distances on 4000 samples (1000 per part) in the canonical frame (unit diagonal). Pictures (looked "
            "at): " + ", ".join(pngs) + " (held-out input, separate, end-to-end). Peak memory "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB.\n\n"
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Ablation: separate vs end-to-end training", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
