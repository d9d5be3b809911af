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
from sdm_core.support import analyze_layout, analyze_support, detect_contacts, detect_symmetric_pairs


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


def steps(shape: Shape) -> dict:
    spec = get_category("chair")
    return {"**analysis** (`analyze_layout`: one sampling shared, support graph, symmetry, layout)":
            lambda: analyze_layout(shape, category="chair"),
            "contacts (8000 samples of their own)": lambda: detect_contacts(shape),
            "contacts + support graph (their own sampling)": lambda: analyze_support(shape, category=spec),
            "symmetric pairs incl. global plane (their own 20000 samples)":
            lambda: detect_symmetric_pairs(shape, category=spec)}


def timings(shape: Shape) -> dict:
    """Median ms of each step, 15 repeats after a warm-up."""
    medians = {}
    for name, step in steps(shape).items():
        step()
        times = []
        for _ in range(15):
            start = time.perf_counter()
            step()
            times.append(1e3 * (time.perf_counter() - start))
        medians[name] = statistics.median(times)
    return medians


def peaks(shape: Shape) -> dict:
    """Peak traced KiB of each step (run after every timing: tracemalloc slows what follows it)."""
    out = {}
    for name, step in steps(shape).items():
        tracemalloc.start()
        step()
        out[name] = tracemalloc.get_traced_memory()[1] / 1024
        tracemalloc.stop()
    return out


def main() -> None:
    rows = ["| triangles | step | median ms | peak KiB |", "|---:|---|---:|---:|"]
    shapes = [chair(4, coarse_after=6), chair(4)]  # the size (about 20K triangles), and 30K
    medians = [timings(shape) for shape in shapes]
    memory = [peaks(shape) for shape in shapes]
    for shape, times, peak in zip(shapes, medians, memory):
        triangles = sum(len(p.mesh.faces) for p in shape.parts)
        rows += [f"| {triangles} | {name} | {times[name]:.1f} | {peak[name]:.0f} |" for name in times]
    body = ("A 10-part chair of subdivided boxes at two sizes (the issue's ~20K triangles, and 30K), 15 repeats "
            "after a warm-up, one run (aim: at most 50 ms for `analyze_layout` at about 20K triangles). The step "
            "rows each draw their own samples, so they do not add up to the first. Contacts are measured against the partner's samples "
            "and their tangent planes (exact closest points on the triangles before: 206 ms at 30K).\n\n"
            + "\n".join(rows))
    write_section("Structure analysis time", body)
    print(body)


if __name__ == "__main__":
    main()
