"""`sdm demo`: the most complete pipeline that exists so far.

Now: procedural chair and table layouts (clean, and perturbed as a generator would emit them), written as
sdm-layout files and read back; every perturbed layout refined exactly (the `auto` backend), the refined
documents written with their reports, and PNG sheets of the variants and of before/after refinement.
"""

from __future__ import annotations

from pathlib import Path

from ..datasets import CHAIR_VARIANTS, TABLE_VARIANTS, make_chair_layout, make_table_layout, perturb
from ..io import read_layout, write_layout
from ..io.preview import render_layouts_png
from ._summary import summarize_layout


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the demo pipeline (writes under demo_out/)")
    p.add_argument("-o", "--out", default="demo_out", help="output folder (default demo_out)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--no-png", action="store_true", help="skip the PNG contact sheet")
    p.set_defaults(run=run)


def run(args) -> int:
    out = Path(args.out) / "layouts"
    layouts, names = [], []
    for k, (base, arms, stretchers) in enumerate(CHAIR_VARIANTS):
        layouts.append(make_chair_layout(args.seed + k, base=base, arms=arms, stretchers=stretchers))
        names.append(f"chair_{k:02d}")
    for k, (base, shelf, stretchers) in enumerate(TABLE_VARIANTS):
        layouts.append(make_table_layout(args.seed + k, base=base, shelf=shelf, stretchers=stretchers))
        names.append(f"table_{k:02d}")
    written = []
    for name, layout in zip(names, layouts):
        for suffix, item in (("", layout), ("_perturbed", perturb(layout, args.seed))):
            path = write_layout(item, out / f"{name}{suffix}.json")
            read_layout(path)  # every file is read back and validated
            written.append((path, item))
    print(f"wrote {len(written)} sdm-layout files to {out}/ ({len(layouts)} structural variants, each clean "
          "and perturbed):")
    for path, item in written:
        print(f"  {path}  {item.n_parts} parts, {len(item.support)} supports, {len(item.symmetry)} symmetry pairs")
    print()
    print(f"example ({names[4]}):")
    print(summarize_layout(layouts[4]))
    from ..refine import refine

    refined_dir = Path(args.out) / "refined"
    print(f"\nrefining the {len(layouts)} perturbed layouts:")
    pairs, titles = [], []
    for path, item in written:
        if "perturbed" not in item.extra:
            continue
        result = refine(item)
        out_path = refined_dir / path.name.replace("_perturbed", "_refined")
        if result.layout is not None:
            doc = result.layout.replace(extra={**result.layout.extra, "refinement": result.report()})
            write_layout(doc, out_path)
        print(f"  {out_path.name}: {result.status.value} by {result.backend}, largest violation "
              f"{result.max_violation_before:.3g} -> {result.max_violation_after:.2g}, {result.nodes} nodes, "
              f"{result.total_time * 1e3:.1f} ms")
        if len(pairs) < 8 and result.layout is not None:
            pairs += [item, result.layout]
            titles += [f"{path.stem} (input)", "refined"]
    if not args.no_png:
        sheet = render_layouts_png(layouts, Path(args.out) / "layouts.png")
        print(f"\nwrote {sheet} (one picture per structural variant)")
        before_after = render_layouts_png(pairs, Path(args.out) / "refinement.png", titles=titles, columns=4)
        print(f"wrote {before_after} (perturbed input beside its refinement)")
    return 0
