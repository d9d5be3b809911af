"""The layout: parts with boxes and the relations between them (the refiner's input and output)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import MAX_COORDINATE
from ..exceptions import LayoutError
from .box import GROUND, Box, FrozenDict, Part, frozen_mapping
from .relations import EqualLength, Support, SupportKind, Symmetry, axis_index

__all__ = ["Layout", "FIXABLE", "fixed_axes"]

FIXABLE = ("center", "half_size", "center.x", "center.y", "center.z", "half_size.x", "half_size.y", "half_size.z")
"""What ``fixed`` may hold of a part: a whole attribute, or one axis of it (an edit that sets x only)."""


def fixed_axes(attr: str) -> tuple[str, tuple[int, ...]]:
    """(attribute, axis indices) of a FIXABLE entry: ``"center"`` -> ("center", (0, 1, 2)), ``"half_size.y"``
    -> ("half_size", (1,)).

    >>> fixed_axes("center.z")
    ('center', (2,))
    """
    name, _, axis = attr.partition(".")
    return name, ((0, 1, 2) if not axis else ("xyz".index(axis),))
"""Box attributes that a layout's `fixed` entry may pin."""


MIN_RELATIVE_HALF_SIZE = 1e-13
"""Smallest positive half size, relative to the layout's size D: thinner parts (5e-324) only arrive by
mistake and overflow every ratio of sizes; a refinement writes the parts it collapses below 1e-12 D as 0."""


