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
from sdm_core.geometry.reconstruction import bounds
from sdm_core.nets import SPVAE, PartVAE, PartVAEConfig, SPVAEConfig
from sdm_core.support.representation import decode_layout, decoded_existence, encode_layout

#: what was tried on the reconstruction's solve (measured 2026-12-20, side by side, 24 right-hand sides at 19.2K)
RECONSTRUCTION_NOTE = (
    "Where the reconstruction's time goes (cProfile, 180 parts): the SuperLU solves with the cached factor "
    "52 %, Rodrigues' formula for the deformation gradients 24 %, the rest copies and the sparse product. "
    "Tried on the solve, none kept: (1) an exact fast Poisson solver for the template (inside each cube face "
    "the cotangent Laplacian is the 5-point stencil, so the faces' interiors are diagonalized by the sine "
    "transform and only the 475 skeleton vertices need a dense Schur complement): equal to SuperLU to 2e-14 "
    "but 0.83x its speed in the reconstruction (the dense transforms cost O(cells) per vertex, 4x SuperLU's "
    "flops, and the FFT form is slower still at 39 points); (2) CHOLMOD's supernodal Cholesky (cholespy): "
    "1.2x in the reconstruction, not worth a dependency; (3) a float32 factor: 1.7x, but 5e-4 relative error "
    "in the positions; (4) a nested-dissection ordering: fewer nonzeros, slower solves. Two threads do not "
    "help (20 solves: 0.72 s in one thread, 0.68 s in two), and two processes solving side by side each run "
    "at half speed: on this machine the solve is bound by memory traffic. So 36 ms per shape is out of reach "
    "here with an exact float64 "
    "reconstruction at 19.2K: the solves alone cost about 28 ms per chair.\n\n")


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
    # SDMNet.decode_vectors decodes one slot at a time over the batch (the shapes that have the slot)
    slot_rows = {}
    for lay in layouts:
        for p in lay.parts:
            slot_rows[p.name] = slot_rows.get(p.name, 0) + 1
    slot_latents = [torch.randn(count, 64) for count in slot_rows.values()]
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
        "PartVAE decodes (one call per slot)": timed(lambda: [partvae.decode(lat) for lat in slot_latents]),
        "reconstruction (all parts, batched)": timed(lambda: reconstruct(all_feats, template=tpl)),
        "refinement (auto backend, per layout)": timed(lambda: [sdm_core.refine(lay) for lay in layouts]),
    }
    rebuilt = reconstruct(all_feats, template=tpl)
    boxes = [p.box for lay in layouts for p in lay.parts]
    def into_boxes():  # as decode_vectors: the decoded half sizes, then each mesh scaled into its refined box
        for v, b in zip(rebuilt, boxes):
            lo, hi = bounds(v)
            np.maximum((hi - lo) / 2.0, 1e-6)
            tpl.mesh(place_in_box(v, b, fit="scale"))

    stages["meshes into their boxes"] = timed(into_boxes)
    # side by side in this run: the layouts the stages had before (2026-12-17) against today's
    def permuting_decode(lat):  # the expand's output permuted to channel-major, a new tensor per layer
        h = partvae.expand(lat).view(len(lat), tpl.n_vertices, -1).permute(2, 1, 0).contiguous()
        h = torch.tanh(torch.addmm(torch.addmm(partvae.dec1.own.bias[:, None], partvae.dec1.own.weight,
                                              h.reshape(h.shape[0], -1)),
                                   partvae.dec1.ring.weight, partvae.dec1.ring_mean(h).reshape(h.shape[0], -1)))
        h = h.view(-1, tpl.n_vertices, len(lat))
        y = torch.addmm(torch.addmm(partvae.dec2.own.bias[:, None], partvae.dec2.own.weight, h.reshape(h.shape[0], -1)),
                        partvae.dec2.ring.weight, partvae.dec2.ring_mean(h).reshape(h.shape[0], -1))
        return y.view(-1, tpl.n_vertices, len(lat)).permute(2, 1, 0).contiguous()

    check = slot_latents[0]
    assert torch.allclose(permuting_decode(check), partvae.decode(check), atol=1e-5)

    def row_wise_boxes():  # numpy's (n, 3) reductions and broadcasts, whose inner loop is a row of 3
        for v, b in zip(rebuilt, boxes):
            np.maximum((v.max(axis=0) - v.min(axis=0)) / 2.0, 1e-6)
            lo, hi = v.min(axis=0), v.max(axis=0)
            half = 0.5 * (hi - lo)
            tpl.mesh((v - 0.5 * (lo + hi)) * np.divide(b.half_size, half, out=np.ones(3), where=half > 0) + b.center)

    pairs = {"PartVAE decodes": (lambda: [permuting_decode(lat) for lat in slot_latents],
                                 lambda: [partvae.decode(lat) for lat in slot_latents]),
             "meshes into their boxes": (row_wise_boxes, into_boxes)}
    side = ["| stage | before (ms per shape) | now (ms per shape) | ratio |", "|---|---:|---:|---:|"]
    for name, (before, now) in pairs.items():
        ratios, b_times, n_times = [], [], []
        before(), now()
        for _ in range(5):  # interleaved: both see the same machine
            b_times.append(timing(before, 1)), n_times.append(timing(now, 1))
            ratios.append(b_times[-1] / n_times[-1])
        side.append(f"| {name} | {1e3 * np.median(b_times) / args.batch:.2f} | {1e3 * np.median(n_times) / args.batch:.2f}"
                    f" | {np.median(ratios):.2f}x |")
    rows = ["| stage | ms per batch | ms per shape |", "|---|---:|---:|"]
    sizes = ", ".join(str(c) for c in slot_rows.values())
    for name, seconds in stages.items():
        rows.append(f"| {name} | {1e3 * seconds:.1f} | {1e3 * seconds / args.batch:.2f} |")
    total = sum(stages.values()) / args.batch
    rows.append(f"| **total** | {1e3 * sum(stages.values()):.1f} | **{1e3 * total:.1f}** |")
    body = (f"`benchmarks/generation.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, batch of {args.batch} "
            f"chairs ({n_parts} parts, {n_parts / args.batch:.1f} per chair) at 19.2K triangles per part, "
            f"median of 3 after a warm-up. The PartVAE stage makes one call per slot as `SDMNet.decode` does "
            f"({len(slot_rows)} calls of {sizes} rows).\n\n" + "\n".join(rows) +
            f"\n\nTarget: <= 36 ms per shape (the paper on a GTX 1080Ti): {'met' if 1e3 * total <= 36 else 'not met'}"
            f" ({1e3 * total:.1f} ms). Largest stage: {max(stages, key=stages.get)}.\n\n"
            "Side by side in this run (median of 5 interleaved pairs): the PartVAE decode as it was (the expand's "
            "output permuted to channel-major, a new tensor per step) against the inference path (the expand's "
            "rows reordered once, so its product is channel-major; in-place accumulation and tanh), and the "
            "placement with numpy's row-wise (n, 3) reductions and broadcasts against column-wise ones:\n\n"
            + "\n".join(side) + "\n\n" + RECONSTRUCTION_NOTE
            + f"Total {time.time() - started:.0f} s.\n")
    write_section("Generation", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
