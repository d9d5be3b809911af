"""Generation cost per shape at 19.2K triangles per part, stage by stage, batched on 2 CPU cores.

The stages of `SDMNet.decode` timed on a batch of 16 chairs: the SP-VAE decode, the decoding of the
valid structure (existence and support by the category's rules) from each vector, the PartVAE decodes
(their cost does not depend on the weights, so freshly initialized networks of the right sizes are
used), the reconstruction of real deformation features (procedural chair parts registered at 19.2K), the
exact refinement of perturbed procedural chair layouts (what a decoder emits), and moving the meshes
into their refined boxes. A trained chair model at 19.2K is not part of this run (training one takes
days on this CPU, see "Training throughput"); the stage costs are what the pipeline pays.

Writes the section "Generation" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/generation.py [--chairs 4] [--batch 16]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch
from geometry import timing
from refine_solvers import write_section

import sdm_core
from sdm_core.categories import get_category
from sdm_core.datasets import make_shape, perturb
from sdm_core.geometry import extract_features, get_template, place_in_box, reconstruct, register_part
from sdm_core.nets import SPVAE, PartVAE, PartVAEConfig, SPVAEConfig
from sdm_core.support.representation import decode_layout, decoded_existence, encode_layout


def timed(fn, repeats: int = 3) -> float:
    """Median seconds of `repeats` calls after one warm-up call."""
    fn()
    return timing(fn, repeats)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--chairs", type=int, default=4)
    parser.add_argument("--batch", type=int, default=16)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    torch.set_grad_enabled(False)
    started = time.time()
    tpl, spec = get_template("19.2k"), get_category("chair")
    shapes = [make_shape("chair", seed, base="legs") for seed in range(args.chairs)]
    feats = []  # per chair: (P, V, 9)
    for s in shapes:
        verts = np.stack([register_part(p.mesh, resolution=tpl, name=p.name).vertices for p in s.shape.parts])
        feats.append(extract_features(verts, template=tpl))
    batch = [k % args.chairs for k in range(args.batch)]
    all_feats = np.concatenate([feats[k] for k in batch])
    n_parts = len(all_feats)
    layouts = [perturb(shapes[k].layout, seed=j) for j, k in enumerate(batch)]
    dim = spec.n_slots * (2 * spec.n_slots + 9 + 64)
    spvae = SPVAE(SPVAEConfig(input_dim=dim)).eval()
    partvae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors).eval()
    z = torch.randn(args.batch, 128)
    latents = torch.randn(n_parts, 64)
    # structure decoding: the valid structure of each decoded vector (sdm_core.support.validity); the vectors
    # are the layouts' own with the noise of a decoder on every flag
    rng = np.random.default_rng(0)
    n = spec.n_slots
    reps = []
    for lay in layouts:
        rep = encode_layout(lay, spec)
        rep[:, :2 * n + 1] = np.clip(rep[:, :2 * n + 1] + rng.normal(0.0, 0.15, (n, 2 * n + 1)), -0.2, 1.2)
        reps.append(rep)
    halves = np.ones((n, 3))

    def structures():
        for rep in reps:
            decode_layout(rep, spec, half_sizes=halves, exists=decoded_existence(rep, spec))

    stages = {
        "SP-VAE decode": timed(lambda: spvae.decode(z)),
        "structure decoding (valid, per shape)": timed(structures),
        "PartVAE decodes (all parts of the batch)": timed(lambda: partvae.decode(latents)),
        "reconstruction (all parts, batched)": timed(lambda: reconstruct(all_feats, template=tpl)),
        "refinement (auto backend, per layout)": timed(lambda: [sdm_core.refine(lay) for lay in layouts]),
    }
    rebuilt = reconstruct(all_feats, template=tpl)
    boxes = [p.box for lay in layouts for p in lay.parts]
    stages["meshes into their boxes"] = timed(lambda: [tpl.mesh(place_in_box(v, b, fit="scale"))
                                                        for v, b in zip(rebuilt, boxes)])
    rows = ["| stage | ms per batch | ms per shape |", "|---|---:|---:|"]
    for name, seconds in stages.items():
        rows.append(f"| {name} | {1e3 * seconds:.1f} | {1e3 * seconds / args.batch:.2f} |")
    total = sum(stages.values()) / args.batch
    rows.append(f"| **total** | {1e3 * sum(stages.values()):.1f} | **{1e3 * total:.1f}** |")
    body = (f"`benchmarks/generation.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, batch of {args.batch} "
            f"chairs ({n_parts} parts, {n_parts / args.batch:.1f} per chair) at 19.2K triangles per part, "
            "median of 3 after a warm-up.\n\n" + "\n".join(rows) +
            f"\n\nTarget: <= 36 ms per shape (the paper on a GTX 1080Ti): {'met' if 1e3 * total <= 36 else 'not met'}"
            f" ({1e3 * total:.1f} ms). Largest stage: {max(stages, key=stages.get)}.\n\n"
            + f"Total {time.time() - started:.0f} s.\n")
    write_section("Generation", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
