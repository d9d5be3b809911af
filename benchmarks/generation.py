"""Generation cost per shape at 19.2K triangles per part, stage by stage and end to end, batched on 2 CPU cores.

The stages of `SDMNet.decode` timed on a batch of 16 chairs: the SP-VAE decode, the decoding of the
valid structure (existence and support by the category's rules) from each vector, the PartVAE decodes
with their denormalization (`SDMNet.decode_features`), the reconstruction of real deformation features
(procedural chair parts registered at 19.2K), the exact refinement of perturbed procedural chair layouts
(what a decoder emits), and moving the meshes into their refined boxes. Then `SDMNet.decode_vectors` in
one call, which does all of them but the SP-VAE (and what lies between them: conversions, the shapes'
meshes). The model is a chair model at 19.2K with freshly initialized networks of the right sizes, shared
between labels as training shares them, and the registered chairs' feature statistics: the cost of a
decode does not depend on the weights, and training a chair model at 19.2K takes days on this CPU ("Training
throughput").

Writes the section "Generation" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/generation.py [--chairs 4] [--batch 16]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import torch
from geometry import timing
from refine_solvers import write_section

import sdm_core
from sdm_core.categories import get_category
from sdm_core.datasets import make_shape, perturb
from sdm_core.datasets.dataset import denormalize_features
from sdm_core.geometry import extract_features, get_template, place_in_box, reconstruct, register_part
from sdm_core.geometry import reconstruction as reconstruction_module
from sdm_core.geometry.reconstruction import bounds
from sdm_core.nets import SPVAE, PartVAE, PartVAEConfig, SPVAEConfig
from sdm_core.nets.model import SDMNet
from sdm_core.nets.separate import partvae_groups
from sdm_core.support import vector_blocks
from sdm_core.support.representation import decode_layout, decoded_existence, encode_layout, slot_of_parts

#: the reconstruction's solve: what was tried before (2026-12-20) and what is kept (2026-12-21)
RECONSTRUCTION_NOTE = (
    "The reconstruction's solve is the sine-transform solver (`sdm_core.geometry._poisson`, exact: it equals "
    "SuperLU's solution to rounding, tested; 2.1x SuperLU's path, 2026-12-21). Inside each cube face the "
    "template's cotangent Laplacian is the 5-point stencil, so with the cube's edges (the 475 skeleton "
    "vertices) eliminated by a dense Schur complement, each face's interior is diagonalized by the orthonormal "
    "sine transform, applied as two matrix products per face. Tried and not kept, 2026-12-20: CHOLMOD's "
    "supernodal Cholesky (cholespy; also through cvxopt: 1.0 ms per column against SuperLU's 0.8), a float32 "
    "factor (5e-4 relative error in the positions), a nested-dissection ordering (fewer nonzeros, slower "
    "solves), SuperLU's own factor as dense column blocks with BLAS-3 products (the blocks of a surface mesh's "
    "factor are 4 columns wide on average: 2x slower). Earlier the same day: the PartVAE decode's tanh in "
    "numpy (about 10x torch's CPU kernel here), 32-bit sparse indices, the output left channel-major "
    "(1.24-1.38x), and the placement's column-wise reductions (9x).\n\n")


def previous_rs_product(comp, out, where) -> None:
    """Rodrigues' formula as it was before commit 4075e03: ``sin`` and ``cos`` (numpy's scalar loops
    here) and a fresh temporary for every step."""
    wx, wy, wz = comp[0], comp[1], comp[2]
    theta2 = wx * wx + wy * wy + wz * wz
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    rot = ((1 - b * (wy * wy + wz * wz), b * wx * wy - a * wz, b * wx * wz + a * wy),
           (b * wx * wy + a * wz, 1 - b * (wx * wx + wz * wz), b * wy * wz - a * wx),
           (b * wx * wz - a * wy, b * wy * wz + a * wx, 1 - b * (wx * wx + wy * wy)))
    stretch = ((comp[3], comp[4], comp[5]), (comp[4], comp[6], comp[7]), (comp[5], comp[7], comp[8]))
    for r in range(3):
        for s in range(3):
            out[where(r, s)] = rot[r][0] * stretch[0][s] + rot[r][1] * stretch[1][s] + rot[r][2] * stretch[2][s]


def previous_gradient_columns(f: np.ndarray) -> np.ndarray:
    """`gradient_columns` as it was before commit 4075e03: blocks of 4096 entries."""
    n_batch, v_count = f.shape[:2]
    out = np.empty((v_count, 3, 3, n_batch))
    step = max(1, 4096 // n_batch)
    channel_major = f.transpose(2, 1, 0)
    in_place = channel_major.strides[-1] == channel_major.itemsize and f.dtype == np.float64
    for v0 in range(0, v_count, step):
        comp = channel_major[:, v0:v0 + step]
        if not in_place:
            comp = np.ascontiguousarray(comp, dtype=np.float64)
        previous_rs_product(comp, out[v0:v0 + step], lambda r, s: (slice(None), s, r))
    return out.reshape(3 * v_count, 3 * n_batch)


def previous_decode_features(net: SDMNet, reps, exists):
    """`SDMNet.decode_features` as it was before commit 4075e03: one PartVAE call per slot, each
    block denormalized in float64 into a new array, the blocks concatenated."""
    n = net.spec.n_slots
    latent = vector_blocks(n).latent
    keys, blocks = [], []
    for s, (label, _) in enumerate(net.spec.slots):
        rows = np.flatnonzero(exists[:, s])
        if not len(rows):
            continue
        with torch.no_grad():
            feats = net.partvaes[label].decode_channel_major(torch.as_tensor(reps[rows, s, latent])).numpy()
        blocks.append(denormalize_features(feats, net.minimum[label].T[:, :, None], net.maximum[label].T[:, :, None]))
        keys += [(b, s) for b in rows]
    return keys, np.concatenate(blocks, axis=2)


def chair_model(tpl, spec, feats_by_label: dict) -> SDMNet:
    """A 19.2K chair model with fresh networks (shared as training shares them) and the statistics of the
    registered chairs' features (labels they lack take the legs')."""
    labels = sorted({label for label, _ in spec.slots})
    partvaes = {}
    for _, members in partvae_groups(labels, spec):
        vae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors).eval()
        partvaes.update({label: vae for label in members})
    stats = {label: np.stack(feats_by_label.get(label, feats_by_label["leg_front_left"])) for label in labels}
    n = spec.n_slots
    spvae = SPVAE(SPVAEConfig(input_dim=n * vector_blocks(n).width)).eval()
    return SDMNet(Path("unsaved"), {"category": "chair", "resolution": "19.2k"}, partvaes, spvae,
                  {k: v.min(axis=0) for k, v in stats.items()}, {k: v.max(axis=0) for k, v in stats.items()})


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
    feats, by_label = [], {}  # per chair: (P, V, 9)
    for s in shapes:
        verts = np.stack([register_part(p.mesh, resolution=tpl, name=p.name).vertices for p in s.shape.parts])
        feats.append(extract_features(verts, template=tpl))
        for p, f in zip(s.shape.parts, feats[-1]):
            by_label.setdefault(p.label, []).append(f)
    net = chair_model(tpl, spec, by_label)
    batch = [k % args.chairs for k in range(args.batch)]
    layouts = [perturb(shapes[k].layout, seed=j) for j, k in enumerate(batch)]
    # the decoded vectors: the layouts' own, with the noise of a decoder on every flag and random latents
    rng = np.random.default_rng(0)
    n = spec.n_slots
    reps = []
    for lay in layouts:
        rep = encode_layout(lay, spec, latents=rng.normal(size=(lay.n_parts, 64)))
        rep[:, :2 * n + 1] = np.clip(rep[:, :2 * n + 1] + rng.normal(0.0, 0.15, (n, 2 * n + 1)), -0.2, 1.2)
        reps.append(rep)
    reps = np.stack(reps).astype(np.float32)
    exists = np.stack([decoded_existence(rep, spec) for rep in reps])
    keys, _ = net.decode_features(reps, exists)
    n_parts = len(keys)
    # the reconstruction's input as decode_features hands it over: float32 channel-major (9, V, P), here the
    # registered chairs' real features in the decoded parts' order
    real = {(b, s): f for b, k in enumerate(batch) for s, f in zip(slot_of_parts(shapes[k].layout, spec), feats[k])}
    fallback = feats[0][0]
    handed_over = np.ascontiguousarray(np.stack([real.get(key, fallback) for key in keys]).transpose(2, 1, 0),
                                       dtype=np.float32).transpose(2, 1, 0)
    z = torch.randn(args.batch, 128)
    halves = np.ones((n, 3))

    def structures():
        for rep, ex in zip(reps, exists):
            decode_layout(rep, spec, half_sizes=halves, exists=ex)

    rebuilt = reconstruct(handed_over, template=tpl)
    boxes = [layouts[b].parts[0].box for b, _ in keys]

    def into_boxes():  # as decode_vectors: the decoded half sizes, then each mesh scaled into its refined box
        for v, b in zip(rebuilt, boxes):
            lo, hi = bounds(v)
            np.maximum((hi - lo) / 2.0, 1e-6)
            tpl.mesh(place_in_box(v, b, fit="scale"))

    stages = {
        "SP-VAE decode": timed(lambda: net.spvae.decode(z)),
        "structure decoding (valid, per shape)": timed(structures),
        "PartVAE decodes, denormalized (one call per network)": timed(lambda: net.decode_features(reps, exists)),
        "reconstruction (all parts, batched)": timed(lambda: reconstruct(handed_over, template=tpl)),
        "refinement (auto backend, per layout)": timed(lambda: [sdm_core.refine(lay) for lay in layouts]),
        "meshes into their boxes": timed(into_boxes),
    }
    decoded = net.decode_vectors(reps)
    assert all(shape.status == "ok" for shape in decoded), [shape.message for shape in decoded]
    whole = timed(lambda: net.decode_vectors(reps))

    # side by side in this run: before commit 4075e03 against now
    def with_previous(fn):
        def run():
            real_columns, real_features = reconstruction_module.gradient_columns, SDMNet.decode_features
            reconstruction_module.gradient_columns = previous_gradient_columns
            SDMNet.decode_features = previous_decode_features
            try:
                return fn()
            finally:
                reconstruction_module.gradient_columns, SDMNet.decode_features = real_columns, real_features
        return run

    float64_view = np.ascontiguousarray(handed_over.transpose(2, 1, 0), dtype=np.float64).transpose(2, 1, 0)
    before_keys, before_feats = previous_decode_features(net, reps, exists)
    assert sorted(before_keys) == sorted(keys)
    _, now_feats = net.decode_features(reps, exists)
    order = {key: k for k, key in enumerate(keys)}
    largest = np.abs(now_feats[:, :, [order[key] for key in before_keys]] - before_feats).max()
    assert largest <= 1e-5 * np.abs(before_feats).max(), largest
    assert np.allclose(with_previous(lambda: reconstruct(float64_view, template=tpl))(),
                       reconstruct(float64_view, template=tpl), rtol=0, atol=1e-12)
    pairs = {"PartVAE decodes, denormalized": (lambda: previous_decode_features(net, reps, exists),
                                               lambda: net.decode_features(reps, exists)),
             "reconstruction": (with_previous(lambda: reconstruct(float64_view, template=tpl)),
                                lambda: reconstruct(handed_over, template=tpl)),
             "SDMNet.decode_vectors, end to end": (with_previous(lambda: net.decode_vectors(reps)),
                                                   lambda: net.decode_vectors(reps))}
    side = ["| stage | before (ms per shape) | now (ms per shape) | ratio | numpy peak MiB before / now |",
            "|---|---:|---:|---:|---:|"]
    for name, (before, now) in pairs.items():
        ratios, b_times, n_times = [], [], []
        before(), now()
        for _ in range(5):  # interleaved: both see the same machine
            b_times.append(timing(before, 1)), n_times.append(timing(now, 1))
            ratios.append(b_times[-1] / n_times[-1])
        side.append(f"| {name} | {1e3 * np.median(b_times) / args.batch:.2f} | {1e3 * np.median(n_times) / args.batch:.2f}"
                    f" | {np.median(ratios):.2f}x | {traced_peak_mib(before):.0f} / {traced_peak_mib(now):.0f} |")
    rows = ["| stage | ms per batch | ms per shape |", "|---|---:|---:|"]
    for name, seconds in stages.items():
        rows.append(f"| {name} | {1e3 * seconds:.1f} | {1e3 * seconds / args.batch:.2f} |")
    total = sum(stages.values()) / args.batch
    rows.append(f"| sum of the stages | {1e3 * sum(stages.values()):.1f} | {1e3 * total:.1f} |")
    end_to_end = (whole + stages["SP-VAE decode"]) / args.batch
    rows.append(f"| **SP-VAE decode + `SDMNet.decode_vectors` (one call)** | {1e3 * (whole + stages['SP-VAE decode']):.1f}"
                f" | **{1e3 * end_to_end:.1f}** |")
    calls = len({id(net.partvaes[spec.slots[s][0]]) for _, s in keys})
    body = (f"`benchmarks/generation.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, batch of {args.batch} "
            f"chairs ({n_parts} parts, {n_parts / args.batch:.1f} per chair) at 19.2K triangles per part, "
            f"median of 3 after a warm-up. The model: a chair model at 19.2K with fresh networks shared between "
            f"labels as training shares them ({calls} PartVAE calls per batch) and the statistics of {args.chairs} "
            f"registered procedural chairs' features; the decoded vectors are perturbed chair layouts with noisy "
            f"flags and random latents. The last row is the whole decode in one call (the stages and what lies "
            f"between them: conversions, the shapes' mesh objects).\n\n" + "\n".join(rows) +
            f"\n\nTarget: <= 36 ms per shape (the paper on a GTX 1080Ti): {'met' if 1e3 * end_to_end <= 36 else 'not met'}"
            f" ({1e3 * end_to_end:.1f} ms, end to end). Largest stage: {max(stages, key=stages.get)}.\n\n"
            "Side by side in this run (median of 5 interleaved pairs), before commit 4075e03 against now: the "
            "PartVAE decodes with one call per slot and a float64 denormalization into new arrays, concatenated, "
            "against one call per network (a chair's four stretcher slots, its arms and each pair of legs share "
            "one) denormalized in place in float32; the reconstruction with Rodrigues' formula by `sin` and `cos` "
            "in blocks of 4096 entries on float64 features, against `tan(t/2)` in blocks of 32768 entries with "
            "reused buffers on the float32 features as decoded (converted block by block); and the whole decode "
            "with both (numpy's peak only: torch's tensors are not traced, and one call per network makes the decoders' "
            "own temporaries up to 4x larger, as for a chair's four stretcher slots):\n\n" + "\n".join(side) + "\n\n"
            "Where the time went, measured while the reconstruction was changed: numpy's `sin` and `cos` of "
            "float64 are scalar loops here (13-15 ns per entry each) and its `tan` is vectorized (1.5 ns), and "
            "`sin t = 2u / (1 + u^2)`, `1 - cos t = 2u^2 / (1 + u^2)` with `u = tan(t/2)` are exact without a "
            "series branch near 0. With blocks of 4096 entries every numpy call was short enough that the two "
            "solver threads waited on each other's interpreter lock: at 32 parts, Rodrigues' formula took 0.74 "
            "ms per part on one thread and 0.83 on two; now 0.36 and 0.25. The decode's float64 denormalization "
            "and concatenation wrote 124 MB per 16-chair batch.\n\n" + RECONSTRUCTION_NOTE
            + f"Peak resident memory of the run {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB. "
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Generation", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
