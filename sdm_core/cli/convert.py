"""`sdm convert IN.json -o OUT.json`: StructureNet hierarchy JSON -> sdm-layout."""

from __future__ import annotations

from ..io import import_structurenet, write_layout
from ._summary import summarize_layout


def add_parser(sub) -> None:
    p = sub.add_parser("convert", help="convert a StructureNet hierarchy JSON file to sdm-layout",
                       description="Import a StructureNet/PartNet hierarchy: leaf boxes become axis-aligned "
                       "parts, ADJ edges support relations, REF_SYM edges symmetry pairs.")
    p.add_argument("input", help="StructureNet hierarchy JSON file")
    p.add_argument("-o", "--output", required=True, help="sdm-layout JSON file to write")
    p.add_argument("--category", help="map PartNet names to this category's labels (chair, table)")
    p.add_argument("--max-axis-angle", type=float, default=5.0,
                   help="degrees off the world axes before a box gets a warning (default 5)")
    p.set_defaults(run=run)


def run(args) -> int:
    result = import_structurenet(args.input, category=args.category, max_axis_angle=args.max_axis_angle)
    write_layout(result.layout, args.output)
    for warning in result.warnings:
        print(f"warning: {warning}")
    print(f"wrote {args.output}")
    print(summarize_layout(result.layout))
    return 0
