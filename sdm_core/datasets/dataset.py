"""Loading a prepared dataset directory into train/test arrays ready for the networks.

Features are normalized per part type (label) into [-0.95, 0.95] with the statistics ``prepare`` stored
(``x' = 0.95 (2 (x - min) / (max - min) - 1)`` per vertex and feature, ranges below 1e-6 widened to 1e-6),
as the official SDM-NET code does. Nothing here imports torch unless ``as_torch`` is called.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from .._extras import require
from .._json import read_json_file
from ..exceptions import InvalidInputError

__all__ = ["Dataset", "Split", "load"]

_RANGE_FLOOR = 1e-6


@dataclass
class Split:
    """One split of a dataset.

    Attributes
    ----------
    ids : list of str
    structure : (N, n_slots, 2 n_slots + 9) float32
        The representation vectors without their latent part (existence, supports, supported-by, center,
        symmetry flag and plane).
    exists : (N, n_slots) bool
    features : dict of str -> (M, V, 9) float32
        Normalized features of every part of each label.
    owners : dict of str -> (M, 2) int
        ``(shape index, slot)`` of each row of ``features[label]``.
    """

    ids: list
    structure: np.ndarray
    exists: np.ndarray
    features: dict = field(default_factory=dict)
    owners: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.ids)

    def as_torch(self, device="cpu"):
        """The same arrays as torch tensors (imports torch)."""
        torch = require("torch")

        return {"structure": torch.as_tensor(self.structure, device=device),
                "exists": torch.as_tensor(self.exists, device=device),
                "features": {k: torch.as_tensor(v, device=device) for k, v in self.features.items()},
                "owners": {k: torch.as_tensor(v, device=device) for k, v in self.owners.items()}}


@dataclass
class Dataset:
    """A loaded dataset: its manifest, train and test splits, and the per-label normalization."""

    path: Path
    manifest: dict
    train: Split
    test: Split
    minimum: dict
    maximum: dict

    @property
    def labels(self) -> list:
        return list(self.manifest["labels"])

    @property
    def slots(self) -> list:
        return list(self.manifest["slots"])

    @property
    def spec(self):
        """The dataset's category (:class:`~sdm_core.structures.CategorySpec`): the document in its
        manifest (a user category, slots widened to the data), else the built-in of that name."""
        return spec_of(self.manifest, str(self.path / "manifest.json"))

    def arrays(self, shape_id: str) -> dict:
        """The prepared arrays of one shape (``shapes/<id>.npz``: features, vertices, boxes, part_names,
        part_labels; and from ``structure.npz`` its ``structure`` and ``slots`` under the dataset's
        slots), features in their own units."""
        path = self.path / "shapes" / f"{shape_id}.npz"
        if not path.is_file():
            raise InvalidInputError(f"shape {shape_id!r} is not prepared in {str(self.path)!r} (no {path.name})")
        with np.load(path) as data:
            out = {k: data[k] for k in data.files}
        return {**out, **self.slot_structure(shape_id)}

    def slot_structure(self, shape_id: str) -> dict:
        if not hasattr(self, "_structures"):
            path = self.path / "structure.npz"
            if not path.is_file():
                raise InvalidInputError(f"{str(self.path)!r} has no structure.npz (prepared by an older version, "
                                        "or interrupted): run `sdm prepare` on it again")
            with np.load(path) as data:
                self._structures = {k: data[k] for k in data.files}
        try:
            return {key: self._structures[f"{shape_id}.{key}"] for key in ("structure", "slots")}
        except KeyError:
            raise InvalidInputError(f"shape {shape_id!r} is not in {str(self.path / 'structure.npz')!r}; "
                                    "run `sdm prepare` on the dataset again") from None

    def record(self, shape_id: str) -> dict:
        """The JSON record of one shape (source, normalization, analyzed layout, registration quality)."""
        path = self.path / "shapes" / f"{shape_id}.json"
        if not path.is_file():
            raise InvalidInputError(f"shape {shape_id!r} is not prepared in {str(self.path)!r} (no {path.name})")
        return read_json_file(path, what=f"record of shape {shape_id!r}")

    def source_shape(self, shape_id: str):
        """The input shape (its part meshes) in the dataset's canonical frame, as it was registered: the
        procedural generator run again, or the user's files read again, then moved and scaled by the
        recorded normalization."""
        from ..io.meshes import load_shape
        from ..structures import Shape, part_from_mesh
        from .procedural_shapes import make_shape

        record = self.record(shape_id)
        source = record["source"]
        if source["kind"] == "procedural":
            shape = make_shape(source["category"], source["seed"]).shape
        else:
            from .slots import merge_extra_parts, unbounded

            shape = load_shape(source["path"], category=unbounded(self.spec))
            if self.manifest.get("slots_policy") == "merge":  # the parts as they were registered
                shape, _ = merge_extra_parts(shape, self.spec)
        norm = record["normalization"]
        offset, scale = np.asarray(norm["offset"], dtype=float), float(norm["scale"])
        parts = []
        for p in shape.parts:
            mesh = p.mesh.copy()
            mesh.vertices = (np.asarray(mesh.vertices, dtype=float) - offset) * scale
            parts.append(part_from_mesh(p.name, p.label, mesh))
        return Shape(tuple(parts), shape.category)

    def normalize(self, label: str, features: np.ndarray) -> np.ndarray:
        return normalize_features(features, self.minimum[label], self.maximum[label])

    def denormalize(self, label: str, features: np.ndarray) -> np.ndarray:
        """Inverse of the normalization: features in the units of ``extract_features``."""
        return denormalize_features(features, self.minimum[label], self.maximum[label])


def normalize_features(features, minimum, maximum) -> np.ndarray:
    """Features mapped into [-0.95, 0.95] by the per-vertex statistics (float32; see the module docstring)."""
    return (0.95 * (2.0 * (features - minimum) / np.maximum(maximum - minimum, _RANGE_FLOOR) - 1.0)).astype(np.float32)


def denormalize_features(features, minimum, maximum) -> np.ndarray:
    """The inverse of :func:`normalize_features` (float64, in the units of ``extract_features``)."""
    return (np.asarray(features, dtype=np.float64) / 0.95 + 1.0) / 2.0 * np.maximum(maximum - minimum,
                                                                                   _RANGE_FLOOR) + minimum


def spec_of(doc: dict, where: str):
    """The category a manifest or model document carries: its ``category_spec`` document, else the
    built-in named by ``category``."""
    from ..categories import category_from_dict, get_category

    if doc.get("category_spec"):
        return category_from_dict(doc["category_spec"], source=f"{where}: `category_spec`")
    return get_category(doc["category"])


def load(path: str | PathLike) -> Dataset:
    """Load a dataset directory written by :func:`~sdm_core.datasets.preparation.prepare`.

    Raises
    ------
    InvalidInputError
        The directory or its manifest is missing, of another format, or has no category (slots).
    """
    root = Path(path)
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        raise InvalidInputError(f"{str(root)!r} is not a dataset directory (no manifest.json); create one with "
                                "`sdm prepare`")
    manifest = read_json_file(manifest_path, what="dataset manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != "sdm-dataset":
        got = manifest.get("format") if isinstance(manifest, dict) else manifest
        raise InvalidInputError(f"{manifest_path}: `format` must be 'sdm-dataset'; got {got!r}")
    if not manifest.get("slots"):
        raise InvalidInputError(f"{manifest_path}: the dataset has no category, so its parts have no slots; "
                                "prepare it with --category")
    with np.load(root / "normalization.npz") as data:
        minimum = {k[:-4]: data[k] for k in data.files if k.endswith(".min")}
        maximum = {k[:-4]: data[k] for k in data.files if k.endswith(".max")}
    ds = Dataset(root, manifest, None, None, minimum, maximum)
    ds.train = _split(ds, manifest["split"]["train"])
    ds.test = _split(ds, manifest["split"]["test"])
    return ds


def _split(ds: Dataset, ids: list) -> Split:
    from ..support.representation import vector_blocks

    n_slots = len(ds.slots)
    structures, feats, owners = [], {}, {}
    for index, sid in enumerate(ids):
        slot_arrays = ds.slot_structure(sid)
        structures.append(slot_arrays["structure"])
        with np.load(ds.path / "shapes" / f"{sid}.npz") as data:
            for f, label, slot in zip(data["features"], data["part_labels"], slot_arrays["slots"]):
                label = str(label)
                if label not in ds.minimum:  # a label seen only in the test split: train statistics missing
                    continue
                feats.setdefault(label, []).append(ds.normalize(label, f))
                owners.setdefault(label, []).append((index, int(slot)))
    blocks = vector_blocks(n_slots)
    structure = np.stack(structures) if structures else np.zeros((0, n_slots, blocks.structure_width), np.float32)
    return Split(list(ids), structure, structure[:, :, blocks.existence] > 0.5,
                 {k: np.stack(v) for k, v in feats.items()}, {k: np.array(v) for k, v in owners.items()})
