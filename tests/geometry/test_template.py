"""The template box: counts, closedness, orientation, cotangent weights, prolongation."""

import numpy as np
import pytest

from sdm_core.exceptions import InvalidInputError
from sdm_core.geometry.template import RESOLUTIONS, get_template, parse_resolution


@pytest.mark.parametrize("name,faces,cells", [("4.8k", 4800, 20), ("19.2k", 19200, 40), ("76.8k", 76800, 80)])
def test_counts_closed_and_oriented(name, faces, cells):
    t = get_template(name)
    assert (t.cells, t.n_faces, t.n_vertices, len(t.edges)) == (cells, faces, 6 * cells ** 2 + 2, 18 * cells ** 2)
    mesh = t.mesh()
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(1.0)  # positive: normals point outwards
    assert mesh.euler_number == 2
    assert np.allclose(mesh.bounds, [[-0.5] * 3, [0.5] * 3])
    assert get_template(faces) is t  # cached, one object per resolution


def test_cotangent_weights_of_the_right_triangle_grid():
    t = get_template("4.8k")
    # every axis edge is opposite two 45-degree angles (weight 1), every diagonal a right angle (weight 0)
    length = np.linalg.norm(t.vertices[t.edges[:, 0]] - t.vertices[t.edges[:, 1]], axis=1) * t.cells
    axis_edge = np.isclose(length, 1.0)
    assert np.allclose(t.cot_weights[axis_edge], 1.0)
    assert np.allclose(t.cot_weights[~axis_edge], 0.0)
    lap = t.laplacian
    assert abs(lap - lap.T).max() < 1e-12
    assert np.allclose(lap @ np.ones(t.n_vertices), 0.0)


def test_neighbours_match_edges():
    t = get_template("4.8k")
    pairs = {(int(a), int(b)) for a, b in t.edges}
    for v in (0, 100, 2401):
        ring = {int(n) for n in t.neighbors[v] if n >= 0}
        assert ring == {b for a, b in pairs if a == v} | {a for a, b in pairs if b == v}


def test_prolongation_is_exact_on_affine_deformations():
    coarse, fine = get_template("4.8k"), get_template("19.2k")
    a = np.array([[1.0, 0.2, 0.0], [0.0, 2.0, 0.3], [0.1, 0.0, 0.5]])
    out = coarse.prolong(coarse.vertices @ a.T + [1, 2, 3], fine)
    assert np.allclose(out, fine.vertices @ a.T + [1, 2, 3])


def test_restriction_picks_the_coarse_grid_from_the_fine_one():
    from sdm_core.geometry.template import restrict

    coarse, fine = get_template("4.8k"), get_template("19.2k")
    moved = fine.vertices * [2.0, 1.0, 0.5] + 1.0
    assert np.allclose(restrict(moved, fine, coarse), coarse.vertices * [2.0, 1.0, 0.5] + 1.0)
    with pytest.raises(InvalidInputError, match="cannot restrict from 20 to 40"):
        restrict(coarse.vertices, coarse, fine)


def test_prolongation_needs_a_multiple():
    with pytest.raises(InvalidInputError, match="cannot prolong from 40 to 20"):
        get_template("19.2k").prolong(get_template("19.2k").vertices, get_template("4.8k"))


@pytest.mark.parametrize("value", ["19.2K", " 19.2k", 19200, "19200"])
def test_parse_resolution(value):
    assert parse_resolution(value) == 19200 and 19200 in RESOLUTIONS


@pytest.mark.parametrize("value", ["20k", 1000, None, "big"])
def test_parse_resolution_rejects(value):
    with pytest.raises(InvalidInputError, match="resolution must be one of"):
        parse_resolution(value)
