"""Import of PartNet's own release (``data_v0/<anno_id>/``) into part folders that ``sdm analyze`` and
``sdm prepare`` read.

A PartNet shape folder holds ``result_after_merging.json`` (a list with the root node; a node is
``{"id", "name", "text", "objs"?, "children"?}``, its leaves carry ``objs``: the stems of the pieces
in ``objs/<stem>.obj``) and ``meta.json``. What the import does, per shape:

- every leaf's semantic path (``chair/chair_base/regular_leg_base/leg``) is mapped to a label of the
  category by the category's rules in ``sdm_core/categories/maps/partnet.json`` (data: tried in
  order, the first whose ``node`` names a segment of the path wins; a category without rules there
  may bring its own map file, ``--map``). The node the rule matched is one part: its leaves' pieces
  are merged (a back of slats is one ``back``, each ``leg`` node one leg). Parts of a label with one
  slot are merged too; parts of a label with several slots are numbered (``stretcher_0``, ...);
- ``{lr}`` and ``{fb}`` in a label name the side and the corner in the canonical frame (y up, front
  +z, left -x), by the part's centre against the shape's centre;
- the frame: ``front`` says where the shape faces (``+z``, ``-z``, ``+x``, ``-x``; ``auto`` uses the
  category's ``front_rule`` in the map file, e.g. a chair's back lies behind its seat, and ``+z``
  without one); the shape is turned about y so that it faces +z, its floor put at y = 0 and its
  bounding box centred on x = z = 0 (the scale is kept; ``sdm prepare`` normalizes it);
- leaves no rule maps are reported per shape and dropped (``unmapped="drop"``) or kept as label
  ``other`` (``"keep"``: the category must have that label);
- written as ``OUT/<anno_id>/`` with one OBJ per part, ``parts.json`` (file -> label) and
  ``partnet.json`` (provenance: the anno id, ``meta.json``, each part's PartNet nodes, what was
  unmapped). A shape is written into a temporary folder and renamed into place when complete, so a
  failure leaves nothing; ``OUT/import_report.json`` lists every shape (``ok`` / ``failed`` with the
  reason, like ``prepare``'s manifest). Shapes already imported with the same input and options are
  taken as they are (a re-run resumes).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from os import PathLike
from pathlib import Path

import numpy as np

from .._executors import as_executor, run_tasks
from .._extras import require
from .._validation import check_name
from ..exceptions import InvalidInputError, MeshError, SdmError
from ._atomic import atomic_write_text

__all__ = ["FRONTS", "PartNetReport", "import_partnet", "import_partnet_shape", "read_partnet_shape"]

FRONTS = ("auto", "+z", "-z", "+x", "-x")
_TREE = "result_after_merging.json"
_VERSION = 1  # bump when what an imported folder holds changes (enters the resume key)
# turn about y that makes the given front face +z: x' = R x
_TURN = {"+z": np.eye(3), "-z": np.diag([-1.0, 1.0, -1.0]),
         "+x": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
         "-x": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])}


@dataclass
class PartNetReport:
    """What :func:`import_partnet` did: ids imported now, taken as they were, failed (with reasons)."""

    out_dir: Path
    done: list = field(default_factory=list)
    cached: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    unmapped: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def n_ok(self) -> int:
        return len(self.done) + len(self.cached)

    def summary(self) -> str:
        lines = [f"{self.out_dir}: {self.n_ok} shapes imported ({len(self.done)} now, {len(self.cached)} as they "
                 f"were), {len(self.failed)} failed, {self.seconds:.1f} s"]
        lines += [f"  failed {k}: {v}" for k, v in sorted(self.failed.items())]
        lines += [f"  {k}: unmapped {', '.join(v)}" for k, v in sorted(self.unmapped.items()) if v]
        return "\n".join(lines)


@lru_cache(maxsize=1)
def _builtin_maps() -> dict:
    return json.loads(resources.files("sdm_core.categories").joinpath("maps", "partnet.json").read_text("utf-8"))


def _rules_of(spec, map_doc) -> tuple[list, dict | None]:
    doc = map_doc if map_doc is not None else _builtin_maps()
    rules = doc.get(spec.name) if isinstance(doc, dict) else None
    if not rules:
        raise InvalidInputError(f"no PartNet label map for category {spec.name!r}: give a map file (--map) with a "
                                f"{spec.name!r} list of {{\"node\", \"label\"}} rules, like "
                                "sdm_core/categories/maps/partnet.json")
    for k, rule in enumerate(rules):
        if not (isinstance(rule, dict) and isinstance(rule.get("node"), str) and isinstance(rule.get("label"), str)):
            raise InvalidInputError(f"map `{spec.name}[{k}]` must be an object with string `node` and `label`; "
                                    f"got {rule!r}"[:300])
    front = (doc.get("front_rules") or {}).get(spec.name)
    return rules, front


@dataclass(frozen=True)
class _Leaf:
    path: str  # semantic path of names, "chair/chair_base/regular_leg_base/leg"
    ids: tuple  # node ids along the path
    objs: tuple  # piece stems


def _leaves(tree, where: str) -> list[_Leaf]:
    """The leaves of a PartNet tree (each with the pieces it owns), checked."""
    if isinstance(tree, list):
        if len(tree) != 1:
            raise MeshError(f"{where}: must hold a list with one root node; got {len(tree)} entries")
        tree = tree[0]
    out: list[_Leaf] = []

    def walk(node, names, ids, at):
        if not isinstance(node, dict):
            raise MeshError(f"{where}: `{at}` must be a node object; got {type(node).__name__}")
        name = node.get("name")
        if not isinstance(name, str) or not name or "/" in name:
            raise MeshError(f"{where}: `{at}.name` must be a non-empty string without '/'; got {name!r}"[:300])
        children = node.get("children") or []
        objs = node.get("objs") or []
        if not isinstance(children, list) or not isinstance(objs, list):
            raise MeshError(f"{where}: `{at}.children` and `{at}.objs` must be lists")
        for k, stem in enumerate(objs):
            if not isinstance(stem, str):
                raise MeshError(f"{where}: `{at}.objs[{k}]` must be a piece name (a string); got {stem!r}"[:300])
            check_name(stem, f"{at}.objs[{k}]", error=MeshError)
        names, ids = names + [name], ids + [node.get("id")]
        if len(names) > 64:
            raise MeshError(f"{where}: the tree is deeper than 64 levels at `{at}`")
        if not children:
            out.append(_Leaf("/".join(names), tuple(ids), tuple(objs)))
            return
        for k, child in enumerate(children):
            walk(child, names, ids, f"{at}.children[{k}]")
        own = tuple(o for o in objs if o not in {p for leaf in out for p in leaf.objs})
        if own:  # pieces an inner node lists that none of its leaves does: they belong to the node
            out.append(_Leaf("/".join(names), tuple(ids), own))

    walk(tree, [], [], "root")
    return out


def read_partnet_shape(folder: str | PathLike, spec, *, map_doc=None, front: str = "auto", unmapped: str = "drop"):
    """The parts of one PartNet shape folder in the canonical frame.

    Returns ``(parts, info)``: ``parts`` a list of ``(name, label, trimesh.Trimesh)``; ``info`` a dict
    with ``front`` (the one used), ``unmapped`` (leaf paths and piece counts), ``nodes`` (part name ->
    PartNet node ids) and ``meta`` (``meta.json``, or None).

    Raises
    ------
    MeshError
        A bad tree, a missing or unreadable piece, no part that maps to the category.
    """
    from .meshes import load_mesh

    trimesh = require("trimesh")
    root = Path(folder)
    if front not in FRONTS:
        raise InvalidInputError(f"`front` must be one of {', '.join(FRONTS)}; got {front!r}")
    if unmapped not in ("drop", "keep"):
        raise InvalidInputError(f"`unmapped` must be 'drop' or 'keep'; got {unmapped!r}")
    if unmapped == "keep" and not spec.has_label("other"):
        raise InvalidInputError(f"unmapped='keep' labels unmapped pieces 'other', which category {spec.name!r} does "
                                "not have; drop them, or use a category file with an 'other' label")
    rules, front_rule = _rules_of(spec, map_doc)
    tree_path = root / _TREE
    if not tree_path.is_file():
        raise MeshError(f"{root.name}: no {_TREE} (is it a PartNet data_v0 shape folder?)")
    from .._json import read_json_file

    leaves = _leaves(read_json_file(tree_path, what="PartNet tree", error=MeshError), f"{root.name}/{_TREE}")
    pieces_dir = root / "objs" if (root / "objs").is_dir() else root / "obj"
    meshes, instances, missing = {}, {}, []
    report_unmapped = []
    for leaf in leaves:
        segments = leaf.path.split("/")
        rule = next((r for r in rules if r["node"] in segments), None)
        if rule is None and unmapped == "drop":
            report_unmapped.append(f"{leaf.path} ({len(leaf.objs)} piece{'s' * (len(leaf.objs) != 1)})")
            continue
        depth = segments.index(rule["node"]) if rule else len(segments) - 1
        key = (leaf.ids[: depth + 1], "/".join(segments[: depth + 1]), rule["label"] if rule else "other")
        if rule is None:
            report_unmapped.append(f"{leaf.path} ({len(leaf.objs)} piece{'s' * (len(leaf.objs) != 1)}, kept as 'other')")
        for stem in leaf.objs:
            path = pieces_dir / f"{stem}.obj"
            if not path.is_file():
                missing.append(stem)
                continue
            if stem not in meshes:
                meshes[stem] = load_mesh(path, name=f"{root.name}/{stem}")
            instances.setdefault(key, []).append(stem)
    if missing:
        raise MeshError(f"{root.name}: {len(missing)} piece(s) the tree names are missing from "
                        f"{pieces_dir.name}/: {', '.join(sorted(set(missing))[:8])}")
    if not instances:
        raise MeshError(f"{root.name}: no piece maps to a label of category {spec.name!r} "
                        f"(unmapped: {', '.join(report_unmapped[:6]) or 'nothing'})")
    # the frame: turned to face +z, then floor at 0 and centred on x = z = 0
    merged = {key: trimesh.util.concatenate([meshes[s] for s in dict.fromkeys(stems)])
              for key, stems in instances.items()}
    everything = np.vstack([m.vertices for m in merged.values()])
    chosen = front
    if front == "auto":
        chosen = _auto_front(merged, front_rule) or "+z"
    turn = _TURN[chosen]
    everything = everything @ turn.T
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    offset = np.array([(lo[0] + hi[0]) / 2.0, lo[1], (lo[2] + hi[2]) / 2.0])
    parts_by_label: dict = {}
    for (ids, path, pattern), mesh in merged.items():
        mesh = mesh.copy()
        mesh.vertices = np.asarray(mesh.vertices, dtype=float) @ turn.T - offset
        centre = (mesh.bounds[0] + mesh.bounds[1]) / 2.0
        label = pattern.format(lr="left" if centre[0] < 0 else "right", fb="front" if centre[2] > 0 else "back")
        if not spec.has_label(label):
            raise MeshError(f"{root.name}: the map gives {path!r} the label {label!r}, which category {spec.name!r} "
                            "does not have; fix the map (or the category file)")
        parts_by_label.setdefault(label, []).append((centre, mesh, path, ids))
    parts, nodes = [], {}
    for label in spec.labels:
        found = parts_by_label.get(label, [])
        if not found:
            continue
        if spec.max_count[label] == 1 and len(found) > 1:  # one slot: its pieces are one part
            found = [(None, trimesh.util.concatenate([m for _, m, _, _ in found]),
                      "+".join(p for _, _, p, _ in found), sum((list(i) for _, _, _, i in found), []))]
        found.sort(key=lambda item: tuple(np.round(item[1].bounds.mean(axis=0), 9)[[0, 2, 1]]))
        for k, (_, mesh, path, ids) in enumerate(found):
            name = label if len(found) == 1 and spec.max_count[label] == 1 else f"{label}_{k}"
            parts.append((name, label, mesh))
            nodes[name] = {"path": path, "ids": [i for i in ids if i is not None]}
    meta = None
    if (root / "meta.json").is_file():
        try:
            meta = json.loads((root / "meta.json").read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError):
            meta = None
    return parts, {"front": chosen, "unmapped": report_unmapped, "nodes": nodes, "meta": meta}


def _auto_front(merged: dict, rule) -> str | None:
    """The front the category's rule finds (``{"part": "back", "behind": "seat"}``: the back lies behind
    the seat), or None when the rule's labels are not both there."""
    if not rule:
        return None
    centres: dict = {}
    for (_, _, pattern), mesh in merged.items():
        base = pattern.split("{")[0].rstrip("_")
        centres.setdefault(base, []).append(mesh.bounds.mean(axis=0))
    if rule.get("part") not in centres or rule.get("behind") not in centres:
        return None
    d = np.mean(centres[rule["behind"]], axis=0) - np.mean(centres[rule["part"]], axis=0)  # points to the front
    axis = int(np.argmax(np.abs(d[[0, 2]]))) * 2
    return ("+" if d[axis] > 0 else "-") + "xyz"[axis]


