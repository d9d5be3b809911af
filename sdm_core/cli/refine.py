"""`sdm refine IN.json -o OUT.json`: the exact refinement of an sdm-layout document.

With ``--meshes`` the input is a shape folder (``layout.json`` and ``parts/``, as `sdm generate` writes
them) and the output is one too: each part mesh goes with its box, by the axis-aligned map from the
input box onto the refined one.

Exit codes: 0 optimal; 3 infeasible (no OUT; the conflicting relations are printed); 4 time limit (OUT
written with status ``time_limit`` when a solution exists); 1 bad input or a solver error.
"""

from __future__ import annotations

import json
import sys

from ..io import atomic_write_text, read_layout, write_layout


def add_parser(sub) -> None:
    p = sub.add_parser("refine", help="refine part boxes exactly (support, symmetry, equal length, stability)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("layout", nargs="?", help="input sdm-layout JSON file (a shape folder with --meshes)")
    p.add_argument("-o", "--output", help="refined sdm-layout JSON file to write (a shape folder with --meshes)")
    p.add_argument("--meshes", action="store_true",
                   help="input and output are shape folders: the part meshes move with their boxes")
    p.add_argument("--backend", default="auto", help="solver backend (default auto; see --list-backends)")
    p.add_argument("--alpha", type=float, default=10.0, help="weight of size changes (default 10)")
    p.add_argument("--eps", type=float, default=0.1, help="contact band in supported half sizes (default 0.1)")
    p.add_argument("--ground-y", type=float, default=None, help="floor height (default: lowest input face)")
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds per solve (default 60)")
    p.add_argument("--report", help="also write the refinement report as JSON here")
    p.add_argument("--export", help="write the problem as MODEL.lp or MODEL.mps for other solvers")
    p.add_argument("--list-backends", action="store_true", help="list the backends and whether each is installed")
    p.set_defaults(run=run)


def _list_backends() -> int:
    from ..refine import backend_table

    print(f"{'backend':<12} {'installed':<10} {'auto rank':<10} description")
    for row in backend_table():
        rank = str(row["auto_rank"]) if row["auto_rank"] else "-"
        hint = "" if row["installed"] else f"  (needs {', '.join(row['requires'])})"
        print(f"{row['name']:<12} {'yes' if row['installed'] else 'no':<10} {rank:<10} {row['description']}{hint}")
    return 0


def run(args) -> int:
    if args.list_backends:
        return _list_backends()
    if not args.layout:
        print("error: give an input layout (or --list-backends)")
        return 1
    from ..refine import Status, build_problem, get_backend, refine
    from ..refine.export import export_problem

    if args.backend != "auto":
        try:
            get_backend(args.backend)
        except ValueError as err:  # unknown name: a usage error, not a traceback
            print(f"error: {err}", file=sys.stderr)
            return 1

    from pathlib import Path

    source = Path(args.layout)
    if source.is_dir() and not args.meshes:
        print(f"error: {str(source)!r} is a directory; add --meshes to refine a shape folder with its part meshes, "
              "or give its layout.json", file=sys.stderr)
        return 1
    if args.meshes and not source.is_dir():
        print(f"error: --meshes needs a shape folder (a directory with layout.json and parts/); got {str(source)!r}",
              file=sys.stderr)
        return 1
    parts = None
    if args.meshes:
        from ..io.shape_folder import read_shape_folder

        layout, parts = read_shape_folder(source)
    else:
        layout = read_layout(args.layout)
    if args.export:
        path = export_problem(build_problem(layout, alpha=args.alpha, eps=args.eps, ground_y=args.ground_y),
                              args.export)
        print(f"wrote {path}")
        if not args.output:
            return 0
    if not args.output:
        print("error: give -o OUT.json for the refined layout" + (" (-o OUT_FOLDER with --meshes)" if parts else ""))
        return 1
    result = refine(layout, backend=args.backend, alpha=args.alpha, eps=args.eps, ground_y=args.ground_y,
                    time_limit=args.time_limit)
    report = result.report()
    if args.report:
        atomic_write_text(args.report, json.dumps(report, indent=2) + "\n")
    print(f"{result.backend}: {result.status.value}, objective {result.objective:.6g}, "
          f"largest violation {result.max_violation_before:.3g} -> "
          f"{result.max_violation_after if result.layout is not None else float('nan'):.3g}, "
          f"{result.total_time * 1e3:.1f} ms")
    if result.status is Status.INFEASIBLE:
        print("infeasible; these relations cannot hold together:")
        for relation in result.conflict:
            print(f"  {relation.describe()}")
        return 3
    if result.layout is None:
        print(f"no solution: {result.message}")
        return 4 if result.status is Status.TIME_LIMIT else 1
    if parts is not None:
        from ..geometry import carry_mesh
        from ..io.shape_folder import write_shape_folder

        moved = [(name, label, carry_mesh(mesh, layout.part(name).box, result.layout.part(name).box))
                 for name, label, mesh in parts]
        write_shape_folder(args.output, result.layout, moved, refinement=result)
    else:
        refined = result.layout.replace(extra={**result.layout.extra, "refinement": report})
        write_layout(refined, args.output)
    print(f"wrote {args.output}")
    if result.status is Status.TIME_LIMIT:
        print(f"time limit reached: best solution written (gap {result.gap:.3g})")
        return 4
    if result.status is not Status.OPTIMAL:
        print(f"solver error: {result.message}")
        return 1
    return 0
