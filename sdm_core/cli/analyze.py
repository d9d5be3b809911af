"""`sdm analyze INPUT -o layout.json`: structure analysis of labeled part meshes.

INPUT is a folder of part files (``stretcher_0.obj`` = part ``stretcher_0``, label ``stretcher``, or a
``parts.json`` manifest) or one labeled mesh file (OBJ o/g names, GLB node names). Writes an sdm-layout
document with the boxes, the support relations, the symmetric pairs and the equal-length groups, and
prints a summary.
"""

from __future__ import annotations

from .._defaults import ANALYSIS
from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="analyze labeled part meshes into an sdm-layout document",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("input", help="part folder or labeled mesh file")
    p.add_argument("-o", "--output", required=True, help="sdm-layout JSON file to write")
    _args.add_category(p, "the shape (checks labels, uses its support look-up table)")
    p.add_argument("--tolerance", type=float, default=ANALYSIS.tolerance,
                   help=f"contact gap, in units of the shape's diagonal (default {ANALYSIS.tolerance:g})")
    p.add_argument("--length-tolerance", type=float, default=ANALYSIS.length_tolerance,
                   help=f"relative length difference that splits an equal-length group (default "
                   f"{ANALYSIS.length_tolerance:g})")
    p.add_argument("--png", help="also write a picture of the part meshes with the support edges drawn")
    p.set_defaults(run=run)


def run(args) -> int:
    from .._validation import check_open_interval
    from ..io import write_layout
    from ..io.meshes import load_shape
    from ..support import analyze_shape
    from ._summary import summarize_layout

    check_open_interval(args.tolerance, "--tolerance", 0.0, 1.0)
    check_open_interval(args.length_tolerance, "--length-tolerance", 0.0, 1.0)
    spec = _args.category_of(args, args.input)
    shape = load_shape(args.input, category=spec)
    layout, analysis = analyze_shape(shape, category=spec, tolerance=args.tolerance,
                                     length_tolerance=args.length_tolerance)
    ambiguous = [{"supporter": i, "supported": j, "evidence": r.describe()}
                 for i, j, r in analysis.readings if len(r.ambiguous) > 1]
    report = {"contacts": len(analysis.contacts), "unexpressed": list(analysis.unexpressed),
              "broken": list(analysis.broken), "ambiguous": ambiguous}
    layout = layout.replace(extra={**layout.extra, "analysis": report})
    write_layout(layout, args.output)
    print(f"wrote {args.output}: {len(analysis.contacts)} contacts, {len(ambiguous)} ambiguous (evidence in the "
          "file's \"analysis\" entry)")
    for line in analysis.broken:
        print(f"warning: {line}")
    for line in analysis.unexpressed:
        print(f"warning: contact not expressed: {line}")
    print(summarize_layout(layout))
    if args.png:
        from ..io.preview import render_meshes_png

        render_meshes_png([[p.mesh for p in shape.parts]], args.png, titles=[f"{args.input}: support"], columns=1,
                          support=[layout], dpi=110)
        print(f"wrote {args.png}")
    return 0
