"""Loading labeled part meshes: a folder of per-part files, or one file whose groups name the parts.

Naming rule (folders): the file stem is the part's name, and its label is the stem without a trailing
``_<number>`` index (``stretcher_0.obj`` is part ``stretcher_0`` with label ``stretcher``). A
``parts.json`` manifest overrides it: ``{"parts": [{"file": "a.obj", "label": "seat", "name": "seat"}]}``
(``name`` optional: the stem) or the short form ``{"a.obj": "seat"}``.

Single files: OBJ ``o``/``g`` names (read from the file itself: trimesh merges objects that share no
material) and GLB/GLTF node names are the part names, labelled by the same rule.
"""

from __future__ import annotations

import json
import re
from os import PathLike
from pathlib import Path

import numpy as np

from .._extras import require
from .._json import strict_json_loads
from .._validation import check_name, check_vertices, short_repr
from ..exceptions import LayoutError, MeshError
from ..structures import Shape

__all__ = ["MESH_SUFFIXES", "label_of", "load_labeled_mesh", "load_mesh", "load_part_folder", "load_shape",
           "write_mesh"]

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
_INDEX = re.compile(r"^(.*?)_(\d+)$")


def label_of(name: str) -> str:
    """The label of a part name: the name without a trailing ``_<number>``.

    >>> label_of("stretcher_0"), label_of("seat"), label_of("leg_front_left")
    ('stretcher', 'seat', 'leg_front_left')
    """
    match = _INDEX.match(name)
    return match.group(1) if match else name


def load_mesh(path: str | PathLike, *, name: str | None = None):
    """One triangle mesh from a file of any format trimesh reads (a scene's geometries are merged).

    Raises
    ------
    MeshError
        The file does not exist, cannot be read, or holds no triangles.
    """
    trimesh = require("trimesh")

    path = Path(path)
    who = f"part {name!r}: " if name else ""
    if not path.is_file():
        raise MeshError(f"{who}mesh file {str(path)!r} does not exist")
    if path.suffix.lower() in _TEXT_FORMATS and not _is_text(path):
        raise MeshError(f"{who}{path.name} is not a text file, and {path.suffix.upper().lstrip('.')} files are text; "
                        "is it another format or damaged?")
    if path.suffix.lower() in (".glb", ".gltf"):
        try:
            _check_gltf(path)
        except MeshError as err:
            raise MeshError(f"{who}{err}") from None
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as err:  # trimesh raises many kinds on broken files  # noqa: BLE001
        raise MeshError(f"{who}cannot read {path.name} ({_describe(err)})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{who}{path.name} holds no triangles; export the part as a triangle mesh")
    check_vertices(mesh.vertices, f"{who}{path.name}", error=MeshError)
    return mesh


_TEXT_FORMATS = (".obj", ".off")


def _is_text(path: Path, probe: int = 1 << 16) -> bool:
    """True if the start of `path` decodes as UTF-8 and holds no NUL byte."""
    with path.open("rb") as handle:
        head = handle.read(probe)
    if b"\0" in head:
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as err:
        return err.start >= len(head) - 3  # a multi-byte character cut by the probe's end
    return True


def write_mesh(mesh, path: str | PathLike) -> Path:
    """Write `mesh` atomically in the format of the suffix (``.obj``, ``.ply``, ``.stl``, ``.off``, ``.glb``)."""
    from ._atomic import atomic_write_bytes

    path = Path(path)
    kind = path.suffix.lower().lstrip(".")
    if "." + kind not in MESH_SUFFIXES or kind == "gltf":
        raise MeshError(f"cannot write {path.name}: the suffix must be one of .obj, .ply, .stl, .off, .glb")
    data = mesh.export(file_type=kind)
    return atomic_write_bytes(path, data.encode("utf-8") if isinstance(data, str) else data)


def _spec(category):
    from ..categories import as_category

    return as_category(category)


def _check_labels(triples, spec) -> None:
    if spec is None:
        return
    for name, label, _ in triples:
        if not spec.has_label(label):
            raise LayoutError(f"part {name!r} has label {label!r}, which category {spec.name!r} does not have "
                              f"(labels: {', '.join(spec.labels)}); rename the file or map it in parts.json")


def _manifest_rows(manifest: Path) -> list:
    try:
        doc = strict_json_loads(manifest.read_text(encoding="utf-8"), source=str(manifest), error=MeshError)
    except UnicodeDecodeError:
        raise MeshError(f"{manifest}: not UTF-8 text") from None
    rows = doc.get("parts") if isinstance(doc, dict) and "parts" in doc else (
        [{"file": f, "label": lab} for f, lab in doc.items()] if isinstance(doc, dict) else None)
    if not isinstance(rows, list):
        raise MeshError(f"{manifest}: must hold {{\"parts\": [{{\"file\", \"label\"}}, ...]}} or "
                        "{\"file\": \"label\"}")
    return rows


