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
    p.add_argument("--no-refine", action="store_true", help="skip the structure refinement")
    p.add_argument("--device", type=_args.device, default="cpu", help="cpu (default), cuda or cuda:N")
    p.add_argument("--watertight", action="store_true", help="also write watertight.obj (the union of the parts)")
    p.set_defaults(run=run)


def run(args) -> int:
    from pathlib import Path

    from ..exceptions import InvalidInputError
    from ..io.preview import render_meshes_png
    from ..io.shape_folder import write_shape_folder
    from ..nets.model import SDMNet

    if args.n < 1:
        raise InvalidInputError(f"-n must be >= 1; got {args.n}")
    net = SDMNet.load(args.model, device=args.device)
    out = Path(args.output)
    shapes = net.generate(args.n, seed=args.seed, refine=not args.no_refine)
    panels, titles, written = [], [], 0
    for k, shape in enumerate(shapes):
        if shape.status != "ok":
            print(f"shape_{k:03d}: skipped ({shape.message})")
            continue
        write_shape_folder(out / f"shape_{k:03d}", shape.layout, shape.parts, refinement=shape.refinement,
                           preview=True, watertight=args.watertight)
        status = shape.refinement.status.value if shape.refinement is not None else "not refined"
        panels.append([m for _, _, m in shape.parts])
        titles.append(f"shape_{k:03d} ({status})")
        written += 1
    if panels:
        render_meshes_png(panels, out / "index.png", titles=titles, columns=4)
    print(f"wrote {written} of {len(shapes)} shapes to {out}" + (f" and {out / 'index.png'}" if panels else ""))
    return 0 if written else 1
