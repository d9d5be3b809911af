"""Ablation: refinement on vs off for generated shapes (violations, stability, set metrics).

The demo's model (`make demo` writes `demo_out/model`) decodes `--shapes` latents drawn with one seed
twice: as decoded (the boxes the meshes' bounding boxes give) and through the exact refinement. Both sets
are measured by the largest violation of every constraint family, the share of shapes that stand
(centre of mass over the floor contact, `sdm_core.metrics.physical_stability`), and the set metrics
against the 40 procedural chairs of the demo's data (MMD, COV, 1-NNA with Chamfer, JSD; 2048 points,
unit-sphere normalization). `benchmarks/ablation_refinement.png` shows shapes before and after.

Writes the section "Ablation: refinement on vs off" of benchmarks/RESULTS.md. Run (after `make demo`):
    .venv/bin/python benchmarks/ablation_refinement.py [--model demo_out/model] [--data demo_out/data]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
import trimesh
from refine_solvers import write_section

from sdm_core.datasets import load
from sdm_core.geometry import sample_surface
from sdm_core.io.preview import render_meshes_png
from sdm_core.metrics import constraint_violations, evaluate_sets, physical_stability
from sdm_core.nets.model import SDMNet

HERE = Path(__file__).parent
FAMILIES = ("support", "ground", "symmetry", "equal_length", "containment", "stable")


def cloud(meshes, points: int, seed: int) -> np.ndarray:
    return sample_surface(trimesh.util.concatenate(list(meshes)), points, seed=seed)[0]


def main(argv=None) -> int:
    root = HERE.parent
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default=str(root / "demo_out" / "model"))
    parser.add_argument("--data", default=str(root / "demo_out" / "data"))
    parser.add_argument("--shapes", type=int, default=64)
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    if not (Path(args.model) / "model.json").exists():
        print(f"no model at {args.model}: run `make demo` first (or pass --model)")
        return 1
    started = time.time()
    net, dataset = SDMNet.load(args.model), load(args.data)
    reference = [cloud([p.mesh for p in dataset.source_shape(i).parts], args.points, k)
                 for k, i in enumerate(list(dataset.train.ids) + list(dataset.test.ids))]
    z = np.random.default_rng(args.seed).normal(size=(args.shapes, net.latent_dim)).astype(np.float32)
    runs = {}
    for refine in (False, True):
        t = time.perf_counter()
        shapes = net.decode(z, refine=refine)
        seconds = time.perf_counter() - t
        ok = [s for s in shapes if s.status == "ok" and (not refine or s.refinement.layout is not None)]
        violations = [constraint_violations(s.layout) for s in ok]
        stability = [physical_stability(s.layout, s.parts) for s in ok]
        clouds = [cloud([m for _, _, m in s.parts], args.points, 100 + k) for k, s in enumerate(ok)]
        metrics = evaluate_sets(clouds, reference, emd="none", points=args.points, seed=args.seed)
        runs[refine] = {"shapes": shapes, "ok": ok, "violations": violations, "stability": stability,
                        "metrics": metrics, "seconds": seconds}
    rows = ["| | refinement off | refinement on |", "|---|---:|---:|"]
    off, on = runs[False], runs[True]
    rows.append(f"| shapes measured (of {args.shapes}) | {len(off['ok'])} | {len(on['ok'])} |")
    for family in FAMILIES:
        rows.append(f"| largest {family} violation, median over shapes | "
                    f"{np.median([v[family] for v in off['violations']]):.3g} | "
                    f"{np.median([v[family] for v in on['violations']]):.3g} |")
    rows.append(f"| largest violation of any family, max over shapes | "
                f"{max(max(v.values()) for v in off['violations']):.3g} | "
                f"{max(max(v.values()) for v in on['violations']):.3g} |")
    rows.append(f"| shapes that stand (centre of mass over the floor contact) | "
                f"{np.mean([s['stable'] for s in off['stability']]):.0%} | "
                f"{np.mean([s['stable'] for s in on['stability']]):.0%} |")
    for key in ("mmd_cd", "cov_cd", "1nna_cd", "jsd"):
        rows.append(f"| {key} against the 40 data chairs | {off['metrics'][key]:.5g} | {on['metrics'][key]:.5g} |")
    rows.append(f"| decode time for the batch (s) | {off['seconds']:.2f} | {on['seconds']:.2f} |")
    refined_status = [s.refinement.status.value for s in on["shapes"] if s.status == "ok"]
    panels, titles = [], []
    for k in range(min(4, len(on["ok"]))):
        before = off["shapes"][k]
        after = on["shapes"][k]
        if before.status == "ok" and after.status == "ok":
            panels += [[m for _, _, m in before.parts], [m for _, _, m in after.parts]]
            titles += [f"shape {k}: decoded", f"shape {k}: refined ({after.refinement.status.value})"]
    png = render_meshes_png(panels, HERE / "ablation_refinement.png", titles=titles, columns=4)
    body = (f"`benchmarks/ablation_refinement.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, the demo's chair "
            f"model ({net.doc['resolution']}), {args.shapes} latents (seed {args.seed}) decoded without and with "
            f"the exact refinement; refinement statuses: "
            f"{ {s: refined_status.count(s) for s in sorted(set(refined_status))} }.\n\n" + "\n".join(rows) +
            "\n\nViolations in the layout's units (canonical frame, unit diagonal). The refinement removes the "
            "violations by construction (every optimal result is verified on its boxes); what it costs or gains in "
            "the set metrics is the effect of moving and rescaling the decoded parts. Picture (looked at): "
            f"`benchmarks/{png.name}`. Peak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} "
            f"MiB.\n\nTotal {time.time() - started:.0f} s.\n")
    write_section("Ablation: refinement on vs off", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
