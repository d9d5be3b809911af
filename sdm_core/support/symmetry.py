"""Reflection symmetry: the global plane of the shape and mirrored pairs of parts.

Global: the shape's left-right plane. The frame's (normal x through the bounding box's centre: the
category convention puts ``_left`` parts on -x) is tried first and kept when the shape is symmetric
across it; then the plane normal to x through the centroid, then the principal planes, made vertical (a
mirror of a shape standing on the floor maps the floor onto itself) and facing left-right (a slightly
turned shape). A plane is verified by reflecting the samples and measuring the distance to the nearest
original sample (90th percentile, in units of the diagonal): the best candidate of the first group with
one within `tolerance` is the shape's plane. Front-back and horizontal planes are never the shape's
plane: a table mirrored both ways is read across x, as its frame says, and one whose top sits off its
base's centre has no global plane (its legs pair left to right across their own planes, below), where a
front-back plane would pair each left leg with the one behind it.

Pairs: part ``i`` mirrors part ``j`` across a plane when the reflected samples of ``i`` and the samples
of ``j`` are close both ways (mean nearest-neighbour distance, in units of the diagonal) and their box
sizes agree axis by axis (the refinement makes them equal: within ``size_tolerance`` relative, or the
contact tolerance of half a percent of the diagonal). The global plane explains first: pairs across it,
and parts that map onto themselves across it (self-symmetric, never a pair). Only parts it leaves
unexplained are paired across local planes (the bisector of the two centers): first those facing the
shape's left-right direction (its plane's normal, else the frame's x); a part one of those planes maps
onto itself is then explained as by a global plane (a table whose base sits off its top's centre has no
plane for the whole shape, yet its front apron is no partner of the back one); planes facing elsewhere
only for what is still unexplained. Only parts whose labels may be partners pair (the same label, the
category's partner, or the same label with left and right swapped: the paper fixes a part's partner
label for a collection). Each part gets at most one partner: pairs whose labels are partners in the
category (``_left`` / ``_right``) come first, then by distance. A given `plane` must be 4 finite
numbers with a non-zero normal; it is scaled to a unit normal.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_open_interval
from ..exceptions import MeshError
from ..structures import CategorySpec, Shape, Symmetry
from .contacts import SYMMETRY_SAMPLES, sample_parts

__all__ = ["detect_global_symmetry", "detect_symmetric_pairs"]

_MAX_POINTS = 1500  # samples used to verify a global plane (queried against all samples)
_PAIR_POINTS = 400  # samples per part used to compare a pair
_SIZE_FLOOR = 0.005  # x diagonal: half sizes this close always agree (the contact tolerance)
_LATERAL_COS = np.cos(np.radians(45.0))  # a local plane faces left-right: nearer to it than to front-back


def _canonical(normal: np.ndarray, point: np.ndarray) -> np.ndarray:
    normal = normal / np.linalg.norm(normal)
    axis = int(np.argmax(np.abs(normal)))
    if normal[axis] < 0:
        normal = -normal
    if np.max(np.abs(normal[np.arange(3) != axis])) < 1e-9:  # snap numerically axis-aligned normals
        normal = np.eye(3)[axis]
    return np.array([*normal, -normal @ point])


def _reflect(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    return points - 2.0 * (points @ plane[:3] + plane[3])[:, None] * plane[:3]


def _plane_score(tree, queries, plane, diagonal) -> float:
    d, _ = tree.query(_reflect(queries, plane))
    return float(np.percentile(d, 90)) / diagonal


def _check_plane(plane) -> np.ndarray:
    """A given plane ``[a, b, c, d]`` as a unit-normal plane, or an InvalidInputError naming it."""
    from ..exceptions import InvalidInputError

    try:
        array = np.asarray(plane, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (4,) or not np.all(np.isfinite(array)):
        raise InvalidInputError(f"`plane` must be 4 finite numbers [a, b, c, d] (a x + b y + c z + d = 0); "
                                f"got {plane!r}"[:300])
    norm = float(np.linalg.norm(array[:3]))
    if norm <= 1e-12:
        raise InvalidInputError(f"`plane` must have a non-zero normal (a, b, c); got {array.tolist()}")
    return array / norm


def _swap_sides(label: str) -> str:
    return "_".join({"left": "right", "right": "left"}.get(t, t) for t in label.split("_"))


def detect_global_symmetry(shape: Shape, *, tolerance: float = 0.01, samples=None, seed: int = 0):
    """The shape's reflection plane ``[a, b, c, d]`` (unit normal, largest component positive) or None:
    the frame's left-right plane when it verifies, else the best of the other candidates."""
    from scipy.spatial import cKDTree

    if not isinstance(shape, Shape):
        raise MeshError(f"`shape` must be a Shape; got {type(shape).__name__}")
    tolerance = check_open_interval(tolerance, "tolerance", 0.0, 1.0)
    samples = samples or sample_parts(shape, budget=SYMMETRY_SAMPLES, seed=seed)
    points = np.vstack([p for p, _ in samples])
    tree = cKDTree(points)
    queries = points
    if len(points) > _MAX_POINTS:  # a seeded subsample of queries (against all points) verifies as well
        queries = points[np.random.default_rng(seed).choice(len(points), _MAX_POINTS, replace=False)]
    lo, hi = shape.bounds
    mid = (lo + hi) / 2.0
    frame = _canonical(np.eye(3)[0], mid)
    if _plane_score(tree, queries, frame, shape.diagonal) <= tolerance:
        return frame
    centroid = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centroid, full_matrices=False)
    # the plane through the centroid normal to x (a shape whose bounding box a part widens on one side),
    # then the principal planes made vertical (a mirror of a shape on the floor maps the floor onto
    # itself; a tilt in y would ask partners standing on it to differ in height) that face left-right:
    # a slightly turned shape. Front-back and horizontal planes are never the shape's plane (the frame
    # puts left and right on x; what mirrors front to back is paired locally, where nothing else explains it)
    aligned = [_canonical(np.eye(3)[0], centroid)]
    vertical = [v * [1.0, 0.0, 1.0] for v in axes if np.hypot(v[0], v[2]) > 0.5]
    tilted = sorted((_canonical(v, centroid) for v in vertical), key=lambda plane: -abs(plane[0]))
    for group in (aligned, [p for p in tilted if abs(p[0]) >= abs(p[2])]):
        if not group:
            continue
        scores = [_plane_score(tree, queries, plane, shape.diagonal) for plane in group]
        best = int(np.argmin(scores))
        if scores[best] <= tolerance:
            return group[best]
    return None


