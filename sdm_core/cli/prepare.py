"""`sdm prepare INPUT -o DATASET_DIR`: a training set from procedural shapes or from your labeled meshes.

INPUT is a category name with ``--procedural N [--seed S]``, or a folder with one sub-folder of part
meshes (or one labeled mesh file) per shape. Every shape is normalized (floor at y = 0, centred on
x = z = 0, unit bounding-box diagonal), analyzed, and each part registered and turned into features. The
run is cached and resumable; failed shapes are listed at the end and in ``manifest.json``.

The category is a built-in (``--category``), your own (``--category-file``, or a ``category.json`` in the
input folder), or the procedural one. A shape with more parts of a label than the category has slots is
handled by ``--slots``: ``widen`` (default: this dataset gets the slots its shapes need, recorded in the
manifest and carried by every model trained on it), ``merge`` (the nearest parts of the label merged until
they fit) or ``refuse`` (the shape fails with the reason).
"""

from __future__ import annotations

from ..datasets.preparation import PrepareConfig
from ..datasets.slots import SLOT_POLICIES
from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("prepare", help="prepare a dataset (analysis, registration, features) for training",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("input", help="category name (with --procedural) or a folder of shapes")
    p.add_argument("-o", "--output", required=True, help="dataset directory to write (created; re-runs resume)")
    _args.add_category(p, "the shapes in a folder (checks labels, orders slots)")
    p.add_argument("--slots", choices=SLOT_POLICIES, default=PrepareConfig.slots,
                   help="more parts of a label than its slots: widen the dataset's slots (default), merge the "
                        "nearest parts, or refuse the shape")
    p.add_argument("--procedural", type=_args.count(1, 1_000_000), metavar="N", help="generate N procedural shapes of the category")
    p.add_argument("--seed", type=_args.seed, default=0, help="first procedural seed (default 0)")
    p.add_argument("--resolution", default=PrepareConfig.resolution,
                   help=f"template resolution: 4.8k, 19.2k, 76.8k (default {PrepareConfig.resolution})")
    p.add_argument("--workers", type=int, default=1, help="shapes prepared in parallel (processes)")
    _args.add_scheduler(p, "prepare the shapes")
    p.add_argument("--preview", action="store_true", help="write preview.png with a sample of shapes")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..datasets.preparation import PrepareConfig, folder_sources, prepare, procedural_sources
    from ..exceptions import InvalidInputError
    from ..geometry import parse_resolution

    parse_resolution(args.resolution)
    from ..categories import get_category

    if args.procedural is not None:
        if args.category_file or (args.category and args.category != args.input):
            given = args.category_file or args.category
            raise InvalidInputError(f"--category {given!r} contradicts the procedural category "
                                    f"{args.input!r}; leave it out")
        sources = procedural_sources(args.input, args.procedural, args.seed)
        spec = get_category(args.input)
    else:
        sources = folder_sources(args.input)
        spec = _args.category_of(args, args.input)
    config = PrepareConfig.for_category(spec, slots=args.slots, resolution=args.resolution)
    client = _args.dask_client(args)
    try:
        report = prepare(sources, args.output, config=config, workers=args.workers, executor=client,
                         progress=not args.quiet, preview=args.preview)
    finally:
        if client is not None:
            client.close()
    print(report.summary())
    _print_slots(args.output)
    print(f"shapes/s: {len(report.done) / report.seconds:.3f}" if report.done else "nothing to prepare")
    return 0 if report.n_ok else 1


def _print_slots(out) -> None:
    """What the slot policy did: labels widened for this dataset, shapes whose parts were merged."""
    import json
    from pathlib import Path

    manifest = json.loads((Path(out) / "manifest.json").read_text())
    for label, (was, now) in (manifest.get("slots_widened") or {}).items():
        print(f"slots: {label!r} widened from {was} to {now} for this dataset (recorded in manifest.json)")
    for entry in manifest["shapes"]:
        if entry.get("merged"):
            print(f"slots: {entry['id']}: merged {', '.join(entry['merged'])}")
