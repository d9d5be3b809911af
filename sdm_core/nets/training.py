"""Training one VAE: seeded random batches, Adam with step decay, atomic resumable checkpoints.

The paper ("Training Details"): Adam at a learning rate of 1e-3 decayed by 0.8 every 1000 steps, batches
of 512 drawn at random from the training set, 20,000 iterations per PartVAE and 120,000 for the SP-VAE:
:data:`PAPER`. :data:`DEMO` is a small configuration that runs on a CPU in minutes (about 5 for 30
chairs at 4.8K): batches of 16, 500 PartVAE and 2500 SP-VAE steps, and a PartVAE learning rate of 3e-3
(measured on 30 procedural chairs at 4.8K: after 300 steps a leg's PartVAE reaches a feature MSE of
0.079 at 1e-3, 0.044 at 3e-3, 0.040 at 5e-3 and diverges at 1e-2; 600 steps at 3e-3 with batches of 16
reach 0.021). The SP-VAE keeps the paper's 1e-3: at 3e-3 it diverged.

A checkpoint holds the model and optimizer states, the scheduler, the step, the state of the batch and
noise generator, the configurations and the loss history, and is written to a temporary file and
renamed. Resuming from it continues exactly where the run stopped (same batches, same noise, same
parameters as an uninterrupted run). Checkpoints are read with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import io
import logging
import math
import pickle
import warnings
from dataclasses import asdict, dataclass
from os import PathLike
from pathlib import Path

import torch

from .._extras import require
from ..exceptions import CheckpointError, InvalidInputError, TrainingDivergedError
from ..io._atomic import atomic_write_bytes
from . import distributed
from .spvae import VAEBase

__all__ = ["BENCH", "BENCH_SHAPES", "DEMO", "PAPER", "TrainConfig", "load_checkpoint", "train_vae"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Optimization settings of one VAE (saved with every checkpoint)."""

    name: str = "demo"
    partvae_steps: int = 500
    spvae_steps: int = 2500
    end_to_end_steps: int = 500
    batch_size: int = 16
    lr: float = 1e-3
    partvae_lr: float | None = 3e-3  # the PartVAEs' rate when it differs from `lr` (None: `lr`)
    decay: float = 0.8
    decay_every: int = 1000
    checkpoint_every: int = 100
    seed: int = 0
    device: str = "cpu"
    # largest gradient norm of a step (None: unclipped). Unclipped, the SP-VAE of the real-data tables (27
    # slots, 25 shapes) trained to a loss of 49 by step 800, one step then took it to 2.8e7 and it never
    # recovered (final 6574, KL 1e4); clipped at 100 the same run ends at 27 (benchmarks/RESULTS.md)
    grad_clip: float | None = 100.0

    def __post_init__(self):
        from .._validation import check_int, check_positive, check_real_in

        put = object.__setattr__
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(f"`TrainConfig.name` must be a non-empty string; got {self.name!r}")
        for name in ("partvae_steps", "spvae_steps", "end_to_end_steps", "seed"):
            put(self, name, check_int(getattr(self, name), f"TrainConfig.{name}", minimum=0))
        for name in ("batch_size", "decay_every", "checkpoint_every"):
            put(self, name, check_int(getattr(self, name), f"TrainConfig.{name}", minimum=1))
        put(self, "lr", check_positive(self.lr, "TrainConfig.lr"))
        for name in ("partvae_lr", "grad_clip"):
            if getattr(self, name) is not None:
                put(self, name, check_positive(getattr(self, name), f"TrainConfig.{name}"))
        put(self, "decay", check_real_in(self.decay, "TrainConfig.decay", 0.0, 1.0, closed="right"))
        if not isinstance(self.device, str) or not self.device:
            raise InvalidInputError(f"`TrainConfig.device` must be a device name such as 'cpu' or 'cuda'; got "
                                    f"{self.device!r}")


# the paper gives no count for its end-to-end ablation: the SP-VAE's is used
PAPER = TrainConfig("paper", partvae_steps=20000, spvae_steps=120000, end_to_end_steps=120000, batch_size=512,
                    lr=1e-3, partvae_lr=None, checkpoint_every=1000)
# a checkpoint of a 4.8K PartVAE or of the chair SP-VAE (weights and Adam's moments) is 50 MB and takes 0.13 to
# 0.3 s to write: every 500 steps instead of every 100 saves about 10 s of the demo's six minutes, and an
# interrupted demo loses at most half a minute of training
DEMO = TrainConfig(checkpoint_every=500)
# a longer CPU schedule (benchmarks/generation_quality.py): both categories' data of BENCH_SHAPES shapes
# prepared and trained in about an hour on 2 cores
BENCH = TrainConfig("bench", partvae_steps=1500, spvae_steps=8000, checkpoint_every=500)
BENCH_SHAPES = 120


