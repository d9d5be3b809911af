"""Mesh convolution over the template's one-ring (Gao et al. 2018, as SDM-NET's PartVAE uses it).

``y_i = W_self x_i + W_nbr mean_{j in N(i)} x_j + b``: a vertex's own features and the mean of its
neighbours' features, each with its own weights. Neighbourhoods are the template's fixed one-rings, held
as a padded ``(V, K)`` index table (a gather, then a masked mean), so a batch is one tensor operation.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["MeshConv", "neighbor_table"]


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
        index, valence = neighbor_table(neighbors)
        self.register_buffer("index", index, persistent=False)
        self.register_buffer("valence", valence, persistent=False)
        self.own = nn.Linear(in_channels, out_channels, bias=True)
        self.ring = nn.Linear(in_channels, out_channels, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, v, c = x.shape
        padded = torch.cat([x, x.new_zeros(b, 1, c)], dim=1)  # row V is the padding's zero
        ring = padded[:, self.index].sum(dim=2) / self.valence  # (B, V, C)
        return self.own(x) + self.ring(ring)
