"""Import of StructureNet / PartNet hierarchy JSON into sdm-layout.

A StructureNet file is a tree of nodes ``{"id", "label", "box", "children", "edges"}``; a node's
``edges`` connect two of its children by index (``part_a``, ``part_b``) with a ``type`` (``ADJ``,
``REF_SYM``, ``ROT_SYM``, ``TRANS_SYM``). A ``box`` is 12 numbers: center (3), full size (3), axis 1 (3),
axis 2 (3); axis 3 is their cross product.

What the import does:

- every leaf becomes a part named after its label (``label_0``, ``label_1``, ... when the label occurs
  more than once) with an axis-aligned box: each box axis is matched to its nearest world axis
  (an optimal assignment on the direction cosines) and its size re-expressed along it; a box more than
  `max_axis_angle` degrees off the world axes gets a warning;
- with a `category` that has a PartNet label map (chair, table), leaves get sdm_core labels
  (``leg_front_left`` by position, front = +z, left = -x) and leaves of the same single-slot label are
  merged into one box (a back made of slats becomes one back); otherwise the leaf name is the label;
- ``ADJ`` edges (also between inner nodes: they are expanded to the leaf pairs whose boxes touch, or the
  closest pair) become contacts, oriented away from the ground: a leaf whose bottom is on the floor
  (within `ground_tolerance` of the shape's height) is supported by ``ground``, and of two parts in
  contact the one fewer contacts away from the floor (then the lower one) is the supporter. The contact
  axis is the one along which the boxes overlap least; along y the kind is ``below``/``above``,
  otherwise ``side`` on that axis. This ordering makes the support graph acyclic by construction;
- ``REF_SYM`` edges become symmetry pairs, leaves matched across the plane between the two nodes, each
  pair's plane taken from its two boxes (snapped to a world axis when within `max_axis_angle`).

Generated files are messy, and the import copes: node ids are ignored (they are all 0 in many files),
duplicate edges and repeated symmetry edges are merged, out-of-range indices and a part in two symmetry
pairs are skipped with a warning. ``ROT_SYM``/``TRANS_SYM`` are not encoded (sdm_core encodes reflection
only) and are counted in the warnings.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from os import PathLike

import numpy as np

from .._json import read_json_file, strict_json_loads
from .._validation import MAX_COORDINATE, check_array, check_open_interval
from ..exceptions import LayoutError
from ..structures import GROUND, Box, CategorySpec, Layout, Part, Support, Symmetry
from ..structures._hops import hops_from

__all__ = ["StructureNetImport", "import_structurenet"]


@dataclass(frozen=True)
class StructureNetImport:
    """What :func:`import_structurenet` returns.

    Attributes
    ----------
    layout : Layout
    warnings : tuple of str
        Everything the import changed or skipped (off-axis boxes, skipped edges, merged leaves).
    sources : dict of str to tuple of str
        For each part name, the semantic paths of the leaves it was made from.
    """

    layout: Layout
    warnings: tuple[str, ...]
    sources: dict


@dataclass
class _Leaf:
    path: str  # semantic path "chair/chair_base/.../leg"
    json_path: str
    box: Box
    angle: float


def import_structurenet(source, *, category: str | CategorySpec | None = None,
                        max_axis_angle: float = 5.0, contact_tolerance: float = 0.02,
                        ground_tolerance: float = 0.01) -> StructureNetImport:
    """Convert a StructureNet hierarchy (a path, JSON text or a parsed dict) into a layout.

    Parameters
    ----------
    source : path, str or dict
    category : str or CategorySpec, optional
        Name the result's category and map PartNet names to its labels (built-in maps: chair, table).
        Default: the root node's label, leaf names as labels.
    max_axis_angle : float, default=5.0
        Degrees; boxes further off the world axes are axis-aligned with a warning.
    contact_tolerance : float, default=0.02
        Largest gap between two boxes still taken as contact, in units of the shape's size.
    ground_tolerance : float, default=0.01
        Largest height above the lowest point at which a leaf counts as standing on the floor, in units
        of the shape's height.

    Returns
    -------
    StructureNetImport

    Raises
    ------
    LayoutError
        If the file is not a StructureNet hierarchy (the message names the JSON path).
    """
    check_open_interval(max_axis_angle, "max_axis_angle", 0.0, 90.0, error=LayoutError)
    check_open_interval(contact_tolerance, "contact_tolerance", 0.0, 1.0, error=LayoutError)
    check_open_interval(ground_tolerance, "ground_tolerance", 0.0, 1.0, error=LayoutError)
    root = _parse(source)
    warnings: list[str] = []
    leaves: list[_Leaf] = []
    adj: set[tuple[int, int]] = set()
    sym_edges: list[tuple[list[int], list[int]]] = []
    ignored = Counter()
    _walk(root, "$", "", leaves, adj, sym_edges, ignored, warnings, max_axis_angle)
    for kind, count in sorted(ignored.items()):
        warnings.append(f"{count} {kind} edge(s) not encoded (sdm_core encodes reflection symmetry only)")

    centers = np.array([leaf.box.center for leaf in leaves])
    halves = np.array([leaf.box.half_size for leaf in leaves])
    lo, hi = (centers - halves).min(0), (centers + halves).max(0)
    size = float(np.max(hi - lo))

    spec = _category_spec(category)
    root_label = root.get("label") if isinstance(root.get("label"), str) and root.get("label") else None
    cat_name = spec.name if spec else (category if isinstance(category, str) else root_label)
    labels, groups = _assign_labels(leaves, spec, (lo + hi) / 2.0, warnings)

    # parts = groups of leaves (one leaf each without a category map)
    part_of = np.empty(len(leaves), dtype=int)
    parts: list[Part] = []
    sources: dict[str, tuple[str, ...]] = {}
    used = Counter()
    total = Counter(labels[members[0]] for members in groups)
    for g, members in enumerate(groups):
        part_of[members] = g
        label = labels[members[0]]
        lower = (centers[members] - halves[members]).min(0)
        upper = (centers[members] + halves[members]).max(0)
        name = label if total[label] == 1 else f"{label}_{used[label]}"
        used[label] += 1
        parts.append(Part(name, label, Box.from_bounds(lower, upper)))
        sources[name] = tuple(leaves[m].path for m in members)
        if len(members) > 1:
            warnings.append(f"part {name!r} merges {len(members)} leaves labeled {label!r}")
    pc = np.array([p.center for p in parts])
    ph = np.array([p.half_size for p in parts])

    contacts = {tuple(sorted((int(part_of[a]), int(part_of[b])))) for a, b in adj}
    contacts = sorted((a, b) for a, b in contacts if a != b)
    bottom = pc[:, 1] - ph[:, 1]
    on_floor = bottom <= lo[1] + ground_tolerance * max(hi[1] - lo[1], 1e-12)
    support = _orient(contacts, pc, ph, on_floor, parts)
    symmetry = _symmetries(sym_edges, part_of, pc, ph, contact_tolerance * size, max_axis_angle, parts,
                           warnings)
    layout = Layout(parts=parts, support=support, symmetry=symmetry, category=cat_name)
    return StructureNetImport(layout=layout, warnings=tuple(warnings), sources=sources)


def _parse(source) -> dict:
    if isinstance(source, dict):
        return source
    if isinstance(source, (str, PathLike)) and not str(source).lstrip().startswith("{"):
        doc = read_json_file(source, what="StructureNet file", error=LayoutError)
    else:
        doc = strict_json_loads(str(source), source="StructureNet input", error=LayoutError)
    if not isinstance(doc, dict):
        raise LayoutError(f"`$` must be a JSON object (the root node); got {type(doc).__name__}")
    return doc


def _walk(node, json_path, parent_path, leaves, adj, sym_edges, ignored, warnings, max_angle) -> list[int]:
    """Collect leaves depth first; return the leaf indices under `node`."""
    if not isinstance(node, dict):
        raise LayoutError(f"`{json_path}` must be a node object; got {type(node).__name__}")
    label = node.get("label")
    if not isinstance(label, str) or not label:
        raise LayoutError(f"`{json_path}.label` must be a non-empty string; got {label!r}")
    sem = f"{parent_path}/{label}" if parent_path else label
    children = node.get("children") or []
    if not isinstance(children, list):
        raise LayoutError(f"`{json_path}.children` must be a list; got {type(children).__name__}")
    if not children:
        if "box" not in node:
            raise LayoutError(f"`{json_path}.box` is missing; every leaf needs its 12-number box")
        box, angle = _aligned_box(node["box"], f"{json_path}.box")
        if angle > max_angle:
            warnings.append(f"leaf {sem!r} ({json_path}) is {angle:.1f} degrees off the world axes; "
                            "its box was axis-aligned to the nearest axes")
        leaves.append(_Leaf(sem, json_path, box, angle))
        return [len(leaves) - 1]
    below = [_walk(child, f"{json_path}.children[{k}]", sem, leaves, adj, sym_edges, ignored, warnings,
                   max_angle) for k, child in enumerate(children)]
    edges = node.get("edges")
    edges = [] if edges is None else edges
    if not isinstance(edges, list):
        raise LayoutError(f"`{json_path}.edges` must be a list; got {type(edges).__name__}")
    expanded: set = set()  # child pairs already expanded: a repeated ADJ edge costs nothing
    for k, edge in enumerate(edges):
        if not isinstance(edge, dict):
            warnings.append(f"`{json_path}.edges[{k}]` is not an object; skipped")
            continue
        a, b, kind = edge.get("part_a"), edge.get("part_b"), edge.get("type")
        if not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(children) for i in (a, b)):
            warnings.append(f"`{json_path}.edges[{k}]` refers to children {a!r}, {b!r} of {len(children)}; skipped")
            continue
        if kind == "ADJ":
            if a != b and (min(a, b), max(a, b)) not in expanded:
                expanded.add((min(a, b), max(a, b)))
                adj.update(_closest_leaf_pairs(below[a], below[b], leaves))
        elif kind == "REF_SYM":
            if a != b:
                sym_edges.append((below[a], below[b]))
        else:
            ignored[str(kind)] += 1
    return [i for group in below for i in group]


def _aligned_box(raw, path: str) -> tuple[Box, float]:
    values = check_array(raw, path, shape=(12,), error=LayoutError, limit=MAX_COORDINATE)
    center, size, ax1, ax2 = values[:3], values[3:6], values[6:9], values[9:12]
    n1, n2 = np.linalg.norm(ax1), np.linalg.norm(ax2)
    if n1 < 1e-12 or n2 < 1e-12 or np.linalg.norm(np.cross(ax1, ax2)) < 1e-9 * n1 * n2:
        raise LayoutError(f"`{path}` has degenerate axes {ax1.tolist()}, {ax2.tolist()}; the two axes must be "
                          "non-zero and not parallel")
    ax1 = ax1 / n1
    ax2 = ax2 - ax1 * (ax1 @ ax2)
    ax2 /= np.linalg.norm(ax2)
    rows = np.array([ax1, ax2, np.cross(ax1, ax2)])
    cosines = np.abs(rows)
    from scipy.optimize import linear_sum_assignment

    box_axis, world_axis = linear_sum_assignment(-cosines)
    angle = float(np.degrees(np.arccos(np.clip(cosines[box_axis, world_axis].min(), 0.0, 1.0))))
    half = np.empty(3)
    half[world_axis] = np.abs(size[box_axis]) / 2.0
    if np.any(half <= 0):
        raise LayoutError(f"`{path}` sizes must be > 0; got {size.tolist()}")
    return Box(center, half), angle


def _gaps(ca, ha, cb, hb) -> np.ndarray:
    """Per-axis separation of two boxes (negative = overlap)."""
    return np.abs(ca - cb) - (ha + hb)


def _closest_leaf_pairs(left: list[int], right: list[int], leaves) -> set[tuple[int, int]]:
    """Leaf pairs of two subtrees whose boxes touch, or the single closest pair."""
    best, best_gap, touching = None, np.inf, set()
    for a in left:
        for b in right:
            gap = np.linalg.norm(np.maximum(_gaps(leaves[a].box.center, leaves[a].box.half_size,
                                                  leaves[b].box.center, leaves[b].box.half_size), 0.0))
            if gap <= 1e-9:
                touching.add((a, b))
            if gap < best_gap:
                best, best_gap = (a, b), gap
    return touching or {best}


@lru_cache(maxsize=1)
def _partnet_maps() -> dict:
    text = resources.files("sdm_core.categories").joinpath("maps", "partnet.json").read_text(encoding="utf-8")
    return json.loads(text)


def _category_spec(category) -> CategorySpec | None:
    if category is None:
        return None
    if isinstance(category, CategorySpec):
        return category
    from ..categories import builtin_categories, get_category

    return get_category(category) if category in builtin_categories() else None


def _assign_labels(leaves, spec, middle, warnings) -> tuple[list[str], list[list[int]]]:
    """Labels per leaf and the groups of leaves that become one part."""
    rules = _partnet_maps().get(spec.name) if spec else None
    if not rules:
        if spec is not None:
            warnings.append(f"no PartNet label map for category {spec.name!r}; leaf names are the labels")
        return [leaf.path.rsplit("/", 1)[-1] for leaf in leaves], [[k] for k in range(len(leaves))]
    labels = []
    for leaf in leaves:
        segments = leaf.path.split("/")
        rule = next((r for r in rules if r["node"] in segments), None)
        if rule is None:
            warnings.append(f"leaf {leaf.path!r} matches no {spec.name} label; kept as {segments[-1]!r}")
            labels.append(segments[-1])
            continue
        x, z = leaf.box.center[0] - middle[0], leaf.box.center[2] - middle[2]
        labels.append(rule["label"].format(lr="left" if x < 0 else "right", fb="front" if z > 0 else "back"))
    groups: dict[str, list[int]] = {}
    order: list[list[int]] = []
    for k, label in enumerate(labels):
        if spec.has_label(label) and spec.max_count.get(label, 1) == 1:
            if label not in groups:
                groups[label] = []
                order.append(groups[label])
            groups[label].append(k)
        else:
            order.append([k])
    return labels, order


def _orient(contacts, pc, ph, on_floor, parts) -> list[Support]:
    """Support edges: ground for floor parts, contacts oriented away from the floor (acyclic)."""
    n = len(pc)
    hops = hops_from(on_floor, contacts, n)
    bottom = pc[:, 1] - ph[:, 1]

    def rank(k):
        return (hops[k], bottom[k], pc[k, 1], k)

    support = [Support(GROUND, parts[k].name) for k in range(n) if on_floor[k]]
    for a, b in contacts:
        i, j = (a, b) if rank(a) < rank(b) else (b, a)
        gaps = _gaps(pc[i], ph[i], pc[j], ph[j])
        axis = int(np.argmax(gaps))
        if axis != 1 and pc[i, axis] == pc[j, axis]:
            axis = 1
        if axis == 1:
            kind = "below" if pc[i, 1] <= pc[j, 1] else "above"
            support.append(Support(parts[i].name, parts[j].name, kind))
        else:
            support.append(Support(parts[i].name, parts[j].name, "side", "xyz"[axis]))
    return support


def _symmetries(sym_edges, part_of, pc, ph, tol, max_angle, parts, warnings) -> list[Symmetry]:
    pairs: list[tuple[int, int]] = []
    partner: dict[int, int] = {}
    repeated = 0
    for left, right in sym_edges:
        ls, rs = sorted(set(part_of[left].tolist())), sorted(set(part_of[right].tolist()))
        plane = _plane(pc[ls].mean(0), pc[rs].mean(0))
        if plane is None:
            continue
        reflected = pc[ls] - 2.0 * ((pc[ls] @ plane[:3]) + plane[3])[:, None] * plane[:3]
        cost = np.linalg.norm(reflected[:, None, :] - pc[rs][None, :, :], axis=2)
        from scipy.optimize import linear_sum_assignment

        for r, c in zip(*linear_sum_assignment(cost)):
            a, b = ls[r], rs[c]
            if a == b or cost[r, c] > tol + np.linalg.norm(ph[a] - ph[b]):
                continue
            if partner.get(a) == b:
                repeated += 1
                continue
            if a in partner or b in partner:
                warnings.append(f"symmetry between {parts[a].name!r} and {parts[b].name!r} skipped: a part has "
                                "at most one symmetric partner")
                continue
            partner[a], partner[b] = b, a
            pairs.append((a, b))
    if repeated:
        warnings.append(f"{repeated} repeated symmetry edge(s) merged")
    result = []
    for a, b in pairs:
        plane = _plane(pc[a], pc[b], max_angle)
        if plane is not None:
            result.append(Symmetry((parts[a].name, parts[b].name), plane))
    return result


def _plane(ca, cb, max_angle: float | None = None) -> np.ndarray | None:
    """The bisector plane of two points, its normal snapped to a world axis within `max_angle` degrees."""
    normal = cb - ca
    length = np.linalg.norm(normal)
    if length < 1e-12:
        return None
    normal = normal / length
    if max_angle is not None:
        axis = int(np.argmax(np.abs(normal)))
        if np.degrees(np.arccos(min(1.0, abs(normal[axis])))) <= max_angle:
            normal = np.eye(3)[axis] * np.sign(normal[axis])
    return np.array([*normal, -normal @ ((ca + cb) / 2.0)])
