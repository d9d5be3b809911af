"""Structure metrics of generated (or analyzed) shapes: constraint violations, physical stability, and
relation precision/recall against a truth.

- :func:`constraint_violations`: the largest violation of each refinement family (docs/refinement.md), measured
  on the boxes (:func:`sdm_core.refine.violations.compute_violations`).
- :func:`physical_stability`: does the shape stand? Its centre of mass (volume-weighted over the parts:
  the part meshes' volumes and centroids when they are closed, their boxes' otherwise) projected on the
  floor must lie inside the support polygon, the convex hull of everything within ``tolerance`` (a
  fraction of the bounding-box diagonal) of the lowest point. The signed margin is the distance from the
  projected centre to the nearest edge line of the polygon (positive inside, in the shape's units;
  outside, minus the largest distance beyond an edge line); a support that is a point or a segment has
  no inside, so its margin is minus the distance to it.
- :func:`relation_scores`: precision, recall and F1 of the support edges (supporter, supported) and of
  the symmetric pairs (unordered) against a truth layout, matched by part name.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidInputError

__all__ = ["constraint_violations", "physical_stability", "relation_scores"]


def constraint_violations(layout, *, eps: float = 0.1, ground_y: float | None = None,
                          formulation: str = "contact") -> dict:
    """Largest violation per constraint family (0.0 where a family holds), in the layout's units, under
    `formulation` (``"contact"`` or ``"paper"``, as in :func:`sdm_core.refine.refine`)."""
    from ..refine.violations import compute_violations

    return compute_violations(layout, eps=eps, ground_y=ground_y, formulation=formulation)


def _mass(parts, layout):
    """(volumes, centroids) of the parts: closed meshes by their own volume, the rest by their boxes."""
    volumes, centroids = [], []
    for k, part in enumerate(parts if parts is not None else layout.parts):
        mesh = part[2] if isinstance(part, tuple) else getattr(part, "mesh", None)
        extent = np.ptp(np.asarray(mesh.vertices), axis=0) if mesh is not None and len(mesh.vertices) else np.zeros(3)
        if mesh is not None and getattr(mesh, "is_volume", False) and mesh.volume > 1e-9 * max(np.prod(extent), 1e-300):
            volumes.append(float(mesh.volume))
            centroids.append(np.asarray(mesh.center_mass, dtype=float))
        else:  # open, flat (a collapsed part) or absent mesh: its box
            box = layout.parts[k] if parts is None else layout.part(part[0])
            volumes.append(float(np.prod(2.0 * box.half_size)))
            centroids.append(np.asarray(box.center, dtype=float))
    return np.array(volumes), np.array(centroids)


def _footprint(parts, layout, tolerance: float):
    """Floor contact points (x, z) and the floor height."""
    if parts is not None:
        points = np.concatenate([np.asarray(m.vertices, dtype=float) for _, _, m in parts])
    else:
        corners = []
        for p in layout.parts:
            lo, hi = p.center - p.half_size, p.center + p.half_size
            corners.append([[x, lo[1], z] for x in (lo[0], hi[0]) for z in (lo[2], hi[2])])
        points = np.concatenate([np.array(c) for c in corners])
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    floor = float(points[:, 1].min())
    touching = points[points[:, 1] <= floor + tolerance * diagonal]
    return touching[:, [0, 2]], floor


def _polygon_margin(point: np.ndarray, support: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    unique = np.unique(np.round(support, 12), axis=0)
    if len(unique) >= 3:
        try:
            hull = ConvexHull(unique)
        except QhullError:  # collinear points
            hull = None
        if hull is not None:
            # equations: n . x + c <= 0 inside; the margin is the smallest distance to a facet
            normals, offsets = hull.equations[:, :2], hull.equations[:, 2]
            return float(-(normals @ point + offsets).max())
    # a point or a segment: minus the distance to it
    if len(unique) == 1:
        return -float(np.linalg.norm(point - unique[0]))
    direction = unique[-1] - unique[0]
    a, b = unique[np.argmin(unique @ direction)], unique[np.argmax(unique @ direction)]
    t = np.clip((point - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-300), 0.0, 1.0)
    return -float(np.linalg.norm(point - (a + t * (b - a))))


def physical_stability(layout, parts=None, *, tolerance: float = 0.005) -> dict:
    """``{"stable": bool, "margin": float, "center_of_mass": [x, y, z], "support_points": int}`` of a
    shape given by its layout (boxes) and optionally its part meshes ``[(name, label, mesh), ...]``."""
    if parts is not None and sorted(n for n, _, _ in parts) != sorted(layout.names):
        raise InvalidInputError("`parts` must hold one mesh per part of the layout")
    volumes, centroids = _mass(parts, layout)
    if volumes.sum() <= 0:
        raise InvalidInputError("the shape has no volume: its centre of mass is undefined")
    com = (volumes[:, None] * centroids).sum(axis=0) / volumes.sum()
    support, _ = _footprint(parts, layout, tolerance)
    margin = _polygon_margin(com[[0, 2]], support)
    return {"stable": bool(margin > 0), "margin": margin, "center_of_mass": com.tolist(),
            "support_points": int(len(support))}


def _prf(truth: set, found: set) -> dict:
    tp = len(truth & found)
    precision = tp / len(found) if found else 1.0
    recall = tp / len(truth) if truth else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1, "true_positives": tp,
            "found": len(found), "truth": len(truth)}


def relation_scores(found, truth) -> dict:
    """Precision/recall/F1 of the support edges and the symmetric pairs of `found` against `truth`."""
    support = ({(e.supporter, e.supported) for e in truth.support}, {(e.supporter, e.supported) for e in found.support})
    symmetry = ({frozenset(s.parts) for s in truth.symmetry}, {frozenset(s.parts) for s in found.symmetry})
    return {"support": _prf(*support), "symmetry": _prf(*symmetry)}
