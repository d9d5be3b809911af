"""Batched 3x3 matrix kernels on a structure-of-arrays layout ``(3, 3, N)``.

numpy's batched ``matmul``/``svd`` on ``(N, 3, 3)`` arrays loop over tiny matrices; with the batch as the
last (contiguous) axis every step is a handful of long vector operations, 5-10x faster.
"""

from __future__ import annotations

import numpy as np


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for (3, 3, N) arrays."""
    return np.einsum("ijn,jkn->ikn", a, b)


def tmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a.T @ b`` for (3, 3, N) arrays."""
    return np.einsum("jin,jkn->ikn", a, b)


def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product of (3, N) arrays."""
    return np.stack([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


def cofactor_det(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cofactor matrix (so ``m^-T = cof / det``) and determinant of (3, 3, N) matrices."""
    cof = np.stack([cross(m[1], m[2]), cross(m[2], m[0]), cross(m[0], m[1])])
    det = np.einsum("in,in->n", m[0], cof[0])
    return cof, det


#: columns per block: keeps the working set of the iteration in cache
BLOCK = 4096


def polar(t: np.ndarray, *, tol: float = 1e-13, max_iter: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """``t = r s`` with ``r`` a rotation and ``s`` symmetric, for (3, 3, N) matrices.

    Scaled Newton iteration ``X <- (z X + X^-T / z) / 2`` (Higham), ``z = |det X|^(-1/3)``, for matrices
    with a positive determinant; the others (locally flipped or degenerate) go through an SVD, where one
    singular value changes sign so that ``r`` stays proper. Works in blocks of columns.
    """
    n = t.shape[2]
    if n > BLOCK:
        r, s = np.empty_like(t), np.empty_like(t)
        for start in range(0, n, BLOCK):
            r[:, :, start:start + BLOCK], s[:, :, start:start + BLOCK] = polar(
                t[:, :, start:start + BLOCK], tol=tol, max_iter=max_iter)
        return r, s
    r = np.empty_like(t)
    _, det0 = cofactor_det(t)
    scale = np.abs(t).reshape(9, n).max(axis=0)
    good = det0 > 1e-9 * np.where(scale > 0, scale, 1.0) ** 3
    idx = np.flatnonzero(good)
    x = t[:, :, idx]
    for _ in range(max_iter):
        cof, det = cofactor_det(x)
        z = np.abs(det) ** (-1.0 / 3.0)
        nxt = 0.5 * (z * x + cof / (z * det))
        step = np.abs(nxt - x).reshape(9, -1).max(axis=0)
        x = nxt
        if step.max() <= tol:
            break
    r[:, :, idx] = x
    bad = np.flatnonzero(~good)
    if len(bad):
        m = np.moveaxis(t[:, :, bad], 2, 0)
        u, _, vt = np.linalg.svd(m)
        flip = np.linalg.det(u @ vt) < 0
        u[flip, :, 2] *= -1.0
        r[:, :, bad] = np.moveaxis(u @ vt, 0, 2)
    s = tmul(r, t)
    s = 0.5 * (s + s.transpose(1, 0, 2))
    return r, s
