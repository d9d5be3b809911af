"""Move part meshes with their refined boxes (docs/refinement.md "Applying the result to meshes")."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..exceptions import InvalidInputError, MeshError
from .result import RefineResult

__all__ = ["apply_refinement", "box_transform"]


def box_transform(old_center, old_half, new_center, new_half) -> np.ndarray:
    """(4, 4) float: scale about the old center by ``new_half / old_half`` per axis, then move to the new center.

    >>> box_transform([0, 0, 0], [1, 1, 1], [1, 2, 3], [2, 1, 1]) @ np.array([1.0, 1, 1, 1])
    array([3., 3., 4., 1.])
    """
    old_center, old_half = np.asarray(old_center, float), np.asarray(old_half, float)
    new_center, new_half = np.asarray(new_center, float), np.asarray(new_half, float)
    scale = new_half / old_half
    matrix = np.eye(4)
    matrix[:3, :3] = np.diag(scale)
    matrix[:3, 3] = new_center - scale * old_center
    return matrix


def apply_refinement(meshes: Mapping, result: RefineResult, *, copy: bool = True) -> dict:
    """Transform each part mesh as its box moved: scale about the old center by q'/q, move to p'.

    Parameters
    ----------
    meshes : mapping of part name to mesh
        ``trimesh.Trimesh`` objects (anything with ``apply_transform``) or ``(n, 3)`` vertex arrays.
    result : RefineResult
        With a refined layout (status optimal or time_limit).
    copy : bool, default=True
        Transform copies (trimesh); arrays are always returned as new arrays.

    Returns
    -------
    dict of part name to mesh
        Parts not in `meshes` are left out; meshes whose name is not a part raise.

    Raises
    ------
    InvalidInputError
        If `result` has no refined layout.
    MeshError
        If a mesh names no part, or a vertex array is not (n, 3) finite.
    """
    if result.layout is None:
        raise InvalidInputError(f"`result` has no refined layout (status {result.status.value!r}); only "
                                "optimal or time_limit results can be applied")
    before, after = result.input_layout, result.layout
    out = {}
    for name, mesh in meshes.items():
        if name not in before.names:
            raise MeshError(f"mesh {name!r} names no part of the layout; parts: {list(before.names)}")
        i = before.index(name)
        matrix = box_transform(before.parts[i].center, before.parts[i].half_size, after.parts[i].center,
                               after.parts[i].half_size)
        if hasattr(mesh, "apply_transform"):
            moved = mesh.copy() if copy else mesh
            moved.apply_transform(matrix)
            out[name] = moved
        else:
            vertices = np.asarray(mesh, dtype=float)
            if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
                raise MeshError(f"mesh {name!r} must be a trimesh or a finite (n, 3) vertex array; got shape "
                                f"{vertices.shape}")
            out[name] = vertices @ matrix[:3, :3].T + matrix[:3, 3]
    return out
