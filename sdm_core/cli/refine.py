"""`sdm refine IN.json -o OUT.json`: the exact refinement of an sdm-layout document.

With ``--meshes`` the input is a shape folder (``layout.json`` and ``parts/``, as `sdm generate` writes
them) and the output is one too: each part mesh goes with its box, by the axis-aligned map from the
input box onto the refined one.

Many files in one process: ``sdm refine A.json B.json ... -o OUT_DIR [--workers N]`` (or a folder of
``.json`` files, or a quoted glob such as ``'gen/*.json'``) writes ``OUT_DIR/<name>.json`` and
``OUT_DIR/<name>.report.json`` for every input and ``OUT_DIR/summary.json``; a bad file is reported and
the others go on.

Exit codes: 0 optimal; 3 infeasible (no OUT; the conflicting relations are printed); 4 time limit (OUT
written with status ``time_limit`` when a solution exists); 1 bad input or a solver error. For many files:
the first that applies of 1 (a file was bad or failed), 3 (one was infeasible), 4 (one hit the time
limit), else 0.
"""

from __future__ import annotations

import json
import sys

from .._defaults import REFINE
from ..io import atomic_write_text, read_layout, write_layout
from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("refine", help="refine part boxes exactly (support, symmetry, equal length, stability)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("layout", nargs="*", help="input sdm-layout JSON file (a shape folder with --meshes); several "
                   "files, a folder of .json files or a quoted glob refine them all into the folder -o")
    p.add_argument("-o", "--output", help="refined sdm-layout JSON file to write (a shape folder with --meshes; "
                   "a folder for many inputs)")
    p.add_argument("--workers", type=int, default=1, help="processes for many inputs (default 1)")
    _args.add_scheduler(p, "refine many inputs")
    p.add_argument("--meshes", action="store_true",
                   help="input and output are shape folders: the part meshes move with their boxes")
    p.add_argument("--backend", default=REFINE.backend, help=f"solver backend (default {REFINE.backend}; see "
                   "--list-backends)")
    p.add_argument("--alpha", type=float, default=REFINE.alpha, help=f"weight of size changes (default {REFINE.alpha:g})")
    p.add_argument("--formulation", choices=("contact", "paper"), default=REFINE.formulation,
                   help=f"contact: parts may touch, footprints keep the input's nesting (what real shapes satisfy); "
                   f"paper: the paper's MIQP with its contact band (default {REFINE.formulation})")
    p.add_argument("--eps", type=float, default=REFINE.eps,
                   help=f"contact band in supported half sizes (--formulation paper; default {REFINE.eps:g})")
    p.add_argument("--ground-y", type=float, default=None, help="floor height (default: lowest input face)")
    p.add_argument("--time-limit", type=float, default=REFINE.time_limit,
                   help=f"seconds per solve (default {REFINE.time_limit:g})")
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
    if _is_batch(args):
        return _run_many(args)
    args.layout = args.layout[0]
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
    from ..exceptions import InvalidInputError

    if args.export and Path(args.export).suffix.lower() not in (".lp", ".mps"):
        raise InvalidInputError(f"--export must name a .lp or .mps file; got {args.export!r}")
    outputs = [Path(p).resolve() for p in (args.output, args.report, args.export) if p]
    if len(set(outputs)) < len(outputs):
        raise InvalidInputError("-o, --report and --export must name different files (one would overwrite another)")
    parts = None
    if args.meshes:
        from ..io.shape_folder import read_shape_folder

        layout, parts = read_shape_folder(source)
    else:
        layout = read_layout(args.layout)
    if args.export:
        path = export_problem(build_problem(layout, alpha=args.alpha, eps=args.eps, ground_y=args.ground_y,
                                             formulation=args.formulation),
                              args.export)
        print(f"wrote {path}")
        if not args.output:
            return 0
    if not args.output:
        print("error: give -o OUT.json for the refined layout" + (" (-o OUT_FOLDER with --meshes)" if parts else ""))
        return 1
    result = refine(layout, backend=args.backend, alpha=args.alpha, eps=args.eps, ground_y=args.ground_y,
                    time_limit=args.time_limit, formulation=args.formulation)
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


_GLOB = set("*?[")


def _is_batch(args) -> bool:
    from pathlib import Path

    first = Path(args.layout[0])
    shape_folder = (first / "layout.json").is_file() and (first / "parts").is_dir()  # --meshes was forgotten
    return len(args.layout) > 1 or (not args.meshes and first.is_dir() and not shape_folder) or (
        not first.exists() and bool(_GLOB & set(args.layout[0])))


def _inputs(patterns) -> list:
    """The layout files named by `patterns`: files, folders (their .json files) and globs, in order."""
    import glob
    from pathlib import Path

    from ..exceptions import InvalidInputError

    files = []
    for pattern in patterns:
        path = Path(pattern)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() == ".json" and p.is_file()
                           and not p.name.endswith(".report.json") and p.name != "summary.json")
            if not found:
                raise InvalidInputError(f"folder {pattern!r} holds no .json layout file")
            files += found
        elif not path.exists() and _GLOB & set(pattern):
            found = sorted(Path(p) for p in glob.glob(pattern) if Path(p).is_file())
            if not found:
                raise InvalidInputError(f"the pattern {pattern!r} matches no file")
            files += found
        else:
            files.append(path)  # a missing file is reported with the others
    return files


