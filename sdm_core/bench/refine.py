"""The refinement benchmark suite (shipped for solver people: `sdm bench refine`).

Families: chairs (6, 8, 10 parts), tables (5, 8), stacks of posts and slabs (6 ... 30 parts), each clean
and perturbed, over several seeds; every installed backend on the same problems, side by side in one
run; plus the continuous relaxation (the official code's approach: integers relaxed to [0, 1]) as a
baseline, with how often its boxes violate containment. Times are medians (over `repeats` runs per
layout, one run when a solve takes over 0.5 s, then over the layouts); peak memory is the Python heap
peak of one extra solve (tracemalloc), beside the time.
"""

from __future__ import annotations

import statistics
import time
import tracemalloc
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..datasets import make_bookcase_layout, make_chair_layout, make_stack_layout, make_table_layout, perturb
from ..exceptions import BackendCapabilityError, BackendUnavailableError, InvalidInputError
from ..refine.api import refine
from ..refine.backends import get_backend, registered_backends
from ..refine.problem import build_problem
from ..refine.result import Status
from ..refine.violations import compute_violations

__all__ = ["FAMILIES", "make_instances", "run_benchmark", "relaxation_baseline", "format_table", "BenchRow"]

_CHAIR = {6: ("legs", False, "none"), 8: ("legs", True, "none"), 10: ("legs", False, "box")}
_TABLE = {5: ("legs", False, "none"), 8: ("legs", False, "h")}
FAMILIES = {"chair": tuple(_CHAIR), "table": tuple(_TABLE), "stack": (6, 10, 14, 20, 30), "airplane": (8,),
            "bookcase": (7, 10)}
"""Family -> part counts. ``airplane`` (about 8 parts; its engines hang from the wings: ``above`` supports)
varies its part count with the seed; its size is nominal. ``bookcase``: side panels, a top, shelves and a
back panel (shelves and back held from the side by both panels): 3 and 6 shelves. A folder of sdm-layout files (e.g. analyzed real
shapes) is a further family through ``run_benchmark(real=...)``."""


def make_instances(family: str, size: int, seeds: Iterable[int], perturbed: bool):
    """The benchmark layouts of one (family, size, clean/perturbed) cell."""
    out = []
    for seed in seeds:
        if family == "chair":
            base, arms, st = _CHAIR[size]
            layout = make_chair_layout(seed, base=base, arms=arms, stretchers=st)
        elif family == "table":
            base, shelf, st = _TABLE[size]
            layout = make_table_layout(seed, base=base, shelf=shelf, stretchers=st)
        elif family == "stack":
            layout = make_stack_layout(seed, n_parts=size)
        elif family == "bookcase":
            layout = make_bookcase_layout(seed, shelves=size - 4, back=True)
        elif family == "airplane":
            from ..datasets import make_layout

            layout = make_layout("airplane", seed)
        else:
            raise InvalidInputError(f"`family` must be one of {sorted(FAMILIES)}; got {family!r}")
        out.append(perturb(layout, seed) if perturbed else layout)
    return out


@dataclass
class BenchRow:
    family: str
    size: int
    perturbed: bool
    backend: str
    n: int
    optimal: int
    solve_ms: float
    total_ms: float
    nodes: float
    peak_kib: float
    max_rel_diff: float  # largest relative objective difference to the reference backend
    violating: int = 0  # relaxation baseline: results violating containment


