"""SP-VAE: the structured-parts VAE on the concatenated representation vectors of all part slots.

Fully connected 1024-512-256 with leaky ReLU, a 128-dimensional latent, and a mirrored decoder; the loss
is ``lambda1 * MSE + lambda2 * KL + l2 * sum of squared weights`` with the paper's lambda1 = 1.0
("Parameters") and lambda2 = 1.0 (the paper's 0.5 is for its reduction; see ``SPVAEConfig.kl_weight``).

**The squared error's reduction** (``recon_reduction``): the paper writes "MSE" without saying over
what. ``"sum"`` (the default) sums the squared error over the numbers of one sample and averages over
the batch, the usual VAE scaling (the KL is summed over the latent in the same way), and what the
original mesh-VAE code does. ``"mean"`` averages over every number too: then the KL term outweighs the
reconstruction by the input size (1287 numbers for chairs, 21,618 for a 4.8K PartVAE) and the posterior
collapses (measured on 30 procedural chairs: decoded existence stuck near 0.5, PartVAE MSE no better
than the mean shape). The history always carries ``mse`` (the per-number mean) for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

__all__ = ["SPVAE", "SPVAEConfig", "VAEBase", "kl_divergence", "squared_error"]


STRUCTURE_WEIGHT = 32.0
"""The default weight of each slot's structure numbers in the SP-VAE's squared error (benchmarks/RESULTS.md,
"SP-VAE structure weight")."""


@dataclass(frozen=True)
class SPVAEConfig:
    input_dim: int
    hidden: tuple = (1024, 512, 256)
    latent: int = 128
    slope: float = 0.2  # leaky ReLU
    recon_weight: float = 1.0  # lambda1
    # lambda2. The paper's 0.5 goes with its "MSE"; under the per-sample sum (recon_reduction) the same
    # 0.5 lets 30 training shapes each keep an island of the latent space (KL 27 nats at the end): held-out
    # shapes and prior samples decode between them (parts shrunk to half their latents' norm).
    # benchmarks/spvae_kl.py measured 0.5, 1, 2, 4, 8 on chairs and tables: 1 is better than 0.5 on every
    # figure in both categories (held-out exact part sets 0.3 -> 0.7 and 0.8 -> 0.9, 1-NNA, COV, JSD)
    # and was chosen on the held-out split; 8 collapses the tables (1-NNA 1.0).
    kl_weight: float = 1.0
    l2_weight: float = 1e-5
    recon_reduction: str = "sum"  # squared error summed per sample ("sum") or averaged per number ("mean")
    # The weight of each slot's structure numbers (existence, relations, box) in the squared error, the
    # PartVAE latents keeping 1. A slot holds 2n + 9 structure numbers against 64 latent numbers of 10x
    # the scale, so at 1 a wrong existence flag is cheap: the demo model decodes held-out armless chairs
    # with arms (existence 0.51-0.86). None (the default) is STRUCTURE_WEIGHT when the input is split
    # into slots (as the training code splits it) and 1 (the plain squared error) otherwise.
    # benchmarks/spvae_structure.py measured 1, 32 and 128 over 3 seeds (RESULTS "SP-VAE structure
    # weight"); 32 was chosen on the held-out split.
    structure_weight: float | None = None
    slots: int = 0  # the slots the input vector splits into; set by the training code (0: not split)
    structure_width: int = 0  # leading structure numbers of each slot's block; set by the training code

    def __post_init__(self):
        from .._validation import check_int, check_nonnegative, check_positive
        from ..exceptions import InvalidInputError
        from .partvae import validate_network_config

        validate_network_config(self, ("input_dim", "latent"))
        for name in ("slots", "structure_width"):
            object.__setattr__(self, name, check_int(getattr(self, name), f"SPVAEConfig.{name}", minimum=0))
        weight = self.structure_weight if self.structure_weight is not None else STRUCTURE_WEIGHT if self.slots else 1.0
        object.__setattr__(self, "structure_weight", check_positive(weight, "SPVAEConfig.structure_weight"))
        if self.slots and (self.input_dim % self.slots or not 0 < self.structure_width < self.input_dim // self.slots):
            raise InvalidInputError(f"`SPVAEConfig.slots` ({self.slots}) must divide input_dim ({self.input_dim}) "
                                    f"into blocks longer than structure_width ({self.structure_width} >= 1)")
        if self.structure_weight != 1.0 and not self.slots:
            raise InvalidInputError(f"`SPVAEConfig.structure_weight` ({self.structure_weight}) needs `slots` and "
                                    "`structure_width` (the training code sets them from the dataset)")
        hidden = self.hidden
        if isinstance(hidden, (str, bytes)) or not isinstance(hidden, (list, tuple)) or not hidden:
            raise InvalidInputError(f"`SPVAEConfig.hidden` must be a non-empty list of layer widths; got {hidden!r}")
        object.__setattr__(self, "hidden", tuple(check_int(w, f"SPVAEConfig.hidden[{k}]", minimum=1)
                                                 for k, w in enumerate(hidden)))
        object.__setattr__(self, "slope", check_nonnegative(self.slope, "SPVAEConfig.slope"))


LOGVAR_BOUND = 8.0
"""Posterior log-variances are bounded smoothly to (-8, 8): standard deviations from 0.018 to 55."""


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)), summed over the latent and averaged over the batch."""
    return (-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()


def squared_error(recon: torch.Tensor, target: torch.Tensor, reduction: str = "sum") -> torch.Tensor:
    """Squared error summed over each sample's numbers and averaged over the batch (``"sum"``), or
    averaged over every number (``"mean"``, torch's ``mse_loss``)."""
    if reduction == "mean":
        return nn.functional.mse_loss(recon, target)
    if reduction == "sum":
        return (recon - target).pow(2).flatten(1).sum(dim=1).mean()
    raise ValueError(f"recon_reduction must be 'sum' or 'mean'; got {reduction!r}")


def _mlp(sizes, slope: float) -> nn.Sequential:
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.LeakyReLU(slope)]
    return nn.Sequential(*layers)


