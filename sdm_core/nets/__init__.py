"""The networks (the only package that imports torch): mesh convolution, PartVAE, SP-VAE, training.

Needs the ``[nets]`` extra (``pip install 'sdm_core[nets]'``); without it, importing this package raises
:class:`~sdm_core.exceptions.MissingDependencyError` naming that command.
"""

from .._extras import require

require("torch")  # before the submodules, so a missing torch is named with its extra

# ruff: noqa: E402

from .meshconv import MeshConv, neighbor_table
from .partvae import PartVAE, PartVAEConfig
from .spvae import SPVAE, SPVAEConfig, VAEBase, kl_divergence
from .training import DEMO, PAPER, TrainConfig, load_checkpoint, train_vae

__all__ = ["DEMO", "PAPER", "MeshConv", "PartVAE", "PartVAEConfig", "SPVAE", "SPVAEConfig", "TrainConfig", "VAEBase",
           "kl_divergence", "load_checkpoint", "neighbor_table", "train_vae"]
