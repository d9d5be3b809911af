"""How deep supported parts reach into their supporters in a set of shapes, and giving new layouts that.

The ``contact`` refinement lets a supported part reach anywhere from touching its supporter to passing
right through it (a through-tenon), because real shapes do both. A generated layout has no such reason:
when the SP-VAE decodes an arm's box too low, ``contact`` keeps the arm reaching through the seat, which
no chair it was trained on does. So a trained model keeps, per kind of edge (the two labels, the kind and
the axis), the range of depths its training shapes show (:func:`support_depths`), and generated layouts
get those ranges on their edges (:func:`with_depths`) before they are refined: the refinement then keeps
each decoded edge within what the data does (``Support.depth``; docs/refinement.md, "Depth ranges").

The depth of an edge is the overlap of the two boxes along its support direction, in units of the
supported part's half size along it: 0 when they touch, 2 when the supported part passes right through.
The procedural shapes sink every part by 0.15 (``LayoutBuilder.above``); shapes made by people vary.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from ..exceptions import InvalidInputError
from ..structures import GROUND, MAX_DEPTH, Layout

__all__ = ["DepthRange", "depths_from_json", "depths_to_json", "edge_depths", "edge_kind", "support_depths",
           "with_depths"]

EdgeKind = tuple  # (supporter label, supported label, kind, axis or None)


@dataclass(frozen=True)
class DepthRange:
    """The depths one kind of edge has in a set of shapes: ``low`` and ``high`` (clipped to ``[0, 2]``) and
    how many edges they come from."""

    low: float
    high: float
    edges: int


def edge_kind(supporter_label: str, supported_label: str, edge) -> EdgeKind:
    """The key of an edge's kind: the two labels, the support kind and the axis of a ``side`` support
    (None for ``below``/``above``, which act along y whether or not the edge says ``axis: "y"``)."""
    return (supporter_label, supported_label, edge.kind.value, edge.axis if edge.kind.value == "side" else None)


def edge_depths(layout: Layout) -> list[tuple[EdgeKind, float]]:
    """``(edge kind, depth)`` of every part-to-part support edge of `layout` (layout order). A negative
    depth is a gap (the analysis reads parts within its tolerance as touching). Ground edges, and edges
    whose supported part is collapsed along the support direction (a refinement's output may have
    those), have no depth and are left out.

    >>> from sdm_core.datasets import make_chair_layout
    >>> dict(edge_depths(make_chair_layout(3, arms=True)))[("seat", "arm_left", "below", None)]
    0.15
    """
    index = layout.name_to_index
    c, h = layout.centers, layout.half_sizes
    out = []
    for edge in layout.support:
        if edge.supporter == GROUND:
            continue
        i, j = index[edge.supporter], index[edge.supported]
        t, s = layout.support_direction(edge)
        if h[j, t] <= 0.0:
            continue
        overlap = s * ((c[i, t] + s * h[i, t]) - (c[j, t] - s * h[j, t]))
        kind = edge_kind(layout.parts[i].label, layout.parts[j].label, edge)
        out.append((kind, round(float(overlap / h[j, t]), 12)))
    return out


def support_depths(layouts: Iterable[Layout]) -> dict[EdgeKind, DepthRange]:
    """Per edge kind of `layouts`: the range of its depths, clipped to ``[0, 2]`` (a gap within the
    analysis's tolerance counts as touching)."""
    seen: dict[EdgeKind, list[float]] = {}
    for layout in layouts:
        if not isinstance(layout, Layout):
            raise InvalidInputError(f"`layouts` must hold Layout objects; got {type(layout).__name__}")
        for kind, depth in edge_depths(layout):
            seen.setdefault(kind, []).append(depth)
    return {kind: DepthRange(float(np.clip(min(v), 0.0, MAX_DEPTH)), float(np.clip(max(v), 0.0, MAX_DEPTH)), len(v))
            for kind, v in sorted(seen.items(), key=lambda item: tuple(str(x) for x in item[0]))}


def with_depths(layout: Layout, ranges: Mapping[EdgeKind, DepthRange]) -> Layout:
    """`layout` with each part-to-part edge whose kind is in `ranges` given that range as its
    ``depth`` (edges of other kinds, and edges that have a depth already, are left as they are)."""
    if not ranges:
        return layout
    labels = {p.name: p.label for p in layout.parts}
    support, changed = [], False
    for edge in layout.support:
        found = None
        if edge.supporter != GROUND and edge.depth is None:
            found = ranges.get(edge_kind(labels[edge.supporter], labels[edge.supported], edge))
        if found is not None:
            edge = replace(edge, depth=(found.low, found.high))
            changed = True
        support.append(edge)
    if not changed:
        return layout
    return layout.replace(support=support)


def depths_to_json(ranges: Mapping[EdgeKind, DepthRange]) -> list[dict]:
    """The ranges as JSON rows (``model.json``'s ``support_depths``)."""
    return [{"supporter": k[0], "supported": k[1], "kind": k[2], "axis": k[3], "depth": [r.low, r.high],
             "edges": r.edges} for k, r in ranges.items()]


def depths_from_json(rows, where: str = "support_depths") -> dict[EdgeKind, DepthRange]:
    """:func:`depths_to_json`'s rows read back; None (a model from before the field) gives no ranges."""
    if rows is None:
        return {}
    if not isinstance(rows, list):
        raise InvalidInputError(f"`{where}` must be a list of rows; got {type(rows).__name__}")
    out = {}
    for k, row in enumerate(rows):
        try:
            low, high = (float(v) for v in row["depth"])
            kind = (str(row["supporter"]), str(row["supported"]), str(row["kind"]),
                    row["axis"] if row["kind"] == "side" else None)
            edges = int(row["edges"])
        except (KeyError, TypeError, ValueError):
            raise InvalidInputError(f"`{where}[{k}]` must hold supporter, supported, kind, axis, depth [low, high] "
                                    f"and edges; got {row!r}") from None
        if not 0.0 <= low <= high <= MAX_DEPTH:
            raise InvalidInputError(f"`{where}[{k}].depth` must be [low, high] with 0 <= low <= high <= "
                                    f"{MAX_DEPTH:g}; got {row['depth']!r}")
        out[kind] = DepthRange(low, high, edges)
    return out
