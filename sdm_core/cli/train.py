"""`sdm train DATASET_DIR -o MODEL_DIR`: train the PartVAEs and the SP-VAE on a prepared dataset.

Separate training (the paper's default): one PartVAE per part type, then the SP-VAE on their latents.
``--config paper`` is the paper's schedule (20,000 / 120,000 steps, batches of 512); ``demo`` is small.
Checkpoints are written as training goes; ``--resume`` continues an interrupted run exactly.
"""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the PartVAEs and the SP-VAE on a prepared dataset",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("dataset", help="dataset directory written by `sdm prepare`")
    p.add_argument("-o", "--output", required=True, help="model directory (checkpoints, model.json)")
    p.add_argument("--config", choices=("demo", "paper"), default="demo", help="training schedule (default demo)")
    p.add_argument("--mode", choices=("separate",), default="separate",
                   help="separate: PartVAEs first, then the SP-VAE on their latents (the paper's default)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoints in the model directory")
    p.add_argument("--seed", type=int, default=None, help="override the configuration's seed")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.set_defaults(run=run)


def run(args) -> int:
    from dataclasses import replace

    from ..datasets import load
    from ..exceptions import InvalidInputError

    try:
        import torch
    except ImportError as err:  # pragma: no cover - torch is a hard dependency
        raise InvalidInputError(f"training needs torch: {err}") from None
    from ..nets.separate import train_separate
    from ..nets.training import DEMO, PAPER

    config = {"demo": DEMO, "paper": PAPER}[args.config]
    if args.seed is not None:
        config = replace(config, seed=args.seed)
    if args.device != "cpu":
        if args.device == "cuda" and not torch.cuda.is_available():
            raise InvalidInputError("--device cuda was asked for but no CUDA device is available; use --device cpu")
        config = replace(config, device=args.device)
    dataset = load(args.dataset)
    out = train_separate(dataset, args.output, config, resume=args.resume, progress=True)
    print(f"wrote {out / 'model.json'} ({len(dataset.train)} training shapes, {config.name} schedule)")
    return 0
