"""Chamfer distance against a brute-force oracle; surface sampling."""

import numpy as np
import pytest
import trimesh

from sdm_core.exceptions import InvalidInputError, MeshError
from sdm_core.geometry.chamfer import chamfer_distance, sample_surface


def _brute(a, b):
    d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return d.min(1).mean() + d.min(0).mean()


def test_matches_brute_force():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(300, 3)), rng.normal(size=(200, 3)) + 0.5
    assert chamfer_distance(a, b) == pytest.approx(_brute(a, b), rel=1e-12)
    assert chamfer_distance(a, a) == 0.0


def test_meshes_are_sampled_with_a_seed():
    box = trimesh.creation.box([1, 1, 1])
    moved = box.copy().apply_translation([0.1, 0, 0])
    d1 = chamfer_distance(box, moved, points=4000, seed=1)
    assert d1 == chamfer_distance(box, moved, points=4000, seed=1)
    assert 0.0 < d1 < 2 * 0.1 ** 2


def test_sample_surface_lies_on_the_surface_uniformly():
    box = trimesh.creation.box([2.0, 1.0, 1.0])
    points, normals = sample_surface(box, 20000, seed=0)
    assert np.allclose(np.abs(points / [1.0, 0.5, 0.5]).max(axis=1), 1.0)  # on the box's boundary
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    # the two 2x1 faces normal to y hold 4 of the 10 area units
    share = np.mean(np.isclose(np.abs(points[:, 1]), 0.5))
    assert share == pytest.approx(0.4, abs=0.02)


def test_bad_inputs():
    with pytest.raises(InvalidInputError, match=r"a must be a mesh or an \(n, 3\) array"):
        chamfer_distance(np.zeros((0, 3)), np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match="b contains NaN"):
        chamfer_distance(np.zeros((2, 3)), [[np.nan, 0, 0]])
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(MeshError, match="no surface area to sample"):
        sample_surface(flat, 10)
