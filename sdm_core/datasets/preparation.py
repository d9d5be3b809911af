"""Preparation of a training set: analysis, registration and features of every shape, cached on disk.

A dataset directory holds::

    manifest.json         {"format": "sdm-dataset", "version": 1, "category", "category_spec" (the
                           dataset's category document, slots included), "slots_policy",
                           "slots_widened" ({label: [category's, dataset's]}), "resolution", "config",
                           "labels", "slots", "shapes": [{"id", "status": "ok" | "failed", "reason",
                           "merged", ...}], "split": {"seed", "train": [ids], "test": [ids]}}
    shapes/<id>.npz       features (P, V, 9) float32, vertices (P, V, 3) float32 (registered, normalized
                          frame), boxes (P, 6) float32 (center, half size), part_names, part_labels
    structure.npz         per ok shape, under the dataset's slots: ``<id>.structure`` (n_slots,
                          2 n_slots + 9) float32 (the representation vector without the latent part)
                          and ``<id>.slots`` (P,) int (the slot of each part)
    shapes/<id>.json      the shape's record: its cache key, normalization, analyzed layout (sdm-layout),
                          the generator's truth layout for procedural shapes, registration quality
    normalization.npz     per part type (label): feature minimum and maximum (V, 9) over the training
                          shapes; features are mapped to [-0.95, 0.95] by ``load``
    preview.png           with ``preview=True``: a sample of shapes, input parts beside registered boxes

**Slots** come from the data (:mod:`sdm_core.datasets.slots`): by default a label gets as many slots
as the dataset's fullest shape needs, and the widened category is written into the manifest;
``slots="merge"`` merges the extra parts by a stated rule, ``slots="refuse"`` fails such shapes with the
reason. The slot-dependent arrays are therefore written once all shapes are known (``structure.npz``).

**Canonical frame** (documented normalization): y up as given, the shape's lowest point on the floor
y = 0, its bounding box centred on x = z = 0, and scaled so that the bounding-box diagonal is 1.

**Caching**: each shape's record carries a key: the SHA-256 of its input (file bytes, or the generator's
category, seed and version) and of every parameter. A re-run skips shapes whose record has the same key;
files are written to a temporary name and renamed (the JSON record last), so an interrupted run leaves
no corrupt file and resumes where it stopped. A shape that fails is recorded with its reason and never
stops the others.

**Executors**: shapes run in parallel through any ``concurrent.futures.Executor`` (``workers=N`` makes a
process pool); a ``dask.distributed.Client`` is accepted too (``pip install "sdm_core[dist]"``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import logging
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._executors import as_executor, run_tasks
from .._extras import require
from ..exceptions import InvalidInputError, SdmError
from ..io._atomic import atomic_write_bytes, atomic_write_text
from ..io._lock import folder_lock

if TYPE_CHECKING:  # the geometry loads on use (prepare_registration)
    from ..geometry.registration import RegistrationConfig

__all__ = ["FORMAT_VERSION", "PrepareConfig", "PrepareReport", "ShapeSource", "folder_sources", "prepare",
           "procedural_sources"]

log = logging.getLogger(__name__)

FORMAT_VERSION = 1

def prepare_registration():
    """The registration preparation uses by default: RegistrationConfig's defaults with 4000 points for each
    part's Chamfer figure (see :class:`PrepareConfig`). Imported on use: the geometry loads with it."""
    from ..geometry.registration import RegistrationConfig

    return RegistrationConfig(quality_points=4000)


_REGISTRATION_FIELDS = ("stiffness", "fine_stiffness", "iterations", "samples", "quality_points")
_GENERATOR_VERSION = 1  # bump when the procedural shapes change
#: bump when the analysis, registration or features change what a prepared shape holds (enters the
#: cache key, so older records are prepared again)
PIPELINE_VERSION = 3  # 2: symmetric pairs need equal (not permuted) box sizes; 3: slots from the data


@dataclass(frozen=True)
class ShapeSource:
    """Where one shape comes from: ``kind`` is "procedural" (category + seed) or "path" (a part folder or
    a labeled mesh file)."""

    id: str
    kind: str
    category: str | None = None
    seed: int | None = None
    path: str | None = None


