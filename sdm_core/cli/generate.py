"""`sdm generate MODEL_DIR -n 16 -o OUT`: new shapes from a trained model, refined and exported.

Each shape is a shape folder ``OUT/shape_<k>/`` (layout.json with the refinement report, parts/*.obj,
shape.obj/ply/glb, preview.png); ``OUT/index.png`` shows them all.
"""

from __future__ import annotations

from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("generate", help="generate shapes from a trained model", description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="model directory written by `sdm train`")
    p.add_argument("-n", type=_args.count(0, 100_000), default=16, help="number of shapes (default 16)")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--seed", type=_args.seed, default=0, help="seed of the latent draws (default 0)")
    p.add_argument("--sampler", choices=("prior", "posterior"), default="prior",
                   help="latents from N(0, I) (prior, the paper's; default) or from the training shapes' "
                        "aggregate posterior (posterior: closer to the data, benchmarks/RESULTS.md)")
    p.add_argument("--no-refine", action="store_true", help="skip the structure refinement")
    p.add_argument("--no-depths", action="store_true",
                   help="refine without the training shapes' support depth ranges (docs/refinement.md, \"Depth ranges\")")
    p.add_argument("--no-calibration", action="store_true",
                   help="decode the latent draws as the paper does, without mapping the decoded part latents onto "
                        "the training parts' moments (SDMNet.latent_calibration)")
    p.add_argument("--device", type=_args.device, default="cpu", help="cpu (default), cuda or cuda:N")
    p.add_argument("--watertight", action="store_true", help="also write watertight.obj (the union of the parts)")
    p.add_argument("--workers", type=_args.count(1, 256), default=1,
                   help="local processes generating chunks of shapes side by side (default 1)")
    _args.add_scheduler(p, "chunks of shapes generated (the model and output folders on a file system every "
                        "worker sees)")
    p.set_defaults(run=run)


INDEX_SHAPES = 64
"""index.png shows at most this many shapes (the first that were made)."""


def run(args) -> int:
    from pathlib import Path

    from ..exceptions import InvalidInputError
    from ..io.preview import render_meshes_png
    from ..io.shape_folder import read_shape_folder
    from ..nets.bulk import generate_many

    if args.n < 1:
        raise InvalidInputError(f"-n must be >= 1; got {args.n}")
    if args.device != "cpu":
        from ..nets.device import checked_device

        checked_device(args.device)
    out = Path(args.output)
    client = _args.dask_client(args)
    try:
        rows = generate_many(args.model, args.n, out, seed=args.seed, sampler=args.sampler, refine=not args.no_refine,
                             depths=not args.no_depths, calibrate=not args.no_calibration, watertight=args.watertight,
                             device=args.device, workers=args.workers,
                             executor=client, progress=args.n > 1 and (args.workers > 1 or client is not None))
    finally:
        if client is not None:
            client.close()
    panels, titles = [], []
    for row in rows:
        if row["status"] != "ok":
            print(f"{row['name']}: skipped ({row['message']})")
        elif len(panels) < INDEX_SHAPES:
            _, parts = read_shape_folder(out / row["name"])
            panels.append([m for _, _, m in parts])
            titles.append(f"{row['name']} ({row['refinement'] or 'not refined'})")
    written = sum(row["status"] == "ok" for row in rows)
    if panels:
        render_meshes_png(panels, out / "index.png", titles=titles, columns=4)
    shown = f" (the first {len(panels)})" if written > len(panels) else ""
    print(f"wrote {written} of {len(rows)} shapes to {out}" + (f" and {out / 'index.png'}{shown}" if panels else ""))
    return 0 if written else 1