def load_part_folder(folder: str | PathLike, *, category=None) -> Shape:
    """A Shape from a folder of per-part mesh files (naming rule or ``parts.json``).

    Part names and labels are checked as file names (:func:`~sdm_core._validation.check_name`); a
    manifest's ``file`` must name a mesh file inside `folder`.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MeshError(f"part folder {str(folder)!r} does not exist or is not a folder")
    manifest = folder / "parts.json"
    entries = []
    if manifest.exists():
        inside = folder.resolve()
        for k, row in enumerate(_manifest_rows(manifest)):
            if not isinstance(row, dict) or "file" not in row or "label" not in row:
                raise MeshError(f"{manifest}: `parts[{k}]` needs \"file\" and \"label\"; got {short_repr(row)}")
            if not isinstance(row["file"], str) or not row["file"] or "\x00" in row["file"]:
                raise MeshError(f"{manifest}: `parts[{k}].file` must be a file name (a string); got "
                                f"{short_repr(row['file'])}")
            path = folder / row["file"]
            try:
                if not path.resolve().is_relative_to(inside):
                    raise MeshError(f"{manifest}: `parts[{k}].file` must name a file inside {str(folder)!r}; got "
                                    f"{row['file']!r}")
                present = path.is_file()
            except OSError as err:  # a name too long for the file system, say
                raise MeshError(f"{manifest}: `parts[{k}].file` {short_repr(row['file'])} cannot be a file here: "
                                f"{err.strerror or err}") from None
            if not present:
                raise MeshError(f"{manifest}: `parts[{k}].file` {row['file']!r} does not exist in {folder}")
            name = check_name(row.get("name", path.stem), f"{manifest.name} parts[{k}].name", error=MeshError)
            label = check_name(row["label"], f"{manifest.name} parts[{k}].label", error=MeshError)
            entries.append((name, label, path))
    else:
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
        if not files:
            raise MeshError(f"part folder {str(folder)!r} holds no mesh file ({', '.join(MESH_SUFFIXES)})")
        entries = [(check_name(p.stem, f"file {p.name!r}: part name", error=MeshError), label_of(p.stem), p)
                   for p in files]
    triples = [(name, label, load_mesh(path, name=name)) for name, label, path in entries]
    _check_labels(triples, _spec(category))
    spec = _spec(category)
    return Shape.from_meshes(triples, category=spec.name if spec else None)


def load_labeled_mesh(path: str | PathLike, *, category=None) -> Shape:
    """A Shape from one mesh file whose OBJ objects/groups or GLB nodes name the parts."""
    trimesh = require("trimesh")

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"mesh file {str(path)!r} does not exist")
    if path.suffix.lower() == ".obj":
        groups = _obj_groups(path)
    else:
        scene = _load_scene(trimesh, path)
        groups = []
        for node in scene.graph.nodes_geometry:
            transform, geometry = scene.graph[node]
            mesh = scene.geometry[geometry].copy()
            mesh.apply_transform(transform)
            groups.append((str(node), mesh))
    if len(groups) == 0 or (len(groups) == 1 and groups[0][0] in ("", None)):
        raise MeshError(f"mesh file {path.name!r} has no part labels (no OBJ o/g names or GLB node names); "
                        "export one object per part named by its label, or use a folder of part files")
    if len(groups) > MAX_PARTS:
        raise MeshError(f"{path.name} has {len(groups):,} parts; a shape has at most {MAX_PARTS} (export one shape "
                        "per file)")
    kind = "group" if path.suffix.lower() == ".obj" else "node"
    for name, _ in groups:
        check_name(name, f"{path.name}: {kind} name", error=MeshError)
    triples = [(name, label_of(name), mesh) for name, mesh in groups]
    _check_labels(triples, _spec(category))
    spec = _spec(category)
    return Shape.from_meshes(triples, category=spec.name if spec else None)


MAX_PARTS = 1000
"""Most parts one shape may have (a chair has about 20; PartNet's largest shapes a few hundred)."""


def _gltf_header(path: Path):
    """The JSON header of a .glb/.gltf file, read without loading its buffers (None if unreadable)."""
    try:
        with path.open("rb") as handle:
            if path.suffix.lower() == ".glb":
                head = handle.read(20)
                if len(head) < 20 or head[:4] != b"glTF" or head[16:20] != b"JSON":
                    return None
                size = int.from_bytes(head[12:16], "little")
                if size > 64 << 20:
                    raise MeshError(f"{path.name}: its JSON header declares {size:,} bytes; not a shape file")
                doc = json.loads(handle.read(size))
            else:
                doc = json.loads(handle.read(64 << 20))
    except (ValueError, UnicodeDecodeError):
        return None  # trimesh reports what is wrong with the file
    return doc if isinstance(doc, dict) else None


def _check_gltf(path: Path) -> None:
    """Refuse a .glb/.gltf whose header declares more parts than a shape has, or (GLB) more bytes of
    embedded buffer than the file holds, before trimesh allocates them."""
    doc = _gltf_header(path)
    if doc is None:
        return
    nodes = doc.get("nodes")
    if isinstance(nodes, list) and len(nodes) > MAX_PARTS:
        raise MeshError(f"{path.name} declares {len(nodes):,} nodes; a shape has at most {MAX_PARTS} parts (is it a "
                        "scene of many shapes? export one shape per file)")
    buffers = doc.get("buffers")
    if path.suffix.lower() == ".glb" and isinstance(buffers, list):
        declared = sum(b.get("byteLength", 0) for b in buffers if isinstance(b, dict) and "uri" not in b
                       and isinstance(b.get("byteLength", 0), int))
        size = path.stat().st_size
        if declared > size:
            raise MeshError(f"{path.name} declares {declared:,} bytes of buffer data but the file holds {size:,}; "
                            "it is truncated or damaged: export it again")


def _load_scene(trimesh, path: Path):
    if path.suffix.lower() in (".glb", ".gltf"):
        _check_gltf(path)
    try:
        return trimesh.load_scene(path)
    except Exception as err:  # trimesh raises many kinds on broken files  # noqa: BLE001
        raise MeshError(f"cannot read {path.name} as a {path.suffix.lstrip('.').upper()} scene: "
                        f"{_describe(err)}") from None


def _describe(err: Exception) -> str:
    text = str(err).strip()
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _obj_index(token: str, n_vertices: int, where: str) -> int:
    head = token.split("/")[0]
    try:
        i = int(head)
    except ValueError:
        raise MeshError(f"{where}: face index {token!r} is not an integer") from None
    if i == 0 or i > n_vertices or i < -n_vertices:
        raise MeshError(f"{where}: face index {i} refers to no vertex (the file has {n_vertices} before it; "
                        "indices start at 1, negative ones count back)")
    return i - 1 if i > 0 else n_vertices + i


def _obj_groups(path: Path) -> list[tuple[str, object]]:
    """(name, mesh) per OBJ ``o``/``g`` block (faces may be polygons, indices v, v/t, v/t/n or negative).

    A malformed line raises :class:`MeshError` naming the file and the line."""
    trimesh = require("trimesh")

    vertices, groups, current = [], {}, None
    order = []
    for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        where = f"{path.name} line {number}"
        if parts[0] == "v":
            try:
                xyz = [float(x) for x in parts[1:4]]
            except ValueError:
                raise MeshError(f"{where}: vertex {' '.join(parts[1:4])!r} is not three numbers") from None
            if len(xyz) != 3:
                raise MeshError(f"{where}: a vertex needs three coordinates; got {len(xyz)}")
            vertices.append(xyz)
        elif parts[0] in ("o", "g"):
            current = " ".join(parts[1:]) or None
            if current is not None and current not in groups:
                groups[current] = []
                order.append(current)
        elif parts[0] == "f":
            if current is None:
                current = ""
                groups.setdefault(current, [])
                order.append(current)
            if len(parts) < 4:
                raise MeshError(f"{where}: a face needs at least three vertices; got {len(parts) - 1}")
            idx = [_obj_index(p, len(vertices), where) for p in parts[1:]]
            groups[current].extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    vertices = check_vertices(np.array(vertices, dtype=float).reshape(-1, 3), path.name, error=MeshError)
    out = []
    for name in order:
        faces = np.array(groups[name], dtype=np.int64).reshape(-1, 3)
        if not len(faces):
            continue
        used, inverse = np.unique(faces, return_inverse=True)
        out.append((name, trimesh.Trimesh(vertices[used], inverse.reshape(-1, 3), process=False)))
    return out


def load_shape(source: str | PathLike, *, category=None) -> Shape:
    """A folder of part files, a shape folder (its ``parts/``), or a labeled mesh file."""
    source = Path(source)
    if source.is_dir():
        if (source / "layout.json").is_file() and (source / "parts").is_dir():  # a shape folder
            source = source / "parts"
        return load_part_folder(source, category=category)
    return load_labeled_mesh(source, category=category)
