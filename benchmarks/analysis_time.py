"""Structure analysis time of a 10-part chair-like shape with ~30K triangles (median of repeats).

Writes its table to benchmarks/RESULTS.md (section "Structure analysis time"). Run:
    .venv/bin/python benchmarks/analysis_time.py
"""

from __future__ import annotations

import statistics
import time
import tracemalloc

import trimesh
from refine_solvers import write_section

from sdm_core.categories import get_category
from sdm_core.structures import Shape
from sdm_core.support import analyze_support, detect_contacts, detect_symmetric_pairs


def chair(subdivisions: int = 4, *, coarse_after: int | None = None) -> Shape:
    """The 10-part chair; parts from index `coarse_after` on get one subdivision fewer."""
    count = [0]

    def box(center, extents):
        mesh = trimesh.creation.box(extents=extents)
        level = subdivisions - (coarse_after is not None and count[0] >= coarse_after)
        count[0] += 1
        for _ in range(level):
            mesh = mesh.subdivide()
        mesh.apply_translation(center)
        return mesh

    parts = [("seat", "seat", box([0, 0.45, 0], [0.5, 0.06, 0.5])),
             ("back", "back", box([0, 0.78, -0.225], [0.5, 0.6, 0.05])),
             ("arm_left", "arm_left", box([-0.225, 0.6, 0.05], [0.05, 0.24, 0.3])),
             ("arm_right", "arm_right", box([0.225, 0.6, 0.05], [0.05, 0.24, 0.3]))]
    for name, x, z in (("leg_front_left", -0.22, 0.22), ("leg_front_right", 0.22, 0.22),
                       ("leg_back_left", -0.22, -0.22), ("leg_back_right", 0.22, -0.22)):
        parts.append((name, name, box([x, 0.21, z], [0.05, 0.42, 0.05])))
    parts.append(("stretcher_0", "stretcher", box([-0.22, 0.12, 0], [0.03, 0.03, 0.44])))
    parts.append(("stretcher_1", "stretcher", box([0.22, 0.12, 0], [0.03, 0.03, 0.44])))
    return Shape.from_meshes(parts, category="chair")


def measure(shape: Shape) -> list[str]:
    spec = get_category("chair")
    steps = {"contacts": lambda: detect_contacts(shape),
             "contacts + support graph": lambda: analyze_support(shape, category=spec),
             "symmetric pairs (incl. global plane)": lambda: detect_symmetric_pairs(shape, category=spec)}
    triangles = sum(len(p.mesh.faces) for p in shape.parts)
    rows, total = [], 0.0
    for name, step in steps.items():
        step()
        times = []
        for _ in range(15):
            start = time.perf_counter()
            step()
            times.append(1e3 * (time.perf_counter() - start))
        tracemalloc.start()
        step()
        peak = tracemalloc.get_traced_memory()[1] / 1024
        tracemalloc.stop()
        median = statistics.median(times)
        if name != "contacts":
            total += median
        rows.append(f"| {triangles} | {name} | {median:.1f} | {peak:.0f} |")
    rows.append(f"| {triangles} | **analysis total** (support graph + symmetry) | {total:.1f} | - |")
    return rows


def main() -> None:
    rows = ["| triangles | step | median ms | peak KiB |", "|---:|---|---:|---:|"]
    rows += measure(chair(4, coarse_after=6))  # the size: about 20K triangles
    rows += measure(chair(4))
    body = ("A 10-part chair of subdivided boxes at two sizes (the issue's ~20K triangles, and 30K), 15 repeats "
            "after a warm-up, one run (aim: under 100 ms). Contacts are measured against the partner's samples "
            "and their tangent planes (exact closest points on the triangles before: 206 ms at 30K).\n\n"
            + "\n".join(rows))
    write_section("Structure analysis time", body)
    print(body)


if __name__ == "__main__":
    main()
