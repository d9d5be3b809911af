"""The networks (the only package that imports torch): mesh convolution, PartVAE, SP-VAE."""

from .meshconv import MeshConv, neighbor_table
from .partvae import PartVAE, PartVAEConfig
from .spvae import SPVAE, SPVAEConfig, kl_divergence

__all__ = ["MeshConv", "PartVAE", "PartVAEConfig", "SPVAE", "SPVAEConfig", "kl_divergence", "neighbor_table"]
