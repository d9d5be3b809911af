"""`sdm train DATASET_DIR -o MODEL_DIR`: train the PartVAEs and the SP-VAE on a prepared dataset.

Separate training (the paper's default): one PartVAE per part type, then the SP-VAE on their latents;
``--mode end-to-end`` optimizes all of them together (the paper's ablation).
``--config paper`` is the paper's schedule (20,000 / 120,000 steps, batches of 512); ``demo`` is small.
Checkpoints are written as training goes; ``--resume`` continues an interrupted run exactly.
``--partvae latent=32,kl_weight=0.5`` and ``--spvae hidden=512x256,latent=64`` set network sizes and
loss weights (the PartVAEConfig / SPVAEConfig fields; tuples as ``512x256``); they are saved in
``model.json`` with the rest.
"""

from __future__ import annotations

from .._extras import require
from . import _args


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the PartVAEs and the SP-VAE on a prepared dataset",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("dataset", help="dataset directory written by `sdm prepare`")
    p.add_argument("-o", "--output", required=True, help="model directory (checkpoints, model.json)")
    p.add_argument("--config", choices=("demo", "bench", "paper"), default="demo",
                   help="training schedule: demo (minutes), bench (about half an hour per category), paper")
    p.add_argument("--mode", choices=("separate", "end-to-end"), default="separate",
                   help="separate: PartVAEs first, then the SP-VAE on their latents (the paper's default); "
                        "end-to-end: all networks optimized together")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoints in the model directory")
    p.add_argument("--partvae-sharing", choices=("partners", "labels", "all"), default="partners",
                   help="partners (default): a label and its symmetric partner share one PartVAE; labels: one "
                        "per label; all: one for every label (the paper's ablation). Separate mode only")
    p.add_argument("--workers", type=_args.count(1, 64), default=1,
                   help="PartVAEs trained at the same time, one process each (default 1)")
    p.add_argument("--nproc", type=_args.count(1, 64), default=1,
                   help="training ranks on this machine (torch.distributed: gloo on CPU, nccl with --device cuda, "
                        "one GPU each); every batch is shared among them. Under torchrun, leave it out")
    p.add_argument("--seed", type=_args.seed, default=None, help="override the configuration's seed")
    p.add_argument("--device", type=_args.device, default="cpu", help="cpu (default) or cuda")
    for name in ("partvae-steps", "spvae-steps", "end-to-end-steps", "batch-size"):
        p.add_argument(f"--{name}", type=int, default=None, help=f"override the configuration's {name}")
    p.add_argument("--lr", type=float, default=None, help="override the starting learning rate (SP-VAE, end-to-end)")
    p.add_argument("--partvae-lr", type=float, default=None, help="override the PartVAEs' starting learning rate")
    p.add_argument("--partvae", type=_network("--partvae"), default=None, metavar="FIELD=VALUE[,FIELD=VALUE]",
                   help="PartVAE sizes and loss weights, e.g. latent=32,kl_weight=0.5 (PartVAEConfig fields)")
    p.add_argument("--spvae", type=_network("--spvae"), default=None, metavar="FIELD=VALUE[,FIELD=VALUE]",
                   help="SP-VAE sizes and loss weights, e.g. hidden=512x256,latent=64 (SPVAEConfig fields)")
    p.set_defaults(run=run)


def _network(flag: str):
    """An argparse type: ``a=1,b=0.5,hidden=512x256,recon_reduction=mean`` -> dict (ints, floats, tuples of
    ints, words); the config classes check the fields and values when the networks are made."""
    import argparse

    def parse(text: str) -> dict:
        out = {}
        for item in text.split(","):
            key, sep, value = item.partition("=")
            key, value = key.strip(), value.strip()
            if not sep or not key or not value:
                raise argparse.ArgumentTypeError(f"{flag} takes FIELD=VALUE pairs separated by commas, e.g. "
                                                 f"latent=32,kl_weight=0.5; got {text!r}")
            if "x" in value and all(part.isdigit() for part in value.split("x")):
                out[key] = tuple(int(part) for part in value.split("x"))
            else:
                try:
                    out[key] = int(value)
                except ValueError:
                    try:
                        out[key] = float(value)
                    except ValueError:
                        out[key] = value
        return out

    return parse


