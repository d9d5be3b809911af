"""Support and symmetry F1 of the mesh analysis against known truth, on the procedural shape collections
of all seven categories (styled part meshes of their own connectivity: turned legs, curved backs, swept
wings, ...), whose generator knows the true support (with kinds) and symmetry pairs; plus, as a second
set, plain box meshes of the same layouts.

Writes its table to benchmarks/RESULTS.md (section "Structure analysis F1"). Run:
    .venv/bin/python benchmarks/analysis_f1.py [--shapes 40]
"""

from __future__ import annotations

import argparse
import time

import trimesh
from refine_solvers import write_section

from sdm_core.categories import get_category
from sdm_core.datasets import CATEGORIES, make_shape
from sdm_core.structures import Shape
from sdm_core.support import analyze_support, detect_symmetric_pairs


def boxes_of(layout) -> Shape:
    meshes = []
    for part in layout.parts:
        mesh = trimesh.creation.box(extents=2 * part.half_size).subdivide()
        mesh.apply_translation(part.center)
        meshes.append((part.name, part.label, mesh))
    return Shape.from_meshes(meshes, category=layout.category)


def f1(truth: set, found: set) -> tuple[float, float, float]:
    tp = len(truth & found)
    precision = tp / len(found) if found else 1.0
    recall = tp / len(truth) if truth else 1.0
    return precision, recall, (2 * precision * recall / (precision + recall) if precision + recall else 0.0)


def measure(category: str, n: int, meshes: str):
    spec = get_category(category)
    truth_e, found_e, truth_k, found_k, truth_s, found_s = set(), set(), set(), set(), set(), set()
    misses = {}
    for seed in range(n):
        generated = make_shape(category, seed)
        layout = generated.layout
        shape = generated.shape if meshes == "styled" else boxes_of(layout)
        analysis = analyze_support(shape, category=spec)
        truth_e |= {(seed, e.supporter, e.supported) for e in layout.support}
        found_e |= {(seed, e.supporter, e.supported) for e in analysis.support}
        truth_k |= {(seed, e.supporter, e.supported, e.kind.value, e.axis_name) for e in layout.support}
        found_k |= {(seed, e.supporter, e.supported, e.kind.value, e.axis_name) for e in analysis.support}
        truth_s |= {(seed, frozenset(s.parts)) for s in layout.symmetry}
        found_s |= {(seed, frozenset(s.parts)) for s in detect_symmetric_pairs(shape, category=spec)}
    for kind, (t, f) in (("missed", (truth_e, found_e)), ("extra", (found_e, truth_e))):
        for _, a, b in t - f:
            misses[(kind, a, b)] = misses.get((kind, a, b), 0) + 1
    return f1(truth_e, found_e), f1(truth_k, found_k)[2], f1(truth_s, found_s), misses


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shapes", type=int, default=40, help="shapes per category (seeds 0..N-1)")
    args = parser.parse_args(argv)
    started = time.time()
    header = ["| category | meshes | shapes | support P | support R | support F1 | kind-aware F1 | symmetry P | "
              "symmetry R | symmetry F1 |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    rows, notes = list(header), []
    for category in CATEGORIES:
        for meshes in ("styled", "boxes"):
            (sp, sr, sf), kf, (yp, yr, yf), misses = measure(category, args.shapes, meshes)
            rows.append(f"| {category} | {meshes} | {args.shapes} | {sp:.3f} | {sr:.3f} | {sf:.3f} | {kf:.3f} | "
                        f"{yp:.3f} | {yr:.3f} | {yf:.3f} |")
            print(rows[-1], flush=True)
            if meshes == "styled" and misses:
                top = sorted(misses.items(), key=lambda kv: -kv[1])[:4]
                notes.append(f"- {category}: " + ", ".join(f"{k} {a}->{b} x{c}" for (k, a, b), c in top))
    body = (f"`benchmarks/analysis_f1.py --shapes {args.shapes}`, {time.strftime('%Y-%m-%d')}. The procedural "
            "shape collections (`sdm_core.datasets.make_shape`, seeds 0..N-1, structure and styles drawn per "
            "seed), analysed with the category's look-up table; truth = the generator's support edges "
            "(kind-aware: kind and axis must match too) and symmetry pairs. `styled`: the collection's own part "
            "meshes; `boxes`: box meshes of the same layouts.\n\n" + "\n".join(rows) +
            "\n\nMost frequent differences on the styled meshes (edges missed by the analysis, or found but not "
            "in the truth):\n\n" + "\n".join(notes) + f"\n\nTotal {time.time() - started:.0f} s.\n")
    write_section("Structure analysis F1", body)
    print(body)


if __name__ == "__main__":
    main()
