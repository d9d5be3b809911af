"""Support relations from contacts: who holds whom, from below, above or the side (Huang et al. 2016).

Rules (documented and tested):

1. **Anchors.** The virtual ``ground`` supports every part whose lowest point is within
   ``ground_tolerance`` (of the shape's height) of the floor; the floor is the shape's lowest point
   (``ground="auto"``), a given height, or absent (``ground=None``). With ``ceiling="auto"`` (or a
   height) parts touching the top are anchored too: they hang from something outside the shape, like a
   lamp's ceiling mount (no node stands for the ceiling; they are simply roots).
2. **Axis** (:mod:`sdm_core.support.kinds`): the axis along which the two boxes come one after the
   other and interpenetrate least. Only relations the shape itself satisfies under the refinement's
   contact formulation are emitted; a contact with no such axis (one box inside the other along every
   axis) is listed in ``SupportAnalysis.unexpressed`` with the reason.
3. **Kind and orientation.** Along y the lower part supports the upper one (``below``) unless the lower
   part reaches no anchor except through the upper one: then it hangs from it (``above``). Along x or z
   the contact is ``side`` along that axis, and support flows away from the anchors: the part fewer
   contacts away from an anchor supports the other; ties go to the lower part (then the earlier one).
4. **Look-up table.** When the category's table has a rule for the label pair (either order) that the
   boxes satisfy along one of the contact's equally plausible axes, the rule decides kind, axis and
   orientation; a rule the geometry contradicts (a "below" supporter that is the upper part) is not
   applied. Cycles are broken by dropping the edge with the smallest contact extent (the weakest
   joint), and reported in ``SupportAnalysis.broken``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..exceptions import MeshError
from ..structures import GROUND, CategorySpec, Shape, Support
from ..structures._hops import hops_from
from .contacts import Contact, detect_contacts
from .kinds import read_contact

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
    unexpressed : tuple of str
        One line per contact no support relation can express (and why).
    readings : tuple of (str, str, ContactReading)
        Supporter, supported and the evidence for each emitted contact edge (its overlap ratios per axis,
        and what decided an ambiguous one).
    """

    support: tuple[Support, ...]
    graph: object
    contacts: tuple[Contact, ...]
    anchors: tuple[str, ...]
    broken: tuple[str, ...] = field(default_factory=tuple)
    unexpressed: tuple[str, ...] = field(default_factory=tuple)
    readings: tuple = field(default_factory=tuple)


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
    contact_tolerance = contact_options.get("tolerance", 0.005)
    if contacts is None:
        contacts = detect_contacts(shape, **contact_options)
    names = shape.names
    index = {name: k for k, name in enumerate(names)}
    low = np.array([float(np.min(p.mesh.vertices[:, 1])) for p in shape.parts])
    high = np.array([float(np.max(p.mesh.vertices[:, 1])) for p in shape.parts])
    centers = np.array([p.center for p in shape.parts])
    height = max(float(high.max() - low.min()), 1e-12)
    ground_tol = ground_tolerance * height
    floor = _level(ground, "ground", float(low.min()))
    top = _level(ceiling, "ceiling", float(high.max()))
    on_floor = np.zeros(len(names), bool) if floor is None else np.abs(low - floor) <= ground_tol
    at_top = np.zeros(len(names), bool) if top is None else np.abs(high - top) <= ground_tol
    anchored = on_floor | at_top

    hops = hops_from(anchored, ((index[c.a], index[c.b]) for c in contacts), len(names))
    neighbours: list[set[int]] = [set() for _ in names]
    for c in contacts:
        neighbours[index[c.a]].add(index[c.b])
        neighbours[index[c.b]].add(index[c.a])
    tol = contact_tolerance * shape.diagonal
    boxes = [(p.center, p.half_size) for p in shape.parts]

    def rank(k):
        return (hops[k], centers[k, 1], k)

    edges = []  # (supporter, supported, kind, axis, extent)
    readings, unexpressed = [], []
    for c in contacts:
        a, b = index[c.a], index[c.b]
        reading = read_contact(boxes[a], boxes[b], c.axis_weights, tol)
        if reading.axis is None:
            unexpressed.append(f"{c.a} - {c.b}: {reading.why}")
            continue
        choice = None
        if category is not None:
            choice = _table_choice(category, shape.parts[a].label, shape.parts[b].label, reading, a, b, centers)
        if choice is not None:
            i, j, kind, side_axis = choice
            reading = reading.decided(f"the support table of {category.name!r}: {shape.parts[i].label} -> "
                                      f"{shape.parts[j].label} {kind}")
        elif reading.axis == 1:
            lower, upper = (a, b) if centers[a, 1] <= centers[b, 1] else (b, a)
            hangs = _hangs(lower, upper, anchored, neighbours)
            if not (reading.allows(1, centers[upper, 1], centers[lower, 1]) if hangs
                    else reading.allows(1, centers[lower, 1], centers[upper, 1])):
                hangs = not hangs  # only the other orientation holds on these boxes
            i, j, kind = (upper, lower, "above") if hangs else (lower, upper, "below")
            side_axis = None
        else:
            t = reading.axis
            i, j = (a, b) if rank(a) < rank(b) else (b, a)
            if not reading.allows(t, centers[i, t], centers[j, t]):
                i, j = j, i  # only the other orientation holds on these boxes (a stretcher through a leg)
            kind, side_axis = "side", "xyz"[t]
        readings.append((names[i], names[j], reading))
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
                           tuple(broken), tuple(unexpressed), tuple(readings))


def _hangs(lower: int, upper: int, anchored, neighbours) -> bool:
    """True when `lower` reaches no anchor except through `upper` (it hangs from it)."""
    seen, stack = {upper, lower}, [lower]
    while stack:
        k = stack.pop()
        if anchored[k]:
            return False
        for m in neighbours[k] - seen:
            seen.add(m)
            stack.append(m)
    return True


def _table_choice(category, label_a, label_b, reading, a, b, centers):
    """The table's (supporter, supported, kind, side axis) for a contact, where the table has a rule for
    the label pair that the geometry allows; else None.

    A vertical rule applies to a vertical contact when it agrees with which part is lower (``below``:
    the supporter underneath; ``above``: the supported part hangs under it). A side rule applies to a
    horizontal contact and orients it (which part holds which; not for two parts of one label); its axis
    is taken when it is one of the contact's equally plausible axes. Either only where the boxes allow
    that orientation (``ContactReading.allows``).
    """
    for i, j, li, lj in ((a, b, label_a, label_b), (b, a, label_b, label_a)):
        rule = category.support_rule(li, lj)
        if rule is None:
            continue
        if rule.kind.value in ("below", "above"):
            lower = centers[i, 1] <= centers[j, 1]
            # below: the supporter underneath; above: the supported part hangs under it
            if reading.axis == 1 and (rule.kind.value == "below") == lower and \
                    reading.allows(1, centers[i, 1], centers[j, 1]):
                return i, j, rule.kind.value, None
            continue
        if reading.axis == 1 or li == lj:
            continue
        axis = rule.axis if rule.axis is not None and "xyz".index(rule.axis) in reading.ambiguous else "xyz"[reading.axis]
        t = "xyz".index(axis)
        if reading.allows(t, centers[i, t], centers[j, t]):
            return i, j, "side", axis
    return None
