"""A picture of what refinement does: strongly perturbed layouts (strength 3) beside their exact refinement.

Writes benchmarks/refinement_gallery.png (linked from RESULTS.md). Run: .venv/bin/python benchmarks/refine_gallery.py
"""

from __future__ import annotations

from pathlib import Path

from refine_solvers import write_section  # the sibling script (benchmarks/ is on sys.path when run)

from sdm_core.datasets import (
    make_bookcase_layout,
    make_chair_layout,
    make_stack_layout,
    make_table_layout,
    perturb,
)
from sdm_core.io.preview import render_layouts_png
from sdm_core.refine import refine

OUT = Path(__file__).with_name("refinement_gallery.png")


def main() -> None:
    cases = [("chair, arms + H stretchers", make_chair_layout(3, base="legs", arms=True, stretchers="h")),
             ("chair, box stretchers", make_chair_layout(5, base="legs", arms=False, stretchers="box")),
             ("table with shelf", make_table_layout(4, base="legs", shelf=True, stretchers="h")),
             ("stack of 14", make_stack_layout(2, n_parts=14)),
             ("bookcase, 4 shelves and a back", make_bookcase_layout(1, shelves=4, back=True))]
    layouts, titles = [], []
    for k, (name, clean) in enumerate(cases):
        noisy = perturb(clean, k, strength=3.0)
        result = refine(noisy, formulation="paper")
        layouts += [noisy, result.layout]
        titles += [f"{name}: input (max violation {result.max_violation_before:.3f})",
                   f"refined: {result.status.value}, {result.total_time * 1e3:.1f} ms"]
    render_layouts_png(layouts, OUT, titles=titles, columns=4, dpi=90)
    write_section("Refinement gallery", "Strongly perturbed layouts (`perturb(..., strength=3)`) beside their exact "
                  "refinement by `auto` (disjunctive); regenerate with `benchmarks/refine_gallery.py`.\n\n"
                  f"![refinement gallery]({OUT.name})")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
