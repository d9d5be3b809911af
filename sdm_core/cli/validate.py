"""`sdm validate FILE`: check an sdm-layout document and print a summary (exit 1 on bad input)."""

from __future__ import annotations

from ..categories import builtin_categories, get_category, load_category
from ..io import read_layout
from ..structures import check_layout_labels
from ._summary import summarize_layout


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="check an sdm-layout file and print a summary",
                       description="Validate an sdm-layout document. Labels are checked against the layout's "
                       "category when it is built in, or against --category-file.")
    p.add_argument("layout", help="sdm-layout JSON file")
    p.add_argument("--category-file", help="check labels against this sdm-category JSON file")
    p.add_argument("--ignore-labels", action="store_true", help="do not check labels against the category")
    p.set_defaults(run=run)


def run(args) -> int:
    layout = read_layout(args.layout)
    spec = None
    if args.category_file:
        spec = load_category(args.category_file)
    elif layout.category in builtin_categories():
        spec = get_category(layout.category)
    if spec is not None and not args.ignore_labels:
        check_layout_labels(layout, spec)
    print(f"{args.layout}: valid sdm-layout v1")
    print(summarize_layout(layout))
    if spec is None and not args.ignore_labels:
        print(f"labels not checked: category {layout.category!r} is not built in (use --category-file)")
    return 0
