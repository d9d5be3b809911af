"""Ablation: joint vs decoupled structure and part-geometry encoding (the paper's Figure "decoupled").

Joint (the paper): the SP-VAE encodes every slot's structure numbers and its PartVAE latent together, so
one latent decodes a structure and part geometries that belong together. Decoupled (the paper's
alternative): an SP-VAE of the same shape trained on the structure numbers alone, and every existing
part's geometry drawn on its own from its PartVAE's prior N(0, I). Both use the same PartVAEs (the
separate model with the demo schedule), the same structure-VAE schedule (2500 steps, batches of 16), the
same latents (`--shapes`, one seed) and the exact refinement; the decoupled vectors go through
:meth:`SDMNet.decode_vectors`, the entry point for structure from elsewhere.

What is measured: the paper's point is coherence ("inconsistent part styles"). The procedural data has
it as a fact: the parts that share a style key in the generator (every leg of a shape; both arms) have
one style, drawn per shape (square, tapered, turned or round legs; block or post arms), and are mirror
images or copies. The spread of a key in a shape is the mean pairwise Chamfer (vertex clouds, squared
distances, both directions) between its parts' meshes, each in its own box's unit frame [-1, 1]^3 and
compared with and without an x mirror (the smaller kept): near the registration noise when the parts
share one geometry. Two references from the training data: the spread within one training shape
(coherent by construction) and between parts of two different training shapes (what parts drawn
independently look like). Beside it: the set metrics of the generated shapes against the 40 data
shapes (2048 points, unit sphere; MMD, COV, 1-NNA with Chamfer, JSD).
`benchmarks/ablation_decoupled_<category>.png` shows shapes of both.

Writes the section "Ablation: joint vs decoupled structure and geometry" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/ablation_decoupled.py [--categories chair table] [--shapes 64]
"""

from __future__ import annotations

import argparse
import itertools
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from ablation_common import (
    PLURAL,
    ablation_dataset,
    add_arguments,
    data_clouds,
    model_dir,
    run_categories,
    separate_model,
    shape_clouds,
)
from refine_solvers import write_section

from sdm_core.io.preview import render_meshes_png
from sdm_core.metrics import evaluate_sets
from sdm_core.metrics.pointclouds import chamfer
from sdm_core.nets.spvae import SPVAE, SPVAEConfig
from sdm_core.nets.training import DEMO, load_checkpoint, train_vae

HERE = Path(__file__).parent
STYLE_KEYS = {"leg": lambda label: label.startswith("leg_") and label != "leg_center",
              "arm": lambda label: label.startswith("arm_")}


def unit_frame(vertices: np.ndarray) -> np.ndarray:
    """Vertices in their bounding box's frame, scaled to [-1, 1] per axis."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    return (vertices - (lo + hi) / 2) / np.maximum((hi - lo) / 2, 1e-9)


def spread(parts) -> dict:
    """Per style key with at least two parts: the mean pairwise Chamfer between those parts' meshes, each in
    its box's unit frame and compared with and without an x mirror (left and right partners are mirror
    images), the smaller kept. Near zero when the parts share one geometry."""
    groups = {}
    for _, label, mesh in parts:
        key = next((k for k, test in STYLE_KEYS.items() if test(label)), None)
        if key is not None:
            groups.setdefault(key, []).append(unit_frame(np.asarray(mesh.vertices, dtype=float)))
    out = {}
    for key, clouds in groups.items():
        if len(clouds) >= 2:
            out[key] = float(np.mean([min(chamfer(a, b), chamfer(a, b * [-1.0, 1.0, 1.0]))
                                      for a, b in itertools.combinations(clouds, 2)]))
    return out


def data_spreads(dataset) -> tuple[dict, dict]:
    """The spread within each training shape (coherent by construction) and across shapes (the parts of
    key k of two different training shapes: what parts drawn independently of each other look like)."""
    within, across, first = {}, {}, []
    for sid in dataset.train.ids:
        arrays = dataset.arrays(sid)
        parts = [(None, str(label), trimesh.Trimesh(v, process=False))
                 for v, label in zip(arrays["vertices"], arrays["part_labels"])]
        for key, value in spread(parts).items():
            within.setdefault(key, []).append(value)
        first.append(parts)
    for a, b in zip(first[:-1], first[1:]):  # one part of each key from consecutive shapes
        for key, test in STYLE_KEYS.items():
            pa = [p for p in a if test(p[1])][:1]
            pb = [p for p in b if test(p[1])][:1]
            if pa and pb:
                across.setdefault(key, []).append(spread(pa + pb)[key])
    return within, across


def structure_vae(dataset, root) -> SPVAE:
    """The decoupled structure VAE: the SP-VAE's architecture on the structure numbers alone."""
    category = dataset.manifest["category"]
    data = torch.as_tensor(dataset.train.structure.reshape(len(dataset.train), -1).astype(np.float32))
    torch.manual_seed(DEMO.seed)
    vae = SPVAE(SPVAEConfig(input_dim=data.shape[1]))
    path = model_dir(root, category, "structure_only") / "spvae.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and int(load_checkpoint(path)["step"]) >= DEMO.spvae_steps:
        vae.load_state_dict(load_checkpoint(path)["model"])
    else:
        train_vae(vae, data, DEMO.spvae_steps, DEMO, checkpoint=path, resume=True, desc="structure SP-VAE")
    return vae.eval()