def _input_key(folder: Path, spec, options: dict) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        if path.is_file() and (path.name in (_TREE, "meta.json") or path.suffix.lower() == ".obj"):
            digest.update(str(path.relative_to(folder)).encode())
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    from ..categories import category_to_dict

    doc = {"files": digest.hexdigest(), "category": category_to_dict(spec), "options": options, "version": _VERSION}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def import_partnet_shape(folder: str | PathLike, out_dir: str | PathLike, spec, *, map_doc=None, front="auto",
                         unmapped="drop") -> dict:
    """Import one shape folder into ``out_dir/<anno_id>/`` (see the module docstring); returns its
    report entry. Never raises for a bad shape: the entry says ``failed`` and why."""
    from .meshes import write_mesh

    folder, out = Path(folder), Path(out_dir)
    sid = folder.name
    try:
        check_name(sid, "anno_id", error=InvalidInputError)
        key = _input_key(folder, spec, {"front": front, "unmapped": unmapped, "map": map_doc})
        target = out / sid
        done = target / "partnet.json"
        if done.is_file():
            try:
                old = json.loads(done.read_text(encoding="utf-8"))
                if old.get("key") == key:
                    return {"id": sid, "status": "ok", "reason": None, "parts": old["parts"], "labels": old["labels"],
                            "unmapped": old["unmapped"], "front": old["front"], "cached": True}
            except (OSError, ValueError, KeyError):
                pass  # a damaged record: imported again
        parts, info = read_partnet_shape(folder, spec, map_doc=map_doc, front=front, unmapped=unmapped)
        staging = out / f".{sid}.partial"
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        try:
            for name, _, mesh in parts:
                write_mesh(mesh, staging / f"{name}.obj")
            manifest = {"parts": [{"file": f"{name}.obj", "label": label} for name, label, _ in parts]}
            atomic_write_text(staging / "parts.json", json.dumps(manifest, indent=1))
            record = {"format": "sdm-partnet-import", "version": _VERSION, "key": key, "anno_id": sid,
                      "category": spec.name, "source": str(folder), "front": info["front"],
                      "parts": [n for n, _, _ in parts], "labels": [lab for _, lab, _ in parts],
                      "nodes": info["nodes"], "unmapped": info["unmapped"], "meta": info["meta"]}
            atomic_write_text(staging / "partnet.json", json.dumps(record, indent=1))  # last: marks it complete
            if target.exists():
                shutil.rmtree(target)
            staging.rename(target)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        return {"id": sid, "status": "ok", "reason": None, "parts": record["parts"], "labels": record["labels"],
                "unmapped": info["unmapped"], "front": info["front"]}
    except (SdmError, ValueError, OSError) as err:
        return {"id": sid, "status": "failed", "reason": f"{type(err).__name__}: {err}"}