@dataclass(frozen=True, eq=False)
class Layout:
    """Part boxes of one shape with their support, symmetry and equal-length relations.

    Construction validates everything the sdm-layout format and docs/refinement.md ("Checks before solving")
    require; errors are :class:`~sdm_core.exceptions.LayoutError` naming the field as a JSON path
    (``support[2].supported``), the bad value and the fix.

    Parameters
    ----------
    parts : sequence of Part
        At least one; names unique.
    support : sequence of Support
        Directed edges supporter -> supported; the supporter may be ``"ground"`` (kind ``below`` only).
        The graph must be acyclic.
    symmetry : sequence of Symmetry
        Reflection pairs; a part belongs to at most one pair.
    equal_length : sequence of EqualLength or None
        None (the default) means "derive the groups from the support graph" (docs/refinement.md); an empty
        sequence means "no groups".
    fixed : mapping of str to sequence of FIXABLE
        Box attributes kept exactly by refinement (hard constraints from editing): ``"center"``,
        ``"half_size"``, or one axis of either (``"center.x"``, ``"half_size.y"``, ...).
    category : str or None
    up_axis : {"y"}
    extra : mapping
        Unknown top-level fields of the document, preserved on round trip.

    Examples
    --------
    >>> seat = Part("seat", "seat", Box([0, 0.45, 0], [0.25, 0.03, 0.25]))
    >>> leg = Part("leg", "leg_front_left", Box([0, 0.21, 0], [0.02, 0.21, 0.02]))
    >>> layout = Layout([seat, leg], support=[Support("ground", "leg"), Support("leg", "seat")])
    >>> layout.names, layout.n_parts
    (('seat', 'leg'), 2)
    >>> Layout([seat, leg], support=[Support("leg", "desk")])
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.LayoutError: `support[0].supported` must name a part of the layout; got 'desk' (parts: 'seat', 'leg'). Fix the name or add the part
    """

    parts: tuple[Part, ...]
    support: tuple[Support, ...] = ()
    symmetry: tuple[Symmetry, ...] = ()
    equal_length: tuple[EqualLength, ...] | None = None
    fixed: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    category: str | None = None
    up_axis: str = "y"
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        put = object.__setattr__
        put(self, "parts", _tuple_of(self.parts, Part, "parts"))
        put(self, "support", _tuple_of(self.support, Support, "support"))
        put(self, "symmetry", _tuple_of(self.symmetry, Symmetry, "symmetry"))
        if self.equal_length is not None:
            put(self, "equal_length", _tuple_of(self.equal_length, EqualLength, "equal_length"))
        if self.category is not None and (not isinstance(self.category, str) or not self.category):
            raise LayoutError(f"`category` must be a non-empty string or absent; got {self.category!r}")
        if self.up_axis != "y":
            raise LayoutError(f"`up_axis` must be 'y'; got {self.up_axis!r}. Rotate the layout so that y "
                              "points up (sdm_core's convention) before loading it")
        put(self, "extra", frozen_mapping(self.extra, "extra", LayoutError))
        index = self._check_parts()
        put(self, "_index", FrozenDict(index))
        put(self, "_derived", {})
        self._check_support(index)
        self._check_symmetry(index)
        self._check_equal_length(index)
        put(self, "fixed", self._check_fixed(index))

    # -- validation ---------------------------------------------------------------------------------
    def _check_parts(self) -> dict[str, int]:
        if not self.parts:
            raise LayoutError("`parts` must hold at least one part; got an empty list. An empty layout "
                              "has nothing to refine")
        index: dict[str, int] = {}
        for k, part in enumerate(self.parts):
            if part.name in index:
                raise LayoutError(f"`parts[{k}].name` must be unique; got {part.name!r}, already used by "
                                  f"parts[{index[part.name]}]. Rename one of the two parts")
            index[part.name] = k
        halves, size = self.half_sizes, self.size
        thin = np.argwhere((halves > 0) & (halves < MIN_RELATIVE_HALF_SIZE * size))
        if len(thin):
            k, axis = (int(v) for v in thin[0])
            raise LayoutError(f"`parts[{k}].half_size` must be 0 (collapsed) or at least {MIN_RELATIVE_HALF_SIZE:g} "
                              f"of the layout's size {size:.6g}; got {halves[k, axis]:.3g} along {'xyz'[axis]} for "
                              f"{self.parts[k].name!r}. Give the part a real thickness")
        return index

    def _known(self, name: str, path: str, index, *, allow_ground: bool = False) -> None:
        if name in index or (allow_ground and name == GROUND):
            return
        if name == GROUND:
            raise LayoutError(f"`{path}` must name a part of the layout; got {GROUND!r}, which can only be "
                              "a supporter (of kind 'below')")
        listed = ", ".join(repr(p.name) for p in self.parts[:12]) + (", ..." if len(self.parts) > 12 else "")
        raise LayoutError(f"`{path}` must name a part of the layout; got {name!r} (parts: {listed}). "
                          "Fix the name or add the part")

    def _check_support(self, index) -> None:
        seen: dict[tuple[str, str], int] = {}
        for k, edge in enumerate(self.support):
            path = f"support[{k}]"
            self._known(edge.supporter, f"{path}.supporter", index, allow_ground=True)
            self._known(edge.supported, f"{path}.supported", index)
            if edge.supporter == edge.supported:
                raise LayoutError(f"`{path}` must relate two different parts; got {edge.supporter!r} "
                                  "supporting itself. Remove the edge")
            if edge.supporter == GROUND and edge.kind is not SupportKind.BELOW:
                raise LayoutError(f"`{path}.kind` must be 'below' when the supporter is {GROUND!r}; got "
                                  f"{edge.kind.value!r}. The floor only holds parts from below")
            if edge.kind is SupportKind.SIDE:
                a = axis_index(edge.axis)
                pi, pj = self.parts[index[edge.supporter]], self.parts[index[edge.supported]]
                ci, cj = float(pi.center[a]), float(pj.center[a])
                # parts a refinement collapsed along the axis (zero size, reported) have no side to keep
                if ci == cj and pi.half_size[a] > 0 and pj.half_size[a] > 0:
                    raise LayoutError(f"`{path}` is a 'side' support along {edge.axis} whose two centers are "
                                      f"equal along {edge.axis} (both {ci}), so the side is undefined. "
                                      "Use the axis along which the parts sit side by side")
            key = (edge.supporter, edge.supported)
            if key in seen:
                raise LayoutError(f"`{path}` repeats support[{seen[key]}] ({edge.supporter!r} -> "
                                  f"{edge.supported!r}); remove the duplicate edge")
            seen[key] = k
        cycle = _find_cycle([(e.supporter, e.supported) for e in self.support])
        if cycle:
            text = " -> ".join([*cycle, cycle[0]])
            raise LayoutError(f"`support` must form no cycle; got the cycle {text}. Remove or reverse one of "
                              "these edges (support flows from the ground upwards)")

    def _check_symmetry(self, index) -> None:
        owner: dict[str, int] = {}
        for k, sym in enumerate(self.symmetry):
            for m, name in enumerate(sym.parts):
                self._known(name, f"symmetry[{k}].parts[{m}]", index)
                if name in owner:
                    raise LayoutError(f"`symmetry[{k}].parts[{m}]` names {name!r}, which is already in "
                                      f"symmetry[{owner[name]}]; a part has at most one symmetric partner. "
                                      "Keep one of the two pairs")
                owner[name] = k

    def _check_equal_length(self, index) -> None:
        for k, group in enumerate(self.equal_length or ()):
            for m, name in enumerate(group.parts):
                self._known(name, f"equal_length[{k}].parts[{m}]", index)

    def _check_fixed(self, index) -> Mapping[str, tuple[str, ...]]:
        if not isinstance(self.fixed, Mapping):
            raise LayoutError(f"`fixed` must map part names to lists of {list(FIXABLE)}; "
                              f"got {type(self.fixed).__name__}")
        clean = {}
        for name, attrs in self.fixed.items():
            self._known(name, f"fixed.{name}", index)
            if isinstance(attrs, str) or not isinstance(attrs, Sequence) or not attrs:
                raise LayoutError(f"`fixed.{name}` must be a non-empty list drawn from {list(FIXABLE)}; "
                                  f"got {attrs!r}")
            for m, attr in enumerate(attrs):
                if attr not in FIXABLE:
                    raise LayoutError(f"`fixed.{name}[{m}]` must be one of {list(FIXABLE)}; got {attr!r}")
            if len(set(attrs)) != len(attrs):
                raise LayoutError(f"`fixed.{name}` must not repeat an attribute; got {list(attrs)!r}")
            for attr in attrs:
                if "." in attr and attr.partition(".")[0] in attrs:
                    raise LayoutError(f"`fixed.{name}` lists {attr.partition('.')[0]!r} and {attr!r}: "
                                      f"{attr.partition('.')[0]!r} already holds every axis; keep one")
            clean[name] = tuple(attrs)
        return FrozenDict(clean)

    # -- access -------------------------------------------------------------------------------------
    @property
    def n_parts(self) -> int:
        return len(self.parts)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    @property
    def name_to_index(self) -> Mapping[str, int]:
        """Read-only mapping of part name -> position in `parts` (what :meth:`index` looks up)."""
        return self._index

    def derived(self, key, compute):
        """``compute()`` once per layout and `key`: data other layers derive from this (frozen) layout, such
        as the refinement's nesting modes, kept with it and never part of its value (not compared, not
        written, not carried by :meth:`with_boxes` or :meth:`replace`)."""
        cache = self._derived
        if key not in cache:
            cache[key] = compute()
        return cache[key]

    def index(self, name: str) -> int:
        """Position of the part called `name` in `parts`."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no part named {name!r}; parts: {list(self.names)}") from None

    def part(self, name: str) -> Part:
        return self.parts[self.index(name)]

    @property
    def centers(self) -> np.ndarray:
        """(n, 3) float: box centers in part order."""
        return np.array([p.center for p in self.parts])

    @property
    def half_sizes(self) -> np.ndarray:
        """(n, 3) float: box half sizes in part order."""
        return np.array([p.half_size for p in self.parts])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the bounding box of all part boxes, (3,) float each."""
        c, h = self.centers, self.half_sizes
        return (c - h).min(axis=0), (c + h).max(axis=0)

    @property
    def size(self) -> float:
        """D = the largest side of the bounding box of all boxes (docs/refinement.md's unit of length)."""
        lo, hi = self.bounds
        return float(np.max(hi - lo))

    def support_direction(self, edge: Support) -> tuple[int, int]:
        """(axis index t, sign s) of a support edge as docs/refinement.md defines them.

        >>> a = Part("a", "a", Box([0, 0, 0], [1, 1, 1]))
        >>> b = Part("b", "b", Box([2, 0, 0], [1, 1, 1]))
        >>> Layout([a, b], support=[Support("a", "b", "side", "x")]).support_direction(Support("b", "a", "side", "x"))
        (0, -1)
        """
        if edge.kind is SupportKind.BELOW:
            return 1, 1
        if edge.kind is SupportKind.ABOVE:
            return 1, -1
        t = axis_index(edge.axis)
        return t, (1 if self.part(edge.supporter).center[t] < self.part(edge.supported).center[t] else -1)

    def support_graph(self):
        """networkx.DiGraph supporter -> supported with ``kind`` and ``axis`` on each edge.

        Nodes are the part names plus ``"ground"`` (always present) with their ``label``.
        """
        import networkx as nx

        graph = nx.DiGraph()
        graph.add_node(GROUND, label=GROUND)
        for part in self.parts:
            graph.add_node(part.name, label=part.label)
        for edge in self.support:
            graph.add_edge(edge.supporter, edge.supported, kind=edge.kind.value, axis=edge.axis_name)
        return graph

    def equal_length_groups(self) -> tuple[EqualLength, ...]:
        """The explicit `equal_length` groups, or those derived from the support graph.

        The derivation is docs/refinement.md's: part ``k`` joins group ``(a, b, t, s)`` for every supporter
        ``a`` of ``k`` (ground included) and every part ``b`` that ``k`` supports in the same direction
        ``(t, s)`` as ``a`` supports ``k``; groups of two or more are kept, groups sharing a part merged.
        Members keep part order; the axis is the support axis.
        """
        if self.equal_length is not None:
            return self.equal_length
        return self.derived("equal_length_groups", self._derive_groups)

    def _derive_groups(self) -> tuple[EqualLength, ...]:
        incoming: dict[str, list[Support]] = {}
        outgoing: dict[str, list[Support]] = {}
        for edge in self.support:
            incoming.setdefault(edge.supported, []).append(edge)
            outgoing.setdefault(edge.supporter, []).append(edge)
        groups: dict[tuple, list[str]] = {}
        for part in self.parts:
            for up in incoming.get(part.name, ()):
                direction = self.support_direction(up)
                for down in outgoing.get(part.name, ()):
                    if self.support_direction(down) == direction:
                        groups.setdefault((up.supporter, down.supported, *direction), []).append(part.name)
        merged = _merge_groups([(members, key[2]) for key, members in groups.items() if len(members) >= 2])
        order = self._index
        return tuple(EqualLength(tuple(sorted(m, key=order.__getitem__)), "xyz"[t]) for m, t in merged)

    # -- derived layouts ----------------------------------------------------------------------------
    def replace(self, **changes) -> Layout:
        """A validated copy with some fields changed (``layout.replace(support=[])``)."""
        return dataclasses.replace(self, **changes)

    def with_boxes(self, centers, half_sizes, *, allow_degenerate: bool = False) -> Layout:
        """The same layout with new boxes ((n, 3) float each, part order).

        Parts keep their names, labels, meshes and extra fields; relations are re-validated.
        ``allow_degenerate=True`` admits zero half sizes (refinement results whose relations collapse a
        part); such a layout is written with its refinement report, and read back only with it.
        """
        centers = np.asarray(centers, dtype=float)
        half_sizes = np.asarray(half_sizes, dtype=float)
        if centers.shape != (self.n_parts, 3) or half_sizes.shape != (self.n_parts, 3):
            raise LayoutError(f"`centers` and `half_sizes` must have shape ({self.n_parts}, 3); "
                              f"got {centers.shape} and {half_sizes.shape}")
        if _valid_boxes(centers, half_sizes, allow_degenerate):  # all at once; else per box, for the message
            centers, half_sizes = centers.copy(), half_sizes.copy()
            centers.flags.writeable = half_sizes.flags.writeable = False
            parts = tuple(p.with_box(Box.trusted(c, h)) for p, c, h in zip(self.parts, centers, half_sizes))
        else:
            parts = tuple(p.with_box(Box.checked(c, h, path=f"parts[{k}]", error=LayoutError,
                                                 allow_zero=allow_degenerate))
                          for k, (p, c, h) in enumerate(zip(self.parts, centers, half_sizes)))
        def undefined_side(e) -> bool:
            a, i, j = axis_index(e.axis), parts[self._index[e.supporter]], parts[self._index[e.supported]]
            if allow_degenerate and (i.half_size[a] <= 0 or j.half_size[a] <= 0):
                return False  # collapsed parts (reported by the refinement) have no side to keep
            return i.center[a] == j.center[a]

        if any(undefined_side(e) for e in self.support if e.kind is SupportKind.SIDE):
            return self.replace(parts=parts)  # the one box-dependent check fails: raise its error
        # only boxes changed and no relation depends on them: copy without re-running the graph checks
        clone = object.__new__(Layout)
        for f in dataclasses.fields(Layout):  # every field as it is (validated), the parts new
            object.__setattr__(clone, f.name, parts if f.name == "parts" else getattr(self, f.name))
        object.__setattr__(clone, "_index", self._index)  # names and order are unchanged
        object.__setattr__(clone, "_derived", {})  # derived data may depend on the boxes
        return clone

    def __repr__(self) -> str:
        return (f"Layout(category={self.category!r}, n_parts={self.n_parts}, support={len(self.support)}, "
                f"symmetry={len(self.symmetry)}, equal_length="
                f"{'derived' if self.equal_length is None else len(self.equal_length)})")


