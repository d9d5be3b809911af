"""Refinement backends side by side on chairs, tables, stacks, airplanes and the analyzed real shapes.

Writes the table to benchmarks/RESULTS.md (section "Refinement backends") and prints it. Run:

    .venv/bin/python benchmarks/refine_solvers.py [--seeds 7] [--repeats 3] [--quick]

Also measures the performance targets of the refinement issue: `auto` on perturbed 10-part chairs and
30-part stacks (median total time including problem construction), and `refine_many` throughput on 1000
perturbed chairs with 2 workers.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

from sdm_core.bench.refine import format_table, run_benchmark
from sdm_core.datasets import make_chair_layout, make_stack_layout, perturb
from sdm_core.refine import refine, refine_many
from sdm_core.refine.backends import registered_backends

RESULTS = Path(__file__).with_name("RESULTS.md")
ROOT = Path(__file__).resolve().parents[1]


def calibration_ms() -> float:
    """A fixed workload like the refiner's, timed: 3M Python additions and 20,000 small numpy calls. This
    machine's speed drifts by up to 2.5x within an hour; this says which phase a table was measured in
    (about 230 ms in a fast phase, 450-500 in a slow one)."""
    import numpy as np

    start, total = time.perf_counter(), 0
    for i in range(3_000_000):
        total += i
    a = np.arange(60.0)
    for _ in range(20_000):
        np.maximum(a, 0.5).sum()
    return 1e3 * (time.perf_counter() - start)


def targets(seeds: int, many: int) -> str:
    """The refinement issue's targets: cold (no cached structure) and cached medians, refine_many rates."""
    from sdm_core.refine.problem import STRUCTURES

    chairs = [perturb(make_chair_layout(s, base="legs", arms=False, stretchers="box"), s) for s in range(seeds)]
    stacks = [perturb(make_stack_layout(s, n_parts=30), s) for s in range(seeds)]
    refine(chairs[0])  # imports and first-call costs out of the way
    before = calibration_ms()
    lines = ["| target | measured (median) | goal |", "|---|---:|---:|"]
    for formulation in ("paper", "contact"):
        for name, layouts, goals in (("perturbed 10-part chair", chairs, (2.0, 1.0)),
                                     ("perturbed 30-part stack", stacks, (20.0, 20.0))):
            cold, cached, statuses = [], [], []
            for layout in layouts:
                for _ in range(5):
                    STRUCTURES.clear()
                    start = time.perf_counter()
                    result = refine(layout, formulation=formulation)
                    cold.append(1e3 * (time.perf_counter() - start))
                for _ in range(5):
                    start = time.perf_counter()
                    result = refine(layout, formulation=formulation)
                    cached.append(1e3 * (time.perf_counter() - start))
                statuses.append(result.status.value)
            ok = "all optimal" if all(s == "optimal" for s in statuses) else str(statuses)
            lines.append(f"| auto, {formulation}, {name}, total ms, cold | {statistics.median(cold):.2f} ms ({ok}) | "
                         f"<= {goals[0]:g} ms |")
            lines.append(f"| auto, {formulation}, {name}, total ms, cached structure | {statistics.median(cached):.2f} ms"
                         f" | <= {goals[1]:g} ms |")
    batch = [perturb(make_chair_layout(s), s) for s in range(many)]
    refine_many(batch[:50], workers=2)  # warm the pool path once
    rates = {}
    for workers in (1, 2):
        start = time.perf_counter()
        results = refine_many(batch, workers=workers, formulation="paper")
        rates[workers] = len(batch) / (time.perf_counter() - start)
        n_opt = sum(r.status.value == "optimal" for r in results)
        lines.append(f"| refine_many (paper), {many} perturbed chairs, {workers} worker{'s' if workers > 1 else ''} | "
                     f"{rates[workers]:.0f} layouts/s ({n_opt} optimal) | "
                     f"{'>= 500 layouts/s' if workers == 2 else '-'} |")
    lines.append(f"| refine_many speed-up, 2 workers over 1 | {rates[2] / rates[1]:.2f}x | - |")
    return (f"Measured {time.strftime('%Y-%m-%d %H:%M')}. Machine phase: the calibration (`calibration_ms`) took "
            f"{before:.0f} ms before this table and {calibration_ms():.0f} ms after it (about 230 ms when the machine "
            "is fast; compare changes with `benchmarks/refine_ab.py`, which interleaves two checkouts in one "
            "process).\n\n" + "\n".join(lines))


def write_section(title: str, body: str) -> None:
    text = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n"
    marker = f"## {title}"
    if marker in text:
        head, _, rest = text.partition(marker)
        tail = rest.split("\n## ", 1)
        text = head + marker + "\n\n" + body + "\n" + ("\n## " + tail[1] if len(tail) > 1 else "")
    else:
        text = text.rstrip() + f"\n\n{marker}\n\n{body}\n"
    RESULTS.write_text(text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=7)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--many", type=int, default=1000)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 1 repeat, chairs only (a smoke run)")
    parser.add_argument("--targets-only", action="store_true", help="re-measure only the targets table")
    args = parser.parse_args(argv)
    if args.targets_only:
        goal = targets(args.seeds, args.many)
        text = RESULTS.read_text()
        head, marker, rest = text.partition("### Targets\n\n")
        tail = rest.split("\n## ", 1)
        RESULTS.write_text(head + marker + goal + "\n" + ("\n## " + tail[1] if len(tail) > 1 else ""))
        print(goal)
        return 0
    if args.quick:
        args.seeds, args.repeats, args.many = 2, 1, 100
    started = time.time()
    progress = lambda text: print(f"... {text}", file=sys.stderr, flush=True)  # noqa: E731
    rows = run_benchmark(seeds=args.seeds, repeats=args.repeats, families=["chair"] if args.quick else None,
                         progress=progress)
    if not args.quick:  # the real family without bonmin: it ran past 3 minutes on the first real shapes
        rows += run_benchmark(backends=[b for b in registered_backends() if b != "bonmin"], families=[],
                              repeats=args.repeats, real=ROOT / "tests" / "refine" / "data" / "real",
                              progress=progress)
    table = format_table(rows)
    goal = targets(args.seeds, args.many)
    header = (f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()} ({platform.python_version()}), "
              f"2 cores, one run, {args.seeds} seeds per cell, median of {args.repeats} repeats per layout; "
              f"total = refine() including problem construction, polishing and the box check; peak KiB = Python "
              f"heap peak of one extra solve (tracemalloc; native solver memory not included); max rel. obj. "
              f"diff = against enumerate where it applies, else disjunctive (for the relaxed baseline: its "
              f"objective relative to the exact one, negative = below the true optimum because it drops the "
              f"integers). Family `real`: the 12 development shapes of ../shared/realdev analyzed by `sdm analyze` "
              f"(tests/refine/data/real, 3-24 parts), as analyzed and perturbed; `airplane`: procedural airplanes "
              f"whose engines hang from the wings (`above` supports); bonmin is not run on `real` (the first real "
              f"shapes kept it past 3 minutes at its 60 s limit per shape). Wall time of the whole run: "
              f"{time.time() - started:.0f} s.")
    write_section("Refinement backends", header + "\n\n" + table + "\n\n### Targets\n\n" + goal)
    print(table)
    print()
    print(goal)
    return 0


if __name__ == "__main__":
    sys.exit(main())
