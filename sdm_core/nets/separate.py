"""Separate training (the paper's default): one PartVAE per part type, then the SP-VAE on their latents.

The SP-VAE's input for a shape is, slot by slot, the representation vector ``[existence, supports,
supported-by, center, symmetry flag, plane, PartVAE latent mean]`` (``2n + 9 + 64`` numbers; zeros for an
empty slot), flattened. A model directory holds::

    model.json           {"format": "sdm-model", "version": 1, labels, slots, resolution, configurations}
    normalization.npz    the dataset's per-label feature statistics (the model is self-contained)
    partvae_<label>.pt   one checkpoint per part type
    spvae.pt             the SP-VAE checkpoint
    posterior.npz        the training shapes' SP-VAE posterior means and log-variances (``ids``, ``mu``,
                         ``logvar``): what ``generate(sampler="posterior")`` draws from

Re-running with ``resume=True`` continues every unfinished checkpoint and skips finished ones.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import asdict
from os import PathLike
from pathlib import Path

import numpy as np
import torch

from ..exceptions import InvalidInputError
from ..io._atomic import atomic_write_text
from . import distributed
from .device import to_model, to_numpy
from .partvae import PartVAE, PartVAEConfig
from .spvae import SPVAE, SPVAEConfig
from .training import TrainConfig, check_model_config, load_checkpoint, train_vae

__all__ = ["SHARING", "partvae_groups", "spvae_inputs", "train_separate", "write_model"]

MODEL_FORMAT_VERSION = 1


def spvae_inputs(structure: np.ndarray, latents: np.ndarray) -> np.ndarray:
    """(N, n_slots * (2n + 9 + d)) SP-VAE inputs from structure (N, n_slots, 2n + 9) and latents
    (N, n_slots, d) (zeros where a slot is empty)."""
    return np.concatenate([structure, latents], axis=2).reshape(len(structure), -1).astype(np.float32)


SHARING = ("partners", "labels", "all")
"""How the PartVAEs are grouped: ``partners`` (default) one network per part type, a label and its
symmetric partner (``arm_left`` / ``arm_right``) being one type; ``labels`` one per label; ``all`` one
for every label (the paper's ablation)."""


def _finished(path: Path, steps: int) -> bool:
    """Whether the checkpoint at `path` has trained `steps` steps (read by rank 0, told to all ranks)."""
    return distributed.on_main(lambda: path.exists() and int(load_checkpoint(path)["step"]) >= steps)


def partvae_groups(labels, spec, sharing: str = "partners") -> list[tuple[str, list[str]]]:
    """``(key, labels)`` of each PartVAE to train: the network ``partvae_<key>.pt`` learns the parts of
    its labels together (each label's features normalized by its own statistics).

    Under ``partners`` a label and its partner in `spec` (a :class:`~sdm_core.structures.CategorySpec`)
    share a network keyed ``"<a>+<b>"``: the paper trains one PartVAE per part *type*, and the two arms
    of a chair are one type seen from two sides (left and right parts are mirror images; their
    normalized features are not mirrored into one frame, so the network learns both sides). Sharing
    doubles each network's data and halves the arms' and legs' training (10 chair PartVAEs become 7)."""
    if sharing not in SHARING:
        raise InvalidInputError(f"`sharing` must be one of {', '.join(SHARING)}; got {sharing!r}")
    labels = sorted(labels)
    if sharing == "all":
        return [("shared", labels)]
    if sharing == "labels":
        return [(label, [label]) for label in labels]
    groups, seen = [], set()
    for label in labels:
        if label in seen:
            continue
        partner = spec.partner(label) if spec is not None else None
        members = sorted({label, partner}) if partner in labels else [label]
        seen.update(members)
        groups.append(("+".join(members), members))
    return groups


def network_configs(n_vertices: int, partvae=None, spvae=None) -> tuple[PartVAEConfig, dict]:
    """The PartVAE config (defaults with `partvae`'s fields over them) and the SP-VAE fields to apply once
    its input size is known; sizes that follow from the data (``n_vertices``, ``input_dim``) may not be set.
    Every value is checked by the config classes."""
    for given, derived, name in ((partvae, {"n_vertices"}, "partvae"),
                                 (spvae, {"input_dim", "slots", "structure_width"}, "spvae")):
        if given is None:
            continue
        if not isinstance(given, dict):
            raise InvalidInputError(f"`{name}` must be a dict of {name.replace('vae', 'VAE').replace('sp', 'SP')}Config "
                                    f"fields; got {type(given).__name__}")
        taken = sorted(derived & set(given))
        if taken:
            raise InvalidInputError(f"`{name}.{taken[0]}` follows from the data and cannot be set; leave it out")
        known = {f.name for f in dataclasses.fields(PartVAEConfig if name == "partvae" else SPVAEConfig)}
        unknown = sorted(set(given) - known)
        if unknown:
            raise InvalidInputError(f"`{name}` has no field {unknown[0]!r}; its fields are {sorted(known - derived)}")
    return dataclasses.replace(PartVAEConfig(n_vertices=n_vertices), **(partvae or {})), dict(spvae or {})


def _train_partvae(features: np.ndarray, steps: int, config: TrainConfig, path: str, resolution: str, *,
                   resume: bool, progress: bool, desc: str, threads: int | None = None,
                   model_config: PartVAEConfig | None = None) -> None:
    """Train one PartVAE to its checkpoint `path` (in this process, or in a worker: `threads` set)."""
    from ..geometry import get_template

    if threads is not None:
        torch.set_num_threads(threads)
    tpl = get_template(resolution)
    torch.manual_seed(config.seed)  # the same initial weights in any process
    vae = PartVAE(model_config or PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors)
    train_vae(vae, torch.as_tensor(features), steps, config, checkpoint=path, resume=resume, progress=progress,
              desc=desc, lr=config.partvae_lr)


def _train_partvaes(jobs: list, config: TrainConfig, resolution: str, *, resume: bool, progress: bool,
                    workers: int, model_config: PartVAEConfig | None = None) -> None:
    """Train the PartVAEs of `jobs` (``(key, features, steps, path)``), `workers` at a time.

    At batches of 16 a PartVAE step gains nothing from a second thread (65 ms on one or two cores at
    4.8K), so on two cores two networks trained side by side, one thread each, finish sooner than one
    after the other (``benchmarks/RESULTS.md``, "Training throughput")."""
    if workers <= 1 or len(jobs) <= 1:
        for key, features, steps, path in jobs:
            _train_partvae(features, steps, config, str(path), resolution, resume=resume, progress=progress,
                           desc=f"PartVAE {key}", model_config=model_config)
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from .._extras import require

    tqdm = require("tqdm.auto").tqdm
    threads = max(1, (torch.get_num_threads() or 1) // workers)
    bar = tqdm(total=len(jobs), desc=f"PartVAEs ({min(workers, len(jobs))} at a time)", disable=not progress)
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn")) as pool:
        pending = {pool.submit(_train_partvae, features, steps, config, str(path), resolution, resume=resume,
                               progress=False, desc=f"PartVAE {key}", threads=threads, model_config=model_config): key
                   for key, features, steps, path in jobs}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    key = pending.pop(future)
                    future.result()  # a worker's error (divergence, a full disk) is raised here, by name
                    bar.update(1)
                    bar.set_postfix(done=key)
        except BaseException:
            for future in pending:
                future.cancel()
            raise
        finally:
            bar.close()


def train_separate(dataset, out_dir: str | PathLike, config: TrainConfig, *, resume: bool = False,
                   progress: bool = False, sharing: str = "partners", workers: int = 1, partvae: dict | None = None,
                   spvae: dict | None = None) -> Path:
    """Train every PartVAE of `dataset` (a :class:`~sdm_core.datasets.Dataset`), then the SP-VAE.

    Parameters
    ----------
    sharing : {"partners", "labels", "all"}
        How labels share PartVAEs (:func:`partvae_groups`). ``"all"`` is the ablation "one PartVAE for
        all part types": one network trained on every label's parts for ``partvae_steps`` times the
        number of labels (the same total budget), written as ``partvae_shared.pt``. Other groups train
        ``partvae_steps``. ``model.json`` names each label's file (``partvae_files``).
    workers : int
        PartVAEs trained at the same time, each in its own process with a share of the threads (the
        results equal a one-process run up to float rounding). The SP-VAE trains afterwards here.
    partvae, spvae : dict, optional
        Network sizes and loss weights over the defaults: :class:`PartVAEConfig` fields (``channels``,
        ``latent``, ``recon_weight``, ``kl_weight``, ``l2_weight``, ``recon_reduction``) and
        :class:`SPVAEConfig` fields (``hidden``, ``latent``, ``slope``, the weights, the reduction). Saved in
        ``model.json`` (what :meth:`SDMNet.load` builds the networks from); a resumed run must ask for the
        sizes its checkpoints have.

    Returns the model directory.
    """
    from ..geometry import get_template

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"`workers` must be an integer >= 1; got {workers!r}")
    if workers > 1 and distributed.world_size() > 1:
        raise InvalidInputError(f"`workers` ({workers}) must be 1 on {distributed.world_size()} ranks: the ranks "
                                "already share every PartVAE's batches (use one or the other)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    train = dataset.train
    if len(train) == 0:
        raise InvalidInputError(f"dataset {str(dataset.path)!r} has no training shapes; prepare more shapes")
    resolution = dataset.manifest["resolution"]
    tpl = get_template(resolution)
    n_slots = len(dataset.slots)
    cfg, sp_fields = network_configs(tpl.n_vertices, partvae, spvae)
    latents = np.zeros((len(train), n_slots, cfg.latent), dtype=np.float32)
    groups = partvae_groups(train.features, dataset.spec, sharing)
    jobs = []
    for key, members in groups:
        steps = config.partvae_steps * (len(members) if sharing == "all" else 1)
        path = out / f"partvae_{key}.pt"
        if not (resume and _finished(path, steps)):
            jobs.append((key, np.concatenate([train.features[label] for label in members]), steps, path))
    _train_partvaes(jobs, config, resolution, resume=resume, progress=progress, workers=workers, model_config=cfg)
    part_configs, files = {}, {}
    for key, members in groups:
        vae = PartVAE(cfg, tpl.neighbors)
        path = out / f"partvae_{key}.pt"
        state = distributed.on_main(load_checkpoint, path)
        check_model_config(path, state, cfg)
        vae.load_state_dict(state["model"])
        vae.to(distributed.rank_device(config.device)).eval()  # the latents are encoded where the networks train
        for label in members:
            with torch.no_grad():  # on the network's device, back to numpy from it
                mu, _ = vae.encode(to_model(train.features[label], vae))
            owners = train.owners[label]
            latents[owners[:, 0], owners[:, 1]] = to_numpy(mu)
            part_configs[label] = asdict(cfg)
            files[label] = path.name
    inputs = torch.as_tensor(spvae_inputs(train.structure, latents))
    sp_cfg = dataclasses.replace(SPVAEConfig(input_dim=inputs.shape[1], slots=n_slots,
                                             structure_width=train.structure.shape[2]), **sp_fields)
    torch.manual_seed(config.seed)
    spvae = SPVAE(sp_cfg)
    sp_path = out / "spvae.pt"
    if resume and _finished(sp_path, config.spvae_steps):  # trained already: with this run's settings?
        check_model_config(sp_path, distributed.on_main(load_checkpoint, sp_path), sp_cfg)
    else:
        train_vae(spvae, inputs, config.spvae_steps, config, checkpoint=sp_path, resume=resume, progress=progress,
                  desc="SP-VAE")
    return distributed.on_main(write_model, out, dataset, config, "separate", part_configs, sp_cfg,
                               extra={"partvae_files": files, "partvae_sharing": sharing})


def write_model(out: Path, dataset, config: TrainConfig, mode: str, part_configs: dict, sp_cfg: SPVAEConfig, *,
                extra: dict | None = None) -> Path:
    """Write ``normalization.npz``, ``posterior.npz`` (the training shapes' SP-VAE posterior) and
    ``model.json`` (last, so a model directory with it is complete; it holds the depth ranges of the
    training shapes' support edges, ``support_depths``).
    On several ranks, rank 0 calls it (:func:`~sdm_core.nets.distributed.on_main`)."""
    shutil.copyfile(dataset.path / "normalization.npz", out / "normalization.npz")
    doc = {"format": "sdm-model", "version": MODEL_FORMAT_VERSION, "mode": mode,
           "category": dataset.manifest["category"], "category_spec": dataset.manifest.get("category_spec"),
           "labels": dataset.labels, "slots": dataset.slots,
           "resolution": dataset.manifest["resolution"], "dataset": str(dataset.path),
           "train_config": asdict(config), "partvae_configs": part_configs, "spvae_config": asdict(sp_cfg),
           "prepare_config": dataset.manifest.get("config"), "train_shapes": list(dataset.train.ids),
           **(extra or {})}
    from ..support.depth import depths_to_json
    from .model import SDMNet, training_support_depths

    doc["support_depths"] = depths_to_json(training_support_depths(dataset))
    # the training shapes' SP-VAE posterior, what sampler="posterior" draws from (before model.json: a
    # model directory with model.json is complete)
    text = json.dumps(doc, indent=1, default=list)
    SDMNet.from_document(out, json.loads(text)).write_posterior(dataset)
    atomic_write_text(out / "model.json", text)
    return out
