"""Refinement at scale: perturbed stacks of 10 to 1000 parts, every exact backend, one time limit.

Each (backend, size) runs in its own process (so its peak memory is its own and a solver that overruns
its limit cannot stall the others); the parent kills a case at 3x the limit plus 30 s. Reports the
status, the whole call's time against the limit, the node count, the peak RSS, and per backend the
growth exponent k of time ~ n^k fitted over the sizes that finished before the limit. Writes the
section "Refinement at scale" of benchmarks/RESULTS.md.

    .venv/bin/python benchmarks/refine_scaling.py [--time-limit 10] [--sizes 10 30 100 300 1000]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time

import numpy as np
from refine_solvers import write_section

BACKENDS = ("disjunctive", "milp", "scip", "bonmin")
CHILD = r"""
import json, resource, sys, time
from sdm_core.datasets import make_stack_layout, perturb
from sdm_core.refine import build_problem, refine
backend, n, limit = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
layout = perturb(make_stack_layout(0, n_parts=n), 0)
start = time.perf_counter()
result = refine(layout, backend=backend, time_limit=limit, formulation="paper")
elapsed = time.perf_counter() - start
problem = build_problem(layout, formulation="paper")
print(json.dumps({"status": result.status.value, "time": elapsed, "nodes": result.nodes,
                  "objective": result.objective, "binaries": problem.n_binary,
                  "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def run_case(backend: str, n: int, limit: float) -> dict:
    started = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, backend, str(n), str(limit)], capture_output=True,
                             text=True, timeout=3 * limit + 30)
    except subprocess.TimeoutExpired:
        return {"status": "killed", "time": time.perf_counter() - started, "nodes": None, "rss_mib": None}
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        return {"status": f"failed ({out.stderr.strip().splitlines()[-1][:60] if out.stderr.strip() else out.returncode})",
                "time": time.perf_counter() - started, "nodes": None, "rss_mib": None}
    return json.loads(lines[-1])


def exponent(points: list[tuple[int, float]]) -> str:
    if len(points) < 2:
        return "-"
    n, t = np.log([p[0] for p in points]), np.log([p[1] for p in points])
    return f"{np.polyfit(n, t, 1)[0]:.2f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--time-limit", type=float, default=10.0)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 30, 100, 300, 1000])
    parser.add_argument("--backends", nargs="+", default=list(BACKENDS))
    args = parser.parse_args(argv)
    started = time.perf_counter()
    rows = ["| backend | parts | binaries | status | total s | x limit | nodes | peak RSS MiB |",
            "|---|---:|---:|---|---:|---:|---:|---:|"]
    fits, worst = [], {}
    for backend in args.backends:
        finished = []
        for n in args.sizes:
            got = run_case(backend, n, args.time_limit)
            ratio = got["time"] / args.time_limit
            worst[backend] = max(worst.get(backend, 0.0), ratio)
            if got["status"] == "optimal":
                finished.append((n, got["time"]))
            rss = f"{got['rss_mib']:.0f}" if got.get("rss_mib") else "-"
            rows.append(f"| {backend} | {n} | {got.get('binaries', '-')} | {got['status']} | {got['time']:.2f} | "
                        f"{ratio:.2f} | {got['nodes'] if got['nodes'] is not None else '-'} | {rss} |")
            print(rows[-1], flush=True)
        fits.append(f"| {backend} | {exponent(finished)} | {len(finished)} of {len(args.sizes)} | "
                    f"{worst[backend]:.2f} |")
    body = (f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()} (Python {platform.python_version()}), "
            f"2 cores; perturbed stacks (`make_stack_layout(0, n_parts=n)`, seed 0), `refine(..., time_limit="
            f"{args.time_limit:g})`, each case a fresh process (cold: imports excluded, the structure built "
            f"inside the call); total = the whole call; peak RSS = the case's process (scip and bonmin solve in "
            f"a forked child whose memory is not included). Wall time of the run: {time.perf_counter() - started:.0f} s.\n\n"
            + "\n".join(rows) + "\n\nGrowth of the total time with the number of parts (log-log fit over the sizes "
            "that certified optimal before the limit) and the worst ratio to the limit at any size:\n\n"
            "| backend | exponent k (time ~ n^k) | certified | worst x limit |\n|---|---:|---:|---:|\n"
            + "\n".join(fits) + "\n")
    write_section("Refinement at scale", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
