"""Generation quality: what the models generate and reconstruct, against a reference never trained on.

For chairs and tables, at the ``demo`` schedule (the demo's data: 40 procedural shapes, 30 trained on,
10 held out) and at the ``bench`` schedule (:data:`sdm_core.nets.training.BENCH`: more shapes, longer
training, about an hour for both categories on 2 CPU cores):

- **reference**: `--reference` procedural shapes from seeds that no training set uses (100000 on), the
  input meshes themselves (nothing registered): the set generated shapes are compared with;
- **samplers** (`--samplers`): each model generates `--shapes` shapes from one latent seed twice, with
  latents from N(0, I) (``prior``, the paper's) and from the training shapes' aggregate posterior
  (``posterior``, :meth:`sdm_core.nets.model.SDMNet.sample_latents`); every figure below but the held-out
  one is given for each;
- **structural validity**: the share of the generated shapes that decode and whose part set and
  relations break none of the category's rules (:func:`sdm_core.support.validity.structure_violations`);
- **exact held-out part sets**: the share of the held-out shapes of the data that come back from
  encode and decode with exactly their parts (slot by slot);
- **set metrics** against the reference (2048 points, unit sphere): MMD, COV and 1-NNA with the Chamfer
  distance, JSD (:func:`sdm_core.metrics.evaluate_sets`);
- **distance to the training shapes**: the mean Chamfer distance from each generated shape to its
  nearest training shape, beside the same for the reference shapes (new data from the same source):
  a generator that copies its training shapes scores far below the reference's figure;
- **noise and causes**: 1-NNA and COV averaged over three latent seeds (`--seed` and the next two; one
  seed decides 1-NNA to about +-0.04); 1-NNA of the part boxes alone (every part of the generated and the
  reference shapes replaced by its bounding box: the layout without the part geometry); and 1-NNA of
  training shapes encoded and decoded, beside their input meshes (what the decoding reaches with the
  right latents);
- **shapes that stand** (:func:`sdm_core.metrics.physical_stability`) and the largest constraint
  violation after refinement;
- **the yardstick**: `--shapes` new procedural shapes (seeds 200000 on) against the same reference,
  through the same metric code: what a generator indistinguishable from the data scores here;
- a contact sheet per category and schedule, ``benchmarks/generation_quality_<category>_<schedule>.png``:
  the first 16 generated shapes, then reference shapes for comparison (``..._posterior.png`` for the
  posterior sampler).

Data and models are cached under ``--root`` (the demo-schedule data is the ablations' and the demo's);
a re-run measures again without training. Writes the section "Generation quality" of RESULTS.md. Run:
    .venv/bin/python benchmarks/generation_quality.py [--schedules demo bench] [--categories chair table]
        [--bench-shapes N]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from ablation_common import PLURAL, cloud, data_clouds, shape_clouds
from refine_solvers import write_section

from sdm_core.datasets import load, prepare, procedural_sources
from sdm_core.datasets.preparation import PrepareConfig
from sdm_core.io.preview import render_meshes_png
from sdm_core.metrics import evaluate_sets, physical_stability

HERE = Path(__file__).parent
ROOT = Path("/tmp/sdm_quality")
REFERENCE_SEED = 100_000
YARDSTICK_SEED = 200_000
TARGETS = {"bench": {"validity": 0.98, "exact_parts": 0.9, "1nna_cd": 0.70, "cov_cd": 0.5},
           "demo": {"validity": 0.95}}


def schedule_of(name: str):
    from sdm_core.nets.training import BENCH, DEMO

    return {"demo": DEMO, "bench": BENCH}[name]


def bench_shapes(args) -> int:
    """How many shapes the ``bench`` data has: ``--bench-shapes``, by default ``BENCH_SHAPES``."""
    from sdm_core.nets.training import BENCH_SHAPES

    return getattr(args, "bench_shapes", None) or BENCH_SHAPES


def run_name(schedule: str, args) -> str:
    """The model folder and picture suffix of a schedule: ``bench_<n>`` for bench data of another size."""
    from sdm_core.nets.training import BENCH_SHAPES

    n = bench_shapes(args)
    name = schedule if schedule == "demo" or n == BENCH_SHAPES else f"{schedule}_{n}"
    steps = getattr(args, "partvae_steps", None)
    return name if steps is None or steps == schedule_of(schedule).partvae_steps else f"{name}_pv{steps}"


def data_of(root: Path, category: str, schedule: str, args=None):
    """The schedule's prepared data: 40 shapes for ``demo`` (the demo's), :func:`bench_shapes` for ``bench``."""
    n = 40 if schedule == "demo" else bench_shapes(args)
    folder = root / f"{category}_{n}"
    if not (folder / "manifest.json").exists():
        # a smaller set is a prefix of this one (seeds 0 on): its prepared shapes seed the cache
        # (each record carries its cache key, so prepare checks them and takes them)
        sizes = {int(p.name[len(category) + 1:]): p for p in root.glob(f"{category}_*")
                 if p.name[len(category) + 1:].isdigit() and (p / "shapes").is_dir()}
        smaller = [k for k in sizes if k < n]
        if smaller and not (folder / "shapes").exists():
            shutil.copytree(sizes[max(smaller)] / "shapes", folder / "shapes")
        prepare(procedural_sources(category, n, seed=0), folder, config=PrepareConfig(resolution="4.8k"), workers=2)
    return load(folder)


def reference_clouds(category: str, count: int, points: int) -> tuple[list, list]:
    """`count` procedural shapes from seeds no training set uses, as clouds and as meshes (for the sheet)."""
    from sdm_core.datasets.procedural_shapes import make_shape

    meshes = [[p.mesh for p in make_shape(category, REFERENCE_SEED + k).shape.parts] for k in range(count)]
    return [cloud(m, points, 10_000 + k) for k, m in enumerate(meshes)], meshes


def measure(category: str, schedule: str, args) -> list:
    """One result per sampler of `args.samplers` (the model, its held-out reconstructions and the
    reference are shared)."""
    from sdm_core.nets.evaluation import reconstruction_errors
    from sdm_core.nets.model import POSTERIOR_FILE, SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.support.depth import edge_depths
    from sdm_core.support.validity import structure_violations

    t = time.perf_counter()
    dataset = data_of(Path(args.root), category, schedule, args)
    prepare_s = time.perf_counter() - t
    t = time.perf_counter()
    config = schedule_of(schedule)
    if getattr(args, "partvae_steps", None) is not None:
        config = replace(config, partvae_steps=args.partvae_steps)
    model = train_separate(dataset, Path(args.root) / "models" / category / run_name(schedule, args), config,
                           resume=True, progress=True, workers=2)
    train_s = time.perf_counter() - t
    net = SDMNet.load(model)
    if not (model / POSTERIOR_FILE).is_file() or not net.latent_calibration("prior"):
        net.write_posterior(dataset)  # a model cached from before the posterior file or its part latents
    if "support_depths" not in net.doc:  # a model cached from before the depth ranges
        net.write_support_depths(dataset)
    reference, reference_meshes = reference_clouds(category, args.reference, args.points)
    train = data_clouds(dataset, args.points)[:len(dataset.train)]
    # how near new data lies to the training shapes: the yardstick of the generated shapes' distance
    novelty = evaluate_sets(train, reference, emd="none", points=args.points, seed=args.seed)["mmd_cd"]
    reference_boxes = [cloud(part_boxes(m), args.points, 10_000 + k) for k, m in enumerate(reference_meshes)]
    # what the decoding reaches with the right latents: training shapes (as many as are generated) encoded and
    # decoded, against the reference, beside the same training shapes' input meshes
    few = list(dataset.train.ids)[:args.shapes]
    mu, _ = net.posterior_of_arrays([dataset.arrays(i) for i in few])
    recon = evaluate_sets(shape_clouds(net.decode(mu), args.points), reference, emd="none", points=args.points,
                          seed=args.seed)
    train_vs_reference = evaluate_sets(train[:args.shapes], reference, emd="none", points=args.points,
                                       seed=args.seed)["1nna_cd"]
    rows = reconstruction_errors(net, dataset, split="test")
    exact = [r for r in rows if r["status"] == "ok" and r["parts_in"] == r["parts_out"]]
    results = []
    for sampler in args.samplers:
        t = time.perf_counter()
        shapes = net.generate(args.shapes, seed=args.seed, sampler=sampler)
        generate_s = time.perf_counter() - t
        # the decoded part latents' spread against the training parts' (what the calibration undoes), and the
        # same draws decoded as the paper decodes them
        spread = float(np.mean([np.mean(1.0 / scale) for scale, _ in net.latent_calibration(sampler).values()]))
        plain = [s for s in net.generate(args.shapes, seed=args.seed, sampler=sampler, calibrate=False) if s.status == "ok"]
        paper = evaluate_sets(shape_clouds(plain, args.points), reference, emd="none", points=args.points, seed=args.seed)
        # one latent seed decides 1-NNA to about +-0.04 (128 classifications): the mean over three seeds beside it
        seeds = [evaluate_sets(shape_clouds(net.generate(args.shapes, seed=seed, sampler=sampler), args.points),
                               reference, emd="none", points=args.points, seed=args.seed) for seed in latent_seeds(args)[1:]]
        ok = [s for s in shapes if s.status == "ok"]
        # the layout alone: every part replaced by its bounding box, in the generated and the reference shapes
        boxes = evaluate_sets([cloud(part_boxes([m for _, _, m in s.parts]), args.points, 100 + k) for k, s in enumerate(ok)],
                              reference_boxes, emd="none", points=args.points, seed=args.seed)
        violations = [structure_violations(s.layout, net.spec) for s in ok]
        valid = [s for s, v in zip(ok, violations) if not v]
        refined = [s for s in ok if s.refinement is not None and s.refinement.layout is not None]
        stand = [physical_stability(s.layout, s.parts)["stable"] for s in ok]
        # a part reaching more than half its size through its supporter: no training shape has one
        sunk = [any(depth > 1.0 for _, depth in edge_depths(s.layout)) for s in ok]
        clouds = shape_clouds(ok, args.points)
        metrics = evaluate_sets(clouds, reference, emd="none", points=args.points, seed=args.seed)
        nearest = evaluate_sets(train, clouds, emd="none", points=args.points, seed=args.seed)["mmd_cd"]
        panels = [[m for _, _, m in s.parts] for s in ok[:16]]
        titles = [f"generated {k}" + ("" if not v else f" (invalid: {v[0][:40]})")
                  for k, v in enumerate(violations[:16])]
        panels += reference_meshes[:8]
        titles += [f"reference {k}" for k in range(min(8, len(reference_meshes)))]
        suffix = "" if sampler == "prior" else f"_{sampler}"
        png = render_meshes_png(panels, HERE / f"generation_quality_{category}_{run_name(schedule, args)}{suffix}.png",
                                titles=titles, columns=8)
        first_broken = next((v for v in violations if v), None)
        results.append({
            "category": category, "schedule": schedule, "sampler": sampler, "train_shapes": len(dataset.train),
            "held_out": len(dataset.test), "generated": len(shapes), "decoded": len(ok),
            "validity": len(valid) / len(shapes), "first_violation": first_broken[0] if first_broken else None,
            "exact_parts": len(exact) / len(rows) if rows else float("nan"),
            "stand": float(np.mean(stand)) if stand else float("nan"),
            "sunk": float(np.mean(sunk)) if sunk else float("nan"),
            "without_depths": sum(bool(s.message) for s in ok) / len(shapes),
            "violation_after": max((s.refinement.max_violation_after for s in refined), default=float("nan")),
            "refined": len(refined), **{k: metrics[k] for k in ("mmd_cd", "cov_cd", "1nna_cd", "jsd")},
            "nearest_train": nearest, "nearest_train_reference": novelty, "spread": spread,
            "uncalibrated": {k: paper[k] for k in ("mmd_cd", "cov_cd", "1nna_cd", "jsd")},
            "latent_seeds": latent_seeds(args), "seeds_1nna": float(np.mean([metrics["1nna_cd"]] + [m["1nna_cd"] for m in seeds])),
            "seeds_cov": float(np.mean([metrics["cov_cd"]] + [m["cov_cd"] for m in seeds])),
            "boxes_1nna": boxes["1nna_cd"], "recon_1nna": recon["1nna_cd"], "train_1nna": train_vs_reference,
            "seconds": {"prepare": prepare_s, "train": train_s, "generate": generate_s}, "png": png.name,
        })
    return results


def latent_seeds(args) -> list:
    """The latent seeds of the three-seed mean: ``--seed`` and the next two."""
    return [args.seed, args.seed + 1, args.seed + 2]


def part_boxes(meshes) -> list:
    """Each mesh's axis-aligned bounding box as a mesh (the layout without the part geometry)."""
    import trimesh

    return [trimesh.creation.box(bounds=m.bounds) for m in meshes]


