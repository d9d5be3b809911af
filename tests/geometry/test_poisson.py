"""The sine-transform solver of the template's pinned Laplacian against SuperLU and the residual."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from sdm_core.geometry._operators import template_operators
from sdm_core.geometry._poisson import build_face_poisson
from sdm_core.geometry.template import get_template


@pytest.mark.parametrize("res", ["4.8k", "19.2k"])
def test_solution_equals_superlu_and_has_a_rounding_residual(res):
    tpl = get_template(res)
    ops = template_operators(tpl)
    pinned = tpl.laplacian.tocsr()[1:, 1:]
    assert ops.poisson is not None
    rng = np.random.default_rng(0)
    b = rng.normal(size=(tpl.n_vertices - 1, 7))
    x = ops.poisson.solve(b)
    ref = ops.pinned_laplacian.solve(b)
    assert np.abs(x - ref).max() < 1e-11 * np.abs(ref).max()
    assert np.abs(pinned @ x - b).max() < 1e-10 * np.abs(b).max()
    one = ops.poisson.solve(b[:, 3])  # a single right-hand side, as a vector
    assert one.shape == (tpl.n_vertices - 1,) and np.allclose(one, x[:, 3], rtol=0, atol=1e-12 * np.abs(x).max())


def test_order_covers_every_row_once_and_faces_come_first():
    tpl = get_template("4.8k")
    solver = template_operators(tpl).poisson
    assert np.array_equal(np.sort(solver.order), np.arange(tpl.n_vertices - 1))
    m = tpl.cells - 1
    assert solver.m == m and solver.n_interior == 6 * m * m
    grid = tpl.grid[1:][solver.order]
    on_faces = ((grid == 0) | (grid == tpl.cells)).sum(axis=1)
    assert (on_faces[:solver.n_interior] == 1).all() and (on_faces[solver.n_interior:] >= 2).all()
    first_face = grid[:m * m]  # the x = 0 face in row-major (y, z) order
    assert (first_face[:, 0] == 0).all()
    assert np.array_equal(first_face[:, 1:], np.stack(np.meshgrid(np.arange(1, m + 1), np.arange(1, m + 1),
                                                                  indexing="ij"), -1).reshape(-1, 2))


def test_ordered_solve_is_the_solve_in_its_row_order():
    tpl = get_template("4.8k")
    solver = template_operators(tpl).poisson
    b = np.random.default_rng(1).normal(size=(tpl.n_vertices - 1, 3))
    ordered = b[solver.order]
    x_int, x_skel = solver.solve_ordered(np.ascontiguousarray(ordered[:solver.n_interior]),
                                         np.ascontiguousarray(ordered[solver.n_interior:]))
    assert np.array_equal(np.r_[x_int, x_skel], solver.solve(b)[solver.order])


def test_a_template_that_is_not_the_grid_stencil_gets_no_solver():
    """Moved vertices change the cotangent weights: the face blocks are no longer the 5-point stencil."""
    tpl = get_template("4.8k")
    i, j = tpl.edges.T
    w = tpl.cot_weights * (1.0 + 0.01 * np.sin(np.arange(len(i))))
    n = tpl.n_vertices
    adj = sp.csr_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    lap = (sp.diags(np.asarray(adj.sum(axis=1)).ravel()) - adj).tocsr()
    assert build_face_poisson(tpl, lap[1:, 1:]) is None
    shuffled = tpl.grid.copy()
    shuffled[1:] = np.random.default_rng(0).permutation(shuffled[1:])  # the faces' members are not their grid
    assert build_face_poisson(dataclasses.replace(tpl, grid=shuffled), tpl.laplacian.tocsr()[1:, 1:]) is None
    assert build_face_poisson(tpl, tpl.laplacian.tocsr()[1:, 1:]) is not None
    coupled = tpl.laplacian.tolil()  # a weight between two vertices of different faces' interiors
    interior = template_operators(tpl).poisson.order[:2] + 1
    far = template_operators(tpl).poisson.order[template_operators(tpl).poisson.n_interior - 1] + 1
    coupled[interior[0], far] = coupled[far, interior[0]] = -0.5
    assert build_face_poisson(tpl, coupled.tocsr()[1:, 1:]) is None


def test_a_template_with_one_interior_row_per_face_gets_no_solver():
    from sdm_core.geometry.template import _build

    tiny = _build(2)  # 2 cells per side: each face has one interior vertex, its first and last row at once
    assert build_face_poisson(tiny, tiny.laplacian.tocsr()[1:, 1:]) is None