def detect_symmetric_pairs(shape: Shape, *, plane=None, tolerance: float = 0.02, size_tolerance: float = 0.05,
                           category: CategorySpec | None = None, seed: int = 0, samples=None) -> list[Symmetry]:
    """Mirrored part pairs (see the module docstring); the global plane is detected unless given.

    `samples` are per-part ``(points, normals)`` from ``sample_parts`` (default: drawn here, SYMMETRY_SAMPLES in all:
    the pair and plane scores are nearest-sample distances, so they need a dense sampling).
    """
    from scipy.spatial import cKDTree

    if not isinstance(shape, Shape):
        raise MeshError(f"`shape` must be a Shape; got {type(shape).__name__}")
    tolerance = check_open_interval(tolerance, "tolerance", 0.0, 1.0)
    size_tolerance = check_open_interval(size_tolerance, "size_tolerance", 0.0, 1.0)
    if plane is not None:
        plane = _check_plane(plane)
    samples = samples or sample_parts(shape, budget=SYMMETRY_SAMPLES, seed=seed)
    if plane is None:
        plane = detect_global_symmetry(shape, samples=samples, seed=seed)
    rng = np.random.default_rng(seed)
    trees = [cKDTree(p) for p, _ in samples]  # over all samples: distances stay at full density
    queries = [p[rng.choice(len(p), _PAIR_POINTS, replace=False)] if len(p) > _PAIR_POINTS else p
               for p, _ in samples]
    D = shape.diagonal
    n = shape.n_parts
    halves = np.array([p.half_size for p in shape.parts])
    centers = np.array([p.center for p in shape.parts])

    def mirror_score(i, j, candidate) -> float:
        # reflection is an involution: j's samples reflected onto i measure the way back
        there = trees[j].query(_reflect(queries[i], candidate))[0].mean()
        back = trees[i].query(_reflect(queries[j], candidate))[0].mean()
        return max(there, back) / D

    def same_size(i, j) -> bool:
        # a reflection that maps one axis-aligned box onto another keeps its sizes axis by axis (the
        # refinement requires q_i = q_j); a seat and a back of the same dimensions mirror across a
        # tilted plane but are no pair
        limit = np.maximum(size_tolerance * np.maximum(halves[i], halves[j]), _SIZE_FLOOR * D)
        return bool(np.all(np.abs(halves[i] - halves[j]) <= limit))

    labels = [p.label for p in shape.parts]

    def may_pair(i, j) -> bool:
        # the partner of a label is fixed for a collection: the same label, the category's partner, or
        # the same label once left and right are swapped (a top and a shelf of one size are no pair)
        a, b = labels[i], labels[j]
        return a == b or _swap_sides(a) == b or (category is not None and category.partner(a) == b)

    def prior(item):
        score, i, j, _ = item
        is_partner = category is not None and category.partner(shape.parts[i].label) == shape.parts[j].label
        return (not is_partner, score)

    def assign(candidates, taken, pairs):
        for _score, i, j, candidate in sorted(candidates, key=prior):
            if i in taken or j in taken:
                continue
            taken |= {i, j}
            pairs.append(Symmetry((shape.parts[i].name, shape.parts[j].name), candidate))

    taken: set[int] = set()
    pairs: list[Symmetry] = []
    if plane is not None:
        found = []
        for i in range(n):
            for j in range(i + 1, n):
                if same_size(i, j) and may_pair(i, j):
                    score = mirror_score(i, j, plane)
                    if score <= tolerance:
                        found.append((score, i, j, plane))
        assign(found, taken, pairs)
        # parts that map onto themselves across the global plane are explained by it
        taken |= {i for i in range(n) if i not in taken and mirror_score(i, i, plane) <= tolerance}
    # the shape's left-right direction: its plane's normal, else the frame's x (left = -x)
    lateral = np.eye(3)[0] if plane is None else np.asarray(plane[:3], dtype=float)

    def local_pairs(facing_lateral: bool) -> list:
        found = []
        for i in range(n):
            for j in range(i + 1, n):
                if i in taken or j in taken or not same_size(i, j) or not may_pair(i, j):
                    continue
                # offsets below the contact tolerance are no offset: a bisector tilted by them would ask
                # the refinement to keep a difference that the floor and equal-length rows forbid
                delta = np.where(np.abs(centers[j] - centers[i]) <= _SIZE_FLOOR * D, 0.0, centers[j] - centers[i])
                if not delta.any():
                    continue
                local = _canonical(delta, (centers[i] + centers[j]) / 2.0)
                if (abs(local[:3] @ lateral) >= _LATERAL_COS) != facing_lateral:
                    continue
                score = mirror_score(i, j, local)
                if score <= tolerance:
                    found.append((score, i, j, local))
        return found

    # left-right pairs across their own planes first (a base set off its top's centre: no plane verifies
    # for the whole shape, each pair of legs mirrors across its own); a part one of those planes maps onto
    # itself is explained by the left-right mirror as it would be by a global plane (a front apron is
    # never paired with the back one for looking alike); local planes facing elsewhere only for the rest
    known = len(pairs)
    assign(local_pairs(True), taken, pairs)
    for found in pairs[known:]:
        taken |= {i for i in range(n) if i not in taken and mirror_score(i, i, found.plane) <= tolerance}
    assign(local_pairs(False), taken, pairs)
    return sorted(pairs, key=lambda s: (shape.names.index(s.parts[0])))
