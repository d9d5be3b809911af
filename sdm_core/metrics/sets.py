"""Set metrics between generated and reference shapes (point clouds), as latent_3d_points and PointFlow
compute them.

- **MMD** (minimum matching distance): for every *reference* cloud the distance to its nearest
  generated cloud, averaged over the references.
- **COV** (coverage): the fraction, in [0, 1], of reference clouds that are the nearest reference of at
  least one generated cloud.
- **1-NNA** (1-nearest-neighbour accuracy): every cloud of the union of both sets is classified by the
  set of its nearest other cloud (leave-one-out); the accuracy over all clouds. 0.5 is ideal, 1.0 means
  the sets are told apart perfectly.
- **JSD** (Jensen-Shannon divergence, base 2) between the occupancy distributions of the two sets on a
  28^3 grid of the cube [-0.5, 0.5]^3 whose points lie within the radius-0.5 sphere: every point of every
  cloud counts for its nearest grid point; the two count vectors are normalized and compared. The
  clouds should lie in that sphere (``normalize(..., "unit-sphere")`` or ``"unit-bbox"`` puts them there);
  points outside it count for their nearest grid point with a :class:`JSDRangeWarning`, as
  latent_3d_points counts them (it warns "Point-clouds are not in unit sphere" and goes on).

Distances are whatever matrix is passed: :func:`~sdm_core.metrics.pointclouds.pairwise_chamfer` (squared,
summed) or :func:`~sdm_core.metrics.pointclouds.pairwise_emd` (unsquared mean).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..exceptions import InvalidInputError

__all__ = ["JSDRangeWarning", "coverage", "jsd", "minimum_matching_distance", "normalize", "one_nna", "occupancy_grid"]


def _matrix(d, name: str) -> np.ndarray:
    arr = np.asarray(d, dtype=np.float64)
    if arr.ndim != 2 or 0 in arr.shape:
        raise InvalidInputError(f"{name} must be a non-empty 2-d distance matrix; got shape {arr.shape}")
    return arr


def minimum_matching_distance(d_gen_ref) -> float:
    """MMD from the (n_generated, n_reference) distance matrix."""
    d = _matrix(d_gen_ref, "d_gen_ref")
    return float(d.min(axis=0).mean())


def coverage(d_gen_ref) -> float:
    """COV from the (n_generated, n_reference) distance matrix (first index on ties)."""
    d = _matrix(d_gen_ref, "d_gen_ref")
    return float(len(np.unique(d.argmin(axis=1))) / d.shape[1])


def one_nna(d_ref_ref, d_ref_gen, d_gen_gen) -> float:
    """1-NNA from the three distance matrices (reference-reference, reference-generated,
    generated-generated)."""
    rr, rg, gg = _matrix(d_ref_ref, "d_ref_ref"), _matrix(d_ref_gen, "d_ref_gen"), _matrix(d_gen_gen, "d_gen_gen")
    n_ref, n_gen = len(rr), len(gg)
    if rr.shape != (n_ref, n_ref) or gg.shape != (n_gen, n_gen) or rg.shape != (n_ref, n_gen):
        raise InvalidInputError(f"1-NNA matrices must be (R, R), (R, G), (G, G); got {rr.shape}, {rg.shape}, "
                                f"{gg.shape}")
    full = np.block([[rr, rg], [rg.T, gg]])
    np.fill_diagonal(full, np.inf)
    label = np.r_[np.ones(n_ref), np.zeros(n_gen)]
    predicted = label[full.argmin(axis=0)]
    return float((predicted == label).mean())


def _grid(resolution: int) -> np.ndarray:
    spacing = 1.0 / float(resolution - 1)
    axis = np.arange(resolution) * spacing - 0.5
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid[np.linalg.norm(grid, axis=1) <= 0.5]


class JSDRangeWarning(UserWarning):
    """Points outside the JSD grid's sphere: they count for the nearest grid point, as latent_3d_points
    counts them, but the grid no longer covers the clouds evenly."""


def outside_share(points, bound: float = 0.5 + 1e-3) -> float:
    """The share of `points` (any shape ending in 3) farther than `bound` from the origin (latent_3d_points'
    0.5 + 1e-3)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return float((np.linalg.norm(p, axis=1) > bound).mean()) if len(p) else 0.0


def occupancy_grid(clouds, resolution: int = 28) -> np.ndarray:
    """Counts of points per grid point (nearest grid point) over all `clouds` (N, n, 3) or a list of (n_i, 3)."""
    from scipy.spatial import cKDTree

    if resolution < 2:
        raise InvalidInputError(f"resolution must be >= 2; got {resolution}")
    grid = _grid(resolution)
    points = np.concatenate([np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in clouds])
    outside = outside_share(points)
    if outside:  # latent_3d_points warns and goes on: every point still counts for its nearest grid point
        warnings.warn(f"{outside:.1%} of the points lie outside the sphere of radius 0.5 around the origin (the JSD "
                      "grid of latent_3d_points); each counts for its nearest grid point. Normalize the clouds "
                      "with 'unit-sphere' or 'unit-bbox' to keep them inside", JSDRangeWarning, stacklevel=2)
    index = cKDTree(grid).query(points)[1]
    return np.bincount(index, minlength=len(grid)).astype(np.float64)


def jsd(generated, reference, *, resolution: int = 28) -> float:
    """Jensen-Shannon divergence (base 2) of the occupancy distributions of the two sets."""
    from scipy.stats import entropy

    p, q = occupancy_grid(generated, resolution), occupancy_grid(reference, resolution)
    if p.sum() == 0 or q.sum() == 0:
        raise InvalidInputError("JSD needs at least one point in each set")
    p, q = p / p.sum(), q / q.sum()
    return float(entropy((p + q) / 2.0, base=2) - (entropy(p, base=2) + entropy(q, base=2)) / 2.0)


def normalize(points, mode: str = "unit-sphere") -> np.ndarray:
    """One cloud (n, 3) normalized: ``"unit-sphere"``: centred on its bounding-box centre and scaled so that
    its farthest point is at 0.5 (a sphere of unit diameter, the JSD grid's); ``"unit-bbox"``: centred and
    scaled to a bounding-box diagonal of 1 (inside the same sphere); ``"none"``: unchanged."""
    p = np.asarray(points, dtype=np.float64)
    if mode == "none":
        return p
    if mode not in ("unit-sphere", "unit-bbox"):
        raise InvalidInputError(f"normalization must be 'unit-sphere', 'unit-bbox' or 'none'; got {mode!r}")
    centre = (p.min(axis=0) + p.max(axis=0)) / 2.0
    q = p - centre
    size = np.linalg.norm(q, axis=1).max() * 2.0 if mode == "unit-sphere" else np.linalg.norm(np.ptp(p, axis=0))
    if size <= 0:
        raise InvalidInputError("a cloud of coincident points cannot be normalized; use --normalize none")
    return q / size
