"""SDMNet: a trained model directory turned into shapes (decode, generate, interpolate).

Decoding goes as the paper's "Shape Generation and Refinement" section: SP-VAE decode -> per-slot
representation vectors (existence, support and symmetry read with a 0.5 threshold) -> each existing
part's PartVAE decodes its latent into normalized features -> features in their units -> vertex
positions by the Laplacian reconstruction (its solver built once) -> part boxes (the meshes' bounding boxes around
the decoded centers) -> the exact refinement -> each part mesh moved and scaled into its refined box.
Batched where the work allows it (one SP-VAE pass, one PartVAE pass per network, one reconstruction of
every part; the per-shape half lives in :mod:`sdm_core.nets.decoding`). Generated shapes' part latents are
calibrated first (:mod:`sdm_core.nets.calibration`).
"""

from __future__ import annotations

import io
import json
from os import PathLike
from pathlib import Path

import numpy as np
import torch

from .._json import read_json_file
from ..datasets.dataset import denormalize_features, normalize_features
from ..exceptions import CheckpointError, InvalidInputError
from .decoding import GeneratedShape, GenerationStatus, decode_shapes, training_support_depths
from .device import to_model, to_numpy
from .partvae import PartVAE, PartVAEConfig
from .spvae import SPVAE, SPVAEConfig
from .training import load_checkpoint

__all__ = ["SAMPLERS", "GeneratedShape", "GenerationStatus", "SDMNet", "training_support_depths"]


DECODE_BATCH = 64
"""Shapes decoded together; larger requests are decoded in batches of this size (the same results)."""

POSTERIOR_FILE = "posterior.npz"
"""The SP-VAE posterior of the training shapes in a model directory (``sampler="posterior"`` draws from it)."""

SAMPLERS = ("prior", "posterior")
"""Where generated latents come from: N(0, I) (the paper's), or the training shapes' aggregate posterior."""