@dataclass(frozen=True)
class PrepareConfig:
    """Parameters of :func:`prepare` (all of them enter the cache key).

    Attributes
    ----------
    category : str, optional
        Built-in category of user shapes (checks labels, orders slots); procedural sources carry their own.
    category_doc : dict, optional
        A user category (an sdm-category document, as ``load_category`` reads); overrides `category`.
    slots : str
        What to do with more parts of a label than the category has slots: ``widen`` (default),
        ``merge`` or ``refuse`` (:mod:`sdm_core.datasets.slots`).
    resolution : str
        Template resolution.
    tolerance : float
        Contact tolerance of the analysis (fraction of the diagonal).
    registration : RegistrationConfig
        How parts are registered; default :func:`prepare_registration` (RegistrationConfig's defaults with
        4000 points for each part's Chamfer figure instead of 10000: the figure is a report, and preparation
        registers every part of every shape).
    split_seed : int
    test_fraction : float
        Share of the ok shapes in the test split (the paper: 25 %).
    """

    category: str | None = None
    category_doc: dict | None = None
    slots: str = "widen"
    resolution: str = "19.2k"
    tolerance: float = 0.005
    registration: RegistrationConfig = field(default_factory=prepare_registration)
    split_seed: int = 0
    test_fraction: float = 0.25

    def __post_init__(self):
        from .._validation import check_int, check_open_interval, check_real_in
        from ..geometry.template import parse_resolution
        from .slots import check_policy

        if self.category is not None and (not isinstance(self.category, str) or not self.category):
            raise InvalidInputError(f"`PrepareConfig.category` must be a category name or None; got {self.category!r}")
        if self.category_doc is not None and not isinstance(self.category_doc, dict):
            raise InvalidInputError(f"`PrepareConfig.category_doc` must be an sdm-category document (a dict) or None; "
                                    f"got {type(self.category_doc).__name__}")
        check_policy(self.slots)
        parse_resolution(self.resolution)
        object.__setattr__(self, "tolerance", check_open_interval(self.tolerance, "PrepareConfig.tolerance", 0.0, 0.5))
        from ..geometry.registration import RegistrationConfig

        registration = self.registration
        if isinstance(registration, dict):  # as a stored document gives it
            registration = RegistrationConfig(**{k: tuple(v) if isinstance(v, list) else v
                                                 for k, v in registration.items()})
        if not isinstance(registration, RegistrationConfig):
            raise InvalidInputError(f"`PrepareConfig.registration` must be a RegistrationConfig; got "
                                    f"{type(registration).__name__}")
        object.__setattr__(self, "registration", registration)
        object.__setattr__(self, "split_seed", check_int(self.split_seed, "PrepareConfig.split_seed", minimum=0))
        object.__setattr__(self, "test_fraction", check_real_in(self.test_fraction, "PrepareConfig.test_fraction",
                                                                0.0, 1.0, closed="left"))

    @classmethod
    def for_category(cls, spec, **fields) -> PrepareConfig:
        """A config for the shapes of `spec` (None: no category): a built-in by its name, any other
        category (a user's, or a built-in's copy) by its whole document."""
        from ..categories import builtin_categories, category_to_dict, get_category

        if spec is None:
            return cls(**fields)
        builtin = spec.name in builtin_categories() and spec is get_category(spec.name)  # cached: the same object
        return cls(category=spec.name, category_doc=None if builtin else category_to_dict(spec), **fields)

    def spec(self, category: str | None = None):
        """The category of the shapes (`category`: a procedural source's own), or None."""
        from ..categories import category_from_dict, get_category

        if self.category_doc is not None:
            return category_from_dict(self.category_doc, source="the dataset's category")
        name = category or self.category
        return get_category(name) if name else None

    @classmethod
    def from_dict(cls, doc: dict) -> PrepareConfig:
        """The config a dataset or model document stored (``asdict``), also from documents written before
        the registration fields were nested (they were top-level then); unknown keys are ignored."""
        from ..geometry.registration import RegistrationConfig

        doc = dict(doc or {})
        flat = {k: doc.pop(k) for k in _REGISTRATION_FIELDS if k in doc}
        registration = doc.pop("registration", None) or {}
        if isinstance(registration, dict):
            registration = {**flat, **registration}
            registration = dataclasses.replace(prepare_registration(), **{
                k: tuple(v) if isinstance(v, list) else v for k, v in registration.items()
                if k in {f.name for f in dataclasses.fields(RegistrationConfig)}})
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items() if k in known},
                   registration=registration)