def yardstick(category: str, args) -> dict:
    """New data against the reference: `args.shapes` procedural shapes from seeds no other set uses
    (200000 on), through the same metric code. What a generator indistinguishable from the data scores
    with this many shapes against this reference."""
    from sdm_core.datasets.procedural_shapes import make_shape

    reference, _ = reference_clouds(category, args.reference, args.points)
    fresh = [cloud([p.mesh for p in make_shape(category, YARDSTICK_SEED + k).shape.parts], args.points, 20_000 + k)
             for k in range(args.shapes)]
    metrics = evaluate_sets(fresh, reference, emd="none", points=args.points, seed=args.seed)
    return {"category": category, **{k: metrics[k] for k in ("mmd_cd", "cov_cd", "1nna_cd", "jsd")}}


def closing_line(results: list, started: float) -> str:
    """The sentence that ends a section: the pictures, looked at, and the run's peak memory and time."""
    return ("Pictures (looked at): " + ", ".join(f"`benchmarks/{r['png']}`" for r in results)
            + f". Peak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB; total "
            f"{time.time() - started:.0f} s.\n")


def _verdict(value: float, key: str, schedule: str) -> str:
    target = TARGETS.get(schedule, {}).get(key)
    if target is None:
        return ""
    met = value <= target if key == "1nna_cd" else value >= target
    return f" ({'met' if met else 'not met'}: {'<=' if key == '1nna_cd' else '>='} {target:g})"


