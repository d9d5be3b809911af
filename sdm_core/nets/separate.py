"""Separate training (the paper's default): one PartVAE per part type, then the SP-VAE on their latents.

The SP-VAE's input for a shape is, slot by slot, the representation vector ``[existence, supports,
supported-by, center, symmetry flag, plane, PartVAE latent mean]`` (``2n + 9 + 64`` numbers; zeros for an
empty slot), flattened. A model directory holds::

    model.json           {"format": "sdm-model", "version": 1, labels, slots, resolution, configurations}
    normalization.npz    the dataset's per-label feature statistics (the model is self-contained)
    partvae_<label>.pt   one checkpoint per part type
    spvae.pt             the SP-VAE checkpoint

Re-running with ``resume=True`` continues every unfinished checkpoint and skips finished ones.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict
from os import PathLike
from pathlib import Path

import numpy as np
import torch

from ..exceptions import InvalidInputError
from ..io._atomic import atomic_write_text
from .device import to_model, to_numpy
from .partvae import PartVAE, PartVAEConfig
from .spvae import SPVAE, SPVAEConfig
from .training import TrainConfig, load_checkpoint, train_vae

__all__ = ["spvae_inputs", "train_separate", "write_model"]

MODEL_FORMAT_VERSION = 1


def spvae_inputs(structure: np.ndarray, latents: np.ndarray) -> np.ndarray:
    """(N, n_slots * (2n + 9 + d)) SP-VAE inputs from structure (N, n_slots, 2n + 9) and latents
    (N, n_slots, d) (zeros where a slot is empty)."""
    return np.concatenate([structure, latents], axis=2).reshape(len(structure), -1).astype(np.float32)


def _finished(path: Path, steps: int) -> bool:
    return path.exists() and int(load_checkpoint(path)["step"]) >= steps


def train_separate(dataset, out_dir: str | PathLike, config: TrainConfig, *, resume: bool = False,
                   progress: bool = False, shared_partvae: bool = False) -> Path:
    """Train every PartVAE of `dataset` (a :class:`~sdm_core.datasets.Dataset`), then the SP-VAE.

    ``shared_partvae=True`` is the ablation "one PartVAE for all part types": a single network trained
    on the parts of every label together (features still normalized per label) for ``partvae_steps``
    times the number of labels (the same total budget), written once as ``partvae_shared.pt`` and named
    for every label in ``model.json`` (``partvae_files``).

    Returns the model directory.
    """
    from ..geometry import get_template

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    train = dataset.train
    if len(train) == 0:
        raise InvalidInputError(f"dataset {str(dataset.path)!r} has no training shapes; prepare more shapes")
    tpl = get_template(dataset.manifest["resolution"])
    torch.manual_seed(config.seed)
    n_slots = len(dataset.slots)
    latent_dim = PartVAEConfig(n_vertices=tpl.n_vertices).latent
    latents = np.zeros((len(train), n_slots, latent_dim), dtype=np.float32)
    part_configs, files = {}, {}
    labels = sorted(train.features)
    if shared_partvae:
        groups = [("shared", labels, config.partvae_steps * len(labels))]
    else:
        groups = [(label, [label], config.partvae_steps) for label in labels]
    for key, members, steps in groups:
        cfg = PartVAEConfig(n_vertices=tpl.n_vertices)
        torch.manual_seed(config.seed)
        vae = PartVAE(cfg, tpl.neighbors)
        path = out / f"partvae_{key}.pt"
        data = torch.as_tensor(np.concatenate([train.features[label] for label in members]))
        if resume and _finished(path, steps):
            vae.load_state_dict(load_checkpoint(path)["model"])
        else:
            train_vae(vae, data, steps, config, checkpoint=path, resume=resume, progress=progress,
                      desc=f"PartVAE {key}", lr=config.partvae_lr)
        vae.eval()
        for label in members:
            with torch.no_grad():  # on the network's device, back to numpy from it
                mu, _ = vae.encode(to_model(train.features[label], vae))
            owners = train.owners[label]
            latents[owners[:, 0], owners[:, 1]] = to_numpy(mu)
            part_configs[label] = asdict(cfg)
            files[label] = path.name
    inputs = torch.as_tensor(spvae_inputs(train.structure, latents))
    sp_cfg = SPVAEConfig(input_dim=inputs.shape[1])
    torch.manual_seed(config.seed)
    spvae = SPVAE(sp_cfg)
    sp_path = out / "spvae.pt"
    if not (resume and _finished(sp_path, config.spvae_steps)):
        train_vae(spvae, inputs, config.spvae_steps, config, checkpoint=sp_path, resume=resume, progress=progress,
                  desc="SP-VAE")
    return write_model(out, dataset, config, "separate", part_configs, sp_cfg,
                       extra={"partvae_files": files, "shared_partvae": shared_partvae})


def write_model(out: Path, dataset, config: TrainConfig, mode: str, part_configs: dict, sp_cfg: SPVAEConfig, *,
                extra: dict | None = None) -> Path:
    """Write ``normalization.npz`` and ``model.json`` (last, so a model directory with it is complete)."""
    shutil.copyfile(dataset.path / "normalization.npz", out / "normalization.npz")
    doc = {"format": "sdm-model", "version": MODEL_FORMAT_VERSION, "mode": mode,
           "category": dataset.manifest["category"], "category_spec": dataset.manifest.get("category_spec"),
           "labels": dataset.labels, "slots": dataset.slots,
           "resolution": dataset.manifest["resolution"], "dataset": str(dataset.path),
           "train_config": asdict(config), "partvae_configs": part_configs, "spvae_config": asdict(sp_cfg),
           "prepare_config": dataset.manifest.get("config"), "train_shapes": list(dataset.train.ids),
           **(extra or {})}
    atomic_write_text(out / "model.json", json.dumps(doc, indent=1, default=list))
    return out
