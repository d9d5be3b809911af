"""Real shapes as fixed points of the refinement of their own structure.

For every shape folder ``<category>/<id>/`` (``parts/`` + ``truth.json``) under a root (default
../shared/realdev): the structure the analysis reads (`analyze_layout` with the category) and the
hand-checked truth, each refined under both formulations (docs/refinement.md). Per shape: the largest
part change (centre shift plus size change, max over the axes, the largest over the parts) relative to
the diagonal of the input boxes, and the parts collapsed (a half size below a tenth of its input), the
measure of ../shared/tools/real_fixed_point.py.

Writes the section "Real shapes as fixed points" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/real_fixed_point.py [--root ../shared/realdev]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from refine_solvers import write_section

from sdm_core.io import read_layout
from sdm_core.io.meshes import load_shape
from sdm_core.io.preview import render_meshes_png
from sdm_core.refine import refine
from sdm_core.refine.apply import apply_refinement
from sdm_core.support import analyze_layout

ROOT = Path(__file__).resolve().parents[1]
FORMULATIONS = ("paper", "contact")


def change(before, after) -> tuple[float, list[str]]:
    c, h = before.centers, before.half_sizes
    diagonal = float(np.linalg.norm((c + h).max(axis=0) - (c - h).min(axis=0)))
    per_part = np.abs(after.centers - c).max(axis=1) + np.abs(after.half_sizes - h).max(axis=1)
    collapsed = [before.names[k] for k in np.flatnonzero((after.half_sizes < 0.1 * h).any(axis=1))]
    return float(per_part.max()) / diagonal, collapsed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(ROOT.parent / "shared" / "realdev"))
    parser.add_argument("--time-limit", type=float, default=20.0)
    args = parser.parse_args(argv)
    started = time.time()
    shapes = sorted(Path(args.root).glob("*/*/truth.json"))
    rows = ["| shape | relations | " + " | ".join(f"{f}: change | {f}: collapsed" for f in FORMULATIONS) + " |",
            "|---|---|" + "---:|---:|" * len(FORMULATIONS)]
    summary: dict = {}
    pictures = []  # (paper change, title, [input, paper, contact] meshes) of the analyzed structures
    for truth_path in shapes:
        category, sid = truth_path.parent.parent.name, truth_path.parent.name
        shape = load_shape(truth_path.parent / "parts", category=category)
        meshes = {p.name: p.mesh for p in shape.parts}
        for tag, layout in (("analyzed", analyze_layout(shape, category=category)), ("truth", read_layout(truth_path))):
            cells, panels = [], [list(meshes.values())]
            for formulation in FORMULATIONS:
                result = refine(layout, formulation=formulation, time_limit=args.time_limit)
                if tag == "analyzed" and result.layout is not None:
                    panels.append(list(apply_refinement(meshes, result).values()))
                if result.layout is None:
                    cells += [f"{result.status.value}", "-"]
                    summary.setdefault((tag, formulation), []).append((np.nan, ["(no result)"]))
                    continue
                moved, collapsed = change(layout, result.layout)
                summary.setdefault((tag, formulation), []).append((moved, collapsed))
                cells += [f"{100 * moved:.2f} %", ", ".join(collapsed) or "-"]
            if tag == "analyzed" and len(panels) == 3:
                pictures.append((summary[(tag, "paper")][-1][0], f"{category}/{sid}", panels))
            rows.append(f"| {category}/{sid} | {tag} | " + " | ".join(cells) + " |")
            print(rows[-1], flush=True)
    lines = ["| relations | formulation | median change | max change | shapes > 2 % | shapes with a collapsed part |",
             "|---|---|---:|---:|---:|---:|"]
    for (tag, formulation), values in sorted(summary.items()):
        moves = [m for m, _ in values]
        lines.append(f"| {tag} | {formulation} | {100 * statistics.median(moves):.2f} % | {100 * max(moves):.2f} % | "
                     f"{sum(m > 0.02 for m in moves)} of {len(moves)} | {sum(bool(c) for _, c in values)} |")
    panels, titles = [], []
    for _, name, sheet in sorted(pictures, key=lambda p: -p[0])[:4]:  # where the paper's formulation moves most
        panels += sheet
        titles += [f"{name}: input", f"{name}: refined, paper", f"{name}: refined, contact"]
    png = render_meshes_png(panels, Path(__file__).with_name("real_fixed_point.png"), titles=titles, columns=3, dpi=70)
    body = (f"`benchmarks/real_fixed_point.py`, {time.strftime('%Y-%m-%d')}, the {len(shapes)} real development "
            f"shapes of {Path(args.root).name}: the relations the analysis reads and the hand-checked truth, "
            "each refined under both formulations (default backend); change = largest centre shift plus size "
            "change of a part over the diagonal; collapsed = a half size below a tenth of its input.\n\n"
            + "\n".join(lines) + "\n\n" + "\n".join(rows) + f"\n\nThe four shapes the paper's formulation moves most, "
            f"as input, refined under `paper` and under `contact` (analyzed relations; looked at): `benchmarks/{png.name}`."
            "\n\n![real shapes refined](real_fixed_point.png)" +
            f"\n\nPeak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB. "
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Real shapes as fixed points", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