def table(results: list) -> list:
    head = "| | " + " | ".join(f"{PLURAL[r['category']]}, {r['schedule']}, {r['sampler']}" for r in results) + " |"
    rows = [head, "|---|" + "---:|" * len(results)]

    def row(label, fmt, key):
        cells = [format(r[key], fmt) + _verdict(r[key], key, r["schedule"]) for r in results]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")

    rows.append("| shapes trained on / held out | " + " | ".join(f"{r['train_shapes']} / {r['held_out']}"
                                                               for r in results) + " |")
    rows.append("| generated / decoded / refined | " + " | ".join(f"{r['generated']} / {r['decoded']} / {r['refined']}"
                                                                for r in results) + " |")
    row("structural validity (share of generated)", ".3f", "validity")
    row("held-out shapes with exactly their parts", ".2f", "exact_parts")
    row("MMD-CD against the reference", ".5f", "mmd_cd")
    row("COV-CD", ".3f", "cov_cd")
    row("1-NNA-CD (0.5 ideal)", ".3f", "1nna_cd")
    row("JSD", ".4f", "jsd")
    seeds = ", ".join(str(k) for k in results[0]["latent_seeds"])
    rows.append(f"| 1-NNA-CD / COV-CD, mean over latent seeds {seeds} | " + " | ".join(
        f"{r['seeds_1nna']:.3f} / {r['seeds_cov']:.3f}" for r in results) + " |")
    row("1-NNA-CD of the part boxes alone (each part, generated and reference, replaced by its bounding box)", ".3f",
        "boxes_1nna")
    rows.append("| 1-NNA-CD of training shapes encoded and decoded / of their input meshes (the floor with the right "
                "latents) | " + " | ".join(f"{r['recon_1nna']:.3f} / {r['train_1nna']:.3f}" for r in results) + " |")
    rows.append("| mean CD to the nearest training shape: generated / reference | " + " | ".join(
        f"{r['nearest_train']:.5f} / {r['nearest_train_reference']:.5f}" for r in results) + " |")
    rows.append("| decoded part latents' spread, share of the training parts' (before the calibration) | " + " | ".join(
        f"{r['spread']:.2f}" for r in results) + " |")
    for key, label in (("cov_cd", "COV-CD"), ("1nna_cd", "1-NNA-CD"), ("jsd", "JSD")):
        rows.append(f"| {label} of the same draws decoded as the paper (uncalibrated) | " + " | ".join(
            f"{r['uncalibrated'][key]:.4f}" if key == "jsd" else f"{r['uncalibrated'][key]:.3f}" for r in results) + " |")
    row("shapes that stand", ".0%", "stand")
    row("shapes with a part sunk more than half its size into its supporter", ".0%", "sunk")
    row("shapes refined without the training depth ranges (they collapse a part or admit no solution)", ".0%",
        "without_depths")
    row("largest violation after refinement", ".2g", "violation_after")
    rows.append("| seconds: prepare / train / generate | " + " | ".join(
        f"{r['seconds']['prepare']:.0f} / {r['seconds']['train']:.0f} / {r['seconds']['generate']:.1f}"
        for r in results) + " |")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(ROOT), help="data and models (cached)")
    parser.add_argument("--categories", nargs="+", default=["chair", "table"], choices=["chair", "table"])
    parser.add_argument("--schedules", nargs="+", default=["demo", "bench"], choices=["demo", "bench"])
    parser.add_argument("--shapes", type=int, default=64, help="generated shapes per model")
    parser.add_argument("--reference", type=int, default=64, help="reference shapes per category")
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--seed", type=int, default=7, help="seed of the latents")
    parser.add_argument("--samplers", nargs="+", default=["prior", "posterior"], choices=["prior", "posterior"],
                        help="where the generated latents come from (SDMNet.sample_latents)")
    parser.add_argument("--bench-shapes", type=int, default=None,
                        help="shapes of the bench data (default BENCH_SHAPES); another size trains models of its own")
    parser.add_argument("--no-write", action="store_true", help="print, do not write RESULTS.md")
    args = parser.parse_args(argv)
    started = time.time()
    results = []
    for schedule in args.schedules:
        for category in args.categories:
            results += measure(category, schedule, args)
            print(results[-len(args.samplers):], flush=True)
    sticks = [yardstick(category, args) for category in args.categories]
    stick_rows = ["| new data, against the reference | MMD-CD | COV-CD | 1-NNA-CD | JSD |", "|---|---:|---:|---:|---:|"]
    stick_rows += [f"| {PLURAL[y['category']]} | {y['mmd_cd']:.5f} | {y['cov_cd']:.3f} | {y['1nna_cd']:.3f} | {y['jsd']:.4f} |"
                   for y in sticks]
    broken = [f"{PLURAL[r['category']]} ({r['schedule']}, {r['sampler']}): \"{r['first_violation']}\"" for r in results
              if r["first_violation"]]
    from sdm_core.nets.training import BENCH

    body = (f"`benchmarks/generation_quality.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, 4.8K. Per category and "
            f"schedule: the model trained on the schedule's data (demo: the demo's 40 procedural shapes; bench: "
            f"`BENCH` = {BENCH.partvae_steps} PartVAE / {BENCH.spvae_steps} SP-VAE steps, batches of "
            f"{BENCH.batch_size}), {args.shapes} shapes generated per sampler (latent seed {args.seed}; `prior`: N(0, I), the paper's; "
            f"`posterior`: the training shapes' aggregate posterior; the decoded part latents calibrated to the training parts' moments, `SDMNet.latent_calibration`; valid decoding, refined under `contact` with the training shapes' depth ranges), and a reference of {args.reference} procedural shapes from seeds {REFERENCE_SEED} on "
            f"(never trained on; their input meshes); {args.points} points, unit sphere.\n\n"
            + "\n".join(table(results)) + "\n\n"
            + f"The yardstick: {args.shapes} new procedural shapes (seeds {YARDSTICK_SEED} on) against the same reference, "
            "through the same metric code (what a generator indistinguishable from the data scores here):\n\n"
            + "\n".join(stick_rows) + "\n\n"
            + ("First rule broken, where any: " + "; ".join(broken) + ". " if broken else "")
            + closing_line(results, started))
    if not args.no_write:
        write_section("Generation quality", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
