import numpy as np
import pytest
import trimesh

from sdm_core.datasets import make_shape
from sdm_core.exceptions import InvalidInputError, MeshError
from sdm_core.io.meshes import load_labeled_mesh
from sdm_core.io.shape_folder import read_shape_folder, write_shape_folder


def test_round_trip_and_formats(tmp_path):
    s = make_shape("chair", 2)
    parts = [(p.name, p.label, p.mesh) for p in s.shape.parts]
    root = write_shape_folder(tmp_path / "chair", s.layout, parts)
    layout, back = read_shape_folder(root)
    assert layout.names == s.layout.names
    for (n, _, a), (m, _, b) in zip(parts, back):
        assert n == m and np.allclose(a.vertices, b.vertices, atol=1e-6)
    grouped = load_labeled_mesh(root / "shape.obj")  # one group per part, read back by name
    assert set(grouped.names) == set(layout.names)
    glb = trimesh.load(root / "shape.glb")
    assert set(glb.graph.nodes_geometry) == set(layout.names)
    ply = trimesh.load(root / "shape.ply")
    assert len(ply.vertices) == sum(len(m.vertices) for _, _, m in parts) and len(np.unique(ply.visual.vertex_colors, axis=0)) > 1
    assert (root / "preview.png").read_bytes()[:4] == b"\x89PNG"


def test_analysis_reads_a_shape_folder(tmp_path):
    from sdm_core.io.meshes import load_shape

    s = make_shape("table", 1)
    root = write_shape_folder(tmp_path / "t", s.layout, [(p.name, p.label, p.mesh) for p in s.shape.parts],
                              preview=False)
    assert set(load_shape(root).names) == set(s.layout.names)  # parts/, not shape.obj/ply/glb


def test_errors(tmp_path):
    s = make_shape("mug", 0)
    with pytest.raises(InvalidInputError, match="`parts` must hold at least one"):
        write_shape_folder(tmp_path / "x", s.layout, [])
    with pytest.raises(InvalidInputError, match=r"parts \['lid'\] are not in the layout"):
        write_shape_folder(tmp_path / "x", s.layout, [("lid", "lid", trimesh.creation.box())])
    with pytest.raises(MeshError, match="is not a shape folder"):
        read_shape_folder(tmp_path)