class SDMNet:
    """A trained SDM-NET (separate training) loaded from its model directory."""

    def __init__(self, path: Path, doc: dict, partvaes: dict, spvae: SPVAE, minimum: dict, maximum: dict):
        from ..datasets.dataset import spec_of
        from ..geometry import get_template

        self.path, self.doc = path, doc
        self.partvaes, self.spvae = partvaes, spvae
        self.minimum, self.maximum = minimum, maximum
        self.spec = spec_of(doc, str(path / "model.json"))  # the dataset's category, slots included
        from ..support.depth import depths_from_json

        # the depth of each kind of support edge in the training shapes (sdm_core.support.depth); a model
        # from before the field has none until write_support_depths
        self.support_depths = depths_from_json(doc.get("support_depths"), f"{path / 'model.json'}: support_depths")
        self._steps = {}
        self.template = get_template(doc["resolution"])

    @classmethod
    def load(cls, path: str | PathLike, *, device: str = "cpu") -> SDMNet:
        """The model in directory `path`, its networks on `device` (``cpu``, ``cuda``, ``cuda:N``)."""
        root = Path(path)
        doc_path = root / "model.json"
        if not doc_path.is_file():
            raise CheckpointError(f"{str(root)!r} is not a model directory (no model.json); train one with `sdm train`")
        doc = read_json_file(doc_path, what="model file", error=CheckpointError)
        if not isinstance(doc, dict) or doc.get("format") != "sdm-model":
            got = doc.get("format") if isinstance(doc, dict) else doc
            raise CheckpointError(f"{doc_path}: `format` must be 'sdm-model'; got {got!r}")
        missing = [k for k in ("resolution", "partvae_configs", "spvae_config", "slots") if k not in doc]
        if missing:
            raise CheckpointError(f"{doc_path} is damaged or not written by `sdm train`: it lacks "
                                  f"{', '.join(repr(k) for k in missing)}; train the model again")
        from .device import checked_device

        target = checked_device(device)
        try:
            return cls.from_document(root, doc).to(target)
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise CheckpointError(f"{doc_path} is damaged or not written by `sdm train` "
                                  f"({type(err).__name__}: {err}); train the model again") from None

    @classmethod
    def from_document(cls, root: str | PathLike, doc: dict) -> SDMNet:
        """The model that `doc` (the contents of a ``model.json``) describes, its network files read from
        `root`, on the CPU; :meth:`load` checks the document first. Training uses it to write
        ``posterior.npz`` before ``model.json``."""
        from ..geometry import get_template

        root = Path(root)

        tpl = get_template(doc["resolution"])
        partvaes, steps, by_file = {}, {}, {}
        files = doc.get("partvae_files") or {}
        for label, cfg in doc["partvae_configs"].items():
            name = files.get(label, f"partvae_{label}.pt")  # one file per label, or one shared by all
            if name not in by_file:
                vae = PartVAE(PartVAEConfig(**cfg), tpl.neighbors)
                state = load_checkpoint(root / name)
                vae.load_state_dict(state["model"])
                by_file[name], steps[name] = vae.eval(), state["step"]
            partvaes[label] = by_file[name]
        spvae = SPVAE(SPVAEConfig(**{k: tuple(v) if isinstance(v, list) else v
                                     for k, v in doc["spvae_config"].items()}))
        state = load_checkpoint(root / "spvae.pt")
        spvae.load_state_dict(state["model"])
        steps["spvae.pt"] = state["step"]
        with np.load(root / "normalization.npz") as data:
            minimum = {k[:-4]: data[k] for k in data.files if k.endswith(".min")}
            maximum = {k[:-4]: data[k] for k in data.files if k.endswith(".max")}
        net = cls(root, doc, partvaes, spvae.eval(), minimum, maximum)
        net._steps = steps
        return net

    def save(self, path: str | PathLike) -> Path:
        """Write this model as a model directory at `path` (``model.json`` last, every file atomically);
        :meth:`load` reads it back. The checkpoints hold the weights only (no optimizer state: training
        resumes from the directory `sdm train` wrote)."""
        from ..io._atomic import atomic_write_bytes, atomic_write_text
        from .training import save_checkpoint

        out = Path(path)
        if out.resolve() == self.path.resolve():
            raise CheckpointError(f"cannot save a model onto its own directory {str(out)!r}; choose another path")
        out.mkdir(parents=True, exist_ok=True)
        files = self.doc.get("partvae_files") or {}
        for label, vae in self.partvaes.items():
            name = files.get(label, f"partvae_{label}.pt")
            save_checkpoint(out / name, {"model": vae.state_dict(), "step": self._step(name)})
        save_checkpoint(out / "spvae.pt", {"model": self.spvae.state_dict(), "step": self._step("spvae.pt")})
        if (self.path / POSTERIOR_FILE).is_file():
            atomic_write_bytes(out / POSTERIOR_FILE, (self.path / POSTERIOR_FILE).read_bytes())
        buffer = io.BytesIO()
        np.savez(buffer, **{f"{k}.min": v for k, v in self.minimum.items()},
                 **{f"{k}.max": v for k, v in self.maximum.items()})
        atomic_write_bytes(out / "normalization.npz", buffer.getvalue())
        atomic_write_text(out / "model.json", json.dumps({**self.doc, "saved_from": str(self.path)}, indent=1,
                                                         default=list))
        return out

    def decode_features(self, reps, exists) -> tuple[list[tuple[int, int]], np.ndarray]:
        """The parts' deformation features from representation vectors ``(B, n_slots, width)``: ``(keys,
        features)`` with ``keys[k] = (b, s)`` the shape and slot of column ``k`` of the float32 channel-major
        ``(9, V, len(keys))`` features (denormalized: in the units of ``extract_features``), for every slot
        ``s`` of shape ``b`` with ``exists[b, s]`` whose label has a PartVAE.

        One PartVAE pass per network over the whole batch: slots that share a network (a chair's four
        stretcher slots, its two arms) decode in one call, so the expand layer's weights are read once; each
        slot's rows are then denormalized in place by its label's statistics."""
        from ..geometry.features import N_FEATURES

        latent = self._blocks().latent
        by_network = {}
        for s, (label, _) in enumerate(self.spec.slots):
            rows = np.flatnonzero(exists[:, s])
            if len(rows) and label in self.partvaes:
                by_network.setdefault(id(self.partvaes[label]), []).append((s, label, rows))
        keys, blocks = [], []
        for members in by_network.values():
            vae = self.partvaes[members[0][1]]
            with torch.no_grad():
                latents = np.concatenate([reps[rows, s, latent] for s, _, rows in members])
                decoded = vae.decode_channel_major(to_model(latents, vae))  # (9, V, rows), a fresh tensor
                start = 0
                for s, label, rows in members:
                    scale, offset = self._denormalization(label, decoded.device)
                    decoded[:, :, start:start + len(rows)].mul_(scale).add_(offset)
                    start += len(rows)
                    keys += [(b, s) for b in rows]
            blocks.append(to_numpy(decoded))
        if not blocks:
            return [], np.zeros((N_FEATURES, self.template.n_vertices, 0), dtype=np.float32)
        return keys, np.concatenate(blocks, axis=2)

    def _denormalization(self, label: str, device) -> tuple[torch.Tensor, torch.Tensor]:
        """``(scale, offset)``, float32 ``(9, V, 1)`` tensors on `device`, with ``x * scale + offset`` the
        denormalized channel-major features of `label` (:func:`~sdm_core.datasets.dataset.denormalize_features`
        in the decoder's own precision: one pass in place, where the float64 version writes 8 bytes per
        number into a new array). Cached per label and device."""
        cache = self.__dict__.setdefault("_denorm", {})
        key = (label, str(device))
        if key not in cache:  # the map is affine: its offset is the image of 0, its scale that of 1 minus it
            lo, hi = self.minimum[label].T[:, :, None], self.maximum[label].T[:, :, None]
            offset = denormalize_features(np.zeros(1), lo, hi)
            scale = denormalize_features(np.ones(1), lo, hi) - offset
            cache[key] = tuple(torch.as_tensor(a, dtype=torch.float32, device=device) for a in (scale, offset))
        return cache[key]

    def to(self, device) -> SDMNet:
        """Move every network to `device` (inputs follow them: :mod:`sdm_core.nets.device`)."""
        for vae in {id(v): v for v in self.partvaes.values()}.values():
            vae.to(device)
        self.spvae.to(device)
        return self

    @property
    def device(self):
        from .device import device_of

        return device_of(self.spvae)

    def _step(self, name: str) -> int:
        return int(self._steps.get(name, 0))

    @property
    def latent_dim(self) -> int:
        return self.spvae.config.latent

    def encode(self, source) -> torch.Tensor:
        """The SP-VAE latent mean ``(128,)`` of a shape: a part folder, a shape folder (its ``parts/``) or a
        labeled mesh file, prepared exactly as the training data was (canonical frame, analysis,
        registration with the training set's parameters, features, normalization)."""
        from ..categories import category_to_dict
        from ..datasets.preparation import PrepareConfig, ShapeSource, prepare_source, shape_structure

        path = Path(source)  # load_shape reads part folders, shape folders and labeled mesh files
        # the registration the training data had (older model directories: the defaults); the model's
        # category and slots; parts beyond its slots are merged by the stated rule
        stored = {k: v for k, v in (self.doc.get("prepare_config") or {}).items()
                  if k not in ("category", "category_doc", "slots", "resolution")}
        cfg = PrepareConfig.from_dict({**stored, "category": self.spec.name, "category_doc": category_to_dict(self.spec),
                                       "slots": "merge", "resolution": self.doc["resolution"]})
        record, arrays = prepare_source(ShapeSource(path.stem, "path", path=str(path)), cfg)
        return self.encode_arrays([{**arrays, **shape_structure(record, self.spec)}])[0]

    def encode_arrays(self, shapes) -> torch.Tensor:
        """SP-VAE latent means ``(N, 128)`` of prepared shapes: mappings with ``features`` (P, V, 9) in their
        own units, ``part_labels``, ``slots`` and ``structure``, as :meth:`Dataset.arrays
        <sdm_core.datasets.Dataset.arrays>` returns them (no registration is run again). Parts are encoded
        in one PartVAE pass per label."""
        return self.posterior_of_arrays(shapes)[0]

    def posterior_of_arrays(self, shapes) -> tuple[torch.Tensor, torch.Tensor]:
        """The SP-VAE posterior of prepared shapes (as :meth:`encode_arrays` takes them): means and
        log-variances ``(N, 128)`` on the CPU."""
        mu, logvar, _, _ = self._encode_arrays(shapes)
        return mu, logvar

    def _encode_arrays(self, shapes) -> tuple[torch.Tensor, torch.Tensor, np.ndarray, np.ndarray]:
        """:meth:`posterior_of_arrays` and the parts' PartVAE latent means ``(N, n_slots, d)`` with the mask of
        the slots that hold a part ``(N, n_slots)``."""
        from .separate import spvae_inputs

        shapes = list(shapes)
        n = self.spec.n_slots
        latent = self.partvaes[next(iter(self.partvaes))].config.latent
        latents = np.zeros((len(shapes), n, latent), dtype=np.float32)
        filled = np.zeros((len(shapes), n), dtype=bool)
        rows = {}
        for b, arrays in enumerate(shapes):
            for feats, label, slot in zip(arrays["features"], arrays["part_labels"], arrays["slots"]):
                if str(label) in self.partvaes and slot >= 0:
                    rows.setdefault(str(label), []).append((b, int(slot), feats))
        for label, items in rows.items():
            x = normalize_features(np.stack([f for _, _, f in items]), self.minimum[label], self.maximum[label])
            with torch.no_grad():
                mu, _ = self.partvaes[label].encode(to_model(x, self.partvaes[label]))
            for (b, slot, _), m in zip(items, to_numpy(mu)):
                latents[b, slot] = m
                filled[b, slot] = True
        structure = np.stack([np.asarray(a["structure"], dtype=np.float32) for a in shapes])
        with torch.no_grad():
            mu, logvar = self.spvae.encode(to_model(spvae_inputs(structure, latents), self.spvae))
        # on the CPU, wherever the networks are
        return torch.as_tensor(to_numpy(mu)), torch.as_tensor(to_numpy(logvar)), latents, filled

    def write_posterior(self, dataset) -> Path:
        """Encode the training shapes of `dataset` (the data the model was trained on) and write their
        SP-VAE posterior to ``posterior.npz`` in the model directory, atomically; ``sdm train`` does this
        itself, so only model directories written before it need the call."""
        from ..io._atomic import atomic_write_bytes

        ids = list(dataset.train.ids)
        if not ids:
            raise InvalidInputError(f"dataset {str(dataset.path)!r} has no training shapes to take the posterior of; "
                                    "give the dataset the model was trained on")
        self._check_slots(dataset)
        mu, logvar, latents, filled = [], [], [], []
        for lo in range(0, len(ids), DECODE_BATCH):
            for got, into in zip(self._encode_arrays([dataset.arrays(i) for i in ids[lo:lo + DECODE_BATCH]]),
                                 (mu, logvar, latents, filled)):
                into.append(np.asarray(got))
        buffer = io.BytesIO()
        # the parts' PartVAE latents: the moments generated part latents are calibrated to (latent_calibration)
        np.savez(buffer, ids=np.asarray(ids, dtype=str), mu=np.concatenate(mu), logvar=np.concatenate(logvar),
                 part_latents=np.concatenate(latents), part_filled=np.concatenate(filled))
        atomic_write_bytes(self.path / POSTERIOR_FILE, buffer.getvalue())
        for key in ("_posterior", "_calibration"):
            self.__dict__.pop(key, None)
        return self.path / POSTERIOR_FILE

    def _check_slots(self, dataset) -> None:
        """The dataset the model was trained on has the model's slots (what the training data writers check)."""
        if list(dataset.slots) != list(self.doc["slots"]):
            raise InvalidInputError(f"dataset {str(dataset.path)!r} has slots {list(dataset.slots)}, the model "
                                    f"{list(self.doc['slots'])}; give the dataset the model was trained on")

    def write_support_depths(self, dataset) -> Path:
        """Learn the depth ranges of the support edges from the training shapes of `dataset` (the data the
        model was trained on; :func:`training_support_depths`) and write them into ``model.json``,
        atomically. ``sdm train`` does this itself, so only model directories written before it need the
        call; until then generated shapes are refined without depth ranges."""
        from ..io._atomic import atomic_write_text
        from ..support.depth import depths_to_json

        self._check_slots(dataset)
        self.support_depths = training_support_depths(dataset)
        self.doc = {**self.doc, "support_depths": depths_to_json(self.support_depths)}
        atomic_write_text(self.path / "model.json", json.dumps(self.doc, indent=1, default=list))
        return self.path / "model.json"

    def training_posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """Means and log-variances ``(N, latent)`` of the training shapes' SP-VAE posterior, as
        :meth:`write_posterior` stored them."""
        if "_posterior" not in self.__dict__:
            path = self.path / POSTERIOR_FILE
            if not path.is_file():
                raise CheckpointError(f"model {str(self.path)!r} has no {POSTERIOR_FILE} (written by `sdm train` "
                                      "since the posterior sampler exists); write it with "
                                      "`SDMNet.load(model).write_posterior(load(data))`, or use sampler='prior'")
            try:
                with np.load(path) as data:
                    mu, logvar = np.asarray(data["mu"], np.float32), np.asarray(data["logvar"], np.float32)
            except (OSError, ValueError, KeyError) as err:
                raise CheckpointError(f"{path} is damaged ({type(err).__name__}: {err}); write it again with "
                                      "`SDMNet.write_posterior`") from None
            if mu.ndim != 2 or mu.shape != logvar.shape or mu.shape[1] != self.latent_dim or not len(mu) \
                    or not (np.isfinite(mu).all() and np.isfinite(logvar).all()):
                raise CheckpointError(f"{path} holds means {mu.shape} and log-variances {logvar.shape}; the model "
                                      f"needs (N >= 1, {self.latent_dim}) finite arrays: write it again with "
                                      "`SDMNet.write_posterior`")
            self.__dict__["_posterior"] = (mu, logvar)
        return self.__dict__["_posterior"]

    def sample_latents(self, n: int, *, seed: int = 0, sampler: str = "prior") -> torch.Tensor:
        """`n` SP-VAE latents drawn with `seed`: ``prior``, N(0, I) as the paper samples; ``posterior``, the
        training shapes' aggregate posterior (a training shape drawn uniformly, then its latent from its
        posterior N(mu, sigma^2)), which is what the SP-VAE's decoder was trained on. The same seed gives
        both samplers the same normal draws."""
        from .._validation import check_int

        n = check_int(n, "n", minimum=0)
        if sampler not in SAMPLERS:
            raise InvalidInputError(f"sampler must be one of {', '.join(SAMPLERS)}; got {sampler!r}")
        generator = torch.Generator().manual_seed(seed)
        eps = torch.randn(n, self.latent_dim, generator=generator)
        if sampler == "prior":
            return eps
        mu, logvar = (torch.as_tensor(a) for a in self.training_posterior())
        pick = torch.randint(len(mu), (n,), generator=generator)
        return mu[pick] + torch.exp(0.5 * logvar[pick]) * eps

    def latent_calibration(self, sampler: str = "prior") -> dict:
        """Per label ``(scale, offset)``, ``(d,)`` arrays: ``latent * scale + offset`` maps the PartVAE latents
        the SP-VAE decodes from `sampler`'s draws onto the training parts' per-dimension mean and standard
        deviation (:mod:`sdm_core.nets.calibration` says why). The decoded moments are those of
        :data:`~sdm_core.nets.calibration.CALIBRATION_DRAWS` draws of `sampler` (a fixed seed), in the slots
        whose existence number exceeds 0.5 (decode's default threshold). Empty for a model whose
        ``posterior.npz`` predates the stored part latents (:meth:`write_posterior` adds them). Cached."""
        from .calibration import CALIBRATION_DRAWS, CALIBRATION_SEED, calibration_table, training_part_latents

        if sampler not in SAMPLERS:
            raise InvalidInputError(f"sampler must be one of {', '.join(SAMPLERS)}; got {sampler!r}")
        cache = self.__dict__.setdefault("_calibration", {})
        if sampler not in cache:
            path = self.path / POSTERIOR_FILE
            trained = training_part_latents(path, self.spec.slots)
            blocks = self._blocks()
            width = blocks.latent.stop - blocks.latent.start
            if any(parts.shape[1] != width for parts in trained.values()):
                got = sorted({parts.shape[1] for parts in trained.values()})
                raise CheckpointError(f"{path} holds part latents of width {got}; the model's PartVAEs have {width}: "
                                      "write it again with `SDMNet.write_posterior`")
            table = {}
            if trained:
                z = self.sample_latents(CALIBRATION_DRAWS, seed=CALIBRATION_SEED, sampler=sampler)
                with torch.no_grad():
                    reps = to_numpy(self.spvae.decode(to_model(z, self.spvae))).reshape(len(z), self.spec.n_slots, -1)
                table = calibration_table(trained, reps, reps[:, :, blocks.existence] > 0.5, self.spec.slots,
                                          blocks.latent)
            cache[sampler] = table
        return cache[sampler]

    def calibrate_vectors(self, reps, *, sampler: str = "prior") -> np.ndarray:
        """A copy of representation vectors ``(B, n_slots, width)`` decoded from `sampler`'s draws with each
        slot's PartVAE latent mapped by its label's :meth:`latent_calibration` (the structure numbers are
        left as they are)."""
        out = self._vectors(reps, copy=True)
        latent = self._blocks().latent
        table = self.latent_calibration(sampler)
        for s, (label, _) in enumerate(self.spec.slots):
            if label in table:
                scale, offset = table[label]
                out[:, s, latent] = out[:, s, latent] * scale + offset
        return out

    def _vectors(self, reps, *, copy: bool = False) -> np.ndarray:
        """`reps` as float32 representation vectors ``(B, n_slots, width)`` of this model (a copy with `copy`),
        else an InvalidInputError naming the shape it needs."""
        n = self.spec.n_slots
        width = self.spvae.config.input_dim // n  # the structure numbers + the PartVAE latent
        out = np.array(reps, dtype=np.float32) if copy else np.asarray(reps, dtype=np.float32)
        if out.ndim != 3 or out.shape[1:] != (n, width):
            raise InvalidInputError(f"representation vectors must have shape (B, {n}, {width}); got {out.shape}")
        return out

    def _blocks(self):
        """The :class:`~sdm_core.support.representation.VectorBlocks` of this model's representation vectors."""
        from ..support import vector_blocks

        n = self.spec.n_slots
        return vector_blocks(n, self.spvae.config.input_dim // n - vector_blocks(n).structure_width)

    def reconstruct(self, source, *, refine: bool = True) -> GeneratedShape:
        """Encode a shape and decode it again (the network's reconstruction of it)."""
        return self.decode(self.encode(source)[None], refine=refine)[0]

    def generate(self, n: int, *, seed: int = 0, refine: bool = True, sampler: str = "prior",
                 depths: bool = True, calibrate: bool = True) -> list[GeneratedShape]:
        """`n` shapes from latents drawn with `seed` by `sampler` (:meth:`sample_latents`); `depths` as
        in :meth:`decode_vectors`. With `calibrate` (the default) the decoded part latents are mapped onto
        the training parts' moments (:meth:`latent_calibration`); ``calibrate=False`` decodes the draws as
        the paper does."""
        return self.decode(self.sample_latents(n, seed=seed, sampler=sampler), refine=refine, depths=depths,
                           calibration=sampler if calibrate else None)

    def interpolate(self, z_a, z_b, steps: int, *, refine: bool = True, depths: bool = True) -> list[GeneratedShape]:
        """Shapes along the straight line between two latents (both ends included)."""
        a, b = torch.as_tensor(z_a, dtype=torch.float32), torch.as_tensor(z_b, dtype=torch.float32)
        t = torch.linspace(0.0, 1.0, steps)[:, None]
        return self.decode((1 - t) * a + t * b, refine=refine, depths=depths)

    def decode(self, z, *, refine: bool = True, threshold: float = 0.5, formulation: str = "contact",
               valid: bool = True, depths: bool = True, calibration: str | None = None) -> list[GeneratedShape]:
        """Shapes from SP-VAE latents ``(B, 128)``; `formulation` is the refinement's (docs/refinement.md);
        `valid` decodes the most probable structure the category's rules allow
        (:mod:`sdm_core.support.validity`) instead of thresholding every flag on its own; `depths` keeps
        the support edges within the training shapes' depths (:meth:`decode_vectors`). `calibration`, the
        sampler `z` was drawn by, maps the decoded part latents by :meth:`latent_calibration` (what
        :meth:`generate` does); by default `z` is decoded as it is (an encoded shape comes back as itself)."""
        if calibration is not None and calibration not in SAMPLERS:
            raise InvalidInputError(f"calibration must be None or a sampler ({', '.join(SAMPLERS)}), the one the "
                                    f"latents were drawn by; got {calibration!r}")
        z = torch.as_tensor(z, dtype=torch.float32)
        with torch.no_grad():
            reps = to_numpy(self.spvae.decode(to_model(z, self.spvae))).reshape(len(z), self.spec.n_slots, -1)
        if calibration is not None:
            reps = self.calibrate_vectors(reps, sampler=calibration)
        return self.decode_vectors(reps, refine=refine, threshold=threshold, formulation=formulation, valid=valid,
                                   depths=depths)

    def decode_vectors(self, reps, *, refine: bool = True, threshold: float = 0.5,
                       formulation: str = "contact", valid: bool = True, depths: bool = True) -> list[GeneratedShape]:
        """Shapes from representation vectors ``(B, n_slots, 2n + 9 + 64)`` (what the SP-VAE decodes; a
        pipeline with its own structure generator can hand them in directly).

        With `depths` (the default) and the ``contact`` formulation, each decoded support edge gets the
        range of depths its kind of edge has in the training shapes (:attr:`support_depths`,
        ``Support.depth``) for its refinement: a part decoded reaching through its supporter is refined
        back to the depth the data shows (``paper`` keeps the paper's own band). A layout the ranges make
        infeasible, or whose refinement under them collapses a part to zero size (no training part has
        that), is refined without them when that refines it (its ``message`` says so). The shape's
        ``layout`` does not keep the ranges (they are generation's prior: an edit refines it freely);
        its ``refinement.layout`` does."""
        reps = self._vectors(reps)
        if len(reps) > DECODE_BATCH:  # bounded memory: at 19.2K one shape's part vertices are about 2.5 MB
            return [shape for start in range(0, len(reps), DECODE_BATCH)
                    for shape in self.decode_vectors(reps[start:start + DECODE_BATCH], refine=refine,
                                                     threshold=threshold, formulation=formulation, valid=valid,
                                                     depths=depths)]
        return decode_shapes(self, reps, self._blocks(), refine=refine, threshold=threshold, formulation=formulation,
                             valid=valid, depths=depths)
