"""Chamfer distance between point sets or meshes (the convention of the metrics: squared, both ways)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..exceptions import InvalidInputError, MeshError

__all__ = ["chamfer_distance", "sample_surface"]


def sample_surface(mesh, count: int, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """`count` points uniformly distributed over the surface of `mesh` and their face normals.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    count : int
    seed : int, default 0
        The same seed gives the same points.

    Returns
    -------
    points : (count, 3) float
    normals : (count, 3) float
        Unit normals of the faces the points lie on.
    """
    faces = np.asarray(mesh.faces)
    vertices = np.asarray(mesh.vertices, dtype=float)
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1)
    total = area.sum()
    if len(faces) == 0 or not total > 0:
        raise MeshError("the mesh has no surface area to sample; it needs at least one non-degenerate face")
    rng = np.random.default_rng(seed)
    face = rng.choice(len(faces), size=count, p=area / total)
    u, v = rng.random(count), rng.random(count)
    outside = u + v > 1.0
    u[outside], v[outside] = 1.0 - u[outside], 1.0 - v[outside]
    t = tri[face]
    points = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    normals = cross[face] / area[face][:, None]
    return points, normals


def _points(value, name: str, count: int, seed: int) -> np.ndarray:
    if hasattr(value, "faces") and hasattr(value, "vertices"):
        return sample_surface(value, count, seed=seed)[0]
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise InvalidInputError(f"{name} must be a mesh or an (n, 3) array of points with n >= 1; "
                                f"got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def chamfer_distance(a, b, *, points: int = 10000, seed: int = 0) -> float:
    """Chamfer distance: mean squared distance from `a` to `b` plus mean squared distance from `b` to `a`.

    Parameters
    ----------
    a, b : trimesh.Trimesh or (n, 3) float
        Meshes are sampled uniformly on their surfaces with `points` points and `seed` (``b`` with
        ``seed + 1``); arrays are used as given.
    points : int, default 10000
    seed : int, default 0

    Returns
    -------
    float
        In squared units of the input (no normalization).

    Examples
    --------
    >>> chamfer_distance([[0.0, 0, 0]], [[3.0, 4, 0]])
    50.0

    Notes
    -----
    ``O((n + m) log(n + m))`` with KD-trees.
    """
    pa = _points(a, "a", points, seed)
    pb = _points(b, "b", points, seed + 1)
    d_ab = cKDTree(pb).query(pa)[0]
    d_ba = cKDTree(pa).query(pb)[0]
    return float(np.mean(d_ab ** 2) + np.mean(d_ba ** 2))