class VAEBase(nn.Module):
    """Reparametrized forward pass and the weighted loss shared by the SP-VAE and the PartVAE.

    Subclasses define ``encode`` (returning mean and log-variance), ``decode`` and a ``config`` with
    ``recon_weight``, ``kl_weight`` and ``l2_weight``.
    """

    def forward(self, x: torch.Tensor, *, sample: bool = True, generator: torch.Generator | None = None,
                within: tuple[int, int] | None = None):
        """Decoded `x`, the posterior mean and log-variance. ``within=(n, lo)``: `x` is rows ``lo:lo + len(x)``
        of a batch of `n` (one rank's share): the noise is drawn for the whole batch and these rows taken,
        so every rank draws what one process would."""
        mu, logvar = self.encode(x)
        # a smooth bound on the log-variance: unbounded, one large step can make exp(logvar) overflow the
        # reparametrized sample and the KL (a chair SP-VAE of the demo schedule went from a loss of 86 to
        # 4e13 within 50 steps); the bound keeps gradients (tanh, not a clamp)
        logvar = LOGVAR_BOUND * torch.tanh(logvar / LOGVAR_BOUND)
        if not sample:
            return self.decode(mu), mu, logvar
        if generator is None:
            noise = torch.randn_like(mu)
        else:  # drawn where the generator lives (the CPU), then moved
            n, lo = within if within is not None else (len(mu), 0)
            noise = torch.randn((n, *mu.shape[1:]), generator=generator, dtype=mu.dtype)[lo:lo + len(mu)]
            noise = noise.to(mu.device)
        return self.decode(mu + noise * (0.5 * logvar).exp()), mu, logvar

    def reconstruction_error(self, recon: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The ``recon`` term: :func:`squared_error` under ``config.recon_reduction``."""
        return squared_error(recon, target, self.config.recon_reduction)

    def decayed_parameters(self) -> list:
        """The parameters the ``l2`` term sums over: every layer's weights (no biases)."""
        return [p for n, p in self.named_parameters() if n.endswith("weight")]

    def loss(self, x: torch.Tensor, *, sample: bool = True, generator: torch.Generator | None = None,
             l2_grad: bool = True, shard: tuple[int, int] | None = None) -> dict:
        """The terms (``recon``: the squared error reduced as ``config.recon_reduction`` says, ``mse``: its
        mean per number, ``kl``, ``l2``: sum of squared weights) and their weighted ``total``.

        `generator` draws the reparametrization noise (training passes its own, so a resumed run
        continues exactly). ``l2_grad=False`` computes the ``l2`` term without its gradient (``total``
        has the same value, its gradient lacks ``2 * l2_weight * w``): training does that and lets
        Adam add the same gradient as weight decay inside its fused step, which saves the penalty's
        backward pass over every weight (a quarter of a PartVAE step at 4.8K).

        ``shard=(lo, hi)``: the terms of rows ``lo:hi`` of the batch `x` only, with the noise one process
        would draw for them (training on several ranks, :mod:`sdm_core.nets.distributed`)."""
        within = None
        if shard is not None:
            within, x = (len(x), shard[0]), x[shard[0]:shard[1]]
        recon, mu, logvar = self(x, sample=sample, generator=generator, within=within)
        c = self.config
        weights = self.decayed_parameters()
        if l2_grad:
            l2 = sum(p.pow(2).sum() for p in weights)
        else:
            with torch.no_grad():
                l2 = sum(torch.linalg.vector_norm(p).square() for p in weights)
        terms = {"recon": self.reconstruction_error(recon, x), "mse": nn.functional.mse_loss(recon, x).detach(),
                 "kl": kl_divergence(mu, logvar), "l2": l2}
        terms["total"] = c.recon_weight * terms["recon"] + c.kl_weight * terms["kl"] + c.l2_weight * terms["l2"]
        return terms


class SPVAE(VAEBase):
    """Input and output ``(B, input_dim)``; ``encode`` gives ``(mu, logvar)`` of shape ``(B, latent)``."""

    def __init__(self, config: SPVAEConfig):
        super().__init__()
        self.config = config
        sizes = (config.input_dim, *config.hidden)
        self.encoder = _mlp(sizes, config.slope)
        self.mu = nn.Linear(sizes[-1], config.latent)
        self.logvar = nn.Linear(sizes[-1], config.latent)
        self.decoder = _mlp((config.latent, *reversed(config.hidden)), config.slope)
        self.out = nn.Linear(sizes[1], config.input_dim)
        if config.structure_weight != 1.0:
            block = torch.ones(config.input_dim // config.slots)
            block[:config.structure_width] = config.structure_weight
            self.register_buffer("column_weights", block.repeat(config.slots), persistent=False)

    def reconstruction_error(self, recon: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """:func:`squared_error` with each slot's structure numbers weighted by ``config.structure_weight``
        (the plain squared error at 1)."""
        if self.config.structure_weight == 1.0:
            return super().reconstruction_error(recon, target)
        weighted = (recon - target).pow(2) * self.column_weights
        if self.config.recon_reduction == "mean":
            return weighted.mean()
        return weighted.flatten(1).sum(dim=1).mean()

    def encode(self, x: torch.Tensor):
        h = self.encoder(x)
        return self.mu(h), self.logvar(h)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.out(self.decoder(z))