def relaxation_baseline(layout) -> tuple[float, dict]:
    """The continuous relaxation (binaries in [0, 1]) solved by HiGHS's QP: (objective, violations);
    ``(nan, None)`` when HiGHS finds no solution even at a feasibility tolerance of 1e-7 (or takes more
    than 10 s: its QP solver can cycle on degenerate relaxations)."""
    import scipy.sparse as sp

    from ..refine.formulation import bounds_all, mixed_integer_rows
    from ..refine.qp import highs_qp

    problem = build_problem(layout, formulation="paper")
    A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
    n_all, n = problem.n_variables, problem.n_continuous
    lb, ub = bounds_all(problem)
    hessian = sp.diags_array(np.concatenate([2.0 * problem.weights, np.zeros(n_all - n)]), format="csc")
    hessian.eliminate_zeros()
    solution = None
    for tolerance in (1e-10, 1e-7):  # HiGHS 1.16's QP solver fails on some relaxations at 1e-10
        solution = highs_qp(hessian, np.concatenate([-2.0 * problem.weights * problem.x0, np.zeros(n_all - n)]),
                            sp.vstack([A_eq, A_ub], format="csc"),
                            np.concatenate([b_eq, -np.inf * np.ones(A_ub.shape[0])]), np.concatenate([b_eq, b_ub]),
                            lb, ub, tolerance=tolerance, time_limit=10.0)
        if solution is not None:
            break
    if solution is None:
        return float("nan"), None
    x = solution[:n]
    centers, halves = problem.to_boxes(np.clip(x, problem.lb, problem.ub))
    refined = layout.with_boxes(centers, np.maximum(halves, 0.0), allow_degenerate=True)
    return problem.objective(x), compute_violations(refined, reference=layout, ground_y=problem.ground_y,
                                                    formulation="paper")


def run_benchmark(*, backends: Sequence[str] | None = None, families: Sequence[str] | None = None,
                  sizes: Sequence[int] | None = None, seeds: int = 7, repeats: int = 3, time_limit: float = 60.0,
                  export_dir: str | Path | None = None, progress=None,
                  real: str | Path | None = None, formulation: str = "paper") -> list[BenchRow]:
    """Run every backend on every instance; rows per (family, size, clean/perturbed, backend).

    `formulation` is the refinement's (default ``"paper"``: the MIQP the backends are benchmarked on;
    ``"contact"`` is a convex QP). The relaxation baseline is always of the paper's MIQP.

    The first available backend in `backends` order that solves all instances exactly is the reference
    for `max_rel_diff` (``enumerate`` where it applies, else ``disjunctive``). `real`, a folder of
    sdm-layout files (analyzed real shapes), adds the family ``real`` (size 0: the files' own sizes; its
    "clean" cell is the files as given, "perturbed" the files perturbed).
    """
    names = list(backends or [b for b in registered_backends()])
    solvers = {}
    for name in names:
        try:
            solvers[name] = get_backend(name)
        except BackendUnavailableError:
            continue
    rows: list[BenchRow] = []
    cells = [(family, size, perturbed, None) for family in (sorted(FAMILIES) if families is None else families)
             for size in sizes or FAMILIES[family] if size in FAMILIES[family] for perturbed in (False, True)]
    if real is not None:
        from ..io import read_layout

        files = sorted(Path(real).glob("*.json"))
        if not files:
            raise InvalidInputError(f"`real` must be a folder of sdm-layout .json files; {str(real)!r} has none")
        found = [read_layout(f) for f in files]
        cells += [("real", 0, False, found), ("real", 0, True, [perturb(lay, k) for k, lay in enumerate(found)])]
    for family, size, perturbed, given in cells:
        layouts = given if given is not None else make_instances(family, size, range(seeds), perturbed)
        if export_dir is not None:
            from ..refine.export import export_problem

            for k, layout in enumerate(layouts):
                stem = f"{family}{size}_{'perturbed' if perturbed else 'clean'}_{k}"
                export_problem(build_problem(layout, formulation=formulation), Path(export_dir) / f"{stem}.lp")
                export_problem(build_problem(layout, formulation=formulation), Path(export_dir) / f"{stem}.mps")
        objectives: dict[str, list[float]] = {}
        for name, solver in solvers.items():
            if progress:
                progress(f"{family} {size} {'perturbed' if perturbed else 'clean'} {name}")
            solve, total, nodes, objs, optimal = [], [], [], [], 0
            try:
                for layout in layouts:
                    times = []
                    for _ in range(repeats):
                        start = time.perf_counter()
                        result = refine(layout, backend=solver, time_limit=time_limit, formulation=formulation)
                        times.append((time.perf_counter() - start, result.solve_time))
                        if times[0][0] > 0.5:  # slow solves are timed once: the run stays bounded
                            break
                    total.append(statistics.median(t for t, _ in times))
                    solve.append(statistics.median(s for _, s in times))
                    nodes.append(result.nodes if result.nodes is not None else np.nan)
                    objs.append(result.objective if result.status.has_solution else np.nan)
                    optimal += result.status is Status.OPTIMAL
                tracemalloc.start()
                refine(layouts[0], backend=solver, time_limit=time_limit, formulation=formulation)
                peak = tracemalloc.get_traced_memory()[1] / 1024
                tracemalloc.stop()
            except BackendCapabilityError:
                continue
            objectives[name] = objs
            rows.append(BenchRow(family, size, perturbed, name, len(layouts), optimal,
                                 1e3 * statistics.median(solve), 1e3 * statistics.median(total),
                                 float(np.nanmedian(nodes)) if not np.all(np.isnan(nodes)) else float("nan"),
                                 peak, float("nan")))
        reference = next((objectives[r] for r in ("enumerate", "disjunctive") if r in objectives), None)
        if reference is not None:
            for row in rows[-len(objectives):]:
                mine = np.array(objectives[row.backend])
                ref = np.array(reference)
                row.max_rel_diff = float(np.nanmax(np.abs(mine - ref) / np.maximum(np.abs(ref), 1e-12)))
        # the official code's approach: integers relaxed
        start = time.perf_counter()
        relaxed = [relaxation_baseline(layout) for layout in layouts]
        elapsed = (time.perf_counter() - start) / len(layouts)
        violating = sum(v["containment"] > 1e-6 * layout.size for (_, v), layout in zip(relaxed, layouts)
                        if v is not None)
        diffs = [(obj - ref) / max(abs(ref), 1e-12) for (obj, v), ref in zip(relaxed, reference or [])
                 if v is not None]
        solved = sum(v is not None for _, v in relaxed)  # n of the row: relaxations HiGHS solved
        rows.append(BenchRow(family, size, perturbed, "relaxed (baseline)", solved, 0, 1e3 * elapsed,
                             1e3 * elapsed, float("nan"), float("nan"),
                             float(np.min(diffs)) if diffs else float("nan"), violating))
    return rows


