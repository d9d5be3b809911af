"""`sdm refine --meshes`: a shape folder refined with its part meshes moving with their boxes."""

from types import SimpleNamespace

import numpy as np
import trimesh

from sdm_core.cli.main import main
from sdm_core.datasets import make_shape, perturb
from sdm_core.geometry import map_between_boxes
from sdm_core.io.shape_folder import read_shape_folder, write_shape_folder
from sdm_core.structures import Box


def _noisy_shape_folder(path):
    """A procedural chair whose boxes were perturbed, with each mesh carried into its perturbed box."""
    truth = make_shape("chair", 3)
    noisy = perturb(truth.layout, seed=2)
    parts = [(p.name, p.label, trimesh.Trimesh(map_between_boxes(p.mesh.vertices, truth.layout.part(p.name).box,
                                                                 noisy.part(p.name).box), p.mesh.faces,
                                               process=False)) for p in truth.shape.parts]
    write_shape_folder(path, noisy, parts, preview=False)
    return noisy, parts


def test_map_between_boxes_is_the_axis_aligned_box_map():
    # a collapsed part's box (half size 0 on z, as refinement may leave it; Box itself refuses it)
    a = SimpleNamespace(center=np.array([1.0, 2.0, 3.0]), half_size=np.array([0.5, 1.0, 0.0]))
    b = Box([0.0, 0.0, 0.0], [1.0, 0.5, 2.0])
    corners = np.array([[0.5, 1.0, 3.0], [1.5, 3.0, 3.0], [1.0, 2.0, 3.0]])
    # x and y scale onto the target; z (flat in the source) only moves
    assert np.allclose(map_between_boxes(corners, a, b), [[-1.0, -0.5, 0.0], [1.0, 0.5, 0.0], [0.0, 0.0, 0.0]])


def test_refine_meshes_moves_every_part_with_its_refined_box(tmp_path, capsys):
    noisy, parts = _noisy_shape_folder(tmp_path / "in")
    # the paper's band: the perturbation breaks it (it keeps every contact, which the default formulation admits)
    assert main(["refine", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--meshes", "--formulation", "paper"]) == 0
    layout, moved = read_shape_folder(tmp_path / "out")
    assert layout.extra["refinement"]["status"] == "optimal"
    assert layout.extra["refinement"]["max_violation_after"] < 1e-9 < layout.extra["refinement"]["max_violation_before"]
    for (name, label, mesh), (name2, label2, before) in zip(moved, parts):
        assert (name, label) == (name2, label2) and np.array_equal(mesh.faces, before.faces)
        box = layout.part(name).box
        # procedural meshes fill their boxes, so the moved meshes fill the refined boxes
        assert np.allclose(mesh.bounds, [box.center - box.half_size, box.center + box.half_size], atol=1e-6)
        # and the map is the box-to-box map of the input mesh (an independent reconstruction)
        assert np.allclose(mesh.vertices, map_between_boxes(before.vertices, noisy.part(name).box, box), atol=1e-6)
    for name in ("shape.obj", "shape.ply", "shape.glb"):
        assert (tmp_path / "out" / name).exists()
    assert "wrote" in capsys.readouterr().out


def test_refine_meshes_usage_errors(tmp_path, capsys):
    _noisy_shape_folder(tmp_path / "in")
    assert main(["refine", str(tmp_path / "in"), "-o", str(tmp_path / "out.json")]) == 1
    assert "is a directory; add --meshes" in capsys.readouterr().err
    assert main(["refine", str(tmp_path / "in" / "layout.json"), "-o", str(tmp_path / "o"), "--meshes"]) == 1
    assert "--meshes needs a shape folder" in capsys.readouterr().err
    assert main(["refine", str(tmp_path), "-o", str(tmp_path / "o"), "--meshes"]) == 1
    assert "is not a shape folder (no layout.json)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "out.json").exists()
