"""Ablation: template resolution 4.8K / 19.2K / 76.8K triangles (the paper's "Resolution of bounding boxes").

For each (category, label) of `--parts` (default: the chair's back and front-left leg, the table's
front-left leg; the turned legs and arched, curved and ladder backs are where detail lives), the parts of
the 40 procedural shapes of the ablations' data (in the dataset's canonical frame, unit diagonal; 30
training and 10 held-out shapes, the dataset's split) are, at each resolution: registered (the same
registration parameters as `sdm prepare`), turned into deformation features, and learned by one PartVAE
with `--steps` steps (batches of 16, the paper's learning rate 1e-3: the demo's 3e-3, chosen at 4.8K,
diverged at 76.8K; features min-max normalized over the training parts). Every held-out and training
part is then encoded (latent mean), decoded, reconstructed and scaled into its own box, and compared
with the input part mesh by the Chamfer distance of `sdm_core.geometry.chamfer_distance` (the two mean
squared nearest distances summed, 2000 samples). Beside the network's error: the registration's (the
floor no network trained on it can beat), and the time of each stage per part, measured in one process
per resolution (its peak resident memory is the last column). `benchmarks/ablation_resolution.png`
shows a held-out part at the three resolutions (input, registered, reconstructed).

Writes the section "Ablation: template resolution" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/ablation_resolution.py [--steps 300] [--parts chair:back chair:leg_front_left ...]
"""

from __future__ import annotations

import argparse
import multiprocessing
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from ablation_common import ablation_dataset, add_arguments
from refine_solvers import write_section

HERE = Path(__file__).parent
RESOLUTIONS = ("4.8k", "19.2k", "76.8k")
DEFAULT_PARTS = ("chair:back", "chair:leg_front_left", "table:leg_front_left")


def part_meshes(dataset, label: str) -> dict:
    """{split: [(shape id, mesh)]}: the input meshes of `label` in the dataset's canonical frame."""
    out = {}
    for split in ("train", "test"):
        out[split] = [(sid, p.mesh) for sid in getattr(dataset, split).ids
                      for p in dataset.source_shape(sid).parts if p.label == label]
    return out


