"""Deformation features: identity, exact affine cases, consistency of rotations, polar decomposition."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdm_core.exceptions import InvalidInputError
from sdm_core.geometry import features as features_module
from sdm_core.geometry.features import (
    deformation_gradients,
    extract_features,
    features_to_gradients,
    gradient_columns,
    polar_decompose,
)
from sdm_core.geometry.template import get_template

IDENTITY = [0, 0, 0, 1, 0, 0, 1, 0, 1]


@pytest.mark.parametrize("res", ["4.8k", "19.2k"])
def test_undeformed_template_is_identity(res):
    t = get_template(res)
    f = extract_features(t.vertices + [3.0, -1.0, 2.0], template=t)  # translation does not matter
    assert f.shape == (t.n_vertices, 9)
    assert np.abs(f - IDENTITY).max() < 1e-9


@pytest.mark.parametrize("rotvec,scale", [([0.3, -1.2, 0.5], [2.0, 0.5, 3.0]), ([0.0, 2.5, 0.0], [0.1, 1.0, 1.0]),
                                          ([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])])
def test_rotated_and_anisotropically_scaled_template_is_exact(rotvec, scale):
    t = get_template("4.8k")
    rot = Rotation.from_rotvec(rotvec).as_matrix()
    f = extract_features(t.vertices @ (rot @ np.diag(scale)).T, template=t)
    expected = np.r_[rotvec, scale[0], 0, 0, scale[1], 0, scale[2]]
    assert np.abs(f - expected).max() < 1e-9
    grads = deformation_gradients(t.vertices @ (rot @ np.diag(scale)).T, template=t)
    assert np.abs(grads - rot @ np.diag(scale)).max() < 1e-9


def test_batch_equals_one_at_a_time():
    t = get_template("4.8k")
    x, y, z = t.vertices.T
    bent = np.stack([x + 0.3 * y ** 2, y, z * (1 + 0.5 * y)], 1)
    batch = np.stack([bent, t.vertices * [1, 2, 3], bent * 2])
    f = extract_features(batch, template=t)
    assert f.shape == (3, t.n_vertices, 9)
    for k in range(3):
        assert np.allclose(f[k], extract_features(batch[k], template=t), atol=1e-12)


def test_rotations_are_consistent_beyond_pi():
    """A 270-degree twist: the principal rotation vector jumps by ~2 pi, the features do not."""
    t = get_template("4.8k")
    p = t.vertices * [0.3, 1.0, 0.3]
    x, y, z = p.T
    ang = (y + 0.5) * 1.5 * np.pi
    twisted = np.stack([x * np.cos(ang) - z * np.sin(ang), y, x * np.sin(ang) + z * np.cos(ang)], 1)
    f = extract_features(twisted, template=t)
    i, j = t.edges.T
    jumps = np.linalg.norm(f[i, :3] - f[j, :3], axis=1)
    rot, _ = polar_decompose(deformation_gradients(twisted, template=t))
    principal = Rotation.from_matrix(rot).as_rotvec()
    assert np.linalg.norm(principal[i] - principal[j], axis=1).max() > 2 * np.pi - 0.5
    assert jumps.max() < np.pi
    # the top cap turned by -270 degrees about y (x -> z), represented as such (not as +90)
    top = t.grid[:, 1] == t.cells
    assert np.allclose(np.median(f[top, :3], axis=0), [0, -1.5 * np.pi, 0], atol=0.01)


def test_polar_decomposition():
    rng = np.random.default_rng(0)
    t = rng.normal(size=(500, 3, 3))
    r, s = polar_decompose(t)
    assert np.allclose(r @ s, t, atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(s, np.swapaxes(s, 1, 2))
    negative = np.linalg.det(t) < 0  # flipped: S carries the reflection, R stays proper
    assert negative.any() and (np.linalg.eigvalsh(s[negative]).min(axis=1) < 0).all()
    with pytest.raises(InvalidInputError, match=r"gradients must have shape \(\.\.\., 3, 3\)"):
        polar_decompose(np.zeros((4, 3)))


def test_features_to_gradients_inverts_the_feature_map():
    t = get_template("4.8k")
    x, y, z = t.vertices.T
    bent = np.stack([x + 0.3 * y ** 2, y * 1.5, z + 0.2 * x * y], 1)
    f = extract_features(bent, template=t)
    assert np.allclose(features_to_gradients(f), deformation_gradients(bent, template=t), atol=1e-12)


def test_rodrigues_formula_against_scipy_over_several_blocks_and_at_its_edge_angles():
    """R S from features by the tan(t/2) form, against scipy's rotation matrices: angles 0 (exactly and
    below any float's square), near and at pi, beyond 2 pi, huge; float32 features as their float64
    conversion; two full blocks and a partial one."""
    rng = np.random.default_rng(4)
    n = 2 * features_module._RS_BLOCK + 5
    f = np.empty((n, 9))
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angles = rng.uniform(0.0, 7.0, n)
    edges = [0.0, 1e-200, 1e-12, 1e-4, np.pi - 1e-9, np.pi, np.pi + 1e-9, 2 * np.pi, 10.0, 1e6]
    angles[:len(edges)] = edges
    angles[-len(edges):] = edges  # in the partial last block too
    f[:, :3] = axis * angles[:, None]
    f[:, 3:] = rng.normal(size=(n, 6))
    upper = [0, 1, 2, 1, 3, 4, 2, 4, 5]
    expected = Rotation.from_rotvec(f[:, :3]).as_matrix() @ f[:, 3:][:, upper].reshape(n, 3, 3)
    assert np.abs(features_to_gradients(f) - expected).max() <= 1e-12 * max(1.0, np.abs(expected).max())
    single = f.astype(np.float32)
    assert np.array_equal(features_to_gradients(single), features_to_gradients(single.astype(np.float64)))
    # the reconstruction's layout of the same products: row 3v + s, column r B + b
    batch = f[:3 * 20000].reshape(3, 20000, 9)
    cols = gradient_columns(batch)
    want = features_to_gradients(batch).transpose(1, 3, 2, 0).reshape(3 * 20000, 9)
    assert np.array_equal(cols, want)


def test_bad_inputs():
    t = get_template("4.8k")
    with pytest.raises(InvalidInputError, match=r"vertices must have shape \(2402, 3\) or \(B, 2402, 3\)"):
        extract_features(np.zeros((10, 3)), template=t)
    bad = t.vertices.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidInputError, match="vertices contains NaN"):
        deformation_gradients(bad, template=t)
    with pytest.raises(InvalidInputError, match=r"features must have shape \(V, 9\)"):
        features_to_gradients(np.zeros((10, 8)))
    with pytest.raises(InvalidInputError, match="features contains NaN"):
        features_to_gradients(np.full((10, 9), np.nan))
