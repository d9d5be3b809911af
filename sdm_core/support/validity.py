"""Valid structures: what a category allows (data), the check of a layout against it, and the decoding of
a representation into the most probable structure that is valid by construction.

The rules come from the category document:

- ``rules.exclusive``: groups of labels of which one at most appears (a chair's four legs, its swivel
  base);
- ``rules.together``: labels that appear all or none (a chair's four legs);
- ``rules.required``: labels every shape has (a seat);
- ``partners``: symmetric partners appear together (an arm comes with the other arm);
- the support table: a part is held by a part of a label the table lets hold it (or by the ground,
  where the table has a ground rule for its label), and with a ground anchor every part reaches the
  ground through such holds. A category without table rules allows every hold.

A layout is also checked for cycles and for partners nested the same way: when ``a`` holds ``b``, the
partner of ``a`` holds the partner of ``b`` (a part without a partner is its own).

Decoding (:func:`valid_existence`, :func:`valid_support`): the existence flags are read as
probabilities and the most probable set of slots the rules allow is found exactly (a small integer
program: log-likelihood, the rules as linear constraints, reachability from the ground as a flow);
then the support scores, averaged over mirror images, give a maximum-weight spanning arborescence from
the ground over the table's holds (every part held, no cycle), to which every further hold scored above
the threshold is added, mirror pairs together, while the graph stays acyclic.
"""

from __future__ import annotations

import numpy as np

from ..structures import GROUND, CategorySpec, Layout

__all__ = ["structure_violations", "valid_existence", "valid_support"]

_EPS = 1e-6


def _allowed(spec: CategorySpec):
    """``holds(supporter label, supported label) -> bool`` by the table (everything when it is empty), and
    ``grounded(label) -> bool``."""
    table = spec.support
    if not table:
        return (lambda a, b: True), (lambda b: True)
    ground_rules = {b for (a, b) in table if a == GROUND}

    def holds(a, b):
        return (a, b) in table

    def grounded(b):
        return b in ground_rules if ground_rules else True

    return holds, grounded


def mirror_slots(spec: CategorySpec) -> list[int]:
    """The slot that mirrors each slot: the partner label's slot of the same index, else itself."""
    index = {slot: s for s, slot in enumerate(spec.slots)}
    out = []
    for s, (label, k) in enumerate(spec.slots):
        partner = spec.partner(label)
        out.append(index.get((partner, k), s) if partner else s)
    return out


def valid_existence(probabilities, spec: CategorySpec) -> np.ndarray:
    """The most probable existence mask ``(n_slots,) bool`` the category's rules allow, for independent
    slot probabilities `probabilities` (clipped to [1e-6, 1 - 1e-6]). Exact (scipy's HiGHS MIP).

    Raises
    ------
    LayoutError
        If no set of slots satisfies the rules (a category whose rules contradict each other).
    """
    from scipy.optimize import LinearConstraint, milp

    from ..exceptions import LayoutError

    p = np.clip(np.asarray(probabilities, dtype=float), _EPS, 1.0 - _EPS)
    n = spec.n_slots
    labels = [label for label, _ in spec.slots]
    slots_of = {label: [s for s in range(n) if labels[s] == label] for label in spec.labels}
    holds, grounded = _allowed(spec)
    rules = spec.rules
    likely = p > 0.5
    if _mask_ok(likely, spec, labels, holds, grounded):  # the unconstrained optimum is allowed: it is the answer
        return likely
    groups = list(rules.get("exclusive", ()))
    # variables: x (n slots), y (one per exclusive group), f (flow on each allowed hold, incl. the ground)
    arcs = []
    if "ground" in spec.anchors:
        arcs = [(-1, s) for s in range(n) if grounded(labels[s])]
        arcs += [(t, s) for t in range(n) for s in range(n) if t != s and holds(labels[t], labels[s])]
    nx_, ny, nf = n, len(groups), len(arcs)
    size = nx_ + ny + nf
    cost = np.zeros(size)
    cost[:n] = -(np.log(p) - np.log1p(-p))  # maximize the log-likelihood
    rows, lower, upper = [], [], []

    def row(entries, lo, hi):
        r = np.zeros(size)
        for k, v in entries:
            r[k] += v
        rows.append(r)
        lower.append(lo)
        upper.append(hi)

    for label, partner in spec.partners.items():
        for a, b in zip(slots_of[label], slots_of[partner]):
            if a < b:
                row([(a, 1.0), (b, -1.0)], 0.0, 0.0)
    for group in rules.get("together", ()):
        firsts = [slots_of[label][0] for label in group]
        for a, b in zip(firsts, firsts[1:]):
            row([(a, 1.0), (b, -1.0)], 0.0, 0.0)
    for g, group in enumerate(groups):
        for label in group:
            for s in slots_of[label]:
                row([(s, 1.0), (n + g, -1.0)], -np.inf, 0.0)
    if groups:
        row([(n + g, 1.0) for g in range(ny)], -np.inf, 1.0)
    for label in rules.get("required", ()):
        row([(s, 1.0) for s in slots_of[label]], 1.0, np.inf)
    for s in range(n):  # slots of a label fill in order
        label, k = spec.slots[s]
        if k > 0:
            row([(s, 1.0), (s - 1, -1.0)], -np.inf, 0.0)
    if arcs:
        big = float(n)
        for a, (t, s) in enumerate(arcs):
            row([(n + ny + a, 1.0), (s, -big)], -np.inf, 0.0)
            if t >= 0:
                row([(n + ny + a, 1.0), (t, -big)], -np.inf, 0.0)
        for s in range(n):  # a present slot receives one unit more than it passes on
            entries = [(n + ny + a, 1.0) for a, (_, head) in enumerate(arcs) if head == s]
            entries += [(n + ny + a, -1.0) for a, (tail, _) in enumerate(arcs) if tail == s]
            row(entries + [(s, -1.0)], 0.0, 0.0)
    integrality = np.r_[np.ones(nx_ + ny), np.zeros(nf)]
    bounds_hi = np.r_[np.ones(nx_ + ny), np.full(nf, float(n))]
    from scipy.optimize import Bounds

    constraints = [LinearConstraint(np.array(rows), lower, upper)] if rows else []
    result = milp(cost, integrality=integrality, bounds=Bounds(np.zeros(size), bounds_hi), constraints=constraints)
    if result.x is None:
        raise LayoutError(f"category {spec.name!r}: no set of parts satisfies its rules ({result.message})")
    return np.asarray(result.x[:n] > 0.5)


