"""The refiner of this checkout against another one, side by side in one process (interleaved rounds).

This machine's speed drifts by up to 2.5x within an hour (a fixed Python loop: 165 to 400 ms), so a
change is judged by the ratio of two refiners timed in alternating rounds of one process, never by
absolute times taken at different moments. Run:

    git worktree add /tmp/base <commit>
    .venv/bin/python benchmarks/refine_ab.py /tmp/base [--rounds 15]

The baseline's ``sdm_core`` is copied under another package name (its imports are relative) so both load
in one interpreter. Cases: the refinement issue's targets (perturbed 10-part chairs and 30-part stacks,
seeds 0-6), cold (no cached structure) and cached, both formulations. Prints a table and, with
``--write``, puts it in benchmarks/RESULTS.md under "Refinement backends" / "Side by side".
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")
ROOT = Path(__file__).resolve().parents[1]
CASES = [(form, kind, mode) for kind in ("chair", "stack") for form in ("paper", "contact")
         for mode in ("cold", "cached")]


def load_baseline(checkout: Path, into: Path):
    """The baseline checkout's sdm_core, imported as ``sdm_baseline``."""
    source = checkout / "sdm_core"
    if not (source / "refine").is_dir():
        raise SystemExit(f"{checkout} has no sdm_core/refine: give the root of a checkout")
    shutil.copytree(source, into / "sdm_baseline", ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, str(into))
    return importlib.import_module("sdm_baseline.refine"), importlib.import_module("sdm_baseline.refine.problem"), \
        importlib.import_module("sdm_baseline.datasets")


def layouts(datasets, kind: str):
    if kind == "chair":
        return [datasets.perturb(datasets.make_chair_layout(s, base="legs", arms=False, stretchers="box"), s)
                for s in range(7)]
    try:
        stacks = [datasets.make_stack_layout(s, n_parts=30) for s in range(7)]
    except TypeError:  # checkouts before make_stack_layout(seed, *, n_parts)
        stacks = [datasets.make_stack_layout(30, s) for s in range(7)]
    return [datasets.perturb(stack, s) for s, stack in enumerate(stacks)]


def measure(sides, form: str, kind: str, mode: str, rounds: int) -> list[tuple[float, float]]:
    """(median ms per refine, peak KiB of one round) per side, rounds alternating between the sides."""
    inputs = [layouts(datasets, kind) for _, _, datasets in sides]
    for (refine, _, _), batch in zip(sides, inputs):
        refine.refine(batch[0], formulation=form)  # first-call costs out of the way
    times = [[] for _ in sides]
    for _ in range(rounds):
        for k, ((refine, problem, _), batch) in enumerate(zip(sides, inputs)):
            start = time.perf_counter()
            for layout in batch:
                if mode == "cold":
                    problem.STRUCTURES.clear()
                refine.refine(layout, formulation=form)
            times[k].append(1e3 * (time.perf_counter() - start) / len(batch))
    peaks = []
    for (refine, problem, _), batch in zip(sides, inputs):
        tracemalloc.start()
        for layout in batch:
            if mode == "cold":
                problem.STRUCTURES.clear()
            refine.refine(layout, formulation=form)
        peaks.append(tracemalloc.get_traced_memory()[1] / 1024)
        tracemalloc.stop()
    return [(statistics.median(t), p) for t, p in zip(times, peaks)]


def write_subsection(title: str, body: str, *, before: str) -> None:
    """Replace (or insert before the heading `before`) the subsection `title` of benchmarks/RESULTS.md."""
    text = RESULTS.read_text()
    marker = f"### {title}\n\n"
    if marker in text:
        head, _, rest = text.partition(marker)
        cut = min((i for i in (rest.find("\n### "), rest.find("\n## ")) if i >= 0), default=len(rest))
        text = head + marker + body + "\n" + rest[cut:]
    else:
        head, found, rest = text.partition(before)
        if not found:
            raise SystemExit(f"benchmarks/RESULTS.md has no {before!r} heading")
        text = head + marker + body + "\n\n" + found + rest
    RESULTS.write_text(text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("baseline", type=Path, help="root of the checkout to compare against")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--label", default=None, help="how the baseline is named in the table")
    parser.add_argument("--write", action="store_true", help="write the table to benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import sdm_core.datasets
    import sdm_core.refine
    import sdm_core.refine.problem

    with tempfile.TemporaryDirectory() as tmp:
        base = load_baseline(args.baseline.resolve(), Path(tmp))
        work = (sdm_core.refine, sdm_core.refine.problem, sdm_core.datasets)
        label = args.label or args.baseline.name
        lines = [f"| case | {label} ms | this checkout ms | ratio | {label} peak KiB | this peak KiB |",
                 "|---|---:|---:|---:|---:|---:|"]
        for form, kind, mode in CASES:
            (b, bp), (w, wp) = measure([base, work], form, kind, mode, args.rounds)
            lines.append(f"| {form}, perturbed {'10-part chair' if kind == 'chair' else '30-part stack'}, {mode} | "
                         f"{b:.2f} | {w:.2f} | {w / b:.2f} | {bp:.0f} | {wp:.0f} |")
            print(lines[-1], flush=True)
    table = "\n".join(lines)
    if args.write:
        note = (f"`benchmarks/refine_ab.py` {time.strftime('%Y-%m-%d')}: medians of {args.rounds} interleaved "
                "rounds in one process (7 layouts per round; peak = Python heap of one round, tracemalloc).")
        write_subsection("Side by side", note + "\n\n" + table, before="### Targets")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
