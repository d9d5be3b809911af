"""Where generated shapes lose to real ones: the set metrics of each stage between the data and a sample.

For chairs and tables at a schedule (the data and models of ``generation_quality.py``, cached under
``--root``), each row is a set of as many shapes as the training split, against the same held-out
reference (procedural shapes from seeds no training set uses), Chamfer distance, 2048 points:

1. **inputs**: the training shapes' own meshes (what the data is; the floor of 1-NNA for sets of these
   sizes, 0.5 only for large equal sets);
2. **registered**: their parts as the template registered onto them (the dataset's vertices: what the
   features describe);
3. **decoded posteriors**: the model's decodes of the training shapes' SP-VAE posterior means (what the
   networks reconstruct);
4. **prior samples**: decodes of latents from N(0, I), two seeds (what generation makes);
5. **a Gaussian fitted to the posterior means**: one ex-post density estimate, sampled (a sampler near
   the data's latents instead of the prior).

A step between two rows is what that stage costs. Writes the section "Quality ladder" of RESULTS.md.
Run: ``.venv/bin/python benchmarks/quality_ladder.py [--schedule demo] [--root /tmp/sdm_quality]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import generation_quality as gq
import numpy as np
from ablation_common import cloud
from refine_solvers import write_section

KEYS = ("mmd_cd", "cov_cd", "1nna_cd")


def ladder(category: str, schedule: str, root: Path, points: int) -> list[tuple[str, int, dict]]:
    import torch
    import trimesh

    from sdm_core.datasets.procedural_shapes import make_shape
    from sdm_core.metrics import evaluate_sets
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate

    ds = gq.data_of(root, category, schedule)
    model = train_separate(ds, root / "models" / category / schedule, gq.schedule_of(schedule), resume=True,
                           progress=True, workers=2)
    net = SDMNet.load(model)
    reference, _ = gq.reference_clouds(category, 64, points)
    ids = list(ds.train.ids)
    n = len(ids)
    arrays = [ds.arrays(i) for i in ids]

    def clouds_of(meshes_per_shape):
        return [cloud(meshes, points, 100 + k) for k, meshes in enumerate(meshes_per_shape)]

    def decoded(z):
        return clouds_of([[m for _, _, m in s.parts] for s in net.decode(z) if s.status == "ok"])

    sets = [("inputs", clouds_of([[p.mesh for p in make_shape(category, int(i.rsplit("_", 1)[1])).shape.parts]
                                  for i in ids])),
            ("registered", clouds_of([[trimesh.Trimesh(v, net.template.faces, process=False) for v in a["vertices"]]
                                      for a in arrays]))]
    mu = net.encode_arrays(arrays)
    sets.append(("decoded posterior means", decoded(mu)))
    for seed in (0, 1):
        sets.append((f"prior N(0, I), seed {seed}", decoded(torch.randn(n, net.latent_dim,
                                                                        generator=torch.Generator().manual_seed(seed)))))
    means = mu.numpy().astype(np.float64)
    cov = np.cov(means.T) + 1e-6 * np.eye(means.shape[1])
    z = np.random.default_rng(0).multivariate_normal(means.mean(axis=0), cov, size=n)
    sets.append(("Gaussian fitted to the posterior means", decoded(torch.as_tensor(z, dtype=torch.float32))))
    rows = []
    for name, clouds in sets:
        metrics = evaluate_sets(clouds, reference, emd="none", points=points)
        rows.append((name, len(clouds), {k: metrics[k] for k in KEYS}))
        print(category, name, len(clouds), {k: round(metrics[k], 3) for k in KEYS}, flush=True)
    norms = np.linalg.norm(means, axis=1)
    rows.append(("(posterior means' norm, median; a prior sample's is about sqrt(latent))", n,
                 {"norm": float(np.median(norms)), "prior": float(np.sqrt(means.shape[1]))}))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(gq.ROOT), help="data and models (cached; generation_quality.py's)")
    parser.add_argument("--schedule", default="demo", choices=["demo", "bench"])
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--no-write", action="store_true", help="print, do not write RESULTS.md")
    args = parser.parse_args(argv)
    started = time.time()
    lines = ["| category | set | shapes | MMD-CD | COV-CD | 1-NNA-CD |", "|---|---|---:|---:|---:|---:|"]
    notes = []
    for category in ("chair", "table"):
        for name, count, m in ladder(category, args.schedule, Path(args.root), args.points):
            if "norm" in m:
                notes.append(f"{category}: the posterior means' median norm is {m['norm']:.2f}; a prior sample's is "
                             f"about {m['prior']:.2f}.")
                continue
            lines.append(f"| {category} | {name} | {count} | {m['mmd_cd']:.4f} | {m['cov_cd']:.3f} | "
                         f"{m['1nna_cd']:.3f} |")
    body = (f"`benchmarks/quality_ladder.py`, {time.strftime('%Y-%m-%d')}, schedule `{args.schedule}`, against 64 "
            f"held-out reference shapes, {args.points} points, unit sphere; every set has as many shapes as the "
            f"training split (so the rows compare; 1-NNA of unequal sets is not centred at 0.5). Wall time "
            f"{time.time() - started:.0f} s.\n\n" + "\n".join(lines) + "\n\n" + " ".join(notes))
    if not args.no_write:
        write_section("Quality ladder", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
