"""`sdm evaluate GENERATED_DIR REFERENCE_DIR -o report.json`: set metrics of generated shapes.

Both folders hold meshes (OBJ/PLY/GLB/OFF/STL, sampled uniformly on the surface with ``--points`` and
``--seed``), point clouds (``.npy`` (N, 3) arrays, PLY points) used as given apart from the
normalization, or shape folders as `sdm generate` writes them. The report has ``mmd_cd``, ``cov_cd``,
``1nna_cd``, ``mmd_emd``, ``cov_emd``, ``1nna_emd``, ``jsd`` (COV a fraction in [0, 1]) and
``n_generated``, ``n_reference``, ``points``, ``normalization``, ``emd``. Conventions: see
``sdm_core.metrics`` (those of latent_3d_points and PointFlow).
"""

from __future__ import annotations

import json

from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="MMD, COV, 1-NNA (CD and EMD) and JSD of generated against reference "
                       "shapes", description=__doc__.split("\n\n")[0])
    p.add_argument("generated", help="folder of generated shapes")
    p.add_argument("reference", help="folder of reference shapes")
    p.add_argument("-o", "--output", required=True, help="report JSON file")
    p.add_argument("--points", type=_args.count(1, 100_000), default=2048, help="points per shape (default 2048)")
    p.add_argument("--emd", choices=("exact", "approx", "none"), default="exact",
                   help="exact assignment (default), an approximation on 512-point subsets, or none")
    p.add_argument("--normalize", choices=("unit-sphere", "unit-bbox", "none"), default="unit-sphere",
                   help="per-shape normalization (default unit-sphere: centred, radius 0.5)")
    p.add_argument("--seed", type=_args.seed, default=0, help="seed of the surface sampling (default 0)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for the EMD assignments (default -1: one per core)")
    _args.add_scheduler(p, "the Chamfer and EMD matrices computed in blocks")
    p.add_argument("--markdown", action="store_true", help="also print the report as a markdown table")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..exceptions import InvalidInputError
    from ..io import atomic_write_text
    from ..metrics import evaluate_sets, load_clouds

    if args.points < 1:
        raise InvalidInputError(f"--points must be >= 1; got {args.points}")
    gen_names, gen = load_clouds(args.generated, points=args.points, seed=args.seed)
    ref_names, ref = load_clouds(args.reference, points=args.points, seed=args.seed + 1000)
    client = _args.dask_client(args)
    try:
        report = evaluate_sets(gen, ref, emd=args.emd, normalization=args.normalize, points=args.points,
                               seed=args.seed, workers=-1 if args.workers is None else args.workers, executor=client,
                               progress=client is not None)
    finally:
        if client is not None:
            client.close()
    report.update(generated=str(args.generated), reference=str(args.reference))
    if client is not None:
        report["scheduler"] = args.scheduler
    atomic_write_text(args.output, json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.output}: {report['n_generated']} generated, {report['n_reference']} reference shapes, "
          f"{report['points']} points, EMD {report['emd']}")
    if args.markdown:
        print("\n| metric | value |\n|---|---:|")
        for key in ("mmd_cd", "cov_cd", "1nna_cd", "mmd_emd", "cov_emd", "1nna_emd", "jsd"):
            value = report[key]
            print(f"| {key} | {'-' if value is None else f'{value:.6g}'} |")
    return 0
