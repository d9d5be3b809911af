"""The paper's per-part representation vector (``2n + 73`` numbers) and its exact inverse.

Row ``s`` of the ``(n, 2n + 73)`` array is the category's slot ``s`` (label, index), ``n = spec.n_slots``:

=========  =======  ===========================================================================
columns    size     meaning
=========  =======  ===========================================================================
0          1        existence
1..n       n        supports whom (slot j supported by this part)
n+1..2n    n        supported by whom; **the diagonal entry marks support by the ground** (a part
                    never supports itself, so the diagonal is free: the format needs no extra column)
2n+1..     3        box center
2n+4       1        has a symmetric partner
2n+5..     4        symmetry plane ``[a, b, c, d]`` (unit normal)
2n+9..     64       PartVAE latent (zeros when none is given)
=========  =======  ===========================================================================

Decoding thresholds flags at 0.5, makes the support sets consistent (an edge exists when either end
says so), takes each edge's kind from the category's look-up table (or, without a rule, ``below``
when the supporter is lower, else ``above``; a ``side`` rule without an axis takes the horizontal axis
along which the centers differ most), and pairs flagged parts with the reflection of another flagged
part across their plane (nearest reflected center, the partner table first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import InvalidInputError, LayoutError
from ..structures import GROUND, Box, CategorySpec, Layout, Part, Support, Symmetry

__all__ = ["LATENT_DIM", "VectorBlocks", "vector_blocks", "vector_length", "encode_layout", "decode_layout",
           "slot_names", "slot_of_parts"]

LATENT_DIM = 64


@dataclass(frozen=True)
class VectorBlocks:
    """Where each block of the representation vector lies (the module table), for ``n_slots`` slots and a
    ``latent_dim``-d PartVAE latent: the one place these offsets are written.

    >>> b = VectorBlocks(n_slots=3)
    >>> b.supports, b.center, b.has_partner, b.plane, b.structure_width, b.width
    (slice(1, 4, None), slice(7, 10, None), 10, slice(11, 15, None), 15, 79)
    """

    n_slots: int
    latent_dim: int = LATENT_DIM

    existence = 0

    @property
    def supports(self) -> slice:
        """Column ``1 + j``: this part supports slot ``j``."""
        return slice(1, self.n_slots + 1)

    @property
    def supported_by(self) -> slice:
        """Column ``n + 1 + i``: this part is supported by slot ``i`` (the diagonal: by the ground)."""
        return slice(self.n_slots + 1, 2 * self.n_slots + 1)

    @property
    def center(self) -> slice:
        return slice(2 * self.n_slots + 1, 2 * self.n_slots + 4)

    @property
    def has_partner(self) -> int:
        return 2 * self.n_slots + 4

    @property
    def plane(self) -> slice:
        return slice(2 * self.n_slots + 5, 2 * self.n_slots + 9)

    @property
    def structure_width(self) -> int:
        """Columns before the latent (what datasets store as ``structure``)."""
        return 2 * self.n_slots + 9

    @property
    def latent(self) -> slice:
        return slice(self.structure_width, self.width)

    @property
    def width(self) -> int:
        """``2n + 9 + latent_dim`` (the paper's ``2n + 73`` for a 64-d latent)."""
        return self.structure_width + self.latent_dim


def vector_blocks(spec: CategorySpec | int, latent_dim: int = LATENT_DIM) -> VectorBlocks:
    """The :class:`VectorBlocks` of a category (or a slot count)."""
    return VectorBlocks(spec if isinstance(spec, int) else spec.n_slots, latent_dim)


def vector_length(spec: CategorySpec, latent_dim: int = LATENT_DIM) -> int:
    """``2n + 9 + latent_dim`` (the paper's ``2n + 73`` for a 64-d latent)."""
    return vector_blocks(spec, latent_dim).width


def slot_names(spec: CategorySpec) -> tuple[str, ...]:
    """Default part names of the slots: the label, with ``_<index>`` when the label has several slots."""
    return tuple(label if spec.max_count[label] == 1 else f"{label}_{k}" for label, k in spec.slots)


def slot_of_parts(layout: Layout, spec: CategorySpec) -> list[int]:
    """The slot of each part of `layout` (parts fill their label's slots in part order)."""
    return _slots_of(layout, spec)


def _slots_of(layout: Layout, spec: CategorySpec) -> list[int]:
    index = {slot: s for s, slot in enumerate(spec.slots)}
    used: dict[str, int] = {}
    out = []
    for k, part in enumerate(layout.parts):
        if not spec.has_label(part.label):
            raise LayoutError(f"`parts[{k}].label` must be a label of category {spec.name!r}; got {part.label!r}")
        count = used.get(part.label, 0)
        if count >= spec.max_count[part.label]:
            raise LayoutError(f"`parts[{k}].label` {part.label!r} has more parts than its {spec.max_count[part.label]} "
                              f"slot(s) in category {spec.name!r}; prepare the data with --slots widen (the "
                              "dataset's slots follow its shapes) or --slots merge")
        used[part.label] = count + 1
        out.append(index[(part.label, count)])
    return out


def encode_layout(layout: Layout, spec: CategorySpec, latents=None) -> np.ndarray:
    """The ``(spec.n_slots, 2n + 9 + latent_dim)`` representation of `layout` (see the module table).

    Parts fill their label's slots in part order. `latents` is an ``(n_parts, d)`` array in part
    order (default: 64 zeros per part).
    """
    slots = _slots_of(layout, spec)
    if latents is None:
        latents = np.zeros((layout.n_parts, LATENT_DIM))
    latents = np.asarray(latents, dtype=float)
    if latents.ndim != 2 or latents.shape[0] != layout.n_parts:
        raise InvalidInputError(f"`latents` must have shape ({layout.n_parts}, d); got {latents.shape}")
    b = vector_blocks(spec, latents.shape[1])
    out = np.zeros((b.n_slots, b.width))
    supports, supported_by = out[:, b.supports], out[:, b.supported_by]  # views
    of = dict(zip(layout.names, slots))
    for k, part in enumerate(layout.parts):
        s = slots[k]
        out[s, b.existence] = 1.0
        out[s, b.center] = part.center
        out[s, b.latent] = latents[k]
    for edge in layout.support:
        j = of[edge.supported]
        if edge.supporter == GROUND:
            supported_by[j, j] = 1.0
        else:
            i = of[edge.supporter]
            supports[i, j] = 1.0
            supported_by[j, i] = 1.0
    for sym in layout.symmetry:
        for name in sym.parts:
            out[of[name], b.has_partner] = 1.0
            out[of[name], b.plane] = sym.plane
    return out


def decoded_existence(array, spec: CategorySpec, *, threshold: float = 0.5, valid: bool = True) -> np.ndarray:
    """Which slots of a representation array exist: with `valid`, the most probable set the category's
    rules allow (:func:`~sdm_core.support.validity.valid_existence`, the flags read as probabilities),
    else every flag above `threshold`."""
    flags = np.asarray(array, dtype=float)[:, VectorBlocks.existence]
    if not valid:
        return flags > threshold
    from .validity import valid_existence

    return valid_existence(flags, spec)


def decode_layout(array, spec: CategorySpec, *, half_sizes, names=None, threshold: float = 0.5,
                  valid: bool = True, exists=None) -> Layout:
    """The layout a representation array describes (inverse of :func:`encode_layout`).

    With `valid` (default) the structure is valid by construction (:mod:`sdm_core.support.validity`):
    the most probable existence the category's rules allow (or the given `exists` mask), every part held
    through the table's holds from the ground (a maximum-score arborescence), mirror images held alike;
    without it every flag is thresholded on its own and only cycles are broken.

    Parameters
    ----------
    array : (n_slots, 2n + 9 + d) float
    spec : CategorySpec
    half_sizes : (n_slots, 3) float
        Box half sizes per slot (they come from the decoded part geometry, not from the vector).
    names : sequence of str, optional
        Part name per slot (default :func:`slot_names`).
    threshold : float, default=0.5
    """
    n = spec.n_slots
    b = vector_blocks(spec)
    array = np.asarray(array, dtype=float)
    if array.ndim != 2 or array.shape[0] != n or array.shape[1] < b.structure_width:
        raise InvalidInputError(f"`array` must have shape ({n}, {b.structure_width} + latent); got {array.shape}")
    half_sizes = np.asarray(half_sizes, dtype=float)
    if half_sizes.shape != (n, 3):
        raise InvalidInputError(f"`half_sizes` must have shape ({n}, 3); got {half_sizes.shape}")
    names = tuple(names) if names is not None else slot_names(spec)
    if exists is None:
        exists = decoded_existence(array, spec, threshold=threshold, valid=valid)
    present = np.flatnonzero(np.asarray(exists, dtype=bool))
    if not len(present):
        raise LayoutError("no slot exists (every existence flag is <= threshold); nothing to decode")
    centers = array[:, b.center]
    parts = [Part(names[s], spec.slots[s][0], Box(centers[s], half_sizes[s])) for s in present]
    symmetry, mirror = _pairs(array, spec, present, centers, names, threshold)
    if valid:
        from .validity import valid_support

        scores = np.maximum(array[:, b.supports], array[:, b.supported_by].T)  # i holds j, or j held by i
        holds = valid_support(scores, np.diag(array[:, b.supported_by]), present, spec, threshold, mirror=mirror)
        support = [Support(GROUND, names[j]) if i < 0 else _edge(spec, i, j, centers, names) for i, j in holds]
    else:
        support = [Support(GROUND, names[j]) for j in present if array[j, b.supported_by][j] > threshold]
        support += [_edge(spec, i, j, centers, names) for i, j in _acyclic_edges(array, present, threshold)]
    return Layout(parts, support, symmetry, category=spec.name)


def _acyclic_edges(array, present, threshold: float) -> list[tuple[int, int]]:
    """Part-to-part support edges (i, j) whose score, the larger of "i supports j" and "j is supported by
    i", exceeds `threshold`; of two opposite edges the stronger is kept, and every cycle left is broken
    by dropping its weakest edge (support flows from the ground up: a layout has no cycle). Slot order."""
    import networkx as nx

    b = vector_blocks(len(array))
    supports, supported_by = array[:, b.supports], array[:, b.supported_by]
    score = {}
    for i in present:
        for j in present:
            if i != j:
                value = max(float(supports[i, j]), float(supported_by[j, i]))
                if value > threshold:
                    score[(int(i), int(j))] = value
    kept = {e: v for e, v in score.items() if not (e[::-1] in score and (score[e[::-1]], -e[1]) > (v, -e[0]))}
    graph = nx.DiGraph(list(kept))
    while True:
        try:
            cycle = nx.find_cycle(graph)
        except nx.NetworkXNoCycle:
            break
        graph.remove_edge(*min(cycle, key=lambda e: (kept[(e[0], e[1])], e)))
    return [e for e in sorted(kept) if graph.has_edge(*e)]


def _edge(spec, i, j, centers, names) -> Support:
    li, lj = spec.slots[i][0], spec.slots[j][0]
    rule = spec.support_rule(li, lj)
    if rule is None:
        kind = "below" if centers[i, 1] <= centers[j, 1] else "above"
        return Support(names[i], names[j], kind)
    if rule.kind.value == "side":
        axis = rule.axis or ("x" if abs(centers[i, 0] - centers[j, 0]) >= abs(centers[i, 2] - centers[j, 2]) else "z")
        return Support(names[i], names[j], "side", axis)
    return Support(names[i], names[j], rule.kind)


def _pairs(array, spec, present, centers, names, threshold) -> tuple[list[Symmetry], list[int]]:
    """The decoded symmetric pairs, and each slot's mirror image (its pair, else its partner label's slot,
    else itself)."""
    b = vector_blocks(spec)
    from .validity import mirror_slots

    mirror = mirror_slots(spec)
    flagged = [s for s in present if array[s, b.has_partner] > threshold]
    planes = {s: array[s, b.plane] for s in flagged}
    free = set(flagged)
    out = []

    def reflect(s, plane):
        normal = plane[:3] / np.linalg.norm(plane[:3])
        offset = plane[3] / np.linalg.norm(plane[:3])
        return centers[s] - 2.0 * (centers[s] @ normal + offset) * normal

    for s in flagged:
        if s not in free:
            continue
        free.discard(s)
        label = spec.slots[s][0]
        partner_label = spec.partner(label)
        candidates = [t for t in free if spec.slots[t][0] in (partner_label, label)]
        if not candidates or np.linalg.norm(planes[s][:3]) == 0:
            continue
        target = reflect(s, planes[s])
        candidates.sort(key=lambda t: (spec.slots[t][0] != partner_label, np.linalg.norm(centers[t] - target)))
        t = candidates[0]
        free.discard(t)
        out.append(Symmetry((names[s], names[t]), _snap_plane(planes[s])))
        mirror[s], mirror[t] = t, s
    return out, mirror


#: decoded plane normals within this angle of a coordinate axis are snapped onto it
SNAP_DEGREES = 15.0


def _snap_plane(plane: np.ndarray) -> np.ndarray:
    """A decoded plane normalized, its normal snapped onto the nearest coordinate axis when within
    :data:`SNAP_DEGREES` (a network decodes [0.99, 0.04, -0.1, d] for the x = 0 plane; a reflection maps an
    axis-aligned box onto one of the same size only across an axis-aligned plane)."""
    plane = np.asarray(plane, dtype=float)
    scale = np.linalg.norm(plane[:3])
    normal, offset = plane[:3] / scale, plane[3] / scale
    axis = int(np.argmax(np.abs(normal)))
    if abs(normal[axis]) >= np.cos(np.radians(SNAP_DEGREES)):
        sign = np.sign(normal[axis])
        offset = offset / abs(normal[axis])  # keep the plane's crossing of the axis through the origin
        normal = sign * np.eye(3)[axis]
    return np.array([*normal, offset])
