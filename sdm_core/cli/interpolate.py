"""`sdm interpolate MODEL A B --steps 8 -o OUT` and `sdm reconstruct MODEL SHAPE -o OUT`.

A, B and SHAPE are part folders, shape folders or labeled mesh files; they are prepared as the training
data was, encoded, and decoded (interpolate: along the line between the two latents). Each result is a
shape folder; interpolation also writes ``OUT/strip.png``.
"""

from __future__ import annotations

from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("interpolate", help="shapes between two shapes in the latent space",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="model directory written by `sdm train`")
    p.add_argument("a", help="first shape (part folder, shape folder or labeled mesh file)")
    p.add_argument("b", help="second shape")
    p.add_argument("--steps", type=_args.count(1, 10_000), default=8, help="shapes along the way, both ends included (default 8)")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--no-refine", action="store_true", help="skip the structure refinement")
    p.add_argument("--device", type=_args.device, default="cpu", help="cpu (default), cuda or cuda:N")
    p.set_defaults(run=run_interpolate)
    r = sub.add_parser("reconstruct", help="encode a shape and decode it again", description=__doc__.split("\n\n")[0])
    r.add_argument("model", help="model directory written by `sdm train`")
    r.add_argument("shape", help="part folder, shape folder or labeled mesh file")
    r.add_argument("-o", "--output", required=True, help="shape folder to write")
    r.add_argument("--no-refine", action="store_true", help="skip the structure refinement")
    r.add_argument("--watertight", action="store_true", help="also write watertight.obj (the union of the parts)")
    r.add_argument("--device", type=_args.device, default="cpu", help="cpu (default), cuda or cuda:N")
    r.set_defaults(run=run_reconstruct)


def _write(shape, folder, watertight: bool = False) -> bool:
    from ..io.shape_folder import write_shape_folder

    if shape.status != "ok":
        print(f"{folder}: skipped ({shape.message})")
        return False
    write_shape_folder(folder, shape.layout, shape.parts, refinement=shape.refinement, watertight=watertight)
    return True


def run_interpolate(args) -> int:
    from pathlib import Path

    from ..exceptions import InvalidInputError
    from ..io.preview import render_meshes_png
    from ..nets.model import SDMNet

    if args.steps < 2:
        raise InvalidInputError(f"--steps must be >= 2 (both ends); got {args.steps}")
    net = SDMNet.load(args.model, device=args.device)
    shapes = net.interpolate(net.encode(args.a), net.encode(args.b), args.steps, refine=not args.no_refine)
    out = Path(args.output)
    panels = []
    for k, shape in enumerate(shapes):
        if _write(shape, out / f"step_{k:02d}"):
            panels.append([m for _, _, m in shape.parts])
    if panels:
        render_meshes_png(panels, out / "strip.png", columns=len(panels))
    print(f"wrote {len(panels)} of {len(shapes)} shapes to {out}")
    return 0 if panels else 1


def run_reconstruct(args) -> int:
    from ..nets.model import SDMNet

    shape = SDMNet.load(args.model, device=args.device).reconstruct(args.shape, refine=not args.no_refine)
    ok = _write(shape, args.output, watertight=args.watertight)
    if ok:
        print(f"wrote {args.output}")
    return 0 if ok else 1