def format_table(rows: Sequence[BenchRow]) -> str:
    """A Markdown table of the rows, with each backend's total time as a ratio to the fastest exact one."""
    lines = ["| family | parts | input | backend | optimal | solve ms (median) | total ms (median) | x fastest | "
             "nodes | peak KiB | max rel. obj. diff | containment violated |",
             "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    cells: dict[tuple, list[BenchRow]] = {}
    for row in rows:
        cells.setdefault((row.family, row.size, row.perturbed), []).append(row)
    for group in cells.values():
        exact = [r.total_ms for r in group if not r.backend.startswith("relaxed") and r.optimal == r.n]
        fastest = min(exact) if exact else float("nan")
        for r in group:
            relaxed = r.backend.startswith("relaxed")
            lines.append(
                f"| {r.family} | {r.size or 'each'} | {'perturbed' if r.perturbed else 'clean'} | {r.backend} | "
                f"{'-' if relaxed else f'{r.optimal}/{r.n}'} | {r.solve_ms:.2f} | {r.total_ms:.2f} | "
                f"{'-' if relaxed else f'{r.total_ms / fastest:.1f}'} | "
                f"{'-' if np.isnan(r.nodes) else f'{r.nodes:.0f}'} | {'-' if np.isnan(r.peak_kib) else f'{r.peak_kib:.0f}'} | "
                f"{'-' if np.isnan(r.max_rel_diff) else f'{r.max_rel_diff:.1e}'} | "
                f"{f'{r.violating}/{r.n}' if relaxed else '-'} |")
    return "\n".join(lines)
