"""`sdm import partnet DATA_V0_DIR -o SHAPES_DIR --category chair`: PartNet's own release to part folders.

Each ``data_v0/<anno_id>/`` (``result_after_merging.json``, ``objs/*.obj``, ``meta.json``) becomes
``SHAPES_DIR/<anno_id>/`` with one OBJ per part, labeled by the category's PartNet map (semantic paths
such as ``chair/chair_base/regular_leg_base/leg`` -> ``leg_front_left`` by side and corner), turned to
face +z, floor at y = 0. ``sdm analyze`` and ``sdm prepare`` read the result; ``import_report.json``
lists every shape (failed ones with the reason, unmapped nodes per shape). See ``sdm_core.io.partnet``.
"""

from __future__ import annotations

from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("import", help="import shapes from another format into part folders",
                       description=__doc__.split("\n\n")[0])
    formats = p.add_subparsers(dest="format", metavar="FORMAT")
    formats.required = True
    q = formats.add_parser("partnet", help="PartNet data_v0 folders (result_after_merging.json + objs/)",
                           description=__doc__.split("\n\n")[1])
    q.add_argument("input", help="PartNet's data_v0 folder (one sub-folder per anno id)")
    q.add_argument("-o", "--output", required=True, help="folder of part folders to write (re-runs resume)")
    _args.add_category(q, "the shapes (its PartNet map names the labels)")
    q.add_argument("--ids", help="file with the anno ids to import, one per line (default: every sub-folder)")
    q.add_argument("--map", help="a PartNet map JSON file for your category (format of "
                                 "sdm_core/categories/maps/partnet.json)")
    q.add_argument("--front", choices=("auto", "+z", "-z", "+x", "-x"), default="auto",
                   help="where the shapes face (default auto: the category's front rule, else +z)")
    q.add_argument("--unmapped", choices=("drop", "keep"), default="drop",
                   help="nodes no rule maps: drop them (default) or keep them as label 'other'")
    q.add_argument("--workers", type=_args.count(1, 256), default=1, help="shapes imported in parallel (processes)")
    _args.add_scheduler(q, "shapes imported (the input and output folders on a file system every worker sees)")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(run=run)


def run(args) -> int:
    from pathlib import Path

    from .._json import read_json_file
    from ..exceptions import InvalidInputError
    from ..io.partnet import import_partnet

    spec = _args.category_of(args)
    if spec is None:
        raise InvalidInputError("give the shapes' category: --category NAME or --category-file FILE")
    ids = None
    if args.ids:
        path = Path(args.ids)
        if not path.is_file():
            raise InvalidInputError(f"--ids {args.ids!r} is not a file (one anno id per line)")
        ids = path.read_text(encoding="utf-8").split()
    map_doc = read_json_file(Path(args.map), what="PartNet map") if args.map else None
    client = _args.dask_client(args)
    try:
        where = (lambda p: Path(p).resolve()) if client is not None else Path  # workers run elsewhere
        report = import_partnet(where(args.input), where(args.output), spec, ids=ids,
                                map_doc=map_doc, front=args.front, unmapped=args.unmapped, workers=args.workers,
                                executor=client, progress=not args.quiet)
    finally:
        if client is not None:
            client.close()
    print(report.summary())
    return 0 if report.n_ok else 1