def run(args) -> int:
    import contextlib
    import os
    from dataclasses import replace
    from pathlib import Path

    from ..datasets import load
    from ..exceptions import InvalidInputError
    from ..io._lock import folder_lock

    torch = require("torch")  # MissingDependencyError names the [nets] extra
    from ..nets import distributed
    from ..nets.training import BENCH, DEMO, PAPER

    config = {"demo": DEMO, "bench": BENCH, "paper": PAPER}[args.config]
    if args.seed is not None:
        config = replace(config, seed=args.seed)
    for name in ("partvae_steps", "spvae_steps", "end_to_end_steps", "batch_size"):
        value = getattr(args, name)
        if value is not None:
            if value < (1 if name == "batch_size" else 0):
                flag = "--" + name.replace("_", "-")
                raise InvalidInputError(f"{flag} must be >= {1 if name == 'batch_size' else 0}; got {value}")
            config = replace(config, **{name: value})
    for name in ("lr", "partvae_lr"):
        value = getattr(args, name)
        if value is not None:
            if not value > 0 or value != value or value == float("inf"):
                raise InvalidInputError(f"--{name.replace('_', '-')} must be a positive learning rate; got {value}")
            config = replace(config, **{name: value})
    if args.device != "cpu":
        if not torch.cuda.is_available():
            raise InvalidInputError(f"--device {args.device} was asked for but no CUDA device is available; use "
                                    "--device cpu")
        index = args.device.partition(":")[2]
        if index and int(index) >= torch.cuda.device_count():
            raise InvalidInputError(f"--device {args.device}: this machine has {torch.cuda.device_count()} CUDA "
                                    "device(s)")
        config = replace(config, device=args.device)
    if args.partvae_sharing != "partners" and args.mode != "separate":
        raise InvalidInputError("--partvae-sharing is an option of --mode separate")
    under_torchrun = int(os.environ.get("WORLD_SIZE", "1") or 1) > 1
    if args.nproc > 1 and under_torchrun:
        raise InvalidInputError(f"--nproc {args.nproc} under torchrun (WORLD_SIZE={os.environ['WORLD_SIZE']}): torchrun "
                                "already starts the ranks; leave --nproc out")
    ranks = args.nproc if args.nproc > 1 else int(os.environ.get("WORLD_SIZE", "1") or 1)
    if args.workers > 1 and ranks > 1:
        raise InvalidInputError(f"--workers {args.workers} with {ranks} ranks: the ranks already share every "
                                "PartVAE's batches; use one or the other")
    if ranks > 1 and config.batch_size < ranks:
        raise InvalidInputError(f"--batch-size {config.batch_size} is smaller than the {ranks} ranks: each rank "
                                "computes a share of every batch; use fewer ranks or larger batches")
    dataset = load(args.dataset)
    if Path(args.output).exists() and not Path(args.output).is_dir():
        raise InvalidInputError(f"-o {args.output!r} is a file; give a folder for the model")
    options = {"resume": args.resume, "progress": True, "partvae": args.partvae, "spvae": args.spvae}
    if args.mode == "separate":
        options.update(sharing=args.partvae_sharing, workers=args.workers)
    if under_torchrun:
        distributed.init_from_environment(config.device)
    with contextlib.ExitStack() as held:  # one trainer per model folder: rank 0 holds the lock for all
        distributed.on_main(lambda: held.enter_context(folder_lock(args.output, what="sdm train")) and None)
        if args.nproc > 1:
            distributed.launch(train_rank, args.nproc, args.mode, str(dataset.path), args.output, config, options,
                               device=config.device)
            out = Path(args.output)
        else:
            out = train_rank(args.mode, dataset, args.output, config, options)
    if distributed.is_main():
        how = f", {ranks} ranks" if ranks > 1 else ""
        print(f"wrote {out / 'model.json'} ({len(dataset.train)} training shapes, {config.name} schedule, "
              f"{args.mode}{how})")
    return 0


def train_rank(mode: str, dataset, output: str, config, options: dict):
    """Train `dataset` (a Dataset or its folder) into `output`: what every rank runs."""
    from ..datasets import load
    from ..nets.end_to_end import train_end_to_end
    from ..nets.separate import train_separate

    if not hasattr(dataset, "train"):
        dataset = load(dataset)
    train = train_end_to_end if mode == "end-to-end" else train_separate
    return train(dataset, output, config, **options)
