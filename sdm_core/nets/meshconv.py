"""Mesh convolution over the template's one-ring (Gao et al. 2018, as SDM-NET's PartVAE uses it).

``y_i = W_self x_i + W_nbr mean_{j in N(i)} x_j + b``: a vertex's own features and the mean of its
neighbours' features, each with its own weights. Neighbourhoods are the template's fixed one-rings.

**Layout.** Inside a network the features are held channel-major, ``(C, V, B)``: channel mixing is then
one ``(C_out, C_in) @ (C_in, V * B)`` product and the ring mean one sparse product of the block-diagonal
``kron(I_C, M)`` (``M`` the ``(V, V)`` averaging matrix) with ``(C * V, B)``, both without a copy. At
4.8K with batches of 16, one layer's forward and backward take 4.9 ms this way against 14.3 ms in the
batch-major layout ``(B, V, C)`` (whose ``(B * V, 9) @ (9, 9)`` products run at a fraction of the
BLAS's speed, and whose sparse product needs a transposing copy); inference is 3.2x faster
(``benchmarks/RESULTS.md``, "Training throughput"). The sparse product is CSR in both directions (its
backward is the product with the transpose, kept beside it): torch's COO product is 4x slower at 16
columns. :meth:`MeshConv.forward` takes and returns ``(B, V, C)``; the PartVAE calls
:meth:`MeshConv.channel_major` between layers and converts once at each end.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch
from torch import nn

__all__ = ["MeshConv", "RingMean", "inplace_tanh", "neighbor_table", "ring_mean_matrix"]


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


def ring_mean_matrix(neighbors: np.ndarray, channels: int = 1) -> torch.Tensor:
    """Sparse COO ``(C * V, C * V)`` matrix ``kron(I_C, M)``: its product with ``(C * V, B)`` features
    (channel-major) averages each vertex's one-ring in every channel; ``channels=1`` is ``M`` itself."""
    neighbor_table(neighbors)  # validates: every vertex has a neighbour
    nb = np.asarray(neighbors)
    v_count = len(nb)
    valid = nb >= 0
    rows = np.repeat(np.arange(v_count), valid.sum(axis=1))
    cols = nb[valid]
    weights = (1.0 / valid.sum(axis=1))[rows]
    shift = (v_count * np.arange(channels))[:, None]
    index = np.stack([(rows[None] + shift).ravel(), (cols[None] + shift).ravel()])
    size = channels * v_count
    return torch.sparse_coo_tensor(torch.as_tensor(index), torch.as_tensor(np.tile(weights, channels),
                                   dtype=torch.float32), (size, size), check_invariants=True).coalesce()


def _csr(coo: torch.Tensor) -> torch.Tensor:
    """`coo` in CSR with 32-bit indices: the CPU product converts 64-bit ones on every call (1.34x faster
    at 19.2K, 9 channels, 16 columns)."""
    with warnings.catch_warnings():  # "sparse CSR support is in beta": the product is all we use
        warnings.simplefilter("ignore", UserWarning)
        csr = coo.to_sparse_csr()
        return torch.sparse_csr_tensor(csr.crow_indices().to(torch.int32), csr.col_indices().to(torch.int32),
                                       csr.values(), csr.shape)


def inplace_tanh(x: torch.Tensor) -> torch.Tensor:
    """``x.tanh_()``; with autograd off, a contiguous float32/float64 CPU tensor goes through numpy's
    vectorized tanh, which is about 10x torch's CPU kernel here (0.32 against 3.4 ms for 1.4M float32
    values). With autograd on it is torch's.

    The numpy path does not bump the tensor's version counter: pass only a tensor nothing else holds (a
    layer's fresh output), never one that autograd saved earlier."""
    if (not torch.is_grad_enabled() and x.device.type == "cpu" and x.dtype in (torch.float32, torch.float64)
            and x.is_contiguous() and not x.requires_grad):
        values = x.numpy()
        np.tanh(values, out=values)
        return x
    return x.tanh_()


class _SparseProduct(torch.autograd.Function):
    """``m @ x`` for a constant sparse `m`; the backward is ``mt @ grad`` with ``mt`` its transpose."""

    @staticmethod
    def forward(ctx, x, m, mt):
        ctx.mt = mt
        return m @ x

    @staticmethod
    def backward(ctx, grad):
        return ctx.mt @ grad.contiguous(), None, None


class RingMean(nn.Module):
    """The one-ring mean of channel-major features ``(C, V, B)``, for a fixed channel count.

    One instance can serve every layer of a network with `channels` input channels (the PartVAE shares
    one): its buffers, ``kron(I_C, M)`` and the transpose in CSR, are not saved with the weights.
    """

    def __init__(self, neighbors: np.ndarray, channels: int):
        super().__init__()
        block = ring_mean_matrix(neighbors, channels)
        self.channels, self.n_vertices = channels, len(neighbors)
        self.register_buffer("block", _csr(block), persistent=False)
        self.register_buffer("block_t", _csr(block.t().coalesce()), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c, v, b = x.shape
        if c != self.channels or v != self.n_vertices:
            raise ValueError(f"features must be ({self.channels}, {self.n_vertices}, B) channel-major; got "
                             f"{tuple(x.shape)}")
        flat = x.reshape(c * v, b)
        if torch.is_grad_enabled() and flat.requires_grad:
            return _SparseProduct.apply(flat, self.block, self.block_t).view(c, v, b)
        return (self.block @ flat).view(c, v, b)


class MeshConv(nn.Module):
    """One mesh-convolution layer.

    Parameters
    ----------
    in_channels, out_channels : int
    neighbors : (V, K) int array
        One-ring neighbours padded with -1 (``Template.neighbors``).
    ring : RingMean, optional
        A ring mean of `in_channels` channels over the same template to share (one is built otherwise).

    Shapes: :meth:`forward` takes ``(B, V, in_channels)`` and returns ``(B, V, out_channels)``;
    :meth:`channel_major` takes ``(in_channels, V, B)`` and returns ``(out_channels, V, B)``.
    """

    def __init__(self, in_channels: int, out_channels: int, neighbors: np.ndarray, *, ring: RingMean | None = None):
        super().__init__()
        if ring is not None and (ring.channels != in_channels or ring.n_vertices != len(neighbors)):
            raise ValueError(f"ring must average {in_channels} channels over {len(neighbors)} vertices; got "
                             f"{ring.channels} over {ring.n_vertices}")
        self.ring_mean = ring if ring is not None else RingMean(neighbors, in_channels)
        self.own = nn.Linear(in_channels, out_channels, bias=True)
        self.ring = nn.Linear(in_channels, out_channels, bias=False)

    def channel_major(self, x: torch.Tensor) -> torch.Tensor:
        c, v, b = x.shape
        ring = self.ring_mean(x).view(c, v * b)
        y = torch.addmm(self.own.bias[:, None], self.own.weight, x.reshape(c, v * b))
        if not torch.is_grad_enabled():  # inference: accumulate in place (one pass over the output fewer)
            return y.addmm_(self.ring.weight, ring).view(-1, v, b)
        return torch.addmm(y, self.ring.weight, ring).view(-1, v, b)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.channel_major(x.permute(2, 1, 0).contiguous()).permute(2, 1, 0)
