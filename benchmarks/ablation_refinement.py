"""Ablation: refinement on vs off for generated shapes (violations, stability, set metrics), under each
formulation of the refinement.

The separate model of each category (chairs and tables, demo schedule, 4.8K; trained by
`ablation_common.separate_model` if missing) decodes `--shapes` latents drawn with one seed three times:
as decoded (the boxes the meshes' bounding boxes give) and through the exact refinement under the
paper's formulation and under the contact formulation (docs/refinement.md). Each set is measured by the
largest violation of every constraint family (under the formulation it was refined with; the decoded
set under the contact one), the largest gap between a supported part and its supporter, the share of
shapes that stand (centre of
mass over the floor contact, `sdm_core.metrics.physical_stability`), and the set metrics against the 40
procedural shapes of the category's data (MMD, COV, 1-NNA with Chamfer, JSD; 2048 points, unit-sphere
normalization). `benchmarks/ablation_refinement_<category>.png` shows shapes before and after.

Writes the section "Ablation: refinement on vs off" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/ablation_refinement.py [--categories chair table]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
from ablation_common import (
    PLURAL,
    ablation_dataset,
    add_arguments,
    data_clouds,
    run_categories,
    separate_model,
    shape_clouds,
)
from refine_solvers import write_section

from sdm_core.io.preview import render_meshes_png
from sdm_core.metrics import constraint_violations, evaluate_sets, physical_stability

HERE = Path(__file__).parent
FAMILIES = ("support", "ground", "symmetry", "equal_length", "containment", "stable")


def contact_gap(layout) -> float:
    """Largest gap between a supported part and its supporter along the support direction, over the
    diagonal (0 when every pair meets or overlaps)."""
    c, h = layout.centers, layout.half_sizes
    diagonal = float(np.linalg.norm((c + h).max(axis=0) - (c - h).min(axis=0)))
    worst = 0.0
    for edge in layout.support:
        if edge.supporter == "ground":
            continue
        t, s = layout.support_direction(edge)
        i, j = layout.part(edge.supporter), layout.part(edge.supported)
        worst = max(worst, (s * j.center[t] - j.half_size[t]) - (s * i.center[t] + i.half_size[t]))
    return worst / diagonal


def run(category: str, args) -> tuple[list, str, Path]:
    dataset = ablation_dataset(args.root, category)
    net = separate_model(args.root, dataset)
    reference = data_clouds(dataset, args.points)
    z = np.random.default_rng(args.seed).normal(size=(args.shapes, net.latent_dim)).astype(np.float32)
    runs = {}
    for key, refine, formulation in (("off", False, "contact"), ("paper", True, "paper"), ("contact", True, "contact")):
        t = time.perf_counter()
        shapes = net.decode(z, refine=refine, formulation=formulation)
        seconds = time.perf_counter() - t
        ok = [s for s in shapes if s.status == "ok" and (not refine or s.refinement.layout is not None)]
        violations = [constraint_violations(s.layout, formulation=formulation) for s in ok]
        gaps = [contact_gap(s.layout) for s in ok]
        stability = [physical_stability(s.layout, s.parts) for s in ok]
        clouds = shape_clouds(ok, args.points)
        metrics = evaluate_sets(clouds, reference, emd="none", points=args.points, seed=args.seed)
        runs[key] = {"shapes": shapes, "ok": ok, "violations": violations, "stability": stability,
                     "metrics": metrics, "seconds": seconds, "gaps": gaps}
    cols = [runs[k] for k in ("off", "paper", "contact")]
    on = runs["contact"]
    c = f"| {category} |"

    def row(label, fmt, values):
        return f"{c} {label} | " + " | ".join(format(v, fmt) for v in values) + " |"

    rows = [f"{c} shapes measured (of {args.shapes}) | " + " | ".join(str(len(r["ok"])) for r in cols) + " |"]
    for family in FAMILIES:
        rows.append(row(f"largest {family} violation, median over shapes", ".3g",
                        [np.median([v[family] for v in r["violations"]]) for r in cols]))
    rows.append(row("largest violation of any family, max over shapes", ".3g",
                    [max(max(v.values()) for v in r["violations"]) for r in cols]))
    rows.append(row("largest gap between a supported part and its supporter / diagonal, max over shapes", ".3g",
                    [max(r["gaps"]) for r in cols]))
    rows.append(row("shapes that stand (centre of mass over the floor contact)", ".0%",
                    [np.mean([s["stable"] for s in r["stability"]]) for r in cols]))
    for key in ("mmd_cd", "cov_cd", "1nna_cd", "jsd"):
        rows.append(row(f"{key} against the 40 data {PLURAL[category]}", ".5g", [r["metrics"][key] for r in cols]))
    rows.append(row("decode time for the batch (s)", ".2f", [r["seconds"] for r in cols]))
    off = runs["off"]
    refined_status = [s.refinement.status.value for s in on["shapes"] if s.status == "ok"]
    paper_status = [s.refinement.status.value for s in runs["paper"]["shapes"] if s.status == "ok"]
    panels, titles = [], []
    for k in range(min(4, len(on["ok"]))):
        before = off["shapes"][k]
        after = on["shapes"][k]
        if before.status == "ok" and after.status == "ok":
            panels += [[m for _, _, m in before.parts], [m for _, _, m in after.parts]]
            titles += [f"shape {k}: decoded", f"shape {k}: refined, contact ({after.refinement.status.value})"]
    png = render_meshes_png(panels, HERE / f"ablation_refinement_{category}.png", titles=titles, columns=4)
    text = (f"{PLURAL[category].capitalize()}: refinement statuses, contact "
            f"{ {s: refined_status.count(s) for s in sorted(set(refined_status))} }, paper "
            f"{ {s: paper_status.count(s) for s in sorted(set(paper_status))} }.")
    conflicts = [s.refinement.message for s in on["shapes"] if s.status == "ok" and s.refinement.layout is None]
    if conflicts:
        text += (f" The {len(conflicts)} without a refined layout are decoded structures whose relations contradict "
                 f"each other, proved and named by the refinement (the first: \"{conflicts[0][:240]}...\").")
    below = [s for s, v in zip(on["ok"], on["violations"]) if v["ground"] > 1e-6]
    if below:
        worst = max(below, key=lambda s: constraint_violations(s.layout)["ground"])
        bottoms = {p.name: p.center[1] - p.half_size[1] for p in worst.layout.parts}
        low = min(bottoms, key=bottoms.get)
        held = [e.supporter for e in worst.layout.support if e.supported == low]
        text += (f" The ground row after refinement is not zero on {len(below)} refined shapes: there a part reaches "
                 f"below the floor the ground parts stand on (the measure takes the layout's lowest bottom as the "
                 f"floor). In the worst, `{low}` is {'held by ' + ', '.join(held) if held else 'held by no relation'}"
                 " in the decoded structure; docs/refinement.md constrains the bottoms of ground-supported parts only, so "
                 "nothing keeps such a part above the floor: a decoding defect the refinement does not repair.")
    return rows, text, png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(parser, generated=True, points=True)
    args = parser.parse_args(argv)
    started = time.time()
    rows = ["| category | | refinement off | refined, paper | refined, contact |", "|---|---|---:|---:|---:|"]
    rows, texts, pngs, _ = run_categories(run, args, rows)
    body = (f"`benchmarks/ablation_refinement.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, the separate model of "
            f"each category (demo schedule, 4.8K), {args.shapes} latents (seed {args.seed}) decoded without and "
            "with the exact refinement; set metrics against the 40 data shapes of the category, "
            f"{args.points} points, unit sphere.\n\n" + "\n".join(rows) + "\n\n" + " ".join(texts) +
            " Violations in the layout's units (canonical frame, unit diagonal). The refinement removes the "
            "violations by construction (every optimal result is verified on its boxes); what it costs or gains in "
            "the set metrics is the effect of moving and rescaling the decoded parts. Pictures (looked at): "
            + ", ".join(pngs) + f". Peak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} "
            f"MiB.\n\nTotal {time.time() - started:.0f} s.\n")
    write_section("Ablation: refinement on vs off", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
