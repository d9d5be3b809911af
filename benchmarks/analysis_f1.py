"""Support and symmetry F1 of the mesh analysis against known truth, on meshes built from the
procedural chair and table layouts (each part a box mesh, subdivided so triangles do not align with the
truth); the layouts carry their true support (with kinds) and symmetry pairs.

Writes its table to benchmarks/RESULTS.md (section "Structure analysis F1"). Run:
    .venv/bin/python benchmarks/analysis_f1.py [--seeds 4]
"""

from __future__ import annotations

import argparse

import trimesh
from refine_solvers import write_section

from sdm_core.categories import get_category
from sdm_core.datasets import CHAIR_VARIANTS, TABLE_VARIANTS, make_chair_layout, make_table_layout
from sdm_core.structures import Shape
from sdm_core.support import analyze_support, detect_symmetric_pairs


def shape_of(layout) -> Shape:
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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args(argv)
    rows = ["| category | shapes | support P | support R | support F1 | kind-aware F1 | symmetry P | symmetry R | "
            "symmetry F1 |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for category, maker, variants, keys in (("chair", make_chair_layout, CHAIR_VARIANTS, ("base", "arms", "stretchers")),
                                            ("table", make_table_layout, TABLE_VARIANTS, ("base", "shelf", "stretchers"))):
        spec = get_category(category)
        truth_e, found_e, truth_k, found_k, truth_s, found_s = set(), set(), set(), set(), set(), set()
        count = 0
        for v, variant in enumerate(variants):
            for seed in range(args.seeds):
                layout = maker(seed, **dict(zip(keys, variant)))
                shape = shape_of(layout)
                tag = (v, seed)
                analysis = analyze_support(shape, category=spec)
                truth_e |= {(tag, e.supporter, e.supported) for e in layout.support}
                found_e |= {(tag, e.supporter, e.supported) for e in analysis.support}
                truth_k |= {(tag, e.supporter, e.supported, e.kind.value, e.axis_name) for e in layout.support}
                found_k |= {(tag, e.supporter, e.supported, e.kind.value, e.axis_name) for e in analysis.support}
                truth_s |= {(tag, frozenset(s.parts)) for s in layout.symmetry}
                found_s |= {(tag, frozenset(s.parts)) for s in detect_symmetric_pairs(shape, category=spec)}
                count += 1
        sp, sr, sf = f1(truth_e, found_e)
        _, _, kf = f1(truth_k, found_k)
        yp, yr, yf = f1(truth_s, found_s)
        rows.append(f"| {category} | {count} | {sp:.3f} | {sr:.3f} | {sf:.3f} | {kf:.3f} | {yp:.3f} | {yr:.3f} | "
                    f"{yf:.3f} |")
    body = ("Meshes built from the procedural layouts (every structural variant, "
            f"{args.seeds} seeds each; box parts subdivided once), analysed with the category's look-up table; "
            "truth = the layouts' support edges (kind-aware: kind and axis must match too) and symmetry pairs. "
            "The procedural shape collections of the data issue will replace these box meshes.\n\n" + "\n".join(rows))
    write_section("Structure analysis F1", body)
    print(body)


if __name__ == "__main__":
    main()
