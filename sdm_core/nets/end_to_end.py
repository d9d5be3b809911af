"""End-to-end training: every PartVAE and the SP-VAE optimized together (the paper's ablation).

The paper ("Separate vs. end-to-end training") trains the two levels separately by default and compares
against "optimizing both PartVAEs and SP-VAE simultaneously". Here one step of the joint model, on a
batch of shapes, is:

1. every existing part of the batch goes through its PartVAE (reparametrized): the part-level loss
   ``recon + KL + L2`` of each PartVAE, as in separate training;
2. the parts' latent means, with their gradients, fill the latent fields of the shapes' representation
   vectors, which go through the SP-VAE: its loss ``lambda1 MSE + lambda2 KL + L2`` (the MSE target is
   the representation vector without gradients, so the encoders are moved only by what they encode);
3. the latent fields the SP-VAE decodes go through the PartVAE decoders and are compared with the
   parts' features (the ``chain`` term): geometry reconstructed through both levels.

``total = spvae total + part_weight * mean over labels of the PartVAE totals + chain_weight * chain error``
(squared errors reduced as the networks' ``recon_reduction`` says).
The steps are :attr:`TrainConfig.end_to_end_steps`; the joint checkpoint ``end_to_end.pt`` resumes
exactly like the separate ones (its rows are shape indices drawn by :func:`train_vae`). At the end the
sub-networks are written as the same ``partvae_<label>.pt`` and ``spvae.pt`` as separate training, so
:class:`~sdm_core.nets.model.SDMNet` loads either.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from os import PathLike
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..exceptions import InvalidInputError
from . import distributed
from .partvae import PartVAE
from .spvae import SPVAE, SPVAEConfig, kl_divergence, squared_error
from .training import TrainConfig, check_model_config, load_checkpoint, save_checkpoint, train_vae

__all__ = ["EndToEndConfig", "JointSDMNet", "train_end_to_end"]


@dataclass(frozen=True)
class EndToEndConfig:
    """Weights of the joint loss (saved with the checkpoint)."""

    part_weight: float = 1.0
    chain_weight: float = 1.0

    def __post_init__(self):
        from .._validation import check_nonnegative

        for name in ("part_weight", "chain_weight"):
            object.__setattr__(self, name, check_nonnegative(getattr(self, name), f"EndToEndConfig.{name}"))


class JointSDMNet(nn.Module):
    """The PartVAEs and the SP-VAE as one module whose ``loss`` takes a batch of shape indices.

    Parameters
    ----------
    config : EndToEndConfig
    partvaes : dict of label -> PartVAE
    spvae : SPVAE
    slot_labels : sequence of str
        The label of each slot.
    structure : (N, n_slots, 2 n_slots + 9) array
        The training shapes' representation vectors without latents.
    features : dict of label -> (M, V, 9) array
        Normalized part features.
    owners : dict of label -> (M, 2) int array
        ``(shape index, slot)`` of each feature row.
    """

    def __init__(self, config: EndToEndConfig, partvaes: dict, spvae: SPVAE, slot_labels, structure, features,
                 owners):
        super().__init__()
        self.config = config
        self.partvaes = nn.ModuleDict(partvaes)
        self.spvae = spvae
        self.structure = torch.as_tensor(np.asarray(structure, dtype=np.float32))
        n, n_slots = len(self.structure), self.structure.shape[1]
        self.features = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in features.items()}
        self.rows = torch.full((n, n_slots), -1, dtype=torch.long)  # feature row of (shape, slot), -1: empty
        for own in owners.values():
            own = torch.as_tensor(np.asarray(own), dtype=torch.long)
            self.rows[own[:, 0], own[:, 1]] = torch.arange(len(own))
        self.slots = {label: torch.tensor([s for s, lab in enumerate(slot_labels) if lab == label])
                      for label in self.partvaes}
        self.latent = next(iter(self.partvaes.values())).config.latent

    def loss(self, index: torch.Tensor, *, sample: bool = True, generator: torch.Generator | None = None,
             shard: tuple[int, int] | None = None) -> dict:
        """The joint terms of the shapes `index`; ``shard=(lo, hi)``: of ``index[lo:hi]`` only, with the noise
        one process would draw for them (the parts of a shard are contiguous in the batch's part order)."""
        device = next(self.parameters()).device
        index = index.long().cpu()
        n_batch = len(index)
        lo, hi = shard if shard is not None else (0, n_batch)
        rows = self.rows[index]
        struct = self.structure[index[lo:hi]].to(device)
        batch, n_slots, width = struct.shape
        latents = torch.zeros(batch, n_slots, self.latent, device=device)
        parts, part_totals, shares = [], [], []
        labels = 0  # labels with parts anywhere in the batch (every rank sees the whole batch's index)
        for label, vae in self.partvaes.items():
            sub = rows[:, self.slots[label]]
            b, k = (sub >= 0).nonzero(as_tuple=True)  # row-major: the shard's parts are b in [lo, hi)
            if not len(b):
                continue
            labels += 1
            p_lo, p_hi = int((b < lo).sum()), int((b < hi).sum())
            x_all = self.features[label][sub[b, k]]
            if p_hi > p_lo:
                terms = vae.loss(x_all.to(device), sample=sample, generator=generator, shard=(p_lo, p_hi))
                part_totals.append(terms["total"])
                shares.append((p_hi - p_lo) / len(b))
            elif sample and generator is not None:  # no part here: the noise the others draw, drawn alike
                torch.randn((len(b), self.latent), generator=generator)
            if p_hi == p_lo:
                continue
            x, b, k = x_all[p_lo:p_hi].to(device), b[p_lo:p_hi] - lo, k[p_lo:p_hi]
            mu, _ = vae.encode(x)
            slot = self.slots[label][k]
            latents = latents.index_put((b.to(device), slot.to(device)), mu)
            parts.append((vae, b, slot, x))
        inputs = torch.cat([struct, latents], dim=2).reshape(batch, -1)
        recon, mu, logvar = self.spvae(inputs, sample=sample, generator=generator, within=(n_batch, lo))
        sp = self.spvae.config
        target = inputs.detach()
        terms = {"recon": self.spvae.reconstruction_error(recon, target),
                 "mse": nn.functional.mse_loss(recon, target).detach(), "kl": kl_divergence(mu, logvar),
                 "l2": sum(p.pow(2).sum() for n, p in self.spvae.named_parameters() if n.endswith("weight"))}
        decoded = recon.view(batch, n_slots, -1)[:, :, width:]
        chain = [squared_error(vae.decode(decoded[b.to(device), slot.to(device)]), x, vae.config.recon_reduction)
                 for vae, b, slot, x in parts]
        zero = torch.zeros((), device=device)
        if shard is None:  # the mean over the labels of each label's mean over its parts
            terms["part"] = torch.stack(part_totals).mean() if part_totals else zero
            terms["chain"] = torch.stack(chain).mean() if chain else zero
        else:
            # this shard's part of those means: each label's term weighted by the share of its parts
            # here, over every label of the batch; divided by the shard's share of the shapes, by which
            # training weights every term of a rank (training.train_vae), so that the ranks' weighted
            # sum is the whole batch's term, uneven shares included
            scale = n_batch / ((hi - lo) * labels) if labels else 0.0
            weights = torch.tensor(shares, device=device) * scale
            terms["part"] = (torch.stack(part_totals) * weights).sum() if part_totals else zero
            terms["chain"] = (torch.stack(chain) * weights).sum() if chain else zero
        c = self.config
        terms["total"] = (sp.recon_weight * terms["recon"] + sp.kl_weight * terms["kl"] + sp.l2_weight * terms["l2"]
                          + c.part_weight * terms["part"] + c.chain_weight * terms["chain"])
        return terms


def train_end_to_end(dataset, out_dir: str | PathLike, config: TrainConfig, *, joint: EndToEndConfig | None = None,
                     resume: bool = False, progress: bool = False, partvae: dict | None = None,
                     spvae: dict | None = None) -> Path:
    """Train the PartVAEs and the SP-VAE of `dataset` jointly from scratch; returns the model directory.
    `partvae` and `spvae` set network sizes and loss weights as in :func:`~sdm_core.nets.separate.train_separate`."""
    from ..geometry import get_template
    from .separate import network_configs

    joint = joint or EndToEndConfig()
    out = Path(out_dir)
    train = dataset.train
    if len(train) == 0:
        raise InvalidInputError(f"dataset {str(dataset.path)!r} has no training shapes; prepare more shapes")
    out.mkdir(parents=True, exist_ok=True)
    tpl = get_template(dataset.manifest["resolution"])
    slot_labels = [label for label, _ in dataset.spec.slots]
    torch.manual_seed(config.seed)
    part_cfg, sp_fields = network_configs(tpl.n_vertices, partvae, spvae)
    partvaes = {label: PartVAE(part_cfg, tpl.neighbors) for label in sorted(train.features)}
    n_slots = len(slot_labels)
    sp_cfg = dataclasses.replace(SPVAEConfig(input_dim=n_slots * (train.structure.shape[2] + part_cfg.latent),
                                             slots=n_slots, structure_width=train.structure.shape[2]), **sp_fields)
    model = JointSDMNet(joint, partvaes, SPVAE(sp_cfg), slot_labels, train.structure, train.features, train.owners)
    path = out / "end_to_end.pt"
    steps = config.end_to_end_steps
    done = distributed.on_main(lambda: load_checkpoint(path) if resume and path.exists() else None)
    if done is not None and int(done["step"]) >= steps:
        written = out / "spvae.pt"  # the finished run's SP-VAE as written: with this run's settings?
        if written.exists():
            check_model_config(written, distributed.on_main(load_checkpoint, written), sp_cfg)
        model.load_state_dict(done["model"])
    else:
        train_vae(model, torch.arange(len(train)), steps, config, checkpoint=path, resume=resume, progress=progress,
                  desc="end-to-end")
    model.eval()
    return distributed.on_main(_write_joint, out, dataset, config, model, joint, part_cfg, sp_cfg, steps)


def _write_joint(out: Path, dataset, config: TrainConfig, model: JointSDMNet, joint: EndToEndConfig, part_cfg,
                 sp_cfg: SPVAEConfig, steps: int) -> Path:
    """The joint model's sub-networks as the checkpoints separate training writes, and ``model.json``."""
    from .separate import write_model

    for label, vae in model.partvaes.items():
        save_checkpoint(out / f"partvae_{label}.pt", {"model": vae.state_dict(), "step": steps, "mode": "end-to-end",
                                             "train_config": asdict(config), "model_config": asdict(vae.config)})
    save_checkpoint(out / "spvae.pt", {"model": model.spvae.state_dict(), "step": steps, "mode": "end-to-end",
                             "train_config": asdict(config), "model_config": asdict(sp_cfg)})
    return write_model(out, dataset, config, "end-to-end", {label: asdict(part_cfg) for label in model.partvaes}, sp_cfg,
                       extra={"end_to_end_config": asdict(joint)})
