"""Mesh primitives of the procedural shapes: lofts of star-shaped profiles, tubes, unions, box fitting.

Every primitive returns a closed, outward-oriented ``trimesh.Trimesh`` with its own connectivity (never
the template's). Profiles are ``(k, 2)`` arrays, star-shaped around the origin (polar curves), so the end
caps are fans around their centroid.
"""

from __future__ import annotations

import numpy as np

from .._extras import require

_AXES = {"x": 0, "y": 1, "z": 2}


def polar(radius, k: int = 32) -> np.ndarray:
    """A star-shaped closed profile ``r(theta)`` with `k` points (counter-clockwise)."""
    theta = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    r = radius(theta) if callable(radius) else np.full(k, float(radius))
    return np.stack([r * np.cos(theta), r * np.sin(theta)], 1)


def ellipse(a: float, b: float, k: int = 32) -> np.ndarray:
    return polar(1.0, k) * [a, b]


def superellipse(a: float, b: float, p: float, k: int = 48) -> np.ndarray:
    """``|x/a|^p + |y/b|^p = 1``: p = 2 an ellipse, large p a rounded rectangle."""
    theta = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([a * np.sign(c) * np.abs(c) ** (2 / p), b * np.sign(s) * np.abs(s) ** (2 / p)], 1)


def rounded_rect(a: float, b: float, r: float, n: int = 5) -> np.ndarray:
    """Rectangle of half sizes a x b with corner radius r (``4 n`` points, ``n`` per corner)."""
    r = min(r, 0.999 * a, 0.999 * b)
    pts = []
    for cx, cy, start in ((a - r, b - r, 0.0), (-(a - r), b - r, 0.5 * np.pi), (-(a - r), -(b - r), np.pi),
                          (a - r, -(b - r), 1.5 * np.pi)):
        t = start + np.linspace(0.0, 0.5 * np.pi, n)
        pts.append(np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], 1))
    return np.concatenate(pts)


def loft(profiles, heights, *, axis: str = "y"):
    """Closed mesh through rings: profile ``k`` placed at height ``heights[k]`` along `axis`.

    Profiles are ``(m, 2)`` arrays with the same ``m``. A profile point ``(u, v)`` lands at ``(x, z) = (u, v)``
    for ``axis="y"``, ``(y, z) = (-u, v)`` for ``axis="x"`` and ``(x, y) = (u, -v)`` for ``axis="z"``. End
    caps are fans around the profiles' centroids.
    """
    trimesh = require("trimesh")

    profiles = [np.asarray(p, dtype=float) for p in profiles]
    m = len(profiles[0])
    rings = [np.column_stack([p[:, 0], np.full(m, h), p[:, 1]]) for p, h in zip(profiles, heights)]
    vertices = np.concatenate(rings + [[np.r_[profiles[0].mean(0)[0], heights[0], profiles[0].mean(0)[1]]],
                                       [np.r_[profiles[-1].mean(0)[0], heights[-1], profiles[-1].mean(0)[1]]]])
    faces = []
    idx = np.arange(m)
    nxt = (idx + 1) % m
    for r in range(len(rings) - 1):
        a, b = r * m + idx, r * m + nxt
        c, d = (r + 1) * m + nxt, (r + 1) * m + idx
        faces += [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    bottom, top = len(vertices) - 2, len(vertices) - 1
    last = (len(rings) - 1) * m
    faces += [np.stack([np.full(m, bottom), nxt, idx], 1), np.stack([np.full(m, top), last + idx, last + nxt], 1)]
    mesh = trimesh.Trimesh(vertices, np.concatenate(faces), process=True)
    mesh.fix_normals()
    return _orient(mesh, axis)


def _orient(mesh, axis: str):
    """Rotate a mesh built along y so that its long axis is `axis` (a proper rotation, no mirror)."""
    if axis == "y":
        return mesh
    if axis == "x":  # y -> x
        rot = np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    else:  # y -> z
        rot = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    mesh.vertices = mesh.vertices @ rot.T
    return mesh


def revolve(radius_at, y: np.ndarray, k: int = 32, *, axis: str = "y"):
    """Surface of revolution about `axis`: radius ``radius_at[i]`` at height ``y[i]``, closed at both ends."""
    return loft([polar(r, k) for r in radius_at], y, axis=axis)


def tube(path: np.ndarray, radius: float, k: int = 16):
    """A closed tube of circular section along the polyline `path` (n, 3), capped at both ends."""
    trimesh = require("trimesh")

    path = np.asarray(path, dtype=float)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    theta = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    rings = []
    normal = np.cross(tangents[0], ref)
    normal /= np.linalg.norm(normal)
    for p, t in zip(path, tangents):
        normal = normal - (normal @ t) * t  # parallel transport: no twist
        normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        rings.append(p + radius * (np.cos(theta)[:, None] * normal + np.sin(theta)[:, None] * binormal))
    vertices = np.concatenate(rings + [path[:1], path[-1:]])
    idx = np.arange(k)
    nxt = (idx + 1) % k
    faces = []
    for r in range(len(rings) - 1):
        a, b = r * k + idx, r * k + nxt
        faces += [np.stack([a, b, (r + 1) * k + nxt], 1), np.stack([a, (r + 1) * k + nxt, (r + 1) * k + idx], 1)]
    start, end, last = len(vertices) - 2, len(vertices) - 1, (len(rings) - 1) * k
    faces += [np.stack([np.full(k, start), nxt, idx], 1), np.stack([np.full(k, end), last + idx, last + nxt], 1)]
    mesh = trimesh.Trimesh(vertices, np.concatenate(faces), process=True)
    mesh.fix_normals()
    return mesh


def union(meshes):
    """Boolean union through manifold3d (inputs closed and oriented)."""
    trimesh = require("trimesh")

    meshes = list(meshes)
    if len(meshes) == 1:
        return meshes[0]
    out = trimesh.boolean.union(meshes, engine="manifold")
    out.fix_normals()
    return out


def fit_box(mesh, center, half):
    """`mesh` scaled per axis and moved so that its bounding box is exactly the box (center, half)."""
    lo, hi = mesh.bounds
    scale = 2.0 * np.asarray(half, dtype=float) / np.maximum(hi - lo, 1e-12)
    mesh.vertices = (mesh.vertices - (lo + hi) / 2.0) * scale + np.asarray(center, dtype=float)
    return mesh


def bend(mesh, *, along: str, toward: str, depth: float):
    """Bend `mesh`: displace coordinate `toward` by ``depth * (1 - (2u - 1)^2)`` with u in [0, 1] along `along`."""
    v = mesh.vertices.copy()
    a, t = _AXES[along], _AXES[toward]
    lo, hi = v[:, a].min(), v[:, a].max()
    u = (v[:, a] - lo) / max(hi - lo, 1e-12)
    v[:, t] += depth * (1.0 - (2.0 * u - 1.0) ** 2)
    mesh.vertices = v
    return mesh
