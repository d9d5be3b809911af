"""Ablation: one PartVAE per part type (the paper) vs a single PartVAE for all part types.

On the ablations' data (40 procedural chairs and 40 tables at 4.8K, prepared if missing), per category
two separate-training models from the same seed and the same total PartVAE budget: one PartVAE per label
(500 steps each) and one shared PartVAE (500 x number of labels steps on the parts of every label,
features normalized per label); both followed by the same SP-VAE schedule. Measured by the per-part and
whole-shape Chamfer distance of the reconstructions of the held-out and the training shapes
(`sdm_core.nets.evaluation`); pictures in `benchmarks/ablation_partvae_<category>.png`. Writes the
section "Ablation: one PartVAE per part type vs one for all" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/ablation_partvae.py [--categories chair table]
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

from sdm_core.exceptions import TrainingDivergedError
from sdm_core.nets.evaluation import reconstruction_errors, summarize_reconstruction
from sdm_core.nets.model import SDMNet
from sdm_core.nets.separate import train_separate
from sdm_core.nets.training import DEMO

HERE = Path(__file__).parent


def run(category: str, args) -> tuple[list, str, Path]:
    dataset = ablation_dataset(args.root, category)
    nets, timings, diverged = {}, {}, None
    for name, shared in (("one per part type", False), ("one for all", True)):
        t = time.perf_counter()
        if shared:
            folder = model_dir(args.root, category, "shared_partvae")
            try:
                nets[name] = SDMNet.load(train_separate(dataset, folder, DEMO, resume=True, sharing="all"))
            except TrainingDivergedError as err:
                # the demo's PartVAE rate (3e-3) diverged: the same budget at the paper's 1e-3, said so
                diverged = str(err)
                name = "one for all (lr 1e-3)"
                slower = replace(DEMO, partvae_lr=1e-3)
                nets[name] = SDMNet.load(train_separate(dataset, model_dir(args.root, category, "shared_partvae_1e-3"),
                                                        slower, resume=True, sharing="all"))
        else:
            nets[name] = separate_model(args.root, dataset)
        timings[name] = time.perf_counter() - t
    rows, summary = [], {}
    for name, net in nets.items():
        for split in ("test", "train"):
            s = summarize_reconstruction(reconstruction_errors(net, dataset, split=split))
            summary[(name, split)] = s
            rows.append(f"| {category} | {name} | {timings[name]:.0f} | {split} | {s['same_parts']} of "
                        f"{s['shapes']} | {s['part_chamfer']['median']:.5f} | {s['part_chamfer']['mean']:.5f} | "
                        f"{s['chamfer']['median']:.5f} |")
    png = held_out_sheet(dataset, nets, HERE / f"ablation_partvae_{category}.png")
    shared_name = [n for n in nets if n != "one per part type"][0]
    per, one = summary[("one per part type", "test")], summary[(shared_name, "test")]
    ratio = one["part_chamfer"]["median"] / per["part_chamfer"]["median"]
    counts = {label: len(v) for label, v in dataset.train.features.items()}
    verdict = ("agrees with the paper, which finds one PartVAE per part type better" if ratio > 1 else
               "disagrees with the paper, which finds one PartVAE per part type better (\"not effective in "
               "capturing unique geometric features of different parts\")")
    text = (f"{PLURAL[category].capitalize()}: held-out per-part Chamfer, one for all / one per part type "
            f"{ratio:.2f}x; this {verdict}. Each per-type PartVAE learns from {min(counts.values())}-"
            f"{max(counts.values())} training parts, the shared one from all {sum(counts.values())}.")
    if diverged:
        text += (" The shared PartVAE at the demo's PartVAE rate (3e-3) diverged (its KL grew without bound, then "
                 f"the SP-VAE on its latents stopped: \"{diverged.split(';')[0]}\"); the row is the same budget "
                 "at the paper's rate 1e-3, so the two rows of this category also differ in learning rate (the "
                 "per-type PartVAEs ran at 3e-3).")
    return rows, text, png, ratio


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    started = time.time()
    rows = ["| category | PartVAEs | train s (0: reused) | split | same parts | part Chamfer median | part Chamfer "
            "mean | shape Chamfer median |", "|---|---|---:|---|---:|---:|---:|---:|"]
    rows, texts, pngs, more = run_categories(run, args, rows)
    ratios = [ratio for ratio, in more]
    why = ("" if all(r > 1 for r in ratios) else
           " Why we think it disagrees where it does: with 30 training shapes pooling gives the shared network "
           "several times the parts of any one type, and the procedural part types share most of their geometry "
           "(legs, stretchers and columns are bars; seats, backs, tops and shelves are slabs), so pooling helps "
           "more than specialization costs at this size; the paper's ShapeNet parts number in the thousands "
           "per type and differ more between types.")
    body = (f"`benchmarks/ablation_partvae.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, 30 training and 10 "
            "held-out procedural shapes per category at 4.8K; "
            f"{DEMO.partvae_steps} steps per PartVAE or {DEMO.partvae_steps} x labels for the shared one, then "
            f"{DEMO.spvae_steps} SP-VAE steps.\n\n" + "\n".join(rows) + "\n\n" + " ".join(texts) + why +
            " Chamfer as in the other ablations (canonical frame, unit diagonal). Pictures (looked at): "
            + ", ".join(pngs) + " (held-out input, per part type, one for all). Peak memory "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB.\n\n"
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Ablation: one PartVAE per part type vs one for all", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