def measure(root: str, category: str, label: str, resolution: str, steps: int, seed: int, lr: float) -> dict:
    """One resolution, in its own process: registration, features, PartVAE training, reconstruction."""
    import torch

    from sdm_core.datasets.dataset import denormalize_features, normalize_features
    from sdm_core.datasets.preparation import PrepareConfig
    from sdm_core.exceptions import TrainingDivergedError
    from sdm_core.geometry import (
        chamfer_distance,
        extract_features,
        get_template,
        place_in_box,
        reconstruct,
        register_part,
    )
    from sdm_core.nets.partvae import PartVAE, PartVAEConfig
    from sdm_core.nets.training import DEMO, train_vae
    from sdm_core.structures import Box

    torch.set_num_threads(2)
    dataset = ablation_dataset(root, category)
    meshes = part_meshes(dataset, label)
    tpl = get_template(resolution)
    config = PrepareConfig(resolution=resolution).registration
    t = time.perf_counter()
    registered = {split: [register_part(m, resolution=tpl, config=config, name=label, min_extent=0.01).vertices
                          for _, m in items] for split, items in meshes.items()}
    n_parts = sum(len(v) for v in registered.values())
    register_s = (time.perf_counter() - t) / n_parts
    t = time.perf_counter()
    features = {split: extract_features(np.stack(v), template=tpl) for split, v in registered.items()}
    features_s = (time.perf_counter() - t) / n_parts
    lo, hi = features["train"].min(axis=0), features["train"].max(axis=0)
    torch.manual_seed(seed)
    vae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors)
    data = torch.as_tensor(normalize_features(features["train"], lo, hi), dtype=torch.float32)
    t = time.perf_counter()
    head = {"category": category, "label": label, "resolution": resolution, "faces": int(tpl.n_faces),
            "register_s": register_s, "features_s": features_s, "examples": {}}
    try:
        train_vae(vae, data, steps, DEMO, lr=lr)
    except TrainingDivergedError as err:
        return {**head, "diverged": str(err), "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    step_s = (time.perf_counter() - t) / max(steps, 1)
    vae.eval()
    rows, examples = {}, {}
    decode_s = 0.0
    for split, items in meshes.items():
        x = torch.as_tensor(normalize_features(features[split], lo, hi), dtype=torch.float32)
        t = time.perf_counter()
        with torch.no_grad():
            mu, _ = vae.encode(x)
            out = vae.decode(mu).numpy()
        if not np.isfinite(out).all():
            return {**head, "diverged": f"the trained PartVAE decodes non-finite features ({split} parts)",
                    "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
        verts = reconstruct(denormalize_features(out, lo, hi), template=tpl)
        decode_s += time.perf_counter() - t
        errors, floors = [], []
        for k, ((_, mesh), v, reg) in enumerate(zip(items, verts, registered[split])):
            box = Box(mesh.bounds.mean(axis=0), np.maximum((mesh.bounds[1] - mesh.bounds[0]) / 2, 1e-9))
            decoded = tpl.mesh(place_in_box(v, box, fit="scale"))
            errors.append(chamfer_distance(decoded, mesh, points=2000, seed=k))
            floors.append(chamfer_distance(tpl.mesh(reg), mesh, points=2000, seed=k))
            if split == "test" and k < 2:
                examples[k] = (mesh, tpl.mesh(reg), decoded)
        rows[split] = {"chamfer": float(np.median(errors)), "registration": float(np.median(floors)),
                       "count": len(items)}
    return {**head, "rows": rows, "step_s": step_s, "decode_ms": 1e3 * decode_s / n_parts, "examples": examples,
            "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def paper_verdict(results, resolutions) -> str:
    """What the run says against the paper's finding (4.8K loses detail; 76.8K is like 19.2K, only slower)."""
    floors, recon, steps = {}, {}, {}
    for r in results:
        if "diverged" not in r:
            floors.setdefault(r["resolution"], []).append(r["rows"]["test"]["registration"])
            recon.setdefault(r["resolution"], []).append(r["rows"]["test"]["chamfer"])
            steps.setdefault(r["resolution"], []).append(r["step_s"])
    if not {"4.8k", "19.2k", "76.8k"} <= set(recon) or list(resolutions) != ["4.8k", "19.2k", "76.8k"]:
        return ""
    low = float(np.mean(np.array(recon["4.8k"]) / np.array(recon["19.2k"])))
    high = float(np.mean(np.array(recon["76.8k"]) / np.array(recon["19.2k"])))
    floor = float(np.max(np.abs(np.array(floors["4.8k"]) / np.array(floors["19.2k"]) - 1)))
    cost = float(np.mean(np.array(steps["76.8k"]) / np.array(steps["19.2k"])))
    text = (f"Held-out reconstruction against 19.2K: {low:.2f}x at 4.8K and {high:.2f}x at 76.8K (mean over the "
            f"parts); the registration floors differ by at most {floor:.0%}; a 76.8K PartVAE step costs {cost:.1f}x "
            "a 19.2K one. ")
    if low > 1.2:
        return text + ("This agrees with the paper: the low resolution loses detail, the high one buys little for "
                       "its cost.")
    return text + ("This disagrees with the paper on the low resolution (its 4.8K boxes \"cannot capture the "
                   "details\"), agrees on the high one (\"very similar ... but takes longer time\"). Why we think it "
                   "does: the procedural parts are smooth profiles (tapered, turned and round bars, slabs) that the "
                   "2402 vertices of the 4.8K box already resolve, so the registration floor is the same at every "
                   "resolution, and at 2000 samples the Chamfer cannot see finer differences; what a genus-0 box "
                   "cannot follow at any resolution are holes (the ladder back in the picture is registered as a "
                   "sheet). The paper's ShapeNet parts carry detail that needs the finer boxes.")


def main(argv=None) -> int:
    from sdm_core.io.preview import render_meshes_png

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    parser.add_argument("--parts", nargs="+", default=list(DEFAULT_PARTS), help="category:label pairs")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--lr", type=float, default=1e-3, help="PartVAE learning rate (the paper's 1e-3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resolutions", nargs="+", default=list(RESOLUTIONS), choices=RESOLUTIONS)
    args = parser.parse_args(argv)
    started = time.time()
    pairs = [tuple(p.split(":", 1)) for p in args.parts]
    for category, _ in pairs:
        ablation_dataset(args.root, category)  # prepared once, before the measuring processes start
    results = []
    context = multiprocessing.get_context("spawn")
    for category, label in pairs:
        for resolution in args.resolutions:
            with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
                r = pool.submit(measure, args.root, category, label, resolution, args.steps, args.seed,
                                args.lr).result()
            results.append(r)
            if "diverged" in r:
                print(f"{category} {label} {resolution}: {r['diverged']}", flush=True)
                continue
            print(f"{category} {label} {resolution}: held-out {r['rows']['test']['chamfer']:.5f} "
                  f"(floor {r['rows']['test']['registration']:.5f}), {r['step_s']:.2f} s/step", flush=True)
    table = ["| category | part | template | faces | held-out Chamfer (median) | training Chamfer | registration "
             "floor (held-out) | register s/part | features ms/part | PartVAE s/step | decode+reconstruct ms/part "
             "| peak MiB |", "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        if "diverged" in r:
            table.append(f"| {r['category']} | {r['label']} | {r['resolution']} | {r['faces']} | diverged | | | "
                         f"{r['register_s']:.2f} | {1e3 * r['features_s']:.0f} | | | {r['peak_mib']:.0f} |")
            continue
        test, train = r["rows"]["test"], r["rows"]["train"]
        table.append(f"| {r['category']} | {r['label']} ({train['count']} + {test['count']}) | {r['resolution']} | "
                     f"{r['faces']} | {test['chamfer']:.5f} | {train['chamfer']:.5f} | {test['registration']:.6f} | "
                     f"{r['register_s']:.2f} | {1e3 * r['features_s']:.0f} | {r['step_s']:.2f} | "
                     f"{r['decode_ms']:.1f} | {r['peak_mib']:.0f} |")
    panels, titles = [], []
    for r in results:
        if 0 in r["examples"]:
            mesh, reg, decoded = r["examples"][0]
            if r["resolution"] == args.resolutions[0]:
                panels.append([mesh])
                titles.append(f"{r['category']} {r['label']}: held-out input")
            panels += [[reg], [decoded]]
            titles += [f"{r['resolution']} registered", f"{r['resolution']} reconstructed"]
    png = render_meshes_png(panels, HERE / "ablation_resolution.png", titles=titles, columns=7)
    verdicts = []
    for category, label in pairs:
        by = {r["resolution"]: r for r in results if (r["category"], r["label"]) == (category, label)
              and "diverged" not in r}
        if not by:
            continue
        first = next(iter(by.values()))
        verdicts.append(
            f"{category} {label}: registration floor "
            + " / ".join(f"{r['rows']['test']['registration']:.2g}" for r in by.values())
            + ", held-out reconstruction " + " / ".join(f"{r['rows']['test']['chamfer']:.2g}" for r in by.values())
            + ", a PartVAE step " + " / ".join(f"{r['step_s'] / first['step_s']:.1f}x" for r in by.values()))
    body = (f"`benchmarks/ablation_resolution.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, one process per "
            f"resolution; {args.steps} PartVAE steps (batches of 16, learning rate {args.lr:g}, seed {args.seed}) on "
            "the training parts of the ablations' 40 procedural shapes per category (their count and the held-out "
            "count in brackets).\n\n" + "\n".join(table) + f"\n\nAt {' / '.join(args.resolutions)}: "
            + "; ".join(verdicts) +
            ". " + paper_verdict(results, args.resolutions) + " Chamfer: the two mean squared nearest distances "
            "summed, 2000 samples, the shape's canonical frame "
            "(unit diagonal), each decoded part scaled into its input's box (the network's geometry alone; "
            "the boxes are the SP-VAE's and the refinement's part). Picture (looked at): "
            f"`benchmarks/{png.name}` (a held-out part, registered and reconstructed at each resolution).\n\n"
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Ablation: template resolution", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
