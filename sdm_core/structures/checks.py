"""Checks that relate a layout to a category specification."""

from __future__ import annotations

from collections import Counter

from ..exceptions import LayoutError
from .category import CategorySpec
from .layout import Layout

__all__ = ["check_layout_labels"]


def check_layout_labels(layout: Layout, spec: CategorySpec, *, counts: bool = True) -> None:
    """Raise LayoutError unless every part label is in `spec` and (with `counts`) no label exceeds its
    `max_count`.

    >>> from sdm_core.categories import get_category
    >>> from sdm_core.datasets import make_chair_layout
    >>> check_layout_labels(make_chair_layout(0), get_category("chair"))  # passes silently
    """
    seen = Counter()
    for k, part in enumerate(layout.parts):
        if not spec.has_label(part.label):
            raise LayoutError(f"`parts[{k}].label` must be a label of category {spec.name!r}; got "
                              f"{part.label!r} (labels: {', '.join(spec.labels)}). Relabel the part or "
                              "load a category file that has this label")
        seen[part.label] += 1
        if counts and seen[part.label] > spec.max_count[part.label]:
            raise LayoutError(f"`parts[{k}].label` {part.label!r} occurs {seen[part.label]} times; category "
                              f"{spec.name!r} allows at most {spec.max_count[part.label]}. Merge parts or raise "
                              f"`max_count.{part.label}` in the category file")