def import_partnet(data_dir: str | PathLike, out_dir: str | PathLike, category, *, ids=None, map_doc=None,
                   front: str = "auto", unmapped: str = "drop", workers: int = 1, executor=None,
                   progress: bool = True) -> PartNetReport:
    """Import the shapes of a PartNet ``data_v0`` folder (all, or the anno ids in `ids`) as part folders
    into `out_dir` (module docstring); writes ``out_dir/import_report.json``.

    Parameters
    ----------
    data_dir : path
        PartNet's ``data_v0`` folder (one sub-folder per anno id).
    out_dir : path
    category : CategorySpec or str
    ids : sequence of str, optional
    map_doc : dict, optional
        A map document (``{category name: [rules]}``, ``"front_rules"``) instead of the built-in one.
    front, unmapped : str
    workers : int, default 1
        Shapes imported in parallel (processes).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the shapes are imported instead (one task per shape; each task reads its PartNet folder and
        writes its part folder, so on a cluster both folders must be on a file system every worker
        sees). A task that fails is retried once, then its shape is reported as failed with the cause.
    progress : bool, default True
    """
    from ..categories import as_category

    spec = as_category(category)
    if spec is None:
        raise InvalidInputError("`category` must be given: the map and the labels are the category's")
    if front not in FRONTS:
        raise InvalidInputError(f"`front` must be one of {', '.join(FRONTS)}; got {front!r}")
    if unmapped not in ("drop", "keep"):
        raise InvalidInputError(f"`unmapped` must be 'drop' or 'keep'; got {unmapped!r}")
    _rules_of(spec, map_doc)  # a missing map fails before any shape is read
    if unmapped == "keep" and not spec.has_label("other"):
        raise InvalidInputError(f"--unmapped keep labels unmapped pieces 'other', which category {spec.name!r} does "
                                "not have; drop them, or use a category file with an 'other' label")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"`workers` must be an integer >= 1; got {workers!r}")
    root = Path(data_dir) if executor is None else Path(data_dir).resolve()  # workers run elsewhere
    if not root.is_dir():
        raise InvalidInputError(f"PartNet folder {str(root)!r} does not exist or is not a folder")
    if ids is None:
        folders = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    else:
        ids = [str(i).strip() for i in ids if str(i).strip()]
        for k, sid in enumerate(ids):
            check_name(sid, f"ids[{k}]", error=InvalidInputError)
        folders = [root / sid for sid in dict.fromkeys(ids)]
    if not folders:
        raise InvalidInputError(f"PartNet folder {str(root)!r} holds no shape folder (data_v0/<anno_id>/)")
    out = Path(out_dir) if executor is None else Path(out_dir).resolve()
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"`out_dir` {str(out)!r} is a file; give a folder for the part folders")
    out.mkdir(parents=True, exist_ok=True)
    tqdm = require("tqdm.auto").tqdm
    report = PartNetReport(out)
    started = time.perf_counter()
    entries = {}
    options = dict(map_doc=map_doc, front=front, unmapped=unmapped)
    bar = tqdm(total=len(folders), desc="import", unit="shape", disable=not progress)
    try:
        if workers == 1 and executor is None:
            for folder in folders:
                entries[folder.name] = _checked(folder, out, spec, options)
                bar.update(1)
        else:
            def finished(k: int, ok: bool, value) -> None:  # a lost task is the shape's failure, the rest go on
                entries[folders[k].name] = value if ok else {"id": folders[k].name, "status": "failed",
                                                             "reason": f"worker failed: {value}"}
                bar.update(1)

            with contextlib.ExitStack() as stack:
                pool = (as_executor(executor) if executor is not None
                        else stack.enter_context(ProcessPoolExecutor(max_workers=workers)))
                run_tasks(pool, _checked, folders, out, spec, options, done=finished)
    finally:
        bar.close()
    for folder in folders:
        entry = entries[folder.name]
        if entry["status"] == "ok":
            (report.cached if entry.pop("cached", False) else report.done).append(entry["id"])
            report.unmapped[entry["id"]] = entry.get("unmapped", [])
        else:
            report.failed[entry["id"]] = entry["reason"]
    atomic_write_text(out / "import_report.json", json.dumps(
        {"format": "sdm-partnet-report", "version": _VERSION, "category": spec.name, "source": str(root),
         "front": front, "unmapped_policy": unmapped, "shapes": [entries[f.name] for f in folders]}, indent=1))
    report.seconds = time.perf_counter() - started
    return report


def _checked(folder: Path, out: Path, spec, options: dict) -> dict:
    if not folder.is_dir():
        return {"id": folder.name, "status": "failed", "reason": f"no shape folder {folder.name!r} in the PartNet folder"}
    return import_partnet_shape(folder, out, spec, **options)
