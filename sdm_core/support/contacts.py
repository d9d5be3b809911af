"""Contacts between parts, found on the meshes themselves (not on their boxes).

Each part's surface is sampled (area-weighted, seeded); for every pair whose boxes come within the
tolerance, samples of one part near the other are found with a KD-tree on the other's samples and
measured to the nearest sample or its tangent plane (within one sample spacing of it: the plane stands
in for the surface between samples, measured 2x faster than exact closest points on the triangles with
the same contacts on every test shape); samples inside a watertight partner count too (slightly
overlapping parts). A contact keeps its region: the points of
both sides, the surface normals there, the smallest distance and the region's extent, because the
support direction is read from them.

Tolerance: ``tolerance * D`` with D the shape's bounding-box diagonal (default 0.005, half a percent:
real joints have gaps of a fraction of a percent of the height). Distance alone cannot tell a joint from
a part that merely passes close by, so a contact must also have an extent of at least
``min_extent * D`` (default 0.01) and samples on both sides, where the sampling can show them: a
region smaller than twice one side's sample spacing may have samples of the other side only (a small
bracket under a large, coarsely sampled top).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._extras import require
from .._validation import check_open_interval
from ..exceptions import MeshError
from ..structures import Shape

__all__ = ["Contact", "CONTACT_SAMPLES", "SYMMETRY_SAMPLES", "detect_contacts", "sample_parts", "sample_counts",
           "subsample"]

CONTACT_SAMPLES = 8000
"""Surface samples over a whole shape for contact detection (each part gets at least 300)."""
SYMMETRY_SAMPLES = 20000
"""Surface samples over a whole shape for the symmetry scores: nearest-sample distances of reflected
samples, so denser than the contacts need (the analysis draws these once and gives the contacts the first
CONTACT_SAMPLES of them)."""


@dataclass(frozen=True, eq=False)
class Contact:
    """A contact region between parts `a` and `b` (names, ``a < b`` in shape order).

    Attributes
    ----------
    a, b : str
    points : (k, 3) float
        Samples of either part within the tolerance of the other.
    normals : (k, 3) float
        Outward surface normals at `points` (of the part each point was sampled on).
    from_a : (k,) bool
        Which points lie on `a`.
    distance : float
        Smallest surface distance found (0 when the parts overlap).
    extent : float
        Diagonal of the bounding box of `points`.
    """

    a: str
    b: str
    points: np.ndarray
    normals: np.ndarray
    from_a: np.ndarray
    distance: float
    extent: float

    @property
    def axis_weights(self) -> np.ndarray:
        """(3,) float: mean absolute normal component per axis (which way the contact faces)."""
        return np.abs(self.normals).mean(axis=0)

    @property
    def axis(self) -> str:
        """The axis the contact's surfaces face most: ``"y"`` for a part resting on another."""
        return "xyz"[int(np.argmax(self.axis_weights))]

    def __repr__(self) -> str:
        return (f"Contact({self.a!r}, {self.b!r}, points={len(self.points)}, axis={self.axis!r}, "
                f"distance={self.distance:.3g}, extent={self.extent:.3g})")


