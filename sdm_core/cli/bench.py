"""`sdm bench refine`: the refinement benchmark for solver people (same suite as benchmarks/)."""

from __future__ import annotations

import sys

from .._defaults import REFINE


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark suite (refine)")
    p.add_argument("suite", choices=["refine"], help="which suite")
    p.add_argument("--backends", nargs="+", help="backends to run (default: all installed)")
    p.add_argument("--families", nargs="+", choices=["airplane", "chair", "stack", "table"],
                   help="procedural families (default all)")
    p.add_argument("--real", metavar="DIR", help="also a family of your own sdm-layout files (e.g. analyzed shapes)")
    p.add_argument("--sizes", nargs="+", type=int, help="part counts (default: each family's sizes)")
    p.add_argument("--seeds", type=int, default=7, help="layouts per cell (default 7)")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats per layout (default 3)")
    p.add_argument("--time-limit", type=float, default=REFINE.time_limit,
                   help=f"seconds per solve (default {REFINE.time_limit:g})")
    p.add_argument("--export-dir", help="also write every problem as .lp and .mps here")
    p.add_argument("--formulation", choices=("paper", "contact"), default="paper",
                   help="the refinement problem benchmarked (default paper: the MIQP; contact is a QP)")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..bench.refine import format_table, run_benchmark

    rows = run_benchmark(backends=args.backends, families=args.families, sizes=args.sizes, seeds=args.seeds,
                         repeats=args.repeats, time_limit=args.time_limit, export_dir=args.export_dir,
                         real=args.real, formulation=args.formulation, progress=lambda text: print(f"... {text}", file=sys.stderr))
    print(format_table(rows))
    if args.export_dir:
        print(f"\nproblems written to {args.export_dir}/ (.lp and .mps)")
    return 0
