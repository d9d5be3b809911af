"""One watertight mesh of a whole shape: the boolean union of its part meshes (manifold3d).

The paper ("Watertight models") takes the union of the closed part meshes. Each part is handed to
manifold3d as it is; a part manifold3d refuses (open, duplicated vertices, inconsistent orientation) is
repaired first: vertices merged, faces oriented consistently and outward, holes filled (trimesh); a part
still refused after that is replaced by its convex hull, and the report says so for every part touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._extras import require
from ..exceptions import MeshError

__all__ = ["WatertightResult", "watertight_union"]


@dataclass
class WatertightResult:
    """The union mesh and its figures.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Closed, consistently oriented, manifold.
    volume : float
    genus : int
        Of the whole surface (sum over its components: handles minus ...); a chair whose four legs join
        a seat and two stretchers that close loops has genus > 0.
    components : int
        Connected pieces (parts that touch nothing become separate pieces).
    repaired : dict
        Part name -> what was done to it ("merged vertices and filled holes", "convex hull").
    """

    mesh: object
    volume: float
    genus: int
    components: int
    repaired: dict = field(default_factory=dict)

    def report(self) -> dict:
        return {"volume": self.volume, "genus": self.genus, "components": self.components,
                "vertices": len(self.mesh.vertices), "faces": len(self.mesh.faces), "repaired": dict(self.repaired)}


def _solid_errors(manifold3d) -> tuple[type[Exception], ...]:
    """What manifold3d raises for a mesh it refuses: its own error class (4.0 on) and the builtins before."""
    own = getattr(manifold3d, "ManifoldError", None)
    return (RuntimeError, ValueError, TypeError) + ((own,) if isinstance(own, type) else ())


def _manifold(vertices, faces):
    manifold3d = require("manifold3d")

    v = np.ascontiguousarray(vertices, dtype=np.float32)
    f = np.ascontiguousarray(faces, dtype=np.uint32)
    if len(f) == 0:
        return None
    try:
        solid = manifold3d.Manifold(manifold3d.Mesh(v, f))
    except _solid_errors(manifold3d):  # manifold3d >= 4 raises its own ManifoldError ("Not manifold")
        return None
    return solid if solid.status() == manifold3d.Error.NoError and solid.num_tri() > 0 else None


def _part_solid(name: str, mesh, repaired: dict):
    trimesh = require("trimesh")

    solid = _manifold(mesh.vertices, mesh.faces)
    if solid is not None and solid.volume() > 0:
        return solid
    fixed = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces), process=True)
    fixed.merge_vertices()
    fixed.update_faces(fixed.nondegenerate_faces())
    trimesh.repair.fix_normals(fixed)
    fixed.fill_holes()
    if fixed.is_volume and fixed.volume < 0:
        fixed.invert()
    solid = _manifold(fixed.vertices, fixed.faces)
    if solid is not None and solid.volume() > 0:
        repaired[name] = "merged vertices, oriented faces, filled holes"
        return solid
    try:
        hull = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces)).convex_hull
        solid = _manifold(hull.vertices, hull.faces)
    except Exception:  # qhull refuses flat or degenerate point sets (its own error types)  # noqa: BLE001
        solid = None
    if solid is None:
        raise MeshError(f"part {name!r} cannot be made a closed solid (not even its convex hull: the part is "
                        "flat or empty); remove it or give it a thickness")
    repaired[name] = "replaced by its convex hull (not repairable into a closed surface)"
    return solid


def watertight_union(parts) -> WatertightResult:
    """The union of the part meshes as one watertight mesh.

    Parameters
    ----------
    parts : sequence of (name, label, mesh) or of meshes
        Meshes are anything with ``vertices`` and ``faces``.

    Raises
    ------
    MeshError
        No parts, or a part that cannot be made a solid.
    """
    manifold3d = require("manifold3d")
    trimesh = require("trimesh")

    items = [(p[0], p[2]) if isinstance(p, tuple) else (f"part_{k}", p) for k, p in enumerate(parts)]
    if not items:
        raise MeshError("`parts` must hold at least one mesh; got none")
    repaired: dict = {}
    solids = [_part_solid(name, mesh, repaired) for name, mesh in items]
    union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add) if len(solids) > 1 else solids[0]
    out = union.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(out.vert_properties, dtype=float)[:, :3], np.asarray(out.tri_verts),
                           process=False)
    return WatertightResult(mesh, float(union.volume()), int(union.genus()), len(union.decompose()), repaired)