def _tuple_of(items, cls, name: str) -> tuple:
    if items is None or isinstance(items, (str, bytes, Mapping)) or not hasattr(items, "__iter__"):
        raise LayoutError(f"`{name}` must be a list of {cls.__name__}; got {type(items).__name__}")
    items = tuple(items)
    for k, item in enumerate(items):
        if not isinstance(item, cls):
            raise LayoutError(f"`{name}[{k}]` must be a {cls.__name__}; got {type(item).__name__}")
    return items


def _find_cycle(edges: list[tuple[str, str]]) -> list[str] | None:
    """One directed cycle (as a node list) of the edge list, or None; O(V + E)."""
    adjacency: dict[str, list[str]] = {}
    for a, b in edges:
        adjacency.setdefault(a, []).append(b)
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done
    for root in adjacency:
        if state.get(root):
            continue
        stack = [(root, iter(adjacency.get(root, ())))]
        path = [root]
        state[root] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(child) == 1:
                return path[path.index(child):]
            elif not state.get(child):
                state[child] = 1
                stack.append((child, iter(adjacency.get(child, ()))))
                path.append(child)
    return None


def _merge_groups(groups: list[tuple[list[str], int]]) -> list[tuple[set[str], int]]:
    """Merge groups that share a part (union-find); the merged group keeps the first group's axis."""
    merged: list[tuple[set[str], int]] = []
    for members, axis in groups:
        members = set(members)
        keep = []
        for other, other_axis in merged:
            if other & members:
                members |= other
                axis = other_axis
            else:
                keep.append((other, other_axis))
        merged = [*keep, (members, axis)]
    return merged


def _valid_boxes(centers: np.ndarray, half_sizes: np.ndarray, allow_zero: bool) -> bool:
    """Whether every box passes :meth:`Box.checked` (finite, within MAX_COORDINATE, positive sizes)."""
    both = np.concatenate([centers.ravel(), half_sizes.ravel()])
    if not np.isfinite(both).all() or (both.size and np.abs(both).max() > MAX_COORDINATE):
        return False
    return bool((half_sizes >= 0).all() if allow_zero else (half_sizes > 0).all())