def run(category: str, args) -> tuple[list, str, Path]:
    dataset = ablation_dataset(args.root, category)
    net = separate_model(args.root, dataset)
    structure = structure_vae(dataset, args.root)
    within, across = data_spreads(dataset)
    n, latent = net.spec.n_slots, net.partvaes[next(iter(net.partvaes))].config.latent
    z = torch.as_tensor(np.random.default_rng(args.seed).normal(size=(args.shapes, net.latent_dim)),
                        dtype=torch.float32)
    with torch.no_grad():
        struct = structure.decode(z).numpy().reshape(args.shapes, n, -1)
    prior = np.random.default_rng(args.seed + 1).normal(size=(args.shapes, n, latent)).astype(np.float32)
    timings, generated = {}, {}
    t = time.perf_counter()
    generated["joint"] = net.decode(z)
    timings["joint"] = time.perf_counter() - t
    t = time.perf_counter()
    generated["decoupled"] = net.decode_vectors(np.concatenate([struct, prior], axis=2))
    timings["decoupled"] = time.perf_counter() - t
    reference = data_clouds(dataset, args.points)

    def cell(values):
        return f"{np.median(values):.2g} ({len(values)})" if values else "-"

    rows = [f"| {category} | training shapes (one shape's parts) | - | "
            + " | ".join(cell(within.get(k, [])) for k in STYLE_KEYS) + " | | | | | |",
            f"| {category} | training shapes (parts of two shapes) | - | "
            + " | ".join(cell(across.get(k, [])) for k in STYLE_KEYS) + " | | | | | |"]
    medians = {}
    for name, shapes in generated.items():
        ok = [s for s in shapes if s.status == "ok" and s.refinement is not None and s.refinement.layout is not None]
        spreads = [spread(s.parts) for s in ok]
        per_key = {k: [v[k] for v in spreads if k in v] for k in STYLE_KEYS}
        medians[name] = {k: float(np.median(v)) if v else None for k, v in per_key.items()}
        clouds = shape_clouds(ok, args.points)
        metrics = evaluate_sets(clouds, reference, emd="none", points=args.points, seed=args.seed)
        rows.append(f"| {category} | {name} | {len(ok)} of {args.shapes} | "
                    + " | ".join(cell(v) for v in per_key.values()) +
                    f" | {metrics['mmd_cd']:.5f} | {metrics['cov_cd']:.3f} | {metrics['1nna_cd']:.3f} | "
                    f"{metrics['jsd']:.3f} | {1e3 * timings[name] / args.shapes:.0f} |")
    panels, titles = [], []
    for name, shapes in generated.items():
        for s in [s for s in shapes if s.status == "ok"][:4]:
            panels.append([m for _, _, m in s.parts])
            values = spread(s.parts)
            titles.append(f"{name}: " + (", ".join(f"{k} spread {v:.3f}" for k, v in values.items())
                                         or "no legs or arms"))
    png = render_meshes_png(panels, HERE / f"ablation_decoupled_{category}.png", titles=titles, columns=4)
    notes, agree = [], []
    for key in STYLE_KEYS:
        j, d = medians["joint"][key], medians["decoupled"][key]
        if j is None or d is None:
            continue
        lo, hi = np.median(within[key]), np.median(across[key])
        notes.append(f"{key}s: joint {j:.2g}, decoupled {d:.2g} (one training shape {lo:.2g}, two training "
                     f"shapes {hi:.2g}; decoupled/joint {d / j:.0f}x)")
        agree.append(d > j)
    verdict = ("agrees with the paper: with the geometry decoupled the parts that should match do not" if all(agree)
               else "does not agree with the paper on every key")
    text = f"{PLURAL[category].capitalize()}, median spread: " + "; ".join(notes) + f"; this {verdict}."
    return rows, text, png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(parser, generated=True, points=True)
    args = parser.parse_args(argv)
    started = time.time()
    rows = ["| category | encoding | shapes refined | leg spread, median (shapes) | arm spread, median (shapes) | "
            "MMD-CD | COV-CD | 1-NNA-CD | JSD | ms per shape |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    rows, texts, pngs, _ = run_categories(run, args, rows)
    body = (f"`benchmarks/ablation_decoupled.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, the separate model of "
            f"each category (demo schedule, 30 training shapes at 4.8K) and a structure-only SP-VAE with the same "
            f"schedule; {args.shapes} latents (seed {args.seed}) per encoding, refined; set metrics against the 40 "
            f"data shapes, {args.points} points, unit sphere.\n\n" + "\n".join(rows) + "\n\n" + " ".join(texts) +
            " Spread: the mean pairwise Chamfer between the parts of one key in a shape, in their boxes' unit "
            "frames (mirror allowed), median over the shapes with at least two such parts (their count in "
            "brackets). The paper shows the effect in pictures (a sofa structure with a chair's seat, parts of "
            "mixed styles); here it is measured. Pictures (looked at): " + ", ".join(pngs) +
            f"; titles give each shape's spreads. Peak memory "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB.\n\nTotal "
            f"{time.time() - started:.0f} s.\n")
    write_section("Ablation: joint vs decoupled structure and geometry", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
