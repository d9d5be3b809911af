"""An exact fast solver for the template's pinned cotangent Laplacian (the reconstruction's one solve).

Inside each face of the template cube the cotangent Laplacian is the 5-point stencil of the face's
grid (the diagonals of its right isosceles triangles weigh ``cot 90° = 0``). With the cube's edges and
corners (the *skeleton*) eliminated, each face's interior block is ``w (T ⊗ I + I ⊗ T)`` with the
Dirichlet second difference ``T``, which the orthonormal sine transform ``Q`` diagonalizes:
``(w (T ⊗ I + I ⊗ T))^-1 = (Q ⊗ Q) diag(1 / (w (λ_i + λ_j))) (Q ⊗ Q)``. The skeleton's unknowns solve
the dense Schur complement ``A_SS - A_SI A_II^-1 A_IS`` (a few hundred rows, Cholesky-factored once).

Per right-hand side the work is two 2-D sine transforms per face as matrix products (about 3 MFlop at
19.2K, dense and cache-friendly) against SuperLU's sparse triangular solves (1.4 MFlop that run at
memory speed): RESULTS.md "Generation" measures the two side by side. The coupling between a face and
the skeleton only reaches the face's outermost interior rows and columns (its *rim*), so the
skeleton's right-hand side needs the rim of the interior solution only, and the correction of the
interior by the skeleton's values is a rank-4 term in the transformed basis: neither needs a third
transform.

The solution agrees with SuperLU's to rounding (about 1e-13 relative at 19.2K; the tests allow 1e-11). A template whose face blocks
are not this stencil (any other mesh) gets ``None`` from :func:`build_face_poisson`, and the
reconstruction keeps SuperLU.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .template import Template

__all__ = ["FacePoisson", "build_face_poisson"]

#: the face blocks must equal ``w`` times the 5-point stencil to this relative tolerance
_STENCIL_TOL = 1e-12
#: skeleton columns per block while the Schur complement is assembled (bounds its memory at 80 cells)
_SCHUR_BLOCK = 64


@dataclass(frozen=True, eq=False)
class FacePoisson:
    """The solver for one template; rows of its right-hand sides are in the order of :attr:`order`.

    ``order`` lists pinned-system rows (vertex ``k + 1`` is row ``k``): the six faces' interiors, face
    by face in the grid's row-major ``(u, v)`` order, then the skeleton. :meth:`solve_ordered` takes
    and returns arrays in that order, so a caller that builds its right-hand side in that order (one
    row permutation of its own operator, once) never gathers or scatters.
    """

    m: int  # interior grid points per face side (cells - 1)
    order: np.ndarray  # (V-1,) pinned rows: interiors (6 m^2), then the skeleton
    q: np.ndarray  # (m, m) orthonormal sine transform (symmetric, its own inverse)
    q_rim: np.ndarray  # (2, m) its first and last rows
    inv_eig: np.ndarray  # (6, m, m, 1) 1 / (w_f (λ_i + λ_j))
    skel_from_rows: sp.csr_matrix  # (S, 12 m): A_SI restricted to the rim rows u in {0, m-1}
    skel_from_cols: sp.csr_matrix  # (S, 12 m): A_SI on the rim columns v in {0, m-1}, rows 1..m-2
    rows_from_skel: sp.csr_matrix  # their transposes (A_IS is A_SI^T)
    cols_from_skel: sp.csr_matrix
    schur: tuple | None  # scipy.linalg.cho_factor of the skeleton's Schur complement

    @property
    def n_interior(self) -> int:
        return 6 * self.m * self.m

    def solve_ordered(self, b_interior: np.ndarray, b_skeleton: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(x_interior, x_skeleton)`` for right-hand sides ``(6 m^2, K)`` and ``(S, K)`` (C order)."""
        k = b_interior.shape[1]
        spec = self._transform(b_interior.reshape(6, self.m, self.m, k))
        spec *= self.inv_eig  # the interiors' solution with the skeleton at 0, in the sine basis
        y_rows, y_cols = self._rims(spec)
        r_skel = b_skeleton - self.skel_from_rows @ y_rows - self.skel_from_cols @ y_cols
        x_skel = sla.cho_solve(self.schur, r_skel, check_finite=False)
        spec -= self._rim_transform(self.rows_from_skel @ x_skel, self.cols_from_skel @ x_skel) * self.inv_eig
        return self._transform(spec).reshape(self.n_interior, k), x_skel

    def solve(self, rhs) -> np.ndarray:
        """``x`` with ``A x = rhs`` for rhs ``(V-1,)`` or ``(V-1, K)`` in pinned-system row order."""
        b = np.asarray(rhs, dtype=float)
        cols = b.reshape(len(b), -1)
        x_int, x_skel = self.solve_ordered(np.ascontiguousarray(cols[self.order[:self.n_interior]]),
                                           np.ascontiguousarray(cols[self.order[self.n_interior:]]))
        out = np.empty_like(cols)
        out[self.order[:self.n_interior]] = x_int
        out[self.order[self.n_interior:]] = x_skel
        return out.reshape(b.shape)

    def _transform(self, x: np.ndarray) -> np.ndarray:
        """``Q X Q`` for every face and column of ``x`` (6, m, m, K): two products with the sine matrix."""
        m, k = self.m, x.shape[-1]
        along_u = np.matmul(self.q, x.reshape(6, m, m * k))
        return np.matmul(self.q, along_u.reshape(6 * m, m, k)).reshape(6, m, m, k)

    def _rims(self, spec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rim rows and rim columns of ``Q spec Q``, as (12 m, K) arrays in the rim layouts."""
        m, k = self.m, spec.shape[-1]
        rows = np.matmul(self.q, np.matmul(self.q_rim, spec.reshape(6, m, m * k)).reshape(12, m, k))
        cols = np.matmul(self.q, np.matmul(self.q_rim, spec.reshape(6 * m, m, k)).reshape(6, m, 2 * k))
        return rows.reshape(12 * m, k), cols.reshape(12 * m, k)

    def _rim_transform(self, g_rows: np.ndarray, g_cols: np.ndarray) -> np.ndarray:
        """``Q G Q`` for a G that is zero off its rim: ``Q[:, rim] (G_rows Q) + (Q G_cols) Q[rim, :]``."""
        m, k = self.m, g_rows.shape[-1]
        rows_q = np.matmul(self.q, g_rows.reshape(12, m, k)).reshape(6, 2, m * k)
        out = np.matmul(self.q_rim.T, rows_q).reshape(6, m, m, k)
        q_cols = np.matmul(self.q, g_cols.reshape(6, m, 2 * k)).reshape(6 * m, 2, k)
        out += np.matmul(self.q_rim.T, q_cols).reshape(6, m, m, k)
        return out


def build_face_poisson(template: Template, pinned: sp.spmatrix) -> FacePoisson | None:
    """The solver for `pinned` (the template's Laplacian without vertex 0), or None when its face
    blocks are not a multiple of the 5-point stencil (then the caller keeps its sparse factor)."""
    c = template.cells
    m = c - 1
    if m < 2:  # a face's first and last interior rows coincide: the rim layouts would count them twice
        return None
    grid = template.grid[1:]
    a = sp.csr_matrix(pinned)
    faces = []
    for axis in range(3):
        u_axis, v_axis = (x for x in range(3) if x != axis)
        for side in (0, c):
            inside = ((grid[:, axis] == side) & (grid[:, u_axis] > 0) & (grid[:, u_axis] < c)
                      & (grid[:, v_axis] > 0) & (grid[:, v_axis] < c))
            rows = np.flatnonzero(inside)
            if len(rows) != m * m:
                return None
            face = np.empty(m * m, dtype=np.int64)
            face[(grid[rows, u_axis] - 1) * m + grid[rows, v_axis] - 1] = rows
            faces.append(face)
    interior = np.concatenate(faces)
    is_interior = np.zeros(a.shape[0], dtype=bool)
    is_interior[interior] = True
    skeleton = np.flatnonzero(~is_interior)

    second = sp.diags([-np.ones(m - 1), 2.0 * np.ones(m), -np.ones(m - 1)], [-1, 0, 1])
    stencil = (sp.kron(second, sp.eye(m)) + sp.kron(sp.eye(m), second)).tocsr()
    weights = np.empty(6)
    inner = a[interior][:, interior].tocoo()
    across = (inner.row // (m * m)) != (inner.col // (m * m))
    if across.any() and np.abs(inner.data[across]).max() > _STENCIL_TOL * np.abs(inner.data).max():
        return None  # the faces' interiors couple to each other
    for f, face in enumerate(faces):
        block = a[face][:, face]
        weights[f] = block[0, 0] / 4.0
        if not weights[f] > 0 or abs(block - weights[f] * stencil).max() > _STENCIL_TOL * weights[f]:
            return None

    j = np.arange(1, m + 1)
    q = np.sqrt(2.0 / (m + 1)) * np.sin(np.pi * np.outer(j, j) / (m + 1))
    lam = 2.0 - 2.0 * np.cos(np.pi * j / (m + 1))
    inv_eig = (1.0 / (weights[:, None, None] * (lam[:, None] + lam[None, :])))[..., None]

    # A_SI on the rim layouts: rows u in {0, m-1} (all v), columns v in {0, m-1} (u in 1..m-2 only)
    local = np.arange(6 * m * m).reshape(6, m, m)
    coupling = a[skeleton][:, interior].tocsc()
    if coupling[:, np.setdiff1d(local, np.r_[local[:, [0, -1], :].ravel(), local[:, :, [0, -1]].ravel()])].nnz:
        return None  # a face couples to the skeleton beyond its rim
    in_cols = np.ones((6, m, 2))
    in_cols[:, [0, -1], :] = 0.0
    from_rows = coupling[:, local[:, [0, -1], :].ravel()].tocsr()
    from_cols = (coupling[:, local[:, :, [0, -1]].ravel()] @ sp.diags(in_cols.ravel())).tocsr()
    solver = FacePoisson(m, np.r_[interior, skeleton], q, np.ascontiguousarray(q[[0, -1]]), inv_eig,
                         from_rows, from_cols, from_rows.T.tocsr(), from_cols.T.tocsr(), None)

    # Schur complement A_SS - A_SI A_II^-1 A_IS, a block of skeleton columns at a time
    n_skel = len(skeleton)
    schur = a[skeleton][:, skeleton].toarray()
    for start in range(0, n_skel, _SCHUR_BLOCK):
        unit = np.zeros((n_skel, min(_SCHUR_BLOCK, n_skel - start)))
        unit[np.arange(start, start + unit.shape[1]), np.arange(unit.shape[1])] = 1.0
        spec = solver._rim_transform(solver.rows_from_skel @ unit, solver.cols_from_skel @ unit) * inv_eig
        y_rows, y_cols = solver._rims(spec)
        schur[:, start:start + unit.shape[1]] -= solver.skel_from_rows @ y_rows + solver.skel_from_cols @ y_cols
    schur = 0.5 * (schur + schur.T)
    return replace(solver, schur=sla.cho_factor(schur, lower=True))