@dataclass
class PrepareReport:
    """What :func:`prepare` did: ids done now, taken from the cache, failed (with reasons), and the time."""

    out_dir: Path
    done: list = field(default_factory=list)
    cached: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def n_ok(self) -> int:
        return len(self.done) + len(self.cached)

    def summary(self) -> str:
        lines = [f"{self.out_dir}: {self.n_ok} shapes ok ({len(self.done)} prepared, {len(self.cached)} from the "
                 f"cache), {len(self.failed)} failed, {self.seconds:.1f} s"]
        lines += [f"  failed {k}: {v}" for k, v in sorted(self.failed.items())]
        return "\n".join(lines)


def procedural_sources(category: str, n: int, seed: int = 0) -> list[ShapeSource]:
    """`n` procedural shapes of `category` with seeds ``seed, seed + 1, ...``."""
    from .procedural_shapes import CATEGORIES

    if category not in CATEGORIES:
        raise InvalidInputError(f"`category` must be one of {', '.join(CATEGORIES)}; got {category!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"the number of procedural shapes must be an integer >= 1; got {n!r}")
    return [ShapeSource(f"{category}_{seed + k:05d}", "procedural", category, seed + k) for k in range(n)]


def folder_sources(folder: str | PathLike) -> list[ShapeSource]:
    """One source per sub-folder (a part folder) or labeled mesh file directly inside `folder`."""
    from ..io.meshes import MESH_SUFFIXES

    root = Path(folder)
    if not root.is_dir():
        raise InvalidInputError(f"input folder {str(root)!r} does not exist or is not a folder")
    items = sorted(p for p in root.iterdir() if not p.name.startswith(".") and (p.is_dir() or p.suffix.lower() in MESH_SUFFIXES))
    if not items:
        raise InvalidInputError(f"input folder {str(root)!r} holds no shape: put one sub-folder of part meshes or "
                                f"one labeled mesh file ({', '.join(MESH_SUFFIXES)}) per shape in it")
    return [ShapeSource(p.stem if p.is_file() else p.name, "path", path=str(p)) for p in items]


def _fingerprint(source: ShapeSource) -> dict:
    if source.kind == "procedural":
        return {"category": source.category, "seed": source.seed, "generator": _GENERATOR_VERSION}
    path = Path(source.path)
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    digest = hashlib.sha256()
    for f in files:
        if f.is_file():
            digest.update(str(f.relative_to(path) if path.is_dir() else f.name).encode())
            digest.update(hashlib.sha256(f.read_bytes()).digest())
    return {"files": digest.hexdigest()}


def _key(source: ShapeSource, config: PrepareConfig) -> str:
    doc = {"source": _fingerprint(source), "config": asdict(config), "format": FORMAT_VERSION,
           "pipeline": PIPELINE_VERSION}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=list).encode()).hexdigest()


