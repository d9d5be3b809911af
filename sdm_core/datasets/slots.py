"""Slots from the data: what a dataset does with shapes that have more parts of a label than its
category's ``max_count``.

A label's slot count is a property of the dataset, not only of the category. Three policies
(``PrepareConfig.slots``, ``sdm prepare --slots``):

``widen`` (default)
    The dataset's slots follow its shapes: a label gets as many slots as the shape with most parts of
    it needs (never fewer than the category gives). The widened category is written into the
    manifest (``category_spec``, ``slots_widened``) and travels with every model trained on it, so the
    representation vector and the networks follow the dataset's slots.
``merge``
    The slot count stays the category's; the extra parts are merged by this rule: while a label has
    too many parts, the two of them whose bounding boxes are nearest (smallest gap between the boxes,
    then smallest distance of their centres, then part order) become one part (the meshes joined, the
    name of the earlier part kept). The manifest lists each shape's merges.
``refuse``
    Such a shape fails with the reason (which label, how many parts, how many slots) in the manifest;
    the others are prepared.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np

from ..exceptions import InvalidInputError, LayoutError
from ..structures import CategorySpec, Shape

__all__ = ["SLOT_POLICIES", "check_policy", "label_counts", "merge_extra_parts", "unbounded", "widened"]

SLOT_POLICIES = ("widen", "merge", "refuse")
_UNBOUNDED = 1 << 20  # parts of a label a shape may have while it is read (the policy decides later)


def check_policy(policy) -> str:
    if policy not in SLOT_POLICIES:
        raise InvalidInputError(f"`slots` must be one of {', '.join(map(repr, SLOT_POLICIES))}; got {policy!r}")
    return policy


def unbounded(spec: CategorySpec) -> CategorySpec:
    """`spec` with no limit on the parts of a label (labels are still checked)."""
    return replace(spec, max_count={label: _UNBOUNDED for label in spec.labels})


def label_counts(labels) -> dict:
    return dict(Counter(str(label) for label in labels))


def widened(spec: CategorySpec, counts) -> tuple[CategorySpec, dict]:
    """The dataset's category: `spec` with each label's ``max_count`` raised to the most parts any shape
    has of it (`counts`: one ``{label: count}`` per shape); also ``{label: [category's, dataset's]}``
    for the labels that changed."""
    need = dict(spec.max_count)
    for shape_counts in counts:
        for label, count in shape_counts.items():
            if label in need and count > need[label]:
                need[label] = int(count)
    changed = {label: [spec.max_count[label], need[label]] for label in spec.labels
               if need[label] != spec.max_count[label]}
    return (replace(spec, max_count=need) if changed else spec), changed


def too_many(shape: Shape, spec: CategorySpec) -> list[str]:
    """``label: n parts, k slot(s)`` for every label of `shape` over its slot count."""
    counts = label_counts(p.label for p in shape.parts)
    return [f"{label!r}: {counts[label]} parts, {spec.max_count[label]} slot(s)" for label in spec.labels
            if counts.get(label, 0) > spec.max_count[label]]


def refuse_extra_parts(shape: Shape, spec: CategorySpec) -> None:
    over = too_many(shape, spec)
    if over:
        raise LayoutError(f"the shape has more parts of a label than category {spec.name!r} has slots ("
                          f"{'; '.join(over)}) and the slot policy is 'refuse'; prepare with --slots widen "
                          "(more slots for this dataset) or --slots merge (nearest parts merged)")


def merge_extra_parts(shape: Shape, spec: CategorySpec) -> tuple[Shape, list[str]]:
    """`shape` with the extra parts of every over-full label merged (the module's rule), and one line per
    merge (``stretcher_7 into stretcher_6``)."""
    from .._extras import require
    from ..structures import part_from_mesh

    trimesh = require("trimesh")
    parts = list(shape.parts)
    merges = []
    for label in spec.labels:
        while sum(p.label == label for p in parts) > spec.max_count[label]:
            members = [k for k, p in enumerate(parts) if p.label == label]
            best = None
            for a_pos, a in enumerate(members):
                for b in members[a_pos + 1:]:
                    ba, bb = parts[a].box, parts[b].box
                    gap = np.linalg.norm(np.maximum(np.abs(ba.center - bb.center) - (ba.half_size + bb.half_size), 0.0))
                    key = (float(gap), float(np.linalg.norm(ba.center - bb.center)), a, b)
                    if best is None or key < best:
                        best = key
            _, _, a, b = best
            mesh = trimesh.util.concatenate([parts[a].mesh, parts[b].mesh])
            merges.append(f"{parts[b].name} into {parts[a].name}")
            parts[a] = part_from_mesh(parts[a].name, label, mesh)
            del parts[b]
    return Shape(tuple(parts), shape.category), merges
