"""Mesh convolution over the template's one-ring (Gao et al. 2018, as SDM-NET's PartVAE uses it).

``y_i = W_self x_i + W_nbr mean_{j in N(i)} x_j + b``: a vertex's own features and the mean of its
neighbours' features, each with its own weights. Neighbourhoods are the template's fixed one-rings, held
as a sparse ``(V, V)`` averaging matrix, so a batch is one sparse-dense product (measured 3-5x faster
than a gather over a padded neighbour table, which materializes ``B x V x K x C``).
"""

from __future__ import annotations

import warnings

import numpy as np
import torch
from torch import nn

__all__ = ["MeshConv", "neighbor_table", "ring_mean_matrix"]


def neighbor_table(neighbors: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """``(V, K)`` neighbour indices with the padding (-1) pointed at an extra zero row ``V``, and the
    ``(V, 1)`` valences."""
    nb = np.asarray(neighbors, dtype=np.int64)
    v_count = len(nb)
    valence = (nb >= 0).sum(axis=1, keepdims=True)
    if (valence == 0).any():
        raise ValueError("every vertex needs at least one neighbour; got an isolated vertex")
    padded = np.where(nb >= 0, nb, v_count)
    return torch.as_tensor(padded), torch.as_tensor(valence, dtype=torch.float32)


class MeshConv(nn.Module):
    """One mesh-convolution layer.

    Parameters
    ----------
    in_channels, out_channels : int
    neighbors : (V, K) int array
        One-ring neighbours padded with -1 (``Template.neighbors``).

    Shapes: input ``(B, V, in_channels)``, output ``(B, V, out_channels)``.
    """

    def __init__(self, in_channels: int, out_channels: int, neighbors: np.ndarray):
        super().__init__()
        mean = ring_mean_matrix(neighbors)
        self.register_buffer("mean", mean, persistent=False)
        with warnings.catch_warnings():  # "sparse CSR support is in beta": the product below is all we use
            warnings.simplefilter("ignore", UserWarning)
            # the same matrix in CSR: 2.4x faster products without autograd (generation), measured at 19.2K
            self.register_buffer("mean_csr", mean.to_sparse_csr(), persistent=False)
        self.own = nn.Linear(in_channels, out_channels, bias=True)
        self.ring = nn.Linear(in_channels, out_channels, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, v, c = x.shape
        flat = x.permute(1, 0, 2).reshape(v, b * c)
        # COO with autograd (its backward is the faster one), CSR for inference
        ring = (torch.sparse.mm(self.mean, flat) if torch.is_grad_enabled() else self.mean_csr @ flat)
        ring = ring.reshape(v, b, c).permute(1, 0, 2)
        return self.own(x) + self.ring(ring)


def ring_mean_matrix(neighbors: np.ndarray) -> torch.Tensor:
    """Sparse ``(V, V)`` matrix whose product with ``(V, C)`` features averages each vertex's one-ring."""
    neighbor_table(neighbors)  # validates: every vertex has a neighbour
    nb = np.asarray(neighbors)
    valid = nb >= 0
    rows = np.repeat(np.arange(len(nb)), valid.sum(axis=1))
    weights = (1.0 / valid.sum(axis=1))[rows]
    return torch.sparse_coo_tensor(torch.as_tensor(np.stack([rows, nb[valid]])),
                                   torch.as_tensor(weights, dtype=torch.float32), (len(nb), len(nb)),
                                   check_invariants=True).coalesce()
