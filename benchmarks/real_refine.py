"""Refinement of real structures: each shape of ../shared/realdev analyzed (`sdm analyze`), then refined
by `disjunctive` (the default) and `milp` side by side in one run; median of 3 solves, nodes, status.

    .venv/bin/python benchmarks/real_refine.py [--realdev ../shared/realdev] [--repeats 3]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from refine_solvers import write_section

from sdm_core import read_layout
from sdm_core.refine import build_problem, refine

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ("disjunctive", "milp")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--realdev", default=str(ROOT.parent / "shared" / "realdev"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--time-limit", type=float, default=60.0)
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="sdm-real-refine-"))
    rows = ["| shape | parts | supports | binaries | " + " | ".join(f"{b} status | {b} median s | {b} nodes"
                                                               for b in BACKENDS) + " | milp / disjunctive |",
            "|---|---:|---:|---:|" + "---|---:|---:|" * len(BACKENDS) + "---:|"]
    for truth in sorted(Path(args.realdev).glob("*/*/truth.json")):
        shape, category = truth.parent, truth.parent.parent.name
        out = work / f"{shape.name}.json"
        subprocess.run([str(Path(sys.executable).with_name("sdm")), "analyze", str(shape / "parts"), "--category",
                        category, "-o", str(out)], check=True, capture_output=True)
        layout = read_layout(out)
        cells, medians = [], {}
        for backend in BACKENDS:
            times, result = [], None
            for _ in range(args.repeats):
                started = time.perf_counter()
                result = refine(layout, backend=backend, time_limit=args.time_limit, formulation="paper")
                times.append(time.perf_counter() - started)
            medians[backend] = statistics.median(times)
            cells.append(f"{result.status.value} | {medians[backend]:.3f} | {result.nodes}")
        rows.append(f"| {category}/{shape.name} | {layout.n_parts} | {len(layout.support)} | "
                    f"{build_problem(layout).n_binary} | " + " | ".join(cells)
                    + f" | {medians['milp'] / medians['disjunctive']:.1f}x |")
        print(rows[-1], flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    text = ("Each real development shape analyzed by `sdm analyze --category`, its layout refined (the analyzed "
            f"relations, formulation 'paper'), median of {args.repeats} solves per backend in one run, time limit "
            f"{args.time_limit:g} s. Peak memory {peak:.0f} MiB. Node QPs by DAQP (degenerate "
            "active sets of real shapes defeated quadprog), reliability branching and a rounding incumbent: Table13 "
            "took 60 s without a solution in the issue, 4.9 s with the DAQP fallback, 0.12 s now.\n\n"
            + "\n".join(rows))
    write_section("Refinement of real structures", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
