"""Registration of the template onto analytic and awkward parts, quality figures, and bad input."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from sdm_core.exceptions import InvalidInputError, MeshError
from sdm_core.geometry.chamfer import sample_surface
from sdm_core.geometry.registration import RegistrationConfig, flipped_share, register_part
from sdm_core.geometry.template import get_template


def tapered_box():
    m = trimesh.creation.box([1, 1, 1])
    v = m.vertices.copy()
    s = np.where(v[:, 1] > 0, 0.5, 1.0)
    v[:, 0] *= s
    v[:, 2] *= s
    return trimesh.Trimesh(v * [0.2, 1, 0.2], m.faces)


def bent_slab():
    m = trimesh.creation.box([1.0, 0.06, 0.5]).subdivide().subdivide().subdivide().subdivide()
    v = m.vertices
    ang = v[:, 0] * 1.2
    return trimesh.Trimesh(np.stack([(1 + v[:, 1]) * np.sin(ang), (1 + v[:, 1]) * np.cos(ang) - 1, v[:, 2]], 1),
                           m.faces)


def turned_leg() -> trimesh.Trimesh:
    """A lathe-turned chair leg (y up): a revolved profile with a bulb and a taper."""
    y = np.linspace(0.0, 0.7, 40)
    r = 0.022 + 0.012 * np.exp(-((y - 0.5) / 0.05) ** 2) - 0.008 * y / 0.7
    profile = np.vstack([[0.0, 0.0], np.stack([r, y], 1), [0.0, 0.7]])
    leg = trimesh.creation.revolve(profile, sections=48)  # about z
    return leg.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))


def open_shell():
    c = trimesh.creation.cylinder(radius=0.3, height=1.0, sections=48)
    centers = c.triangles_center
    shell = trimesh.Trimesh(c.vertices, c.faces[(centers[:, 0] > 0) & (np.abs(centers[:, 2]) < 0.49)])
    shell.remove_unreferenced_vertices()
    assert not shell.is_watertight
    return shell


# measured (10K quality points, RegistrationConfig defaults): cylinder 4.1e-5, sphere 6.7e-5, tapered 3.9e-5
# relative at both resolutions, i.e. within 1.1-1.5x the Chamfer of the part against a resampling of itself
ANALYTIC = {
    "cylinder": lambda: trimesh.creation.cylinder(radius=0.1, height=1.0, sections=64),
    "sphere": lambda: trimesh.creation.icosphere(4, radius=0.5),
    "tapered": tapered_box,
}


@pytest.mark.parametrize("name", sorted(ANALYTIC))
def test_analytic_shapes_reach_the_stated_chamfer(name):
    mesh = ANALYTIC[name]()
    reg = register_part(mesh, resolution="4.8k", name=name)
    assert reg.vertices.shape == (2402, 3)
    assert reg.chamfer_relative < 1e-4
    assert reg.chamfer < 2.0 * reg.chamfer_floor
    assert reg.flipped_share < 0.01
    assert np.allclose(reg.box.center, mesh.bounds.mean(axis=0))
    assert reg.mesh().is_watertight  # the template's connectivity


def test_default_resolution_on_a_cylinder():
    reg = register_part(ANALYTIC["cylinder"]())
    assert reg.template.n_faces == 19200 and reg.vertices.shape == (9602, 3)
    assert reg.chamfer_relative < 1e-4 and reg.flipped_share < 0.005
    assert "19.2k template" in reg.summary()


@pytest.mark.parametrize("make", [bent_slab, open_shell, lambda: trimesh.creation.box([1.0, 0.02, 0.6])],
                         ids=["curved", "open", "thin"])
def test_awkward_parts_register_sensibly(make):
    mesh = make()
    reg = register_part(mesh, resolution="4.8k")
    assert reg.chamfer < 2.0 * reg.chamfer_floor and reg.flipped_share < 0.02
    points, _ = sample_surface(mesh, 5000, seed=3)
    assert cKDTree(reg.vertices).query(points)[0].max() < 0.04 * np.linalg.norm(mesh.extents)


def test_multi_component_part_is_covered_by_one_bridging_surface():
    posts = trimesh.util.concatenate([trimesh.creation.box([0.2, 1, 0.2]).apply_translation([x, 0, 0])
                                      for x in (-0.4, 0.4)])
    reg = register_part(posts, resolution="4.8k")
    points, _ = sample_surface(posts, 5000, seed=3)
    # every post is reached (the outer faces closely); the membrane between them is what the docs describe
    assert cKDTree(reg.vertices).query(points)[0].max() < 0.1 * np.linalg.norm(posts.extents)
    assert 1e-3 < reg.chamfer_relative < 2e-2


def test_translation_invariance():
    cyl = ANALYTIC["cylinder"]()
    a = register_part(cyl, resolution="4.8k")
    b = register_part(cyl.copy().apply_translation([5.0, -2.0, 1.0]), resolution="4.8k")
    assert np.abs(b.vertices - [5.0, -2.0, 1.0] - a.vertices).max() < 1e-9


def test_flipped_share_detects_a_fold():
    t = get_template("4.8k")
    assert flipped_share(t, t.vertices) == 0.0
    folded = t.vertices.copy()
    # a pleat: one row of the top face pushed past the next row, so the cells between them turn over
    row = (t.grid[:, 1] == t.cells) & (t.grid[:, 0] == 10) & (t.grid[:, 2] > 0) & (t.grid[:, 2] < t.cells)
    folded[row, 0] += 0.08
    assert flipped_share(t, folded) == pytest.approx(2 * 18 / t.n_faces, abs=4 / t.n_faces)


def _flat():
    return trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], [[0, 1, 2], [0, 2, 3]], process=False)


def test_flat_part_needs_min_extent():
    with pytest.raises(MeshError, match=r"part 'seat': the bounding box has zero volume \(no extent along y\); "
                                        "give the part a thickness or pass min_extent"):
        register_part(_flat(), resolution="4.8k", name="seat")
    reg = register_part(_flat(), resolution="4.8k", min_extent=0.01)
    assert reg.box.half_size[1] == pytest.approx(0.005 * np.sqrt(2))
    assert reg.chamfer_relative < 1e-3


def test_bad_meshes():
    empty = trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
    with pytest.raises(MeshError, match=r"part 'leg': the mesh is empty \(0 vertices, 0 faces\)"):
        register_part(empty, name="leg")
    nan = trimesh.creation.box()
    nan.vertices[0, 0] = np.nan
    with pytest.raises(MeshError, match="part 'leg': 1 vertices are NaN or infinite"):
        register_part(nan, name="leg")
    point = trimesh.Trimesh([[1.0, 2, 3]] * 3, [[0, 1, 2]], process=False)
    with pytest.raises(MeshError, match="part 'leg': all vertices of the mesh are one point"):
        register_part(point, name="leg")
    with pytest.raises(MeshError, match="part 'leg': expected a mesh with vertices and faces"):
        register_part(np.zeros((10, 3)), name="leg")


def test_bad_options():
    cyl = ANALYTIC["cylinder"]()
    with pytest.raises(InvalidInputError, match=r"`RegistrationConfig.plane_weight` must be a float in the range \[0, 1\]; got 1.5"):
        RegistrationConfig(plane_weight=1.5)
    with pytest.raises(InvalidInputError, match="`config` must be a RegistrationConfig; got dict"):
        register_part(cyl, config={"plane_weight": 0.5})
    with pytest.raises(InvalidInputError, match=r"min_extent must be in \[1e-6, 1\) \(a fraction of the diagonal\); got 2.0"):
        register_part(cyl, min_extent=2.0)
    with pytest.raises(InvalidInputError, match="resolution must be one of"):
        register_part(cyl, resolution="1k")


def test_samples_are_queried_in_z_order_and_pool_workers_use_one_thread(monkeypatch):
    from sdm_core.datasets.preparation import _one_thread_per_worker
    from sdm_core.geometry import registration
    from sdm_core.geometry.registration import _morton_order

    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float)
    shuffled = np.random.default_rng(0).permutation(8)
    # the Z-order curve of the cube's corners: x is the lowest bit, then y, then z
    assert np.array_equal(corners[shuffled][_morton_order(corners[shuffled])], corners)
    points = np.random.default_rng(1).random((500, 3))
    assert sorted(_morton_order(points)) == list(range(500))
    monkeypatch.setattr(registration, "QUERY_WORKERS", -1)
    _one_thread_per_worker()
    assert registration.QUERY_WORKERS == 1


def test_register_parts_registers_each_distinct_mesh_once_and_moves_it_onto_its_copies(monkeypatch):
    """Copies (same faces, vertices moved by one translation) get the first one's registration moved by
    the difference of their box centres: equal to their own registration to rounding (the oracle), with
    `copy_of` naming the original; a mesh that is not a copy (scaled, or moved beyond the tolerance in one
    vertex only) is registered itself."""
    from sdm_core.geometry import registration as reg_module
    from sdm_core.geometry.registration import register_parts

    cfg = RegistrationConfig(stiffness=(10.0, 1.0), iterations=3, samples=3000, quality_points=500)
    leg = turned_leg()
    moved = leg.copy()
    moved.apply_translation([0.7, -0.2, 1.3])
    scaled = leg.copy()
    scaled.apply_scale(1.5)
    bent = moved.copy()
    vertices = bent.vertices.copy()
    vertices[0] += 1e-6
    bent = trimesh.Trimesh(vertices, bent.faces, process=False)
    calls = []
    original = reg_module.register_part
    monkeypatch.setattr(reg_module, "register_part", lambda mesh, **kw: calls.append(kw["name"]) or original(mesh, **kw))
    regs = register_parts([leg, moved, scaled, bent, moved], resolution="4.8k", config=cfg,
                          names=["a", "b", "c", "d", "e"])
    assert calls == ["a", "c", "d"]
    assert [r.copy_of for r in regs] == [None, "a", None, None, "a"] and [r.name for r in regs] == list("abcde")
    own = original(moved, resolution="4.8k", config=cfg, name="b")
    for r in (regs[1], regs[4]):
        assert np.abs(r.vertices - own.vertices).max() < 1e-12 and not r.vertices.flags.writeable
        assert np.allclose(r.box.center, own.box.center) and r.chamfer_relative == pytest.approx(own.chamfer_relative)
        assert r.seconds == 0.0
    with pytest.raises(InvalidInputError, match="names must give one name per mesh; got 1 names for 2 meshes"):
        register_parts([leg, moved], resolution="4.8k", config=cfg, names=["a"])
