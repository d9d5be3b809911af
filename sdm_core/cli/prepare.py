"""`sdm prepare INPUT -o DATASET_DIR`: a training set from procedural shapes or from your labeled meshes.

INPUT is a category name with ``--procedural N [--seed S]``, or a folder with one sub-folder of part
meshes (or one labeled mesh file) per shape. Every shape is normalized (floor at y = 0, centred on
x = z = 0, unit bounding-box diagonal), analyzed, and each part registered and turned into features. The
run is cached and resumable; failed shapes are listed at the end and in ``manifest.json``.
"""

from __future__ import annotations

from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("prepare", help="prepare a dataset (analysis, registration, features) for training",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("input", help="category name (with --procedural) or a folder of shapes")
    p.add_argument("-o", "--output", required=True, help="dataset directory to write (created; re-runs resume)")
    p.add_argument("--category", help="category of the shapes in a folder (checks labels, orders slots)")
    p.add_argument("--procedural", type=_args.count(1, 1_000_000), metavar="N", help="generate N procedural shapes of the category")
    p.add_argument("--seed", type=_args.seed, default=0, help="first procedural seed (default 0)")
    p.add_argument("--resolution", default="19.2k", help="template resolution: 4.8k, 19.2k (default), 76.8k")
    p.add_argument("--workers", type=int, default=1, help="shapes prepared in parallel (processes)")
    p.add_argument("--preview", action="store_true", help="write preview.png with a sample of shapes")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..datasets.preparation import PrepareConfig, folder_sources, prepare, procedural_sources
    from ..exceptions import InvalidInputError
    from ..geometry import parse_resolution

    parse_resolution(args.resolution)
    if args.procedural is not None:
        if args.category and args.category != args.input:
            raise InvalidInputError(f"--category {args.category!r} contradicts the procedural category "
                                    f"{args.input!r}; leave --category out")
        sources = procedural_sources(args.input, args.procedural, args.seed)
        category = args.input
    else:
        sources = folder_sources(args.input)
        category = args.category
    config = PrepareConfig(category=category, resolution=args.resolution)
    report = prepare(sources, args.output, config=config, workers=args.workers, progress=not args.quiet,
                     preview=args.preview)
    print(report.summary())
    print(f"shapes/s: {len(report.done) / report.seconds:.3f}" if report.done else "nothing to prepare")
    return 0 if report.n_ok else 1