def _mask_ok(mask, spec: CategorySpec, labels, holds, grounded) -> bool:
    """Whether an existence mask satisfies every rule :func:`valid_existence` imposes."""
    on = {labels[s] for s in np.flatnonzero(mask)}
    if not on:
        return False
    if any(mask[s] and k > 0 and not mask[s - 1] for s, (_, k) in enumerate(spec.slots)):
        return False
    index = {slot: s for s, slot in enumerate(spec.slots)}
    for a, b in spec.partners.items():
        if any(bool(mask[index[(a, k)]]) != bool(mask[index[(b, k)]])
               for k in range(min(spec.max_count[a], spec.max_count[b]))):
            return False
    for group in spec.rules.get("together", ()):
        if len({bool(mask[index[(label, 0)]]) for label in group}) > 1:
            return False
    if sum(bool(set(g) & on) for g in spec.rules.get("exclusive", ())) > 1:
        return False
    if any(label not in on for label in spec.rules.get("required", ())):
        return False
    if "ground" in spec.anchors:
        present = [int(s) for s in np.flatnonzero(mask)]
        reached = {s for s in present if grounded(labels[s])}
        frontier = list(reached)
        while frontier:
            t = frontier.pop()
            for s in present:
                if s not in reached and holds(labels[t], labels[s]):
                    reached.add(s)
                    frontier.append(s)
        if len(reached) != len(present):
            return False
    return True


def valid_support(supports, ground, present, spec: CategorySpec, threshold: float = 0.5, *, mirror=None) -> list:
    """Holds ``(i, j)`` (slot ``i`` supports slot ``j``; ``i = -1`` is the ground) among the `present`
    slots: every part held (with a ground anchor: a spanning arborescence from the ground of maximum
    score over the table's holds), further holds scored above `threshold` added while the graph stays
    acyclic, mirror images together. ``supports[i, j]`` scores "i holds j", ``ground[j]`` "the ground
    holds j"; scores are averaged over mirror images first. `mirror` gives each slot's mirror image
    (default: the partner label's slot; a decoder passes its symmetric pairs).

    Raises
    ------
    LayoutError
        If some present part cannot be held by the table's holds (the existence was not decoded with
        :func:`valid_existence`).
    """
    import networkx as nx

    from ..exceptions import LayoutError

    labels = [label for label, _ in spec.slots]
    holds, grounded = _allowed(spec)
    mirror = list(mirror) if mirror is not None else mirror_slots(spec)
    present = [int(s) for s in present]
    alive = set(present)
    supports = np.asarray(supports, dtype=float)
    ground = np.asarray(ground, dtype=float)

    def score(i, j):
        if i < 0:
            both = [ground[j]] + ([ground[mirror[j]]] if mirror[j] in alive else [])
        else:
            both = [supports[i, j]] + ([supports[mirror[i], mirror[j]]]
                                       if mirror[i] in alive and mirror[j] in alive else [])
        return float(np.mean(both))

    candidates = {}
    anchored = "ground" in spec.anchors
    for j in present:
        if anchored and grounded(labels[j]):
            candidates[(-1, j)] = score(-1, j)
        for i in present:
            if i != j and holds(labels[i], labels[j]):
                candidates[(i, j)] = score(i, j)
    chosen: set = set()
    if anchored:
        graph = nx.DiGraph()
        graph.add_node(-1)
        graph.add_nodes_from(present)
        for (i, j), value in candidates.items():
            graph.add_edge(i, j, weight=value + 1.0)  # positive: Edmonds keeps every node
        try:
            tree = nx.maximum_spanning_arborescence(graph, attr="weight", preserve_attrs=False)
        except nx.NetworkXException:
            unheld = [spec.slots[j][0] for j in present
                      if not any((i, j) in candidates for i in [-1, *present])]
            raise LayoutError(f"no valid holds for the decoded parts of category {spec.name!r}"
                              + (f" (nothing may hold {', '.join(sorted(set(unheld)))})" if unheld else "")) from None
        if set(tree.nodes) != {-1, *present} or tree.in_degree(-1) != 0:
            raise LayoutError(f"the decoded parts of category {spec.name!r} do not all reach the ground")
        chosen = set(tree.edges)
    acyclic = nx.DiGraph()
    acyclic.add_nodes_from([-1, *present])
    acyclic.add_edges_from(chosen)

    def twin(i, j):
        if mirror[j] in alive and (i < 0 or mirror[i] in alive):
            other = (i if i < 0 else mirror[i], mirror[j])
            if other in candidates and other[0] != other[1]:
                return other
        return None

    def add(group) -> bool:
        added = []
        for i, j in sorted(group):
            if i >= 0 and (i == j or nx.has_path(acyclic, j, i)):  # j already reaches i: a cycle
                acyclic.remove_edges_from(added)
                return False
            acyclic.add_edge(i, j)
            added.append((i, j))
        chosen.update(group)
        return True

    for i, j in sorted(chosen):  # the tree's holds, mirrored: partners held alike
        other = twin(i, j)
        if other is not None and other not in chosen:
            add({other})
    for (i, j), value in sorted(candidates.items(), key=lambda kv: (-kv[1], kv[0])):
        if (i, j) in chosen or value <= threshold:
            continue
        other = twin(i, j)
        add({(i, j)} | ({other} if other is not None else set()))
    return sorted(chosen)


