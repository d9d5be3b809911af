"""Support relations from contacts: who holds whom, from below, above or the side (Huang et al. 2016).

Rules (documented and tested):

1. **Anchors.** The virtual ``ground`` supports every part whose lowest point is within
   ``ground_tolerance`` (of the shape's height) of the floor; the floor is the shape's lowest point
   (``ground="auto"``), a given height, or absent (``ground=None``). With ``ceiling="auto"`` (or a
   height) parts touching the top are anchored too: they hang from something outside the shape, like a
   lamp's ceiling mount (no node stands for the ceiling; they are simply roots).
2. **Orientation.** Support flows away from the anchors: of two parts in contact, the one fewer contacts
   away from an anchor supports the other; ties go to the lower part (then the earlier one). This order
   is total, so the geometric graph is acyclic by construction.
3. **Kind.** A contact whose surfaces face up/down (its mean absolute normal is largest along y) is
   vertical: ``below`` when the supporter is the lower part, ``above`` when it hangs the other part.
   Otherwise it is ``side`` along the horizontal axis its surfaces face (x or z).
4. **Look-up table.** When the category's table has a rule for the label pair, its kind (and axis, if
   fixed) wins; a rule for the reversed pair reverses the edge. Reversals can close a cycle: each cycle
   is broken by dropping its edge with the smallest contact extent (the weakest joint), and reported in
   ``SupportAnalysis.broken``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..exceptions import MeshError
from ..structures import GROUND, CategorySpec, Shape, Support
from ..structures._hops import hops_from
from .contacts import Contact, detect_contacts

__all__ = ["SupportAnalysis", "analyze_support"]


@dataclass(frozen=True, eq=False)
class SupportAnalysis:
    """The support structure of a shape.

    Attributes
    ----------
    support : tuple of Support
        Ground edges first (part order), then contact edges (contact order).
    graph : networkx.DiGraph
        supporter -> supported with ``kind``, ``axis`` and ``extent`` (contact extent, 0 for ground)
        on each edge; ``ground`` always a node.
    contacts : tuple of Contact
    anchors : tuple of str
        Parts on the floor (and at the ceiling, when asked for).
    broken : tuple of str
        One line per cycle broken (which edge was dropped and why).
    """

    support: tuple[Support, ...]
    graph: object
    contacts: tuple[Contact, ...]
    anchors: tuple[str, ...]
    broken: tuple[str, ...] = field(default_factory=tuple)


def _level(value, name: str, default: float):
    if value is None:
        return None
    if isinstance(value, str):
        if value != "auto":
            raise MeshError(f"`{name}` must be 'auto', a height or None; got {value!r}")
        return default
    return float(value)


def analyze_support(shape: Shape, *, contacts=None, category: CategorySpec | None = None, ground="auto",
                    ceiling=None, ground_tolerance: float = 0.01, **contact_options) -> SupportAnalysis:
    """Support relations of `shape` by the rules of the module docstring.

    Parameters
    ----------
    shape : Shape
    contacts : list of Contact, optional
        Default: ``detect_contacts(shape, **contact_options)``.
    category : CategorySpec, optional
        Its look-up table fixes kinds (and orientations) by label pair.
    ground, ceiling : "auto", float or None
        Floor and ceiling heights; ``ground="auto"`` is the lowest point, ``ceiling=None`` means none.
    ground_tolerance : float, default=0.01
        In units of the shape's height.

    Returns
    -------
    SupportAnalysis
    """
    import networkx as nx

    if not isinstance(shape, Shape):
        raise MeshError(f"`shape` must be a Shape; got {type(shape).__name__}")
    if contacts is None:
        contacts = detect_contacts(shape, **contact_options)
    names = shape.names
    index = {name: k for k, name in enumerate(names)}
    low = np.array([float(np.min(p.mesh.vertices[:, 1])) for p in shape.parts])
    high = np.array([float(np.max(p.mesh.vertices[:, 1])) for p in shape.parts])
    centers = np.array([p.center for p in shape.parts])
    height = max(float(high.max() - low.min()), 1e-12)
    tol = ground_tolerance * height
    floor = _level(ground, "ground", float(low.min()))
    top = _level(ceiling, "ceiling", float(high.max()))
    on_floor = np.zeros(len(names), bool) if floor is None else np.abs(low - floor) <= tol
    at_top = np.zeros(len(names), bool) if top is None else np.abs(high - top) <= tol
    anchored = on_floor | at_top

    hops = hops_from(anchored, ((index[c.a], index[c.b]) for c in contacts), len(names))

    def rank(k):
        return (hops[k], centers[k, 1], k)

    edges = []  # (supporter, supported, kind, axis, extent)
    for c in contacts:
        a, b = index[c.a], index[c.b]
        i, j = (a, b) if rank(a) < rank(b) else (b, a)
        weights = c.axis_weights
        axis = int(np.argmax(weights))
        kind, side_axis = _kind(axis, centers[i], centers[j], weights)
        if category is not None:
            li, lj = shape.parts[i].label, shape.parts[j].label
            rule = category.support_rule(li, lj)
            if rule is None and category.support_rule(lj, li) is not None:
                i, j = j, i
                rule = category.support_rule(lj, li)
            if rule is not None:
                kind = rule.kind.value
                if kind == "side":
                    side_axis = rule.axis or _side_axis(centers[i], centers[j], weights)
                else:
                    side_axis = None
        edges.append([names[i], names[j], kind, side_axis, c.extent])

    broken = []
    graph = nx.DiGraph()
    graph.add_node(GROUND, label=GROUND)
    for part in shape.parts:
        graph.add_node(part.name, label=part.label)
    for k in np.flatnonzero(on_floor):
        graph.add_edge(GROUND, names[k], kind="below", axis="y", extent=0.0)
    for supporter, supported, kind, axis, extent in edges:
        graph.add_edge(supporter, supported, kind=kind, axis=axis or "y", extent=extent)
    while True:
        try:
            cycle = nx.find_cycle(graph)
        except nx.NetworkXNoCycle:
            break
        weakest = min(cycle, key=lambda e: graph.edges[e[0], e[1]]["extent"])
        graph.remove_edge(weakest[0], weakest[1])
        text = " -> ".join([e[0] for e in cycle] + [cycle[0][0]])
        broken.append(f"cycle {text} broken by dropping {weakest[0]} -> {weakest[1]} (the smallest contact)")
    support = [Support(GROUND, names[k]) for k in np.flatnonzero(on_floor)]
    for supporter, supported, kind, axis, _ in edges:
        if graph.has_edge(supporter, supported):
            support.append(Support(supporter, supported, kind, axis))
    return SupportAnalysis(tuple(support), graph, tuple(contacts), tuple(names[k] for k in np.flatnonzero(anchored)),
                           tuple(broken))


def _side_axis(ci, cj, weights) -> str:
    """The horizontal axis of a side contact: the one its surfaces face, if the centers differ there."""
    order = sorted((0, 2), key=lambda a: -weights[a])
    for a in order:
        if ci[a] != cj[a]:
            return "xyz"[a]
    return "xyz"[order[0]]


def _kind(axis: int, ci, cj, weights) -> tuple[str, str | None]:
    if axis == 1 or (ci[0] == cj[0] and ci[2] == cj[2]):
        return ("below" if ci[1] <= cj[1] else "above"), None
    return "side", _side_axis(ci, cj, weights)