def save_checkpoint(path: Path, state: dict) -> None:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def _parameter_groups(model) -> tuple[list, bool]:
    """Adam's parameter groups: for a :class:`VAEBase`, its ``l2`` penalty as weight decay on the weights.

    ``l2_weight * sum(w ** 2)`` in the loss has the gradient ``2 * l2_weight * w``, which is exactly what
    Adam's (coupled, not AdamW's) ``weight_decay = 2 * l2_weight`` adds to the gradient before its
    moments; the fused kernel does it in the pass it makes anyway. One difference: gradient clipping
    now sees the gradient without the penalty's share (at most ``2e-5 * |w|``). Returns the groups and
    whether the decay is in the optimizer (the loss is then taken with ``l2_grad=False``)."""
    if not isinstance(model, VAEBase):
        return list(model.parameters()), False
    decayed = {id(p) for p in model.decayed_parameters()}
    weights = [p for p in model.parameters() if id(p) in decayed]
    rest = [p for p in model.parameters() if id(p) not in decayed]
    return [{"params": weights, "weight_decay": 2.0 * model.config.l2_weight},
            {"params": rest, "weight_decay": 0.0}], True


#: config fields a checkpoint may lack because they came later: settings take the value the run was
#: trained with before they existed, fields derived from the data take the asked value
_LATER_FIELDS = {"structure_weight": 1.0, "slots": "asked", "structure_width": "asked"}


def check_model_config(path, state: dict, config) -> None:
    """Refuse (CheckpointError) a checkpoint whose network settings differ from `config`'s, naming both."""
    stored, asked = state.get("model_config"), asdict(config)
    if isinstance(stored, dict):
        stored = {**{k: (asked[k] if how == "asked" else how) for k, how in _LATER_FIELDS.items()
                     if k in asked and k not in stored}, **stored}
    if isinstance(stored, dict) and stored != asked:
        differ = sorted(k for k in set(stored) | set(asked) if stored.get(k) != asked.get(k))
        raise CheckpointError(
            f"checkpoint {str(path)!r} was trained with {', '.join(f'{k}={stored.get(k)!r}' for k in differ)}; this "
            f"run asks for {', '.join(f'{k}={asked.get(k)!r}' for k in differ)}. Resume with the same network "
            "settings, or train into a new folder")


