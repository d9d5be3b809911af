"""Sparse operators of a template that features and reconstruction share (built once per template)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse import csgraph

from ._poisson import FacePoisson, build_face_poisson
from .template import Template

#: weight of the (otherwise unobserved) normal column at vertices whose one-ring is planar
_NORMAL_WEIGHT = 1.0


@dataclass(frozen=True, eq=False)
class TemplateOperators:
    """Everything the feature extraction and the reconstruction need that depends only on the template.

    The unknowns of the feature fit are, per coordinate ``r``, the rows ``t_i = T_i[r, :]`` of the
    deformation gradients, stacked as a ``3V`` vector. ``H`` is block-diagonal (the one-ring normal
    equations), ``C`` the ``(V-1, 3V)`` exact-reconstruction constraint and ``S = C H^-1 C^T`` its Schur
    complement, factored once.
    """

    template: Template
    grad_rhs: sp.csr_matrix  # (3V, V): P[:, r] -> 2 sum_j w_ij (P_i - P_j)[r] e_ij
    h_inv: np.ndarray  # (V, 3, 3) inverses of the one-ring normal matrices
    constraint: sp.csr_matrix  # (V-1, 3V)
    laplacian_rows: sp.csr_matrix  # (V-1, V) rows 1.. of the cotangent Laplacian
    schur: object  # factor of C H^-1 C^T (splu)
    rhs_from_gradients: sp.csr_matrix  # (V, 9V): vec(T[:, r, :]) -> (L q)[:, r]
    pinned_laplacian: object  # splu of L[1:, 1:]
    poisson: FacePoisson | None  # the fast exact solver of L[1:, 1:] (None: not the cube's grid stencil)
    rhs_ordered: sp.csr_matrix | None  # rows 1.. of rhs_from_gradients in the order of poisson.order
    bfs_levels: tuple  # ((vertices, parents), ...) from vertex 0 outwards
    face_fill: tuple  # per cube face: (interior vertices, boundary vertices, factor, coupling)


def _block_diag(blocks: np.ndarray) -> sp.csr_matrix:
    n = len(blocks)
    rows = np.repeat(np.arange(n), 9) * 3 + np.tile(np.repeat(np.arange(3), 3), n)
    cols = np.repeat(np.arange(n), 9) * 3 + np.tile(np.tile(np.arange(3), 3), n)
    return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(3 * n, 3 * n))


@functools.cache
def template_operators(template: Template) -> TemplateOperators:
    """The cached :class:`TemplateOperators` of `template` (a few hundred ms at 19.2K, once)."""
    v_count = template.n_vertices
    i, j = template.edges.T
    src, dst = np.r_[i, j], np.r_[j, i]
    weight = np.r_[template.cot_weights, template.cot_weights]
    e = template.vertices[src] - template.vertices[dst]

    # one-ring normal equations: H_i = 2 sum_j w_ij e_ij e_ij^T (+ n n^T where the ring is planar)
    blocks = np.zeros((v_count, 3, 3))
    np.add.at(blocks, src, 2.0 * weight[:, None, None] * e[:, :, None] * e[:, None, :])
    on_boundary = (template.grid == 0) | (template.grid == template.cells)
    planar = on_boundary.sum(axis=1) == 1
    face_axis = np.where(planar, np.argmax(on_boundary, axis=1), -1)
    scale = np.trace(blocks, axis1=1, axis2=2).mean()
    normals = np.zeros((v_count, 3))
    normals[planar, face_axis[planar]] = 1.0
    blocks += _NORMAL_WEIGHT * scale * normals[:, :, None] * normals[:, None, :]
    h_inv = np.linalg.inv(blocks)

    # P[:, r] -> g (3V): g_i = 2 sum_j w_ij (P_i - P_j)[r] e_ij
    rows = (3 * src[:, None] + np.arange(3)).ravel()
    vals = (2.0 * weight[:, None] * e).ravel()
    grad_rhs = (sp.csr_matrix((vals, (rows, np.repeat(src, 3))), shape=(3 * v_count, v_count))
                - sp.csr_matrix((vals, (rows, np.repeat(dst, 3))), shape=(3 * v_count, v_count)))

    # exact reconstruction: sum_j w_kj (t_k + t_j) . e_kj / 2 = (L P)_k[r], for k = 1..V-1
    half = 0.5 * weight[:, None] * e
    own = np.zeros((v_count, 3))
    np.add.at(own, src, half)
    gradients_to_rhs = (sp.csr_matrix((own.ravel(), (np.repeat(np.arange(v_count), 3), np.arange(3 * v_count))),
                                      shape=(v_count, 3 * v_count))
                        + sp.csr_matrix((half.ravel(), (np.repeat(src, 3), (3 * dst[:, None] + np.arange(3)).ravel())),
                                        shape=(v_count, 3 * v_count))).tocsr()
    constraint = gradients_to_rhs[1:]
    laplacian = template.laplacian.tocsr()
    h_inv_sparse = _block_diag(h_inv)
    schur = (constraint @ h_inv_sparse @ constraint.T).tocsc()
    schur_lu = spla.splu(schur, permc_spec="MMD_AT_PLUS_A")

    # reconstruction: b[:, r] = K vec(T[:, r, :]) with K = gradients_to_rhs (same map, all rows)
    pinned = spla.splu(laplacian[1:, 1:].tocsc(), permc_spec="MMD_AT_PLUS_A")
    poisson = build_face_poisson(template, laplacian[1:, 1:])
    rhs_ordered = None if poisson is None else gradients_to_rhs[1:][poisson.order].tocsr()

    # breadth-first levels from vertex 0 for the rotation-consistency pass
    order, pred = csgraph.breadth_first_order(template.adjacency, 0, directed=False, return_predecessors=True)
    level = np.zeros(v_count, dtype=np.int64)
    for v in order[1:]:
        level[v] = level[pred[v]] + 1
    levels = []
    for lev in range(1, level.max() + 1):
        members = np.flatnonzero(level == lev)
        levels.append((members, pred[members]))

    face_fill = tuple(_face_fill(template, axis, side) for axis in range(3) for side in (0, template.cells))
    h_inv.flags.writeable = False
    return TemplateOperators(template, grad_rhs.tocsr(), h_inv, constraint, laplacian[1:], schur_lu,
                             gradients_to_rhs, pinned, poisson, rhs_ordered, tuple(levels), face_fill)


def _face_fill(template: Template, axis: int, side: int):
    """Harmonic interpolation on one cube face: interior vertices from the face's boundary ring."""
    g = template.grid
    on_face = g[:, axis] == side
    members = np.flatnonzero(on_face)
    others = [a for a in range(3) if a != axis]
    ring = ((g[members][:, others] == 0) | (g[members][:, others] == template.cells)).any(axis=1)
    interior, boundary = members[~ring], members[ring]
    sub = template.adjacency[members][:, members]
    lap = sp.diags(np.asarray(sub.sum(axis=1)).ravel()) - sub
    pos = {v: k for k, v in enumerate(members)}
    ii = np.array([pos[v] for v in interior])
    bb = np.array([pos[v] for v in boundary])
    lap = lap.tocsr()
    factor = spla.splu(lap[ii][:, ii].tocsc(), permc_spec="MMD_AT_PLUS_A")
    coupling = -lap[ii][:, bb]
    return interior, boundary, factor, coupling.tocsr()
