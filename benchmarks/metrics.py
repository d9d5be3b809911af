"""Cost of the set metrics on 2 cores, and the bias of the approximate EMD against the exact one.

Generated and reference sets are surface samples of procedural chairs (seeds 0.. and 1000..), normalized
into the unit-diameter sphere. Measured side by side in one run:

- CD-based metrics (MMD, COV, 1-NNA) and JSD for 200 x 200 shapes at 2048 points (the issue's target:
  under a minute), two ways: `chamfer_set_metrics` (exact nearest neighbours by branch and bound, what
  `sdm evaluate` uses) and the three all-pairs Chamfer matrices; the figures must agree exactly;
- exact EMD per pair at 2048 points (median of 5 pairs), and an `--emd-matrix` x `--emd-matrix` cross
  matrix (default 10 x 10; 50 takes about half an hour) computed in full with `pairwise_emd(workers=2)`
  (one assignment per pair, the rows spread over two processes), from which the 50 x 50 time follows;
  the full 1-NNA needs the two within-set matrices too;
- the approximate EMD (exact assignment on 512-point subsets) against the exact EMD on 20 pairs: ratio
  (bias) and the time per pair.

Writes the section "Metrics" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/metrics.py [--shapes 200] [--points 2048] [--emd-matrix 10]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time

import numpy as np
from refine_solvers import write_section

from sdm_core.datasets import make_shape
from sdm_core.geometry import sample_surface
from sdm_core.metrics import (
    chamfer_set_metrics,
    coverage,
    emd_approx,
    emd_exact,
    jsd,
    minimum_matching_distance,
    normalize,
    one_nna,
    pairwise_chamfer,
    pairwise_emd,
)


def clouds(first: int, n: int, points: int) -> np.ndarray:
    import trimesh

    out = []
    for seed in range(first, first + n):
        mesh = trimesh.util.concatenate([p.mesh for p in make_shape("chair", seed).shape.parts])
        out.append(normalize(sample_surface(mesh, points, seed=seed)[0]))
    return np.stack(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shapes", type=int, default=200)
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--emd-matrix", type=int, default=10, help="side of the exact-EMD cross matrix (0: skip)")
    args = parser.parse_args(argv)
    started = time.time()
    gen, ref = clouds(0, args.shapes, args.points), clouds(1000, args.shapes, args.points)
    t = time.perf_counter()
    pruned = chamfer_set_metrics(gen, ref)  # exact nearest neighbours by branch and bound
    pruned_time = time.perf_counter() - t
    t = time.perf_counter()
    rg, rr, gg = pairwise_chamfer(ref, gen), pairwise_chamfer(ref), pairwise_chamfer(gen)
    cd_matrices = time.perf_counter() - t
    t = time.perf_counter()
    figures = {"mmd_cd": minimum_matching_distance(rg.T), "cov_cd": coverage(rg.T), "1nna_cd": one_nna(rr, rg, gg)}
    set_time = time.perf_counter() - t
    same = all(pruned[k] == figures[k] for k in figures)
    t = time.perf_counter()
    figures["jsd"] = jsd(gen, ref)
    jsd_time = time.perf_counter() - t
    exact_times, exact, approx, approx_times = [], [], [], []
    for k in range(20):
        if k < 5:
            t = time.perf_counter()
            exact.append(emd_exact(gen[k], ref[k]))
            exact_times.append(time.perf_counter() - t)
        else:
            exact.append(emd_exact(gen[k], ref[k]))
        t = time.perf_counter()
        approx.append(emd_approx(gen[k], ref[k], points=512, seed=k))
        approx_times.append(time.perf_counter() - t)
    ratio = np.array(approx) / np.array(exact)
    matrix_s = None
    if args.emd_matrix:
        k = args.emd_matrix
        t = time.perf_counter()
        cross = pairwise_emd(gen[:k], ref[:k], workers=2)
        matrix_s = time.perf_counter() - t
        # the matrix's own entries agree with the single solves measured above
        assert all(cross[i, i] == exact[i] for i in range(min(k, len(exact))))
    per_pair = statistics.median(exact_times)
    total_full = cd_matrices + set_time + jsd_time
    total_cd = pruned_time + jsd_time
    share = pruned["cd_pairs"]["exact"] / pruned["cd_pairs"]["total"]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    body = (
        f"`benchmarks/metrics.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, {args.shapes} generated x "
        f"{args.shapes} reference procedural chairs at {args.points} points (unit-diameter sphere).\n\n"
        "| step | seconds |\n|---|---:|\n"
        f"| MMD, COV, 1-NNA by exact nearest neighbours (`chamfer_set_metrics`: bounds, then {share:.1%} of the "
        f"{pruned['cd_pairs']['total']} pairs of the union exactly) | {pruned_time:.1f} |\n"
        f"| the same from the three all-pairs Chamfer matrices (R x G, R x R, G x G; KD-trees, float64) | "
        f"{cd_matrices + set_time:.1f} |\n"
        f"| JSD (28^3 grid) | {jsd_time:.2f} |\n"
        f"| **CD-based metrics and JSD** | **{total_cd:.1f}** (all pairs: {total_full:.1f}; "
        f"{total_full / total_cd:.2f}x) |\n\n"
        f"Target: under 60 s ({'met' if total_cd < 60 else 'not met'}). The two ways give "
        f"{'the same numbers, bit for bit' if same else 'DIFFERENT numbers'}. Peak memory {peak:.0f} MiB. "
        f"Figures: MMD-CD {figures['mmd_cd']:.5f}, COV-CD {figures['cov_cd']:.3f}, 1-NNA-CD "
        f"{figures['1nna_cd']:.3f}, JSD {figures['jsd']:.4f} (two disjoint seed ranges of the same generator: "
        "COV high, 1-NNA near 0.5).\n\n"
        "| EMD | per pair | 50 x 50 cross matrix |\n|---|---:|---:|\n"
        f"| exact (optimal assignment, {args.points} points), median of 5 | {per_pair:.3f} s | "
        + (f"{2500 * matrix_s / args.emd_matrix ** 2 / 60:.0f} min with 2 processes, from the {args.emd_matrix} x "
           f"{args.emd_matrix} matrix measured in full ({matrix_s:.0f} s, {2 * matrix_s / args.emd_matrix ** 2:.2f} s "
           f"per pair per process; {2500 * per_pair / 60:.0f} min in one process)"
           if matrix_s is not None else f"{2500 * per_pair / 60:.0f} min (extrapolated, one process)")
        + " |\n"
        f"| approximate (exact assignment on 512-point subsets), median of 20 | "
        f"{statistics.median(approx_times) * 1e3:.1f} ms | {2500 * statistics.median(approx_times):.0f} s "
        "(extrapolated, one process) |\n\n1-NNA with EMD also needs the two within-set matrices (2 x 1225 pairs "
        "for 50 shapes), about as much again.\n\n"
        f"Bias of the approximate EMD on 20 pairs: approx / exact = {ratio.mean():.3f} on average "
        f"(min {ratio.min():.3f}, max {ratio.max():.3f}); it overestimates the EMD (subsets match less closely) "
        "and `sdm evaluate --emd approx` labels its report accordingly.\n\n"
        f"Total {time.time() - started:.0f} s.\n")
    write_section("Metrics", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
