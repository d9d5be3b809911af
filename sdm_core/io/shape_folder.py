"""Shape folders: what generation writes and what analysis, refinement and editing read.

A shape folder holds::

    layout.json        sdm-layout (with the refinement report under "refinement" when there is one)
    parts/<name>.obj   one mesh per part
    shape.obj          all parts, one group (``g``) per part
    shape.ply          all parts, per-part vertex colours
    shape.glb          all parts as named nodes
    preview.png        a picture of the parts
    watertight.obj     optional: the union of the parts as one closed mesh

Every file is written atomically; ``read_shape_folder`` returns the layout and the part meshes (a folder
of parts without ``layout.json`` is left to :func:`~sdm_core.io.meshes.load_part_folder`).
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import numpy as np

from .._extras import require
from ..exceptions import InvalidInputError, MeshError
from ._atomic import atomic_write_bytes, atomic_write_text, inside
from .layout_json import read_layout, write_layout

__all__ = ["read_shape_folder", "write_shape_folder"]

_COLOURS = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
                     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]], np.uint8)


def write_shape_folder(path: str | PathLike, layout, parts, *, refinement=None, preview: bool = True,
                       watertight: bool = False) -> Path:
    """Write a shape folder.

    Parameters
    ----------
    path : path
        Created if needed.
    layout : Layout
        Names must match the parts'.
    parts : sequence of (name, label, trimesh.Trimesh)
    refinement : RefineResult, optional
        Its report is stored in ``layout.json`` under ``"refinement"``.
    preview : bool, default True
    watertight : bool, default False
        Also write ``watertight.obj``, the union of the parts as one closed mesh (manifold3d), with its
        volume, genus and repairs under ``"watertight"`` in ``layout.json``.
    """
    trimesh = require("trimesh")

    root = Path(path)
    parts = list(parts)
    if not parts:
        raise InvalidInputError("`parts` must hold at least one (name, label, mesh); got none")
    missing = sorted({name for name, _, _ in parts} - set(layout.names))
    if missing:
        raise InvalidInputError(f"parts {missing} are not in the layout (names: {list(layout.names)})")
    for name, _, _ in parts:  # every part file inside the folder, before anything is written
        inside(root, "parts", f"{name}.obj")
    union = None
    if watertight:  # before anything is written: a part that cannot be made solid leaves no folder behind
        from ..geometry.watertight import watertight_union

        union = watertight_union(parts)
    (root / "parts").mkdir(parents=True, exist_ok=True)
    if refinement is not None:
        layout = layout.replace(extra={**layout.extra, "refinement": refinement.report()})
    if union is not None:
        atomic_write_text(root / "watertight.obj", union.mesh.export(file_type="obj"))
        layout = layout.replace(extra={**layout.extra, "watertight": union.report()})
    write_layout(layout, root / "layout.json")
    keep = {f"{name}.obj" for name, _, _ in parts}
    for stale in (root / "parts").glob("*.obj"):  # a part removed by an edit must not come back when read
        if stale.name not in keep and stale.is_file() and not stale.is_symlink():
            stale.unlink()
    blocks, offset = [], 0
    for name, _, mesh in parts:
        atomic_write_text(inside(root, "parts", f"{name}.obj"), mesh.export(file_type="obj"))
        vertices, faces = np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
        # one %-format per block (the same text as f"{x:.9g}" per number, 20x faster than a loop of f-strings)
        blocks.append(f"g {name}\n" + ("v %.9g %.9g %.9g\n" * len(vertices)) % tuple(vertices.ravel().tolist())
                      + ("f %d %d %d\n" * len(faces)) % tuple((faces + 1 + offset).ravel().tolist()))
        offset += len(vertices)
    atomic_write_text(root / "shape.obj", "".join(blocks))
    coloured = []
    for k, (_, _, mesh) in enumerate(parts):
        m = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        m.visual.vertex_colors = np.tile(np.r_[_COLOURS[k % len(_COLOURS)], 255], (len(m.vertices), 1))
        coloured.append(m)
    atomic_write_bytes(root / "shape.ply", trimesh.util.concatenate(coloured).export(file_type="ply"))
    scene = trimesh.Scene()
    for name, _, mesh in parts:
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    atomic_write_bytes(root / "shape.glb", scene.export(file_type="glb"))
    if preview:
        from .preview import render_meshes_png

        render_meshes_png([[m for _, _, m in parts]], root / "preview.png", titles=[root.name], columns=1)
    return root


def read_shape_folder(path: str | PathLike):
    """``(layout, [(name, label, mesh), ...])`` of a shape folder with ``layout.json`` and ``parts/``."""
    from .meshes import load_mesh

    root = Path(path)
    if not (root / "layout.json").is_file():
        raise MeshError(f"{str(root)!r} is not a shape folder (no layout.json); a folder of part meshes is read "
                        "with load_part_folder")
    layout = read_layout(root / "layout.json")
    parts = [(p.name, p.label, load_mesh(inside(root, "parts", f"{p.name}.obj"), name=p.name)) for p in layout.parts]
    return layout, parts
