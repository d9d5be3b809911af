"""Geometry: registration (ours vs trimesh's nricp_amberg), feature extraction and reconstruction times.

Registration: time and Chamfer distance per part at each template resolution, side by side with
``trimesh.registration.nricp_amberg`` started from the same box-scaled template on the same part in the
same run; both Chamfer values are measured the same way (10K seeded surface samples each side). Features
and reconstruction: median time per part, one at a time and batched (64 parts). Peak memory (tracemalloc,
the Python heap incl. numpy buffers) is measured in a separate run of the same call.

Writes the section "Geometry" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/geometry.py            # full (nricp at 76.8K on one part: ~10 min)
    .venv/bin/python benchmarks/geometry.py --quick    # 4.8K and 19.2K, two parts
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from refine_solvers import write_section  # noqa: E402

from sdm_core.geometry import chamfer_distance, extract_features, get_template, reconstruct, register_part  # noqa: E402
from tests.geometry.test_registration import bent_slab, open_shell, tapered_box, turned_leg  # noqa: E402

PARTS = {"turned_leg": turned_leg, "tapered_box": tapered_box, "bent_back": bent_slab, "open_shell": open_shell,
         "torus_handle": lambda: trimesh.creation.torus(0.3, 0.06)}


def peak_mib(fn) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2 ** 20


def nricp(mesh, template):
    from trimesh.registration import nricp_amberg

    lo, hi = mesh.bounds
    src = template.mesh((lo + hi) / 2 + template.vertices * (hi - lo))
    start = time.perf_counter()
    out = nricp_amberg(src, mesh)
    return np.asarray(out), time.perf_counter() - start


def registration_table(resolutions, parts, nricp_limit) -> str:
    rows = ["| part | template | ours s | ours Chamfer | nricp_amberg s | nricp Chamfer | speed-up | "
            "sampling floor | ours peak MiB |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name in parts:
        mesh = PARTS[name]()
        for res in resolutions:
            tpl = get_template(res)
            ours = register_part(mesh, resolution=res, name=name)
            again = register_part(mesh, resolution=res, name=name)
            seconds = min(ours.seconds, again.seconds)
            peak = peak_mib(lambda mesh=mesh, res=res: register_part(mesh, resolution=res))
            if (res, name) in nricp_limit:
                verts, their_s = nricp(mesh, tpl)
                theirs = chamfer_distance(tpl.mesh(verts), mesh, seed=7)
                cells = f"{their_s:.2f} | {theirs:.3g} | {their_s / seconds:.1f}x"
            else:
                cells = "not run | | "
            rows.append(f"| {name} | {tpl.name} | {seconds:.2f} | {ours.chamfer:.3g} | {cells} | "
                        f"{ours.chamfer_floor:.3g} | {peak:.0f} |")
            print(rows[-1], flush=True)
    return "\n".join(rows)


def timing(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def features_row(res: str, leg, repeats: int) -> str:
    tpl = get_template(res)
    verts = register_part(leg, resolution=res).vertices
    factor_start = time.perf_counter()
    feats = extract_features(verts, template=tpl)  # builds and caches the template's factorizations
    reconstruct(feats, template=tpl)
    factor = time.perf_counter() - factor_start
    rng = np.random.default_rng(0)
    batch_v = np.stack([verts * (1 + 0.05 * rng.normal(size=3)) for _ in range(64)])
    batch_f = extract_features(batch_v, template=tpl)
    ex1 = timing(lambda: extract_features(verts, template=tpl), repeats)
    ex64 = timing(lambda: extract_features(batch_v, template=tpl), max(1, repeats // 3)) / 64
    re1 = timing(lambda: reconstruct(feats, template=tpl), repeats * 3)
    re64 = timing(lambda: reconstruct(batch_f, template=tpl), repeats) / 64
    peak = peak_mib(lambda: reconstruct(batch_f, template=tpl))
    return (f"| {tpl.name} | {1e3 * ex1:.1f} | {1e3 * ex64:.1f} | {1e3 * re1:.2f} | {1e3 * re64:.2f} | "
            f"{re64 / re1:.2f} | {factor:.2f} | {peak:.0f} |")


def features_table(resolutions, repeats: int) -> str:
    rows = ["| template | extract 1 part ms | extract per part, batch of 64 ms | reconstruct 1 part ms | "
            "reconstruct per part, batch of 64 ms | batch / single | first use (factor) s | peak MiB (batch) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    leg = turned_leg()
    for res in resolutions:
        rows.append(features_row(res, leg, repeats))
        print(rows[-1], flush=True)
    return "\n".join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="4.8K and 19.2K, two parts, nricp at 4.8K only")
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--features-only", action="store_true",
                        help="re-measure only the features/reconstruction table (keeps the registration table)")
    args = parser.parse_args(argv)
    started = time.time()
    if args.features_only:
        from refine_solvers import RESULTS

        feat = features_table(["4.8k", "19.2k", "76.8k"], args.repeats)
        text = RESULTS.read_text()
        marker = "### Features and reconstruction\n\n"
        head, _, rest = text.partition(marker)
        tail = rest.split("\n\n", 1)[1]
        RESULTS.write_text(head + marker + feat + "\n\n" + tail)
        print(feat)
        return 0
    if args.quick:
        resolutions, parts = ["4.8k", "19.2k"], ["turned_leg", "bent_back"]
        nricp_runs = {("4.8k", p) for p in parts}
    else:
        resolutions, parts = ["4.8k", "19.2k", "76.8k"], list(PARTS)
        nricp_runs = {(r, p) for r in ("4.8k", "19.2k") for p in parts} | {("76.8k", "turned_leg")}
    reg = registration_table(resolutions, parts, nricp_runs)
    feat = features_table(resolutions, args.repeats)
    body = (f"`benchmarks/geometry.py{' --quick' if args.quick else ''}`, {time.strftime('%Y-%m-%d')}, 2 cores. "
            "Chamfer: squared distances, both directions summed, 10K seeded samples per surface; the sampling "
            "floor is the Chamfer of the part against a resampling of itself (a perfect fit measures about "
            "that). nricp_amberg starts from the same box-scaled template with its default schedule.\n\n"
            "### Registration\n\n" + reg + "\n\n### Features and reconstruction\n\n" + feat +
            "\n\nTargets: registration at least 3x faster than nricp_amberg at equal or lower Chamfer; "
            "reconstruction <= 5 ms per 19.2K part, batched faster per part than one at a time (see the "
            "ratios above).\n\n"
            f"Total benchmark time {time.time() - started:.0f} s.\n")
    write_section("Geometry", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
