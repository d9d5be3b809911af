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
import resource
import sys
import time
import tracemalloc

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

#: the reconstruction's solve: what was tried before (2026-12-20) and what is kept (2026-12-21)
RECONSTRUCTION_NOTE = (
    "The reconstruction's solve is the sine-transform solver (`sdm_core.geometry._poisson`, exact: it equals "
    "SuperLU's solution to rounding, tested). Inside each cube face the template's cotangent Laplacian is the "
    "5-point stencil, so with the cube's edges (the 475 skeleton vertices) eliminated by a dense Schur "
    "complement, each face's interior is diagonalized by the orthonormal sine transform, applied as two "
    "matrix products per face. SuperLU's sparse triangular solves do 1.4 MFlop per right-hand side at memory "
    "speed (about 2 GFlop/s here); the transforms do about 3 MFlop as dense products. A first version of this "
    "solver (2026-12-20) was 0.83x SuperLU's speed: it applied four transforms per solve and gathered the "
    "faces out of the system. Now the skeleton's right-hand side reads only the rim of the faces' solution and "
    "the skeleton's correction of the faces is a rank-4 term in the transformed basis (two transforms in all), "
    "and the right-hand side is assembled in the solver's row order (no gather). Tried and not kept, "
    "2026-12-20: CHOLMOD's supernodal Cholesky (cholespy; also through cvxopt, 2026-12-21: 1.0 ms per column "
    "against SuperLU's 0.8), a float32 factor (5e-4 relative error in the positions), a nested-dissection "
    "ordering (fewer nonzeros, slower solves); 2026-12-21: SuperLU's own factor as dense column blocks with "
    "BLAS-3 products (exact, but the blocks of a surface mesh's factor are 4 columns wide on average: 2x "
    "slower). Rodrigues' formula is now the largest part of the reconstruction (numpy's per-element floor; "
    "scipy's Rotation and torch are slower here).\n\n")


def traced_peak_mib(fn) -> float:
    """Peak MiB that numpy allocates during one call of `fn` (tracemalloc; torch's allocations are not traced).
    Run apart from the timings: tracing slows what it traces."""
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2 ** 20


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
    # SDMNet.decode hands the reconstruction a (B, V, 9) view of the decoders' channel-major (9, V, B) output
    handed_over = np.ascontiguousarray(all_feats.transpose(2, 1, 0)).transpose(2, 1, 0)

    def structures():
        for rep in reps:
            decode_layout(rep, spec, half_sizes=halves, exists=decoded_existence(rep, spec))

    stages = {
        "SP-VAE decode": timed(lambda: spvae.decode(z)),
        "structure decoding (valid, per shape)": timed(structures),
        "PartVAE decodes (one call per slot)": timed(lambda: [partvae.decode_channel_major(lat) for lat in slot_latents]),
        "reconstruction (all parts, batched)": timed(lambda: reconstruct(handed_over, template=tpl)),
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
    # side by side in this run: the stages as they were at the start of 2026-12-21 against today's
    c_dim, v_dim = partvae.config.channels, tpl.n_vertices
    blocks64 = {}
    for layer in (partvae.dec1, partvae.dec2):  # the ring means with 64-bit CSR indices, as they were
        blk = layer.ring_mean.block
        blocks64[id(layer)] = torch.sparse_csr_tensor(blk.crow_indices().long(), blk.col_indices().long(),
                                                      blk.values(), blk.shape)

    def previous_conv(layer, x):
        b = x.shape[2]
        ring = (blocks64[id(layer)] @ x.reshape(c_dim * v_dim, b)).view(c_dim, v_dim * b)
        y = torch.addmm(layer.own.bias[:, None], layer.own.weight, x.reshape(c_dim, v_dim * b))
        return y.addmm_(layer.ring.weight, ring).view(-1, v_dim, b)

    def previous_decode(lat):  # torch's tanh_, 64-bit CSR indices, the transposing copy at the end
        weight, bias = partvae._channel_major_expand()
        h = previous_conv(partvae.dec1, torch.addmm(bias[:, None], weight, lat.t()).view(c_dim, v_dim, len(lat))).tanh_()
        return previous_conv(partvae.dec2, h).permute(2, 1, 0).contiguous()

    check = slot_latents[0]
    assert torch.allclose(previous_decode(check), partvae.decode(check), atol=1e-5)

    def row_wise_boxes():  # numpy's (n, 3) reductions and broadcasts, whose inner loop is a row of 3
        for v, b in zip(rebuilt, boxes):
            np.maximum((v.max(axis=0) - v.min(axis=0)) / 2.0, 1e-6)
            lo, hi = v.min(axis=0), v.max(axis=0)
            half = 0.5 * (hi - lo)
            tpl.mesh((v - 0.5 * (lo + hi)) * np.divide(b.half_size, half, out=np.ones(3), where=half > 0) + b.center)

    pairs = {"PartVAE decodes": (lambda: [previous_decode(lat) for lat in slot_latents],
                                 lambda: [partvae.decode_channel_major(lat) for lat in slot_latents]),
             "reconstruction (SuperLU, then the sine transforms)": (
                 lambda: reconstruct(all_feats, template=tpl, solver="superlu"),
                 lambda: reconstruct(handed_over, template=tpl)),
             "meshes into their boxes": (row_wise_boxes, into_boxes)}
    side = ["| stage | before (ms per shape) | now (ms per shape) | ratio | numpy peak MiB before / now |",
            "|---|---:|---:|---:|---:|"]
    for name, (before, now) in pairs.items():
        ratios, b_times, n_times = [], [], []
        before(), now()
        for _ in range(5):  # interleaved: both see the same machine
            b_times.append(timing(before, 1)), n_times.append(timing(now, 1))
            ratios.append(b_times[-1] / n_times[-1])
        peaks = ("torch, not traced" if name == "PartVAE decodes"
                 else f"{traced_peak_mib(before):.0f} / {traced_peak_mib(now):.0f}")
        side.append(f"| {name} | {1e3 * np.median(b_times) / args.batch:.2f} | {1e3 * np.median(n_times) / args.batch:.2f}"
                    f" | {np.median(ratios):.2f}x | {peaks} |")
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
            "Side by side in this run (median of 5 interleaved pairs): the PartVAE decode as it was at the start of "
            "2026-12-21 (torch's tanh, 64-bit CSR indices, a transposing copy of the output) against now (numpy's "
            "tanh in place, about 10x torch's CPU kernel here; 32-bit indices, which the CPU product does not "
            "convert on every call; the output left channel-major for the reconstruction); the reconstruction "
            "with SuperLU's factor (8 parts per chunk, a chunk per core) against the sine-transform solver on the "
            "channel-major view (up to 32 parts per chunk, a chunk per core, each on one BLAS thread); the placement "
            "with numpy's row-wise (n, 3) reductions against column-wise ones:\n\n"
            + "\n".join(side) + "\n\n" + RECONSTRUCTION_NOTE
            + f"Peak resident memory of the run {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB. "
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Generation", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
