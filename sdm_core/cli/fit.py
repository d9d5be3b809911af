"""`sdm fit SRC -o MODEL_DIR`: from meshes to a trained model in one command.

SRC is PartNet's ``data_v0`` folder (imported first, into ``MODEL_DIR/shapes``), a folder with one
sub-folder of part meshes per shape, or a built-in category name with ``--procedural N``. Then the
shapes are prepared (``MODEL_DIR/data``: analysis, registration, features; slots from the data), the
PartVAEs and the SP-VAE trained (the model files at ``MODEL_DIR``, so ``sdm generate MODEL_DIR`` works),
shapes generated (``MODEL_DIR/generated``) and the held-out shapes reconstructed. Every stage resumes
where a re-run finds it (import and preparation are cached, training continues from its checkpoints).
It ends with a summary (``MODEL_DIR/fit_summary.json``): shapes used and refused with the reasons, the
time per stage, the held-out reconstruction error, and the contact sheets ``reconstruction.png`` (held
out inputs beside their reconstructions) and ``index.png`` (generated shapes, then those pairs).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
from pathlib import Path

from ..datasets.preparation import PrepareConfig
from ..datasets.slots import SLOT_POLICIES
from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("fit", help="meshes to a trained model: import or prepare, train, generate, evaluate",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("input", help="PartNet data_v0 folder, a folder of part folders, or a category with --procedural")
    p.add_argument("-o", "--output", required=True, help="model folder to write (re-runs resume)")
    _args.add_category(p, "the shapes")
    p.add_argument("--procedural", type=_args.count(4, 1_000_000), metavar="N",
                   help="INPUT is a built-in category: learn N of its procedural shapes")
    p.add_argument("--config", choices=("demo", "bench", "paper"), default="demo",
                   help="training schedule: demo (minutes), bench (about half an hour per category), paper")
    p.add_argument("--slots", choices=SLOT_POLICIES, default=PrepareConfig.slots,
                   help="more parts of a label than its slots: widen (default), merge or refuse (see sdm prepare)")
    p.add_argument("--resolution", default="4.8k", help="template resolution (default 4.8k)")
    p.add_argument("--workers", type=_args.count(1, 256), default=1, help="processes for import, preparation and the PartVAEs")
    p.add_argument("--front", choices=("auto", "+z", "-z", "+x", "-x"), default="auto",
                   help="PartNet input: where the shapes face (see sdm import partnet)")
    p.add_argument("--generate", type=_args.count(0, 10_000), default=8, metavar="N",
                   help="shapes to generate at the end (default 8)")
    p.add_argument("--seed", type=_args.seed, default=0, help="seed of the split, the training and the generation")
    p.add_argument("--quick", action="store_true", help="a coarse, fast registration (to try things out)")
    p.add_argument("--partvae-steps", type=_args.count(0, 10_000_000), default=None,
                   help="override the schedule's PartVAE steps")
    p.add_argument("--spvae-steps", type=_args.count(0, 10_000_000), default=None,
                   help="override the schedule's SP-VAE steps")
    p.add_argument("--no-png", action="store_true", help="skip the contact sheets")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=run)


def _is_partnet(folder: Path) -> bool:
    return folder.is_dir() and any((p / "result_after_merging.json").is_file() for p in folder.iterdir() if p.is_dir())


def _stage(k: int, total: int, text: str, started: float) -> None:
    print(f"[{k}/{total}] {text} (at {time.perf_counter() - started:.0f} s)", flush=True)


def run(args) -> int:
    from ..categories import builtin_categories, get_category
    from ..datasets import load, prepare
    from ..datasets.preparation import PrepareConfig, folder_sources, procedural_sources
    from ..exceptions import InvalidInputError
    from ..geometry import parse_resolution
    from ..io import atomic_write_text

    parse_resolution(args.resolution)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"-o {args.output!r} is a file; give a folder for the model")
    started, seconds, summary = time.perf_counter(), {}, {"input": args.input}
    source = Path(args.input)
    partnet = args.procedural is None and _is_partnet(source)
    total = 5 if partnet else 4
    stage = 0
    if args.procedural is not None:
        if args.input not in builtin_categories():
            raise InvalidInputError(f"--procedural needs a built-in category as INPUT; got {args.input!r}")
        spec = get_category(args.input)
        sources = procedural_sources(args.input, args.procedural, args.seed)
    else:
        if not source.is_dir():
            raise InvalidInputError(f"INPUT {args.input!r} is not a folder (a PartNet data_v0 folder or a folder of "
                                    "part folders), and --procedural was not given")
        spec = _args.category_of(args, source)
        if spec is None:
            raise InvalidInputError("give the shapes' category: --category NAME, --category-file FILE, or a "
                                    "category.json in the input folder")
    if partnet:
        from ..io.partnet import import_partnet

        stage += 1
        _stage(stage, total, f"importing PartNet shapes from {source}", started)
        t = time.perf_counter()
        imported = import_partnet(source, out / "shapes", spec, front=args.front, workers=args.workers,
                                  progress=not args.quiet)
        print(imported.summary())
        seconds["import"] = time.perf_counter() - t
        summary["import"] = {"ok": imported.n_ok, "failed": imported.failed,
                             "unmapped": {k: v for k, v in imported.unmapped.items() if v}}
        if not imported.n_ok:
            raise InvalidInputError(f"no shape of {source} could be imported (reasons in "
                                    f"{out / 'shapes' / 'import_report.json'})")
        sources = folder_sources(out / "shapes")
    elif args.procedural is None:
        sources = folder_sources(source)

    stage += 1
    _stage(stage, total, f"preparing {len(sources)} shapes ({spec.name}, {args.resolution})", started)
    config = PrepareConfig.for_category(spec, slots=args.slots, resolution=args.resolution, split_seed=args.seed)
    if args.quick:
        config = replace(config, registration=replace(config.registration, iterations=2, stiffness=(10.0, 1.0),
                         fine_stiffness=(), samples=3000, quality_points=500))
    t = time.perf_counter()
    report = prepare(sources, out / "data", config=config, workers=args.workers, progress=not args.quiet)
    print(report.summary())
    seconds["prepare"] = time.perf_counter() - t
    manifest = json.loads((out / "data" / "manifest.json").read_text())
    summary["prepare"] = {"ok": report.n_ok, "failed": report.failed, "slots_policy": args.slots,
                          "slots_widened": manifest.get("slots_widened", {}),
                          "merged": {e["id"]: e["merged"] for e in manifest["shapes"] if e.get("merged")}}
    if report.n_ok < 2:
        raise InvalidInputError(f"{report.n_ok} shape(s) could be prepared; training needs at least 2 (reasons in "
                                f"{out / 'data' / 'manifest.json'})")
    dataset = load(out / "data")

    stage += 1
    _stage(stage, total, f"training ({len(dataset.train)} shapes; held out: {len(dataset.test)}; {args.config} "
           "schedule)", started)
    from ..io._lock import folder_lock
    from ..nets.model import SDMNet
    from ..nets.separate import train_separate
    from ..nets.training import BENCH, DEMO, PAPER

    schedule = replace({"demo": DEMO, "bench": BENCH, "paper": PAPER}[args.config], seed=args.seed)
    for name in ("partvae_steps", "spvae_steps"):
        if getattr(args, name) is not None:
            schedule = replace(schedule, **{name: getattr(args, name)})
    t = time.perf_counter()
    with folder_lock(out, what="sdm fit"):
        train_separate(dataset, out, schedule, resume=True, progress=not args.quiet, workers=args.workers)
    net = SDMNet.load(out)
    seconds["train"] = time.perf_counter() - t
    summary["train"] = {"shapes": len(dataset.train), "held_out": len(dataset.test), "schedule": asdict(schedule)}

    stage += 1
    _stage(stage, total, f"generating {args.generate} shapes and reconstructing the held-out ones", started)
    from ..nets.evaluation import reconstruction_errors, summarize_reconstruction
    from .demo import contact_sheets, describe_shape, export_shapes

    t = time.perf_counter()
    generated = export_shapes(net.generate(args.generate, seed=args.seed), out / "generated", "shape") if args.generate else []
    split = "test" if len(dataset.test) else "train"
    rows = reconstruction_errors(net, dataset, split=split)
    if not args.no_png:
        contact_sheets(out, dataset, net, generated, [], split)
    seconds["generate_and_evaluate"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - started
    figures = summarize_reconstruction(rows)
    summary.update(category=spec.name, reconstruction={"split": split, **figures, "per_shape": rows},
                   generated=[describe_shape(name, shape, net.spec) for name, shape in generated],
                   seconds={k: round(v, 1) for k, v in seconds.items()})
    atomic_write_text(out / "fit_summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    _print(summary, out)
    return 0


def _print(summary: dict, out: Path) -> None:
    prep = summary["prepare"]
    refused = {**summary.get("import", {}).get("failed", {}), **prep["failed"]}
    print(f"\nshapes used: {prep['ok']} ({summary['train']['shapes']} to train, {summary['train']['held_out']} held "
          f"out); refused: {len(refused)}")
    for sid, reason in sorted(refused.items()):
        print(f"  refused {sid}: {reason}")
    for label, (was, now) in prep["slots_widened"].items():
        print(f"slots: {label!r} widened from {was} to {now}")
    rec = summary["reconstruction"]
    if rec.get("chamfer"):
        print(f"held-out reconstruction ({rec['decoded']} of {rec['shapes']} decoded, {rec['same_parts']} with the "
              f"input's parts): Chamfer median {rec['chamfer']['median']:.3g} (registration floor "
              f"{rec['registration_chamfer']['median']:.3g})")
    ok = sum(g["status"] == "ok" for g in summary["generated"])
    valid = sum(g["status"] == "ok" and not g.get("violations") for g in summary["generated"])
    print(f"generated {ok} of {len(summary['generated'])} shapes into {out / 'generated'}/ ({valid} with a structure "
          "valid by the category's rules)")
    print("time per stage: " + ", ".join(f"{k} {v:.0f} s" for k, v in summary["seconds"].items()))
    print(f"wrote {out / 'model.json'} and {out / 'fit_summary.json'}")
