"""Reflection symmetry: the global plane of the shape and mirrored pairs of parts.

Global: candidate planes are the bounding box's three mid-planes and the planes through the centroid
normal to the principal axes of the surface samples; each is verified by reflecting every sample and
measuring the distance to the nearest original sample (90th percentile, in units of the diagonal). The
best candidate within `tolerance` is the shape's plane.

Pairs: part ``i`` mirrors part ``j`` across a plane when the reflected samples of ``i`` and the samples
of ``j`` are close both ways (mean nearest-neighbour distance, in units of the diagonal). The global
plane is tried first; otherwise the bisector plane of the two parts' centers (local symmetry). Only parts
with equal box sizes axis by axis are compared (what the refinement's symmetry rows require). Each part
gets at most one partner: pairs whose labels are partners in the category come first, then by distance.
A part that maps onto itself is self-symmetric, never a pair.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_open_interval
from ..exceptions import MeshError
from ..structures import CategorySpec, Shape, Symmetry
from .contacts import sample_parts

__all__ = ["detect_global_symmetry", "detect_symmetric_pairs"]

_MAX_POINTS = 1500  # samples used to verify a global plane (queried against all samples)
_PAIR_POINTS = 400  # samples per part used to compare a pair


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


def detect_global_symmetry(shape: Shape, *, tolerance: float = 0.01, samples=None, seed: int = 0):
    """The shape's reflection plane ``[a, b, c, d]`` (unit normal, largest component positive) or None."""
    from scipy.spatial import cKDTree

    if not isinstance(shape, Shape):
        raise MeshError(f"`shape` must be a Shape; got {type(shape).__name__}")
    tolerance = check_open_interval(tolerance, "tolerance", 0.0, 1.0)
    samples = samples or sample_parts(shape, seed=seed)
    points = np.vstack([p for p, _ in samples])
    tree = cKDTree(points)
    queries = points
    if len(points) > _MAX_POINTS:  # a seeded subsample of queries (against all points) verifies as well
        queries = points[np.random.default_rng(seed).choice(len(points), _MAX_POINTS, replace=False)]
    lo, hi = shape.bounds
    mid = (lo + hi) / 2.0
    centroid = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centroid, full_matrices=False)
    candidates = [_canonical(np.eye(3)[a], mid) for a in range(3)] + [_canonical(v, centroid) for v in axes]
    best, best_score = None, np.inf
    for plane in candidates:
        d, _ = tree.query(_reflect(queries, plane))
        score = float(np.percentile(d, 90)) / shape.diagonal
        if score < best_score:
            best, best_score = plane, score
    return best if best_score <= tolerance else None


def detect_symmetric_pairs(shape: Shape, *, plane=None, tolerance: float = 0.02, category: CategorySpec | None = None,
                           seed: int = 0, samples=None) -> list[Symmetry]:
    """Mirrored part pairs (see the module docstring); the global plane is detected unless given.

    `samples` are per-part ``(points, normals)`` from ``sample_parts`` (default: drawn here, 20000 in all:
    the pair and plane scores are nearest-sample distances, so they need a dense sampling).
    """
    from scipy.spatial import cKDTree

    if not isinstance(shape, Shape):
        raise MeshError(f"`shape` must be a Shape; got {type(shape).__name__}")
    tolerance = check_open_interval(tolerance, "tolerance", 0.0, 1.0)
    samples = samples or sample_parts(shape, seed=seed)
    if plane is None:
        plane = detect_global_symmetry(shape, samples=samples, seed=seed)
    rng = np.random.default_rng(seed)
    trees = [cKDTree(p) for p, _ in samples]  # over all samples: distances stay at full density
    queries = [p[rng.choice(len(p), _PAIR_POINTS, replace=False)] if len(p) > _PAIR_POINTS else p
               for p, _ in samples]
    D = shape.diagonal
    candidates = []
    for i in range(shape.n_parts):
        for j in range(i + 1, shape.n_parts):
            pi, pj = shape.parts[i], shape.parts[j]
            if np.any(np.abs(pi.half_size - pj.half_size) > 2 * tolerance * D):
                # sizes too different to mirror as boxes: a reflection that maps one axis-aligned box
                # onto another keeps its sizes axis by axis (the refinement requires q_i = q_j); a seat
                # and a back of the same dimensions mirror across a tilted plane but are no pair
                continue
            planes = [plane] if plane is not None else []
            if np.linalg.norm(pi.center - pj.center) > 1e-9 * D:
                planes.append(_canonical(pj.center - pi.center, (pi.center + pj.center) / 2.0))
            for candidate in planes:
                # reflection is an involution: j's samples reflected onto i measure the way back
                there = trees[j].query(_reflect(queries[i], candidate))[0].mean()
                back = trees[i].query(_reflect(queries[j], candidate))[0].mean()
                score = max(there, back) / D
                if score <= tolerance:
                    candidates.append((score, i, j, candidate))
                    break
    def prior(item):
        score, i, j, _ = item
        is_partner = category is not None and category.partner(shape.parts[i].label) == shape.parts[j].label
        return (not is_partner, score)

    taken: set[int] = set()
    pairs = []
    for _score, i, j, candidate in sorted(candidates, key=prior):
        if i in taken or j in taken:
            continue
        taken |= {i, j}
        pairs.append(Symmetry((shape.parts[i].name, shape.parts[j].name), candidate))
    return sorted(pairs, key=lambda s: (shape.names.index(s.parts[0])))