def load_checkpoint(path: str | PathLike) -> dict:
    """A checkpoint's contents (``weights_only=True``); a damaged file raises :class:`CheckpointError`."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError ... on damaged files
        if isinstance(err, pickle.UnpicklingError) or "weights_only" in str(err):
            # torch's own message suggests weights_only=False, i.e. running the file's code: never advised here
            why = "it holds objects other than tensors and numbers, which sdm_core never writes and never runs"
        else:
            why = f"{type(err).__name__}: {str(err).splitlines()[0][:200] if str(err) else 'unreadable'}"
        raise CheckpointError(f"checkpoint {str(path)!r} is damaged or not an sdm_core checkpoint ({why}); delete "
                              "it to train from the start, or restore a copy") from None
    if not isinstance(state, dict) or "model" not in state or "step" not in state:
        raise CheckpointError(f"checkpoint {str(path)!r} is not an sdm_core training checkpoint (no model/step); "
                              "delete it to train from the start")
    return state


def train_vae(model, data: torch.Tensor, steps: int, config: TrainConfig, *, checkpoint: str | PathLike | None = None,
              resume: bool = False, progress: bool = False, desc: str = "train", lr: float | None = None) -> list:
    """Train `model` (an SPVAE or PartVAE) on the rows of `data` for `steps` steps.

    Parameters
    ----------
    model : VAEBase or JointSDMNet
        Anything with ``config`` (a dataclass) and ``loss(batch, generator=)``; the joint model's rows
        are shape indices.
    data : (N, ...) tensor
        Training samples; each step draws ``batch_size`` rows at random (with replacement when N is
        smaller than the batch).
    steps : int
        Total steps of the run (a resumed run continues up to the same total).
    config : TrainConfig
    checkpoint : path, optional
        Written every ``checkpoint_every`` steps and at the end.
    resume : bool
        Continue from `checkpoint` if it exists.
    lr : float, optional
        The starting learning rate (default ``config.lr``).

    Returns
    -------
    list of dict
        Per step: the loss terms as floats.

    Raises
    ------
    TrainingDivergedError
        The loss became NaN or infinite (before the optimizer step, so no non-finite weights are saved).
    """
    tqdm = require("tqdm.auto").tqdm

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise InvalidInputError(f"`steps` must be an integer >= 0; got {steps!r}")
    if len(data) == 0:
        raise InvalidInputError("`data` must hold at least one training sample; got none")
    ranks = distributed.world_size()
    if ranks > 1 and config.batch_size < ranks:
        raise InvalidInputError(f"`TrainConfig.batch_size` ({config.batch_size}) must be at least the number of "
                                f"ranks ({ranks}): each rank computes a share of every batch")
    device = torch.device(distributed.rank_device(config.device))
    model.to(device)
    data = data.to(device)
    groups, decayed = _parameter_groups(model)
    try:  # the fused kernel: 1.6x faster steps of the SP-VAE on a CPU, same arithmetic per element
        optimizer = torch.optim.Adam(groups, lr=lr or config.lr, fused=True)
    except (RuntimeError, TypeError):  # torch builds or devices without it
        optimizer = torch.optim.Adam(groups, lr=lr or config.lr)
    scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=config.decay_every, gamma=config.decay)
    generator = torch.Generator(device="cpu").manual_seed(config.seed)
    history, start = [], 0
    path = Path(checkpoint) if checkpoint is not None else None
    # rank 0 reads the checkpoint and every rank gets its contents (or its error)
    state = distributed.on_main(lambda: load_checkpoint(path) if resume and path is not None and path.exists()
                                else None)
    saved = None if state is None else int(state["step"])  # the step of the checkpoint on disk
    if state is not None:
        check_model_config(path, state, model.config)
        model.load_state_dict(state["model"])
        try:
            optimizer.load_state_dict(state["optimizer"])
        except ValueError as error:  # parameter groups of another layout (before weight decay had its own group)
            raise CheckpointError(
                f"checkpoint {str(path)!r} holds an optimizer state this version cannot continue ({error}); "
                "train again without resuming, or remove the checkpoint") from None
        scheduler.load_state_dict(state["scheduler"])
        generator.set_state(state["generator"])
        history, start = list(state["history"]), int(state["step"])
        log.info("resumed %s at step %d", path, start)

    def save(step: int) -> None:
        nonlocal saved
        if path is not None:
            if distributed.is_main():
                save_checkpoint(path, {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                                       "scheduler": scheduler.state_dict(), "generator": generator.get_state(),
                                       "step": step, "history": history, "train_config": asdict(config),
                                       "model_config": asdict(model.config)})
            saved = step

    model.train()
    net, shard, weight = model, None, 1.0
    if ranks > 1:  # each rank its share of every batch, weighted by its size; DDP averages the gradients
        from torch.nn.parallel import DistributedDataParallel

        shard = distributed.shard(config.batch_size)
        weight = (shard[1] - shard[0]) / config.batch_size
        # every parameter of a VAE takes part in every step; the joint model's PartVAEs may not. The
        # buffers (the mesh convolutions' sparse ring matrices) are constants, made alike on every rank:
        # never synced (torch's suggested replacement of broadcast_buffers=False syncs them at the start)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*broadcast_buffers.*", category=FutureWarning)
            net = DistributedDataParallel(_LossOf(model), device_ids=[device] if device.type == "cuda" else None,
                                          broadcast_buffers=False, gradient_as_bucket_view=True,
                                          find_unused_parameters=not isinstance(model, VAEBase))
    options = {"l2_grad": False} if decayed else {}
    if shard is not None:
        options["shard"] = shard
    bar = tqdm(range(start, steps), initial=start, total=steps, desc=desc, disable=not (progress and distributed.is_main()))
    for step in bar:
        index = torch.randint(len(data), (config.batch_size,), generator=generator).to(device)
        optimizer.zero_grad()
        terms = net(data[index], generator=generator, **options) if ranks > 1 else \
            model.loss(data[index], generator=generator, **options)
        values = {k: float(v) for k, v in zip(terms, distributed.reduce_sum(
            torch.stack([v.detach().double().reshape(()) for v in terms.values()]) * weight).tolist())}
        if not math.isfinite(values["total"]):  # stop before the step: no non-finite weights, no checkpoint of them
            kept = (f"the checkpoint {str(path)!r} keeps step {saved}" if path is not None and saved is not None
                    else "no checkpoint was written")
            raise TrainingDivergedError(
                f"{desc}: the loss became {values['total']} at step {step + 1} of {steps} (learning rate "
                f"{optimizer.param_groups[0]['lr']:g}); the run diverged and {kept}. Train again with a lower "
                "learning rate (TrainConfig lr / partvae_lr, or `sdm train --lr`/`--partvae-lr`)")
        (terms["total"] * (weight * ranks) if ranks > 1 else terms["total"]).backward()
        if config.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
        optimizer.step()
        scheduler.step()
        history.append(values)
        if progress:
            bar.set_postfix(loss=f"{history[-1]['total']:.4g}", mse=f"{history[-1]['mse']:.3g}")
        if path is not None and (step + 1) % config.checkpoint_every == 0:
            save(step + 1)
    save(max(steps, start))
    distributed.barrier()  # the others go on once rank 0's checkpoint is written
    return history


class _LossOf(torch.nn.Module):
    """`model` whose forward is its ``loss``: what DistributedDataParallel wraps (it syncs gradients of
    what goes through ``forward``)."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, batch, **options):
        return self.model.loss(batch, **options)
