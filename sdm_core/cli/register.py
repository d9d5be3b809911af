"""`sdm register PART.obj -o registered.obj`: deform the template box onto one part mesh.

Writes the registered mesh (the template's connectivity) and prints its quality: the Chamfer distance to
the part (with the sampling floor of the estimate) and the share of folded triangles.
"""

from __future__ import annotations

from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("register", help="register the template box onto a part mesh",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("part", help="part mesh file (OBJ, PLY, STL, OFF, GLB)")
    p.add_argument("-o", "--output", required=True, help="registered mesh to write (.obj, .ply, .stl, .off, .glb)")
    p.add_argument("--resolution", default="19.2k", help="template resolution: 4.8k, 19.2k (default) or 76.8k")
    p.add_argument("--min-extent", type=float, default=None,
                   help="pad flat bounding boxes to this fraction of the diagonal (e.g. 0.01)")
    p.add_argument("--features", help="also write the deformation features (V x 9) to this .npy file")
    p.add_argument("--png", help="also write a picture of the part beside the registered mesh")
    p.add_argument("--seed", type=_args.seed, default=0, help="seed of the surface sampling (default 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    from pathlib import Path

    from ..geometry import RegistrationConfig, extract_features, parse_resolution, register_part
    from ..io.meshes import load_mesh, write_mesh

    resolution = parse_resolution(args.resolution)
    if args.features and not args.features.endswith(".npy"):
        from ..exceptions import InvalidInputError

        raise InvalidInputError(f"--features must name a .npy file; got {args.features!r}")
    name = Path(args.part).stem
    mesh = load_mesh(args.part, name=name)
    reg = register_part(mesh, resolution=resolution, name=name, min_extent=args.min_extent,
                        config=RegistrationConfig(seed=args.seed))
    write_mesh(reg.mesh(), args.output)
    print(f"wrote {args.output}")
    print(reg.summary())
    if args.features:
        import io

        import numpy as np

        from ..io._atomic import atomic_write_bytes

        buffer = io.BytesIO()
        np.save(buffer, extract_features(reg.vertices, template=reg.template))
        atomic_write_bytes(args.features, buffer.getvalue())
        print(f"wrote {args.features}")
    if args.png:
        from ..io.preview import render_meshes_png

        render_meshes_png([mesh, reg.mesh()], args.png, titles=[f"{name} (input)", f"registered ({reg.template.name})"],
                          columns=2)
        print(f"wrote {args.png}")
    return 0