def structure_violations(layout: Layout, spec: CategorySpec) -> list[str]:
    """Every way `layout` breaks the category's rules (module docstring); empty when it is valid."""
    import networkx as nx

    out = []
    labels = {p.name: p.label for p in layout.parts}
    present = set(labels.values())
    for part in layout.parts:
        if not spec.has_label(part.label):
            out.append(f"part {part.name!r}: label {part.label!r} is not in category {spec.name!r}")
    groups = [set(g) & present for g in spec.rules.get("exclusive", ())]
    if sum(bool(g) for g in groups) > 1:
        out.append("labels that exclude each other appear together: "
                   + " and ".join("/".join(sorted(g)) for g in groups if g))
    for group in spec.rules.get("together", ()):
        have = set(group) & present
        if have and have != set(group):
            out.append(f"{', '.join(sorted(set(group) - have))} missing beside {', '.join(sorted(have))} (all or none)")
    for label in spec.rules.get("required", ()):
        if label not in present:
            out.append(f"no {label!r} (every {spec.name} has one)")
    for a, b in spec.partners.items():
        if a < b and (a in present) != (b in present):
            out.append(f"{a if a in present else b!r} without its partner {b if a in present else a!r}")
    holds, grounded = _allowed(spec)
    graph = nx.DiGraph()
    graph.add_nodes_from([GROUND, *labels])
    for e in layout.support:
        graph.add_edge(e.supporter, e.supported)
        if e.supporter == GROUND:
            if not grounded(labels.get(e.supported, "")):
                out.append(f"the ground holds {e.supported!r}, which the table does not let it hold")
        elif not holds(labels.get(e.supporter, ""), labels.get(e.supported, "")):
            out.append(f"{e.supporter!r} holds {e.supported!r}: the table has no such hold")
    if not nx.is_directed_acyclic_graph(graph):
        out.append("the holds form a cycle")
    if "ground" in spec.anchors:
        reach = nx.descendants(graph, GROUND)
        for name in labels:
            if name not in reach:
                out.append(f"{name!r} does not reach the ground")
    by_label: dict = {}
    for p in layout.parts:
        by_label.setdefault(p.label, []).append(p.name)
    partner_of = {}  # mirror images: the layout's symmetric pairs, then partner labels
    for a, b in spec.partners.items():
        for x, y in zip(by_label.get(a, []), by_label.get(b, [])):
            partner_of[x], partner_of[y] = y, x
    for sym in layout.symmetry:
        x, y = sym.parts
        partner_of[x], partner_of[y] = y, x
    edges = {(e.supporter, e.supported) for e in layout.support}
    for i, j in sorted(edges):
        twin = (partner_of.get(i, i), partner_of.get(j, j))
        if twin != (i, j) and twin[0] != twin[1] and twin not in edges and (twin[0] == GROUND or twin[0] in labels) \
                and twin[1] in labels:
            out.append(f"{i!r} holds {j!r} but {twin[0]!r} does not hold {twin[1]!r} (partners nested differently)")
    return out
