"""PartVAE: one VAE per part type on the ``V x 9`` deformation features of its registered template.

Encoder: two mesh convolutions (tanh after the first, the second linear, as the paper's "Network
Architecture" says), flattened and mapped by fully connected layers to the mean and log-variance of a
64-dimensional latent. Decoder: the mirror image with its own weights (fully connected to ``V x C``, a
mesh convolution with tanh, a linear mesh convolution back to 9 features). Loss: ``recon_weight * squared
error + kl_weight * KL + l2_weight * sum of squared weights``; the paper takes the PartVAE's weights from
Gao et al. 2018 without printing them, so the defaults here are the SP-VAE's (1.0, 0.5) and 1e-5, with
the squared error summed over a part's ``V x 9`` numbers (``recon_reduction``; see
:mod:`sdm_core.nets.spvae` for why not the per-number mean).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .meshconv import MeshConv, RingMean, inplace_tanh
from .spvae import VAEBase

__all__ = ["PartVAE", "PartVAEConfig"]


@dataclass(frozen=True)
class PartVAEConfig:
    n_vertices: int
    channels: int = 9  # features per vertex inside the network (the input has 9)
    latent: int = 64
    recon_weight: float = 1.0
    kl_weight: float = 0.5
    l2_weight: float = 1e-5
    recon_reduction: str = "sum"  # see sdm_core.nets.spvae

    def __post_init__(self):
        validate_network_config(self, ("n_vertices", "channels", "latent"))


def validate_network_config(cfg, sizes: tuple[str, ...]) -> None:
    """Check a network config's sizes (integers >= 1), loss weights (floats >= 0) and reduction; every error
    names the class, the field and the value."""
    from .._validation import check_in, check_int, check_nonnegative

    owner = type(cfg).__name__
    for name in sizes:
        object.__setattr__(cfg, name, check_int(getattr(cfg, name), f"{owner}.{name}", minimum=1))
    for name in ("recon_weight", "kl_weight", "l2_weight"):
        object.__setattr__(cfg, name, check_nonnegative(getattr(cfg, name), f"{owner}.{name}"))
    check_in(cfg.recon_reduction, f"{owner}.recon_reduction", options=("sum", "mean"))


class PartVAE(VAEBase):
    """Input and output ``(B, V, 9)`` normalized features; latent ``(B, 64)``.

    Parameters
    ----------
    config : PartVAEConfig
    neighbors : (V, K) int array
        The template's padded one-rings.
    """

    def __init__(self, config: PartVAEConfig, neighbors: np.ndarray):
        super().__init__()
        if len(neighbors) != config.n_vertices:
            raise ValueError(f"neighbors must have one row per vertex ({config.n_vertices}); got {len(neighbors)}")
        self.config = config
        c, v = config.channels, config.n_vertices
        rings = {k: RingMean(neighbors, k) for k in {9, c}}  # one per input width, shared by the layers
        self.enc1 = MeshConv(9, c, neighbors, ring=rings[9])
        self.enc2 = MeshConv(c, c, neighbors, ring=rings[c])
        self.mu = nn.Linear(v * c, config.latent)
        self.logvar = nn.Linear(v * c, config.latent)
        self.expand = nn.Linear(config.latent, v * c)
        self.dec1 = MeshConv(c, c, neighbors, ring=rings[c])
        self.dec2 = MeshConv(c, 9, neighbors, ring=rings[c])

    # between the layers the features are channel-major (C, V, B) (sdm_core.nets.meshconv); the flattened
    # vector keeps the batch-major order (B, V, C) the fully connected layers were always trained on
    def encode(self, x: torch.Tensor):
        h = self.enc1.channel_major(x.permute(2, 1, 0).contiguous())
        h = self.enc2.channel_major(torch.tanh(h) if torch.is_grad_enabled() else inplace_tanh(h))
        h = h.permute(2, 1, 0).reshape(len(x), -1)
        return self.mu(h), self.logvar(h)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """``(B, V, 9)`` normalized features from latents ``(B, latent)``.

        Generation (``SDMNet.decode_vectors``) calls :meth:`decode_channel_major`, so a subclass that
        changes decoding overrides that one."""
        return self.decode_channel_major(z).permute(2, 1, 0).contiguous()

    def decode_channel_major(self, z: torch.Tensor) -> torch.Tensor:
        """:meth:`decode` without the final transposing copy: ``(9, V, B)``, the layers' own order (what
        the reconstruction reads vertex block by vertex block)."""
        c, v = self.config.channels, self.config.n_vertices
        if torch.is_grad_enabled():
            h = self.expand(z).view(len(z), v, c).permute(2, 1, 0).contiguous()
            h = torch.tanh(self.dec1.channel_major(h))
        else:  # inference: the expand's rows reordered once (cached) make its product channel-major already,
            # and the layers work in place: 1.22x per decode at 19.2K, side by side (benchmarks/RESULTS.md, "Generation")
            weight, bias = self._channel_major_expand()
            h = inplace_tanh(self.dec1.channel_major(torch.addmm(bias[:, None], weight, z.t()).view(c, v, len(z))))
        return self.dec2.channel_major(h)

    def _channel_major_expand(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The expand layer's weight ``(C * V, latent)`` and bias with rows in channel-major order, rebuilt
        when the parameters change (an optimizer step, a loaded state, a move to another device)."""
        w, b = self.expand.weight, self.expand.bias
        key = (w.data_ptr(), w._version, b.data_ptr(), b._version, w.device, w.dtype)
        cached = self.__dict__.get("_expand_cm")
        if cached is None or cached[0] != key:
            c, v = self.config.channels, self.config.n_vertices
            weight = w.detach().view(v, c, -1).permute(1, 0, 2).reshape(c * v, -1)
            cached = (key, weight, b.detach().view(v, c).t().reshape(-1))
            self.__dict__["_expand_cm"] = cached
        return cached[1], cached[2]
