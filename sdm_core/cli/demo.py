"""`sdm demo`: the whole method on the embedded procedural data, in about six minutes on two cores.

Stages (each prints its time; the long ones show progress bars):

1. layouts: procedural chair and table layouts, clean and perturbed as a generator would emit them,
   written as sdm-layout files, the perturbed ones refined exactly (``layouts/``, ``refined/``,
   ``layouts.png``, ``refinement.png``);
2. data: ``--shapes`` procedural shapes of ``--category`` prepared at ``--resolution`` (analysis,
   registration, features; ``data/``, cached: a re-run reuses it);
3. training: the ``demo`` schedule, separate training (``model/``; a re-run resumes or skips);
4. generation: 8 shapes from the prior and an interpolation between two held-out shapes, refined and
   exported as shape folders (``generated/``, ``interpolation/``);
5. evaluation: every held-out shape encoded, decoded and compared with its input by the Chamfer
   distance, with the constraint violations before and after refinement (``reconstruction.png``).

``index.png`` is the contact sheet (generated shapes, the interpolation, held-out inputs beside their
reconstructions) and ``summary.json`` holds the figures. ``--layouts-only`` runs stage 1 alone.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
from pathlib import Path

from ..datasets import CHAIR_VARIANTS, TABLE_VARIANTS, make_chair_layout, make_table_layout, perturb
from ..io import atomic_write_text, read_layout, write_layout
from ..io.preview import render_layouts_png
from . import _args
from ._summary import summarize_layout


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the whole method on procedural data (writes under demo_out/)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", default="demo_out", help="output folder (default demo_out)")
    p.add_argument("--seed", type=_args.seed, default=0, help="first seed (default 0)")
    p.add_argument("--category", default="chair", help="procedural category to learn (default chair)")
    p.add_argument("--shapes", type=int, default=40, help="procedural shapes to prepare (default 40)")
    p.add_argument("--resolution", default="4.8k", help="template resolution (default 4.8k)")
    p.add_argument("--workers", type=int, default=2, help="processes for the preparation and the PartVAEs (default 2)")
    p.add_argument("--partvae-steps", type=int, default=None, help="override the demo schedule's PartVAE steps")
    p.add_argument("--spvae-steps", type=int, default=None, help="override the demo schedule's SP-VAE steps")
    p.add_argument("--quick", action="store_true", help="a coarse, fast registration (for smoke tests)")
    p.add_argument("--layouts-only", action="store_true", help="stage 1 only: layouts and their refinement")
    p.add_argument("--no-png", action="store_true", help="skip the PNG sheets")
    p.set_defaults(run=run)


def _stage(k: int, total: int, text: str, started: float) -> None:
    print(f"\n[{k}/{total}] {text}  (t = {time.perf_counter() - started:.0f} s)", flush=True)


def run(args) -> int:
    from ..exceptions import InvalidInputError

    if args.shapes < 4:
        raise InvalidInputError(f"--shapes must be >= 4 (a training and a held-out split); got {args.shapes}")
    started = time.perf_counter()
    total = 1 if args.layouts_only else 5
    _stage(1, total, "layouts and their exact refinement", started)
    layout_figures = _layouts(args)
    if args.layouts_only:
        return 0
    out = Path(args.out)
    timings = {"layouts": time.perf_counter() - started}

    _stage(2, total, f"preparing {args.shapes} procedural {args.category} shapes at {args.resolution}", started)
    from ..datasets import load, prepare, procedural_sources
    from ..datasets.preparation import PrepareConfig

    config = PrepareConfig(resolution=args.resolution)
    if args.quick:
        config = replace(config, registration=replace(config.registration, iterations=2, stiffness=(10.0, 1.0),
                         fine_stiffness=(), samples=3000, quality_points=500))
    t = time.perf_counter()
    report = prepare(procedural_sources(args.category, args.shapes, seed=args.seed), out / "data", config=config,
                     workers=args.workers, preview=not args.no_png)
    print(report.summary())
    dataset = load(out / "data")
    timings["prepare"] = time.perf_counter() - t

    _stage(3, total, f"training ({len(dataset.train)} shapes; held out: {len(dataset.test)})", started)
    from ..nets.model import SDMNet
    from ..nets.separate import train_separate
    from ..nets.training import DEMO

    schedule = replace(DEMO, seed=args.seed)
    for name in ("partvae_steps", "spvae_steps"):
        if getattr(args, name) is not None:
            schedule = replace(schedule, **{name: getattr(args, name)})
    t = time.perf_counter()
    train_separate(dataset, out / "model", schedule, resume=True, progress=True, workers=args.workers)
    net = SDMNet.load(out / "model")
    timings["train"] = time.perf_counter() - t

    _stage(4, total, "generating 8 shapes and an interpolation", started)
    t = time.perf_counter()
    generated = export_shapes(net.generate(8, seed=args.seed), out / "generated", "shape")
    ends = [dataset.arrays(i) for i in dataset.test.ids[:2]] if len(dataset.test) >= 2 else \
        [dataset.arrays(i) for i in dataset.train.ids[:2]]
    z = net.encode_arrays(ends)
    lerp = export_shapes(net.interpolate(z[0], z[1], 8), out / "interpolation", "step")
    timings["generate"] = time.perf_counter() - t

    _stage(5, total, "reconstructing the held-out shapes", started)
    from ..nets.evaluation import reconstruction_errors, summarize_reconstruction

    t = time.perf_counter()
    split = "test" if len(dataset.test) else "train"
    rows = reconstruction_errors(net, dataset, split=split)
    figures = summarize_reconstruction(rows)
    timings["evaluate"] = time.perf_counter() - t

    if not args.no_png:
        contact_sheets(out, dataset, net, generated, lerp, split)
    timings["total"] = time.perf_counter() - started
    summary = {
        "category": args.category, "resolution": args.resolution, "seed": args.seed,
        "prepared": report.n_ok, "failed": report.failed, "train_shapes": len(dataset.train),
        "held_out_shapes": len(dataset.test), "schedule": asdict(schedule),
        "reconstruction": {"split": split, **figures, "per_shape": rows},
        "generated": [describe_shape(name, shape, net.spec) for name, shape in generated],
        "interpolation": [describe_shape(name, shape, net.spec) for name, shape in lerp],
        "layouts": layout_figures, "seconds": {k: round(v, 1) for k, v in timings.items()},
    }
    valid = sum(g["status"] == "ok" and not g["violations"] for g in summary["generated"])
    summary["validity"] = {"valid": valid, "generated": len(generated),
                           "share": valid / len(generated) if generated else None}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    _print_summary(summary, out)
    return 0


def _layouts(args) -> dict:
    out = Path(args.out) / "layouts"
    layouts, names = [], []
    for k, (base, arms, stretchers) in enumerate(CHAIR_VARIANTS):
        layouts.append(make_chair_layout(args.seed + k, base=base, arms=arms, stretchers=stretchers))
        names.append(f"chair_{k:02d}")
    for k, (base, shelf, stretchers) in enumerate(TABLE_VARIANTS):
        layouts.append(make_table_layout(args.seed + k, base=base, shelf=shelf, stretchers=stretchers))
        names.append(f"table_{k:02d}")
    written = []
    for name, layout in zip(names, layouts):
        for suffix, item in (("", layout), ("_perturbed", perturb(layout, args.seed))):
            path = write_layout(item, out / f"{name}{suffix}.json")
            read_layout(path)  # every file is read back and validated
            written.append((path, item))
    print(f"wrote {len(written)} sdm-layout files to {out}/ ({len(layouts)} structural variants, each clean "
          "and perturbed)")
    print(f"example ({names[4]}):")
    print(summarize_layout(layouts[4]))
    from ..refine import refine

    refined_dir = Path(args.out) / "refined"
    pairs, titles, results = [], [], []
    for path, item in written:
        if "perturbed" not in item.extra:
            continue
        result = refine(item)
        results.append(result)
        out_path = refined_dir / path.name.replace("_perturbed", "_refined")
        if result.layout is not None:
            doc = result.layout.replace(extra={**result.layout.extra, "refinement": result.report()})
            write_layout(doc, out_path)
        if len(pairs) < 8 and result.layout is not None:
            pairs += [item, result.layout]
            titles += [f"{path.stem} (input)", "refined"]
    optimal = sum(r.status.value == "optimal" for r in results)
    worst_before = max(r.max_violation_before for r in results)
    worst_after = max(r.max_violation_after for r in results if r.layout is not None)
    print(f"refined {len(results)} perturbed layouts into {refined_dir}/: {optimal} optimal, largest violation "
          f"{worst_before:.3g} -> {worst_after:.2g}, {sum(r.total_time for r in results) * 1e3:.0f} ms in all")
    if not args.no_png:
        sheet = render_layouts_png(layouts, Path(args.out) / "layouts.png")
        before_after = render_layouts_png(pairs, Path(args.out) / "refinement.png", titles=titles, columns=4)
        print(f"wrote {sheet} and {before_after}")
    return {"refined": len(results), "optimal": optimal, "max_violation_before": worst_before,
            "max_violation_after": worst_after}


def export_shapes(shapes, folder: Path, prefix: str) -> list:
    from ..io.shape_folder import write_shape_folder

    named = []
    for k, shape in enumerate(shapes):
        name = f"{prefix}_{k:02d}"
        if shape.status == "ok":
            write_shape_folder(folder / name, shape.layout, shape.parts, refinement=shape.refinement, preview=True)
        named.append((name, shape))
    return named


def describe_shape(name: str, shape, spec=None) -> dict:
    row = {"name": name, "status": shape.status.value, "message": shape.message}
    if shape.status == "ok":
        row["parts"] = [n for n, _, _ in shape.parts]
        if spec is not None:  # by the category's rules (sdm_core.support.validity)
            from ..support.validity import structure_violations

            row["violations"] = structure_violations(shape.layout, spec)
        if shape.refinement is not None:
            r = shape.refinement
            row.update(refinement=r.status.value, violation_before=r.max_violation_before,
                       violation_after=r.max_violation_after if r.layout is not None else None)
    return row


def contact_sheets(out: Path, dataset, net, generated, lerp, split: str) -> None:
    from ..io.preview import render_meshes_png

    panels, titles = [], []
    for name, shape in generated + lerp:
        if shape.status == "ok":
            panels.append([m for _, _, m in shape.parts])
            status = shape.refinement.status.value if shape.refinement is not None else "not refined"
            titles.append(f"{name} ({status})" if name.startswith("shape") else f"interpolation {name[-2:]}")
    ids = list(getattr(dataset, split).ids)[:4]
    decoded = net.decode(net.encode_arrays([dataset.arrays(i) for i in ids]))
    pairs, pair_titles = [], []
    for sid, shape in zip(ids, decoded):
        pairs.append([p.mesh for p in dataset.source_shape(sid).parts])
        pair_titles.append(f"{sid} (held out)")
        if shape.status == "ok":
            pairs.append([m for _, _, m in shape.parts])
            pair_titles.append("reconstruction")
        else:
            pairs.pop()
            pair_titles.pop()
    if pairs:
        render_meshes_png(pairs, out / "reconstruction.png", titles=pair_titles, columns=4)
    if panels or pairs:
        render_meshes_png(panels + pairs, out / "index.png", titles=titles + pair_titles, columns=8)


def _print_summary(summary: dict, out: Path) -> None:
    rec = summary["reconstruction"]
    gen = [g for g in summary["generated"] if g["status"] == "ok"]
    valid = sum(not g.get("violations") for g in gen)
    print(f"\ngenerated {len(gen)} of {len(summary['generated'])} shapes into {out / 'generated'}/ ({valid} with a "
          f"structure valid by the category's rules), interpolation in {out / 'interpolation'}/")
    if rec["chamfer"]:
        print(f"held-out reconstruction ({rec['decoded']} of {rec['shapes']} decoded, {rec['same_parts']} with the "
              f"input's parts): Chamfer median {rec['chamfer']['median']:.3g} (registration floor "
              f"{rec['registration_chamfer']['median']:.3g})")
    for key, rows in (("generated", gen), ("held-out", [r for r in rec["per_shape"] if r["status"] == "ok"])):
        before = [r["violation_before"] for r in rows if r.get("violation_before") is not None]
        after = [r["violation_after"] for r in rows if r.get("violation_after") is not None]
        if before:
            print(f"{key}: largest constraint violation before refinement {max(before):.3g}, after "
                  f"{max(after) if after else float('nan'):.2g} ({len(after)} of {len(before)} refined)")
    print(f"wrote {out / 'index.png'} and {out / 'summary.json'} in {summary['seconds']['total']:.0f} s")
