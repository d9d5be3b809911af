"""Shapes made of labeled part meshes (the input of structure analysis)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import check_vertices
from ..exceptions import MeshError
from .box import Box, Part
from .layout import Layout

__all__ = ["Shape", "mesh_arrays", "part_from_mesh"]


def mesh_arrays(name: str, mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(n, 3) float`` and faces ``(m, 3) int`` of a part's mesh, checked.

    Raises
    ------
    MeshError
        If `mesh` has no vertices and faces, is empty, or has NaN or infinite vertices (naming the part).
    """
    if not (hasattr(mesh, "vertices") and hasattr(mesh, "faces")):
        raise MeshError(f"part {name!r}: expected a mesh with vertices and faces (trimesh.Trimesh); "
                        f"got {type(mesh).__name__}")
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0 or len(faces) == 0:
        raise MeshError(f"part {name!r}: the mesh is empty ({len(vertices)} vertices, {len(faces)} faces); "
                        "remove the part or export its geometry again")
    check_vertices(vertices, f"part {name!r}", error=MeshError)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.dtype.kind not in "iu" or faces.min() < 0 \
            or faces.max() >= len(vertices):
        raise MeshError(f"part {name!r}: faces must be (m, 3) vertex indices in [0, {len(vertices)}); repair the "
                        "mesh or export it again")
    return vertices, faces


def part_from_mesh(name: str, label: str, mesh) -> Part:
    """A Part whose box is the axis-aligned bounding box of `mesh` (a ``trimesh.Trimesh``): of the
    vertices its faces use (a stray vertex no face refers to is not geometry).

    Raises
    ------
    MeshError
        If the mesh has no vertices or faces, non-finite vertices, or a zero extent on every axis.
    """
    vertices, faces = mesh_arrays(name, mesh)
    vertices = vertices[np.unique(faces)]
    lower, upper = vertices.min(axis=0), vertices.max(axis=0)
    extent = upper - lower
    if not np.any(extent > 0):
        raise MeshError(f"part {name!r}: all vertices coincide; the part has no extent")
    if extent.max() < 1e-12 * float(np.abs(vertices).max()):
        raise MeshError(f"part {name!r}: its extent {extent.max():g} is below the float precision of its "
                        f"coordinates (up to {float(np.abs(vertices).max()):g}); the part has no usable extent")
    # flat parts (a sheet) get a thickness of 1e-6 of their size so that the box stays valid
    half = np.maximum(extent / 2.0, 1e-6 * float(extent.max()))
    return Part(name, label, Box((lower + upper) / 2.0, half), mesh=mesh)


@dataclass(frozen=True, eq=False)
class Shape:
    """Labeled part meshes of one object, each with its bounding box (y up).

    Parameters
    ----------
    parts : sequence of Part
        Every part carries its mesh (``part.mesh``); names unique.
    category : str, optional
    """

    parts: tuple[Part, ...]
    category: str | None = None

    def __post_init__(self):
        parts = tuple(self.parts)
        if not parts:
            raise MeshError("a shape needs at least one part; got none")
        seen = set()
        for part in parts:
            if not isinstance(part, Part):
                raise MeshError(f"shape parts must be Part objects; got {type(part).__name__}")
            if part.mesh is None:
                raise MeshError(f"part {part.name!r} has no mesh; build it with part_from_mesh(name, label, mesh)")
            if part.name in seen:
                raise MeshError(f"part name {part.name!r} occurs twice; part names must be unique")
            seen.add(part.name)
        object.__setattr__(self, "parts", parts)

    @classmethod
    def from_meshes(cls, meshes: Sequence[tuple[str, str, object]], *, category: str | None = None) -> Shape:
        """A shape from ``(name, label, mesh)`` triples."""
        return cls(tuple(part_from_mesh(name, label, mesh) for name, label, mesh in meshes), category)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    @property
    def n_parts(self) -> int:
        return len(self.parts)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lows = np.array([p.box.lower for p in self.parts])
        highs = np.array([p.box.upper for p in self.parts])
        return lows.min(axis=0), highs.max(axis=0)

    @property
    def diagonal(self) -> float:
        """Length of the diagonal of the shape's bounding box (the unit of analysis tolerances)."""
        lo, hi = self.bounds
        return float(np.linalg.norm(hi - lo))

    def part(self, name: str) -> Part:
        for part in self.parts:
            if part.name == name:
                return part
        raise KeyError(f"no part named {name!r}; parts: {list(self.names)}")

    def to_layout(self, **relations) -> Layout:
        """The shape's boxes as a Layout (meshes kept on the parts) with the given relations."""
        return Layout(self.parts, category=self.category, **relations)