def sample_counts(shape: Shape, budget: int, minimum: int = 300) -> np.ndarray:
    """(n,) int: samples per part for a total `budget`, by area, at least `minimum` each."""
    areas = np.array([max(float(p.mesh.area), 1e-18) for p in shape.parts])
    return np.clip((budget * areas / areas.sum()).astype(int), minimum, 4 * budget // max(shape.n_parts, 1))


def subsample(samples, counts):
    """The first ``counts[k]`` samples of each part: a smaller seeded sampling (samples are i.i.d.)."""
    return [(points[:count], normals[:count]) for (points, normals), count in zip(samples, counts)]


def sample_parts(shape: Shape, *, budget: int = SYMMETRY_SAMPLES, minimum: int = 300, seed: int = 0):
    """Area-weighted surface samples per part: list of ((m, 3) points, (m, 3) normals); `budget` in all."""
    trimesh = require("trimesh")

    counts = sample_counts(shape, budget, minimum)
    out = []
    for k, (part, count) in enumerate(zip(shape.parts, counts)):
        points, faces = trimesh.sample.sample_surface(part.mesh, int(count), seed=seed + k)
        out.append((np.asarray(points), np.asarray(part.mesh.face_normals[faces])))
    return out


def detect_contacts(shape: Shape, *, tolerance: float = 0.005, min_extent: float = 0.01, budget: int = CONTACT_SAMPLES,
                    seed: int = 0, samples=None) -> list[Contact]:
    """All contacts of `shape` (see the module docstring), in shape order of the pairs.

    Parameters
    ----------
    shape : Shape
    tolerance : float, default=0.005
        Largest surface gap of a contact, in units of the shape's diagonal.
    min_extent : float, default=0.01
        Smallest extent of a contact region, in units of the diagonal.
    budget : int, default=CONTACT_SAMPLES (8000)
        Surface samples over the whole shape (each part gets at least 300).
    seed : int, default=0
    samples : list, optional
        Per-part ``(points, normals)`` from :func:`sample_parts` (shared with the symmetry detection).

    Returns
    -------
    list of Contact

    Raises
    ------
    MeshError
        If `shape` is not a Shape; InvalidInputError for out-of-range parameters.
    """
    if not isinstance(shape, Shape):
        raise MeshError(f"`shape` must be a Shape; got {type(shape).__name__}")
    tolerance = check_open_interval(tolerance, "tolerance", 0.0, 0.5)
    min_extent = check_open_interval(min_extent, "min_extent", 0.0, 1.0)
    from scipy.spatial import cKDTree

    D = shape.diagonal
    tol = tolerance * D
    samples = samples or sample_parts(shape, budget=budget, seed=seed)
    trees = [cKDTree(points) for points, _ in samples]
    spacing = [np.sqrt(max(float(p.mesh.area), 1e-18) / len(s[0])) for p, s in zip(shape.parts, samples)]
    solids = [_Solid(p.mesh) for p in shape.parts]
    contacts = []
    for i in range(shape.n_parts):
        for j in range(i + 1, shape.n_parts):
            bi, bj = shape.parts[i].box, shape.parts[j].box
            gap = np.maximum(np.abs(bi.center - bj.center) - (bi.half_size + bj.half_size), 0.0)
            if np.linalg.norm(gap) > tol:
                continue
            near_i, dist_i = _near(samples[i][0], trees[j], samples[j][1], solids[j], tol, spacing[j])
            near_j, dist_j = _near(samples[j][0], trees[i], samples[i][1], solids[i], tol, spacing[i])
            if not near_i.any() and not near_j.any():
                continue
            if not (near_i.any() and near_j.any()):
                # one side only: a contact if the region is too small for the other side's samples to land
                # in it (a bracket under a large top sampled coarsely), else a part passing close by
                seen, other = (samples[i][0][near_i], spacing[j]) if near_i.any() else (samples[j][0][near_j], spacing[i])
                if np.linalg.norm(seen.max(axis=0) - seen.min(axis=0)) > 2.0 * other:
                    continue
            points = np.vstack([samples[i][0][near_i], samples[j][0][near_j]])
            extent = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
            if extent < min_extent * D:
                continue
            normals = np.vstack([samples[i][1][near_i], samples[j][1][near_j]])
            from_a = np.concatenate([np.ones(near_i.sum(), bool), np.zeros(near_j.sum(), bool)])
            distance = float(min(dist_i.min(initial=np.inf), dist_j.min(initial=np.inf)))
            contacts.append(Contact(shape.parts[i].name, shape.parts[j].name, points, normals, from_a,
                                    max(distance, 0.0), extent))
    return contacts


class _Solid:
    """Point containment of a part mesh, built on first use: the facet planes when the mesh is convex
    (its volume is its hull's: a box, a plank), ray tests otherwise; None when it is not watertight."""

    def __init__(self, mesh):
        self.mesh = mesh
        self.is_watertight = mesh.is_watertight
        self.bounds = mesh.bounds
        self._planes = None

    def contains(self, points: np.ndarray) -> np.ndarray:
        if self._planes is None:
            self._planes = False
            try:  # a flat or degenerate part has no hull (or a zero volume): ray tests then
                with np.errstate(invalid="ignore", divide="ignore"):
                    volume = abs(float(self.mesh.volume))
                    hull = self.mesh.convex_hull
                    if volume > 0 and abs(float(hull.volume) - volume) <= 1e-6 * volume:
                        self._planes = (hull.face_normals,
                                        np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0]))
            except Exception:  # noqa: BLE001 (qhull refuses coplanar points with its own error types)
                self._planes = False
        if self._planes is False:
            return self.mesh.contains(points)
        normals, offsets = self._planes
        return np.all(points @ normals.T <= offsets, axis=1)


def _near(points: np.ndarray, tree, normals: np.ndarray, mesh: _Solid, tol: float, spacing: float):
    """Mask of `points` within `tol` of `mesh`'s surface (or inside it, when watertight), and distances.

    The surface is represented by the partner's samples `tree` and their face `normals`: a point is near
    when its nearest sample is within `tol`, or when it lies within `tol` of that sample's tangent plane
    and within one sample spacing of the sample sideways (the plane stands in for the surface between
    samples).
    """
    reach = tol + 2.0 * spacing
    lo, hi = mesh.bounds
    # a point further than `reach` from the partner's bounding box is further from all its samples: one
    # unbounded query for the rest serves both the distance and the inside tests
    close = np.flatnonzero(np.all((points >= lo - reach) & (points <= hi + reach), axis=1))
    d, idx = tree.query(points[close])
    within = d <= reach
    candidates, d, near_idx = close[within], d[within], idx[within]
    mask = np.zeros(len(points), bool)
    inside = np.zeros(len(points), bool)
    if mesh.is_watertight:
        in_box = np.all((points[close] >= lo - tol) & (points[close] <= hi + tol), axis=1)
        box, nearest = close[in_box], idx[in_box]
        if len(box):
            # ray tests only where the nearest partner sample's outward normal faces away from the point
            # (the point is behind that surface): the others are outside, and ray tests cost most here
            behind = np.einsum("ij,ij->i", points[box] - tree.data[nearest], normals[nearest]) < 0.0
            box = box[behind]
        if len(box):
            inside[box] = mesh.contains(points[box])
        mask |= inside
    distances = np.zeros(0)
    if len(candidates):
        offset = points[candidates] - tree.data[near_idx]
        n = normals[near_idx]
        along = np.einsum("ij,ij->i", offset, n)
        lateral = np.linalg.norm(offset - along[:, None] * n, axis=1)
        # the tangent plane stands in for the surface only next to its sample
        plane = np.where(lateral <= spacing, np.abs(along), np.inf)
        dist = np.minimum(d, plane)
        ok = dist <= tol
        mask[candidates[ok]] = True
        distances = dist[ok]
    if mesh.is_watertight and mask.any():
        distances = np.concatenate([distances, np.zeros(int(inside.sum()))])
    return mask, distances