def _canonical(shape):
    """The shape in the canonical frame (floor at 0, centred on x = z = 0, unit diagonal); (shape, scale, offset)."""
    from ..structures import Shape, part_from_mesh

    lo, hi = shape.bounds
    offset = np.array([(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2])
    scale = 1.0 / float(np.linalg.norm(hi - lo))
    parts = []
    for p in shape.parts:
        mesh = p.mesh.copy()
        mesh.vertices = (np.asarray(mesh.vertices, dtype=float) - offset) * scale
        parts.append(part_from_mesh(p.name, p.label, mesh))
    return Shape(tuple(parts), shape.category), scale, offset


def _npz_bytes(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def prepare_shape(source: ShapeSource, config: PrepareConfig, out_dir: str) -> dict:
    """Prepare one shape (runs in a worker): returns its manifest entry. Never raises for a bad shape."""
    shapes_dir = Path(out_dir) / "shapes"
    record_path = shapes_dir / f"{source.id}.json"
    try:
        key = _key(source, config)
    except OSError as err:
        return {"id": source.id, "status": "failed", "reason": f"cannot read the input: {err}"}
    npz_path = shapes_dir / f"{source.id}.npz"
    if record_path.exists() and npz_path.exists():
        try:
            old = json.loads(record_path.read_text())
            if old.get("key") == key and _arrays_intact(npz_path, old.get("arrays")):
                return {**_entry(old), "cached": True}
        except (OSError, ValueError, AttributeError):
            pass  # a damaged record or array file is prepared again
    started = time.perf_counter()
    try:
        record, arrays = prepare_source(source, config)
    except (SdmError, ValueError, OSError) as err:
        return {"id": source.id, "status": "failed", "reason": f"{type(err).__name__}: {err}"}
    except Exception as err:  # a bug must not stop the collection; keep the traceback for the report
        log.debug("shape %s failed:\n%s", source.id, traceback.format_exc())
        return {"id": source.id, "status": "failed", "reason": f"unexpected {type(err).__name__}: {err}"}
    blob = _npz_bytes(**arrays)
    record.update(key=key, seconds=round(time.perf_counter() - started, 3),
                  arrays={"bytes": len(blob), "sha256": hashlib.sha256(blob).hexdigest()})
    shapes_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(npz_path, blob)
    atomic_write_text(record_path, json.dumps(record, indent=1))  # last: marks the shape as done
    return _entry(record)


def _arrays_intact(path: Path, expected) -> bool:
    """True if the array file is the one its record describes (size and SHA-256): a truncated or
    replaced file is prepared again instead of being reused."""
    if not isinstance(expected, dict) or path.stat().st_size != expected.get("bytes"):
        return False
    return hashlib.sha256(path.read_bytes()).hexdigest() == expected.get("sha256")


def _entry(record: dict) -> dict:
    return {"id": record["id"], "status": "ok", "reason": None, "parts": record["parts"],
            "labels": record["labels"], "source": record["source"], "merged": record.get("merged", [])}


def prepare_source(source: ShapeSource, config: PrepareConfig):
    from ..geometry import extract_features, get_template, register_parts
    from ..io import layout_to_dict
    from ..io.meshes import load_shape
    from ..support import analyze_layout
    from .procedural_shapes import make_shape
    from .slots import check_policy, merge_extra_parts, refuse_extra_parts, unbounded

    check_policy(config.slots)
    truth = None
    if source.kind == "procedural":
        generated = make_shape(source.category, source.seed)
        shape, truth = generated.shape, generated.layout
        spec = config.spec(source.category)
    else:
        spec = config.spec()
        shape = load_shape(source.path, category=unbounded(spec) if spec else None)
    category = spec.name if spec else None
    merged = []
    if spec is not None and config.slots == "merge":
        shape, merged = merge_extra_parts(shape, spec)
    elif spec is not None and config.slots == "refuse":
        refuse_extra_parts(shape, spec)
    shape, scale, offset = _canonical(shape)
    layout = analyze_layout(shape, category=unbounded(spec) if spec else None, tolerance=config.tolerance)
    tpl = get_template(config.resolution)
    reg_config = config.registration
    regs = register_parts([p.mesh for p in shape.parts], resolution=tpl, config=reg_config,
                          names=[p.name for p in shape.parts], min_extent=0.01)
    vertices = np.stack([r.vertices for r in regs])
    features = extract_features(vertices, template=tpl)
    arrays = {"features": features.astype(np.float32), "vertices": vertices.astype(np.float32),
              "boxes": np.array([np.r_[p.center, p.half_size] for p in layout.parts], dtype=np.float32),
              "part_names": np.array(layout.names), "part_labels": np.array([p.label for p in layout.parts])}
    record = {
        "id": source.id, "status": "ok", "source": asdict(source), "category": category,
        "normalization": {"scale": scale, "offset": offset.tolist(),
                          "rule": "normalized = (original - offset) * scale"},
        "parts": list(layout.names), "labels": [p.label for p in layout.parts], "merged": merged,
        "layout": layout_to_dict(layout),
        "registration": {p.name: {"chamfer_relative": r.chamfer_relative, "flipped_share": r.flipped_share,
                                  **({"copy_of": r.copy_of} if r.copy_of else {})}
                         for p, r in zip(shape.parts, regs)},
    }
    if truth is not None:
        truth = truth.with_boxes((truth.centers - offset) * scale, truth.half_sizes * scale)
        record["truth"] = layout_to_dict(truth)
    return record, arrays


def shape_structure(record: dict, spec) -> dict:
    """The slot-dependent arrays of a prepared shape under `spec`'s slots: ``structure`` (n_slots,
    2 n_slots + 9) float32 and ``slots`` (P,) int, from the analyzed layout of its record."""
    from ..io import layout_from_dict
    from ..support import encode_layout, vector_blocks
    from ..support.representation import slot_of_parts

    layout = layout_from_dict(record["layout"])
    return {"structure": encode_layout(layout, spec)[:, : vector_blocks(spec).structure_width].astype(np.float32),
            "slots": np.array(slot_of_parts(layout, spec))}


def _one_thread_per_worker() -> None:
    """Initializer of the pools prepare owns: the nearest-neighbour queries on one thread each."""
    from ..geometry import registration

    registration.QUERY_WORKERS = 1


def _executor_of(executor, workers: int):
    if executor is None:
        return ((ProcessPoolExecutor(max_workers=workers, initializer=_one_thread_per_worker), True) if workers > 1
                else (None, False))
    # a dask cluster's workers get what the pools prepare owns get from their initializer: two worker
    # processes each querying on every core slowed each other (measured on a 2-process LocalCluster: 1.23x
    # over one process, against 2.45x)
    return as_executor(executor, on_each_worker=_one_thread_per_worker), False


def prepare(sources, out_dir: str | PathLike, *, config: PrepareConfig | None = None, executor=None,
            workers: int = 1, progress: bool = True, preview: bool = False) -> PrepareReport:
    """Prepare `sources` into the dataset directory `out_dir` (see the module docstring for the format).

    Parameters
    ----------
    sources : sequence of ShapeSource
        From :func:`procedural_sources` or :func:`folder_sources`.
    out_dir : path
    config : PrepareConfig, optional
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Runs the shapes; default: in this process, or a process pool of `workers`.
    workers : int, default 1
    progress : bool, default True
        A tqdm progress bar on stderr.
    preview : bool, default False
        Write ``preview.png`` (up to 8 shapes: input parts and registered boxes).

    Returns
    -------
    PrepareReport
    """
    cfg = config or PrepareConfig()
    sources = list(sources)
    if not sources:
        raise InvalidInputError("`sources` must hold at least one shape; got none")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"`workers` must be an integer >= 1; got {workers!r}")
    from .slots import check_policy

    check_policy(cfg.slots)
    cfg.spec()  # a bad category document fails here, before any shape is read
    ids = [s.id for s in sources]
    if len(set(ids)) != len(ids):
        raise InvalidInputError("shape ids must be unique; two inputs have the same name "
                                f"{sorted({i for i in ids if ids.count(i) > 1})}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"`out_dir` {str(out)!r} is a file; give a folder for the dataset")
    with folder_lock(out, what="sdm prepare"):
        return _prepare_locked(sources, out, cfg, executor, workers, progress, preview, ids)


def _prepare_locked(sources, out: Path, cfg: PrepareConfig, executor, workers: int, progress: bool,
                    preview: bool, ids: list) -> PrepareReport:
    tqdm = require("tqdm.auto").tqdm

    (out / "shapes").mkdir(parents=True, exist_ok=True)
    report = PrepareReport(out)
    started = time.perf_counter()
    pool, owned = _executor_of(executor, workers)
    entries = {}
    bar = tqdm(total=len(sources), desc="prepare", unit="shape", disable=not progress)
    try:
        if pool is None:
            for source in sources:
                entries[source.id] = prepare_shape(source, cfg, str(out))
                bar.update(1)
        else:
            def finished(k: int, ok: bool, value) -> None:  # a worker died twice (out of memory, killed): go on
                sid = sources[k].id
                entries[sid] = value if ok else {"id": sid, "status": "failed", "reason": f"worker failed: {value}"}
                bar.update(1)

            run_tasks(pool, prepare_shape, list(sources), cfg, str(out), done=finished)
    finally:
        bar.close()
        if owned:
            pool.shutdown()
    for sid in ids:
        entry = entries[sid]
        if entry["status"] == "ok":
            (report.cached if entry.pop("cached", False) else report.done).append(sid)
        else:
            report.failed[sid] = entry["reason"]
    _write_manifest(out, [entries[i] for i in ids], cfg, sources)
    if preview:
        _write_preview(out, [entries[i] for i in ids if entries[i]["status"] == "ok"][:8], sources, cfg)
    report.seconds = time.perf_counter() - started
    return report


def _write_manifest(out: Path, entries: list, cfg: PrepareConfig, sources) -> None:
    from ..categories import category_to_dict
    from ..support.representation import slot_names
    from .slots import label_counts, widened

    ok = [e["id"] for e in entries if e["status"] == "ok"]
    rng = np.random.default_rng(cfg.split_seed)
    order = [ok[k] for k in rng.permutation(len(ok))]
    n_test = int(round(cfg.test_fraction * len(ok))) if len(ok) > 1 else 0
    test, train = sorted(order[:n_test]), sorted(order[n_test:])
    names = {s.category for s in sources if s.category}  # procedural sources carry their category
    spec = None
    if len(names) <= 1 and (names or cfg.category or cfg.category_doc):
        spec = cfg.spec(next(iter(names), None))
        if names and names != {spec.name}:
            spec = None  # procedural sources of another category than the configured one
    labels, slots, doc, changed = [], [], None, {}
    if spec is not None:
        if cfg.slots == "widen":
            spec, changed = widened(spec, [label_counts(e["labels"]) for e in entries if e["status"] == "ok"])
        labels, slots, doc = list(spec.labels), list(slot_names(spec)), category_to_dict(spec)
        structure = {}
        for sid in ok:
            record = json.loads((out / "shapes" / f"{sid}.json").read_text())
            for key, value in shape_structure(record, spec).items():
                structure[f"{sid}.{key}"] = value
        atomic_write_bytes(out / "structure.npz", _npz_bytes(**structure))
    _write_normalization(out, train, labels)
    manifest = {"format": "sdm-dataset", "version": FORMAT_VERSION, "category": spec.name if spec else None,
                "category_spec": doc, "slots_policy": cfg.slots, "slots_widened": changed,
                "resolution": cfg.resolution, "config": asdict(cfg), "labels": labels, "slots": slots,
                "shapes": [{k: e.get(k) for k in ("id", "status", "reason", "parts", "labels", "merged")}
                           for e in entries],
                "split": {"seed": cfg.split_seed, "test_fraction": cfg.test_fraction, "train": train, "test": test}}
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1, default=list))