def _run_many(args) -> int:
    """Refine every input into the folder -o (one refined layout and one report each, and a summary)."""
    import time
    from pathlib import Path

    from ..exceptions import InvalidInputError, SdmError
    from ..io._lock import folder_lock
    from ..refine import refine_many
    from .main import describe_os_error

    if args.meshes:
        raise InvalidInputError("--meshes refines one shape folder at a time; give one folder")
    if args.export:
        raise InvalidInputError("--export writes one problem; give one input file")
    if not args.output:
        raise InvalidInputError("many inputs need -o OUT_DIR, the folder for the refined layouts")
    if isinstance(args.workers, bool) or args.workers < 1:
        raise InvalidInputError(f"--workers must be an integer >= 1; got {args.workers}")
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"-o {args.output!r} is a file; many inputs are written into a folder")
    files = _inputs(args.layout)
    stems: dict = {}
    files = list(dict.fromkeys(f.resolve() for f in files))  # one file named twice is one input
    for f in files:
        if f.stem == "summary" or f.stem.endswith(".report"):
            raise InvalidInputError(f"{str(f)!r} would be written over {f.stem}.json, a name the outputs use "
                                    "(summary.json, NAME.report.json); rename it")
        if f.stem in stems and stems[f.stem] != f:
            raise InvalidInputError(f"{str(stems[f.stem])!r} and {str(f)!r} would both be written as "
                                    f"{f.stem}.json in {args.output!r}; rename one of them")
        stems[f.stem] = f
    started = time.perf_counter()
    rows, layouts, slots = [], [], []
    for f in files:
        try:
            layouts.append(read_layout(f))
            slots.append(len(rows))
            rows.append({"input": str(f), "output": None, "status": None})
        except SdmError as err:
            rows.append({"input": str(f), "output": None, "status": "bad input", "message": str(err)})
        except OSError as err:
            rows.append({"input": str(f), "output": None, "status": "bad input", "message": describe_os_error(err)})
    client = _args.dask_client(args) if layouts else None
    try:
        with folder_lock(out, what="sdm refine"):
            results = refine_many(layouts, workers=args.workers, executor=client, backend=args.backend,
                                  alpha=args.alpha, eps=args.eps, ground_y=args.ground_y, time_limit=args.time_limit,
                                  formulation=args.formulation, progress=len(layouts) > 1) if layouts else []
            _write_many(out, rows, slots, results, started, args)
    finally:
        if client is not None:
            client.close()
    return _print_many(rows, out, started)


def _write_many(out, rows, slots, results, started, args) -> None:
    """One refined layout and report per input, and summary.json (rows updated in place)."""
    import time
    from pathlib import Path

    from ..refine import Status

    for k, result in zip(slots, results):
        row, stem = rows[k], Path(rows[k]["input"]).stem
        report = result.report()
        atomic_write_text(out / f"{stem}.report.json", json.dumps(report, indent=2) + "\n")
        row.update(status=result.status.value, objective=result.objective, backend=result.backend,
                   max_violation_before=result.max_violation_before,
                   max_violation_after=result.max_violation_after if result.layout is not None else None,
                   seconds=result.total_time, report=str(out / f"{stem}.report.json"))
        if result.status is Status.INFEASIBLE:
            row["message"] = "; ".join(r.describe() for r in result.conflict) or result.message
        elif result.message:
            row["message"] = result.message
        if result.layout is not None:
            refined = result.layout.replace(extra={**result.layout.extra, "refinement": report})
            row["output"] = str(write_layout(refined, out / f"{stem}.json"))
    summary = {"inputs": len(rows), "counts": _counts(rows), "seconds": time.perf_counter() - started,
               "workers": args.workers, "scheduler": args.scheduler, "files": rows}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n")


def _counts(rows) -> dict:
    counts: dict = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    return counts


def _print_many(rows, out, started) -> int:
    import time
    from pathlib import Path

    counts = _counts(rows)
    width = max(len(Path(r["input"]).name) for r in rows)
    for row in rows:
        detail = (f"objective {row['objective']:.6g}, largest violation {row['max_violation_before']:.3g} -> "
                  f"{row['max_violation_after'] if row['max_violation_after'] is not None else float('nan'):.3g}, "
                  f"{row['seconds'] * 1e3:.1f} ms") if "objective" in row else row.get("message", "")
        print(f"{Path(row['input']).name:<{width}}  {row['status']}: {detail}")
    print(f"{len(rows)} inputs: " + ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
          + f"; wrote {out / 'summary.json'} in {time.perf_counter() - started:.1f} s")
    if counts.get("bad input") or counts.get("error"):
        return 1
    return 3 if counts.get("infeasible") else 4 if counts.get("time_limit") else 0
