"""Refinement backends side by side on chairs, tables and stacks (clean and perturbed, 7 seeds each).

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

RESULTS = Path(__file__).with_name("RESULTS.md")


def targets(seeds: int, many: int) -> str:
    chairs = [perturb(make_chair_layout(s, base="legs", arms=False, stretchers="box"), s) for s in range(seeds)]
    stacks = [perturb(make_stack_layout(30, s), s) for s in range(seeds)]
    lines = ["| target | measured (median) | goal |", "|---|---:|---:|"]
    for name, layouts, goal in (("auto, perturbed 10-part chair, total ms", chairs, 2.0),
                                ("auto, perturbed 30-part stack, total ms", stacks, 20.0)):
        times, statuses = [], []
        for layout in layouts:
            for _ in range(5):
                start = time.perf_counter()
                result = refine(layout)
                times.append(1e3 * (time.perf_counter() - start))
            statuses.append(result.status.value)
        ok = all(s == "optimal" for s in statuses)
        lines.append(f"| {name} | {statistics.median(times):.2f} ms ({'all optimal' if ok else statuses}) | "
                     f"<= {goal:g} ms |")
    batch = [perturb(make_chair_layout(s), s) for s in range(many)]
    refine_many(batch[:50], workers=2)  # warm the pool path once
    start = time.perf_counter()
    results = refine_many(batch, workers=2)
    rate = len(batch) / (time.perf_counter() - start)
    n_opt = sum(r.status.value == "optimal" for r in results)
    lines.append(f"| refine_many, {many} perturbed chairs, 2 workers | {rate:.0f} layouts/s ({n_opt} optimal) | "
                 ">= 500 layouts/s |")
    return "\n".join(lines)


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
    rows = run_benchmark(seeds=args.seeds, repeats=args.repeats, families=["chair"] if args.quick else None,
                         progress=lambda text: print(f"... {text}", file=sys.stderr, flush=True))
    table = format_table(rows)
    goal = targets(args.seeds, args.many)
    header = (f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()} ({platform.python_version()}), "
              f"2 cores, one run, {args.seeds} seeds per cell, median of {args.repeats} repeats per layout; "
              f"total = refine() including problem construction, polishing and the box check; peak KiB = Python "
              f"heap peak of one extra solve (tracemalloc; native solver memory not included); max rel. obj. "
              f"diff = against enumerate where it applies, else disjunctive (for the relaxed baseline: its "
              f"objective relative to the exact one, negative = below the true optimum because it drops the "
              f"integers). Wall time of the whole run: {time.time() - started:.0f} s.")
    write_section("Refinement backends", header + "\n\n" + table + "\n\n### Targets\n\n" + goal)
    print(table)
    print()
    print(goal)
    return 0


if __name__ == "__main__":
    sys.exit(main())