def _write_normalization(out: Path, train: list, labels: list) -> None:
    """Per label: minimum and maximum of every feature at every vertex over the training shapes."""
    lows, highs = {}, {}
    for sid in train:
        with np.load(out / "shapes" / f"{sid}.npz") as data:
            feats, part_labels = data["features"], data["part_labels"]
        for f, label in zip(feats, part_labels):
            label = str(label)
            lows[label] = np.minimum(lows[label], f) if label in lows else f.copy()
            highs[label] = np.maximum(highs[label], f) if label in highs else f.copy()
    arrays = {}
    for label in sorted(lows):
        arrays[f"{label}.min"], arrays[f"{label}.max"] = lows[label], highs[label]
    atomic_write_bytes(out / "normalization.npz", _npz_bytes(**arrays))


def _write_preview(out: Path, entries: list, sources, cfg: PrepareConfig) -> None:
    if not entries:
        return
    from ..geometry import get_template
    from ..geometry.template import restrict
    from ..io.preview import render_meshes_png

    tpl, coarse = get_template(cfg.resolution), get_template("4.8k")  # drawn on the coarse grid's vertices
    panels, titles = [], []
    for entry in entries:
        with np.load(out / "shapes" / f"{entry['id']}.npz") as data:
            registered = [coarse.mesh(restrict(v.astype(float), tpl, coarse)) for v in data["vertices"]]
        panels.append(registered)
        titles.append(f"{entry['id']} ({len(registered)} parts, registered)")
    render_meshes_png(panels, out / "preview.png", titles=titles, columns=4, max_faces=80000)
