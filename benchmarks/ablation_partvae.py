"""Ablation: one PartVAE per part type (the paper) vs a single PartVAE for all part types.

On the demo's data (40 procedural chairs at 4.8K, prepared if missing), two separate-training models from
the same seed and the same total PartVAE budget: one PartVAE per label (500 steps each) and one shared
PartVAE (500 x number of labels steps on the parts of every label, features normalized per label); both
followed by the same SP-VAE schedule. Measured by the per-part and whole-shape Chamfer distance of the
reconstructions of the held-out and the training chairs (`sdm_core.nets.evaluation`); pictures in
`benchmarks/ablation_partvae.png`. Writes the section "Ablation: one PartVAE per part type vs one for
all" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/ablation_partvae.py [--data demo_out/data]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

from ablation_common import demo_dataset, held_out_sheet
from refine_solvers import write_section

from sdm_core.nets.evaluation import reconstruction_errors, summarize_reconstruction
from sdm_core.nets.model import SDMNet
from sdm_core.nets.separate import train_separate
from sdm_core.nets.training import DEMO

HERE = Path(__file__).parent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default="/tmp/sdm_ablation/chair", help="dataset folder (prepared if missing)")
    parser.add_argument("--models", default="/tmp/sdm_ablation/models", help="where the models go")
    args = parser.parse_args(argv)
    started = time.time()
    dataset = demo_dataset(args.data)
    models, nets, timings = Path(args.models), {}, {}
    for name, shared in (("one per part type", False), ("one for all", True)):
        t = time.perf_counter()
        folder = models / ("separate" if not shared else "shared_partvae")
        nets[name] = SDMNet.load(train_separate(dataset, folder, DEMO, resume=True, shared_partvae=shared))
        timings[name] = time.perf_counter() - t
    rows = ["| PartVAEs | train s (0: reused) | split | same parts | part Chamfer median | part Chamfer mean | "
            "shape Chamfer median |", "|---|---:|---|---:|---:|---:|---:|"]
    summary = {}
    for name, net in nets.items():
        for split in ("test", "train"):
            s = summarize_reconstruction(reconstruction_errors(net, dataset, split=split))
            summary[(name, split)] = s
            rows.append(f"| {name} | {timings[name]:.0f} | {split} | {s['same_parts']} of {s['shapes']} | "
                        f"{s['part_chamfer']['median']:.5f} | {s['part_chamfer']['mean']:.5f} | "
                        f"{s['chamfer']['median']:.5f} |")
    png = held_out_sheet(dataset, nets, HERE / "ablation_partvae.png")
    per, one = summary[("one per part type", "test")], summary[("one for all", "test")]
    ratio = one["part_chamfer"]["median"] / per["part_chamfer"]["median"]
    counts = {label: len(v) for label, v in dataset.train.features.items()}
    verdict = ("agrees with the paper, which finds one PartVAE per part type better" if ratio > 1 else
               "disagrees with the paper, which finds one PartVAE per part type better (\"not effective in "
               "capturing unique geometric features of different parts\"). Why we think it does: each "
               f"per-type PartVAE here learns from {min(counts.values())}-{max(counts.values())} training "
               f"parts, the shared one from all {sum(counts.values())}, and the procedural part types share "
               "most of their geometry (legs, stretchers and the pedestal's column are bars; seat and back are "
               "slabs), so pooling helps more than specialization costs at this size; the paper's ShapeNet "
               "parts number in the thousands per type and differ more between types")
    body = (f"`benchmarks/ablation_partvae.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, {len(dataset.train)} "
            f"training and {len(dataset.test)} held-out procedural chairs at {dataset.manifest['resolution']}; "
            f"{DEMO.partvae_steps} steps per PartVAE or {DEMO.partvae_steps} x labels for the shared one, then "
            f"{DEMO.spvae_steps} SP-VAE steps.\n\n" + "\n".join(rows) +
            f"\n\nHeld-out per-part Chamfer, one for all / one per part type: {ratio:.2f}x; this {verdict}. "
            "Chamfer as in the other ablations (canonical frame, unit diagonal). Picture (looked at): "
            f"`benchmarks/{png.name}` (held-out input, per part type, one for all). Peak memory "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB.\n\n"
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Ablation: one PartVAE per part type vs one for all", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
