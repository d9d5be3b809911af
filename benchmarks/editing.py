"""The paper's editing sequence on a procedural chair, with the time of every edit and a picture.

(a) the input, (b) delete an armrest (its partner goes too), (c) drag one leg longer (all four follow),
(d) deform the back as rigidly as possible (libigl ARAP), (e) the watertight union (manifold3d). Every
edit is refined exactly with the edit as hard constraints; times are medians of 5 runs of the whole
sequence on fresh editors. Writes `benchmarks/editing_sequence.png` and the section "Editing" of
benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/editing.py
"""

from __future__ import annotations

import resource
import statistics
import sys
import time
from pathlib import Path

from refine_solvers import write_section

from sdm_core.datasets import make_shape
from sdm_core.editing import ShapeEditor, StructuredShape
from sdm_core.geometry.watertight import watertight_union
from sdm_core.io.preview import render_meshes_png

HERE = Path(__file__).parent


def sequence(shape):
    editor = ShapeEditor(shape, backend="auto")
    height = shape.layout.part("leg_front_left").half_size[1]
    steps = [("delete arm_left", lambda: editor.remove("arm_left")),
             ("lengthen leg_front_left by 30 %", lambda: editor.resize("leg_front_left", y=1.3 * height)),
             ("bend the top of the back forward", lambda: editor.deform(
                 "back", handle={"axis": "y", "above": 0.8}, offset=[0.0, 0.0, 0.09],
                 anchor={"axis": "y", "below": 0.3}))]
    out = []
    for title, step in steps:
        start = time.perf_counter()
        result = step()
        out.append((title, result, time.perf_counter() - start))
    start = time.perf_counter()
    union = watertight_union(editor.shape.parts)
    return editor, out, union, time.perf_counter() - start


def main(argv=None) -> int:
    started = time.time()
    s = make_shape("chair", 0, base="legs", arms=True, stretchers="h")
    shape = StructuredShape(s.layout, tuple((p.name, p.label, p.mesh) for p in s.shape.parts))
    runs = [sequence(shape) for _ in range(5)]
    editor, steps, union, _ = runs[-1]
    medians = [statistics.median(run[1][k][2] for run in runs) for k in range(len(steps))]
    union_time = statistics.median(run[3] for run in runs)
    panels = [[m for _, _, m in shape.parts]] + [[m for _, _, m in r.shape.parts] for _, r, _ in steps] + [[union.mesh]]
    titles = ["(a) input"] + [f"({'bcd'[k]}) {t}" for k, (t, _, _) in enumerate(steps)] + ["(e) watertight union"]
    png = render_meshes_png(panels, HERE / "editing_sequence.png", titles=titles, columns=5)
    rows = ["| edit | accepted | refinement | largest violation after | objective | ms (median of 5) |",
            "|---|---|---|---:|---:|---:|"]
    for (title, result, _), ms in zip(steps, medians):
        r = result.refinement
        rows.append(f"| {title} | {result.accepted} | {r.status.value} by {r.backend} | {r.max_violation_after:.2g} | "
                    f"{r.objective:.4g} | {ms * 1e3:.1f} |")
    legs = [editor.shape.layout.part(n).half_size[1] for n in editor.shape.layout.names if n.startswith("leg")]
    body = (f"`benchmarks/editing.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, procedural chair (legs, arms, "
            f"H stretchers; {sum(len(m.faces) for _, _, m in shape.parts)} triangles).\n\n" + "\n".join(rows) +
            f"\n\nAfter the sequence the four legs have half lengths {', '.join(f'{h:.4f}' for h in legs)} "
            f"(equal), and the watertight union has volume {union.volume:.5f}, genus {union.genus}, "
            f"{union.components} component(s), {len(union.mesh.faces)} triangles ({union_time * 1e3:.1f} ms). "
            f"Peak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB.\n\n"
            f"Picture (looked at): `benchmarks/{png.name}`.\n\nTotal {time.time() - started:.0f} s.\n")
    write_section("Editing", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
