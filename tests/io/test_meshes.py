import json

import numpy as np
import pytest
import trimesh

from sdm_core.cli.main import main
from sdm_core.exceptions import LayoutError, MeshError
from sdm_core.io import read_layout
from sdm_core.io.meshes import label_of, load_labeled_mesh, load_part_folder, load_shape


def box(center, extents):
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(center)
    return mesh


def write_table(folder):
    box([0, 0.72, 0], [1.0, 0.04, 0.7]).export(folder / "top.obj")
    for k, (x, z) in enumerate([(-0.45, 0.3), (0.45, 0.3), (-0.45, -0.3), (0.45, -0.3)]):
        box([x, 0.35, z], [0.05, 0.70, 0.05]).export(folder / f"stretcher_{k}.ply")
    return folder


def test_folder_naming_rule(tmp_path):
    shape = load_part_folder(write_table(tmp_path))
    assert [(p.name, p.label) for p in shape.parts] == [("stretcher_0", "stretcher"), ("stretcher_1", "stretcher"),
                                                        ("stretcher_2", "stretcher"), ("stretcher_3", "stretcher"),
                                                        ("top", "top")]
    assert np.allclose(shape.part("top").center, [0, 0.72, 0])
    assert label_of("leg_front_left") == "leg_front_left" and label_of("arm_12") == "arm"


def test_manifest_overrides_names(tmp_path):
    write_table(tmp_path)
    (tmp_path / "parts.json").write_text(json.dumps({"parts": [
        {"file": "top.obj", "label": "top"}, {"file": "stretcher_0.ply", "label": "leg_front_left", "name": "fl"}]}))
    shape = load_part_folder(tmp_path, category="table")
    assert [(p.name, p.label) for p in shape.parts] == [("top", "top"), ("fl", "leg_front_left")]
    (tmp_path / "parts.json").write_text(json.dumps({"top.obj": "top"}))
    assert load_part_folder(tmp_path).names == ("top",)


def test_labeled_obj_and_glb(tmp_path):
    scene = trimesh.Scene()
    for name, mesh in (("seat", box([0, 0.45, 0], [0.5, 0.05, 0.5])), ("leg_0", box([0, 0.2, 0], [0.05, 0.4, 0.05]))):
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    scene.export(tmp_path / "chair.obj")
    scene.export(tmp_path / "chair.glb")
    for path in (tmp_path / "chair.obj", tmp_path / "chair.glb"):
        shape = load_shape(path)
        assert sorted((p.name, p.label) for p in shape.parts) == [("leg_0", "leg"), ("seat", "seat")]
        assert np.allclose(shape.part("seat").center, [0, 0.45, 0], atol=1e-6)


def test_loader_errors(tmp_path):
    with pytest.raises(MeshError, match=r"part folder '.*nope' does not exist"):
        load_part_folder(tmp_path / "nope")
    with pytest.raises(MeshError, match=r"holds no mesh file"):
        load_part_folder(tmp_path)
    write_table(tmp_path)
    with pytest.raises(LayoutError, match=r"part 'stretcher_0' has label 'stretcher', which category 'mug' does not"):
        load_part_folder(tmp_path, category="mug")
    (tmp_path / "parts.json").write_text(json.dumps({"parts": [{"file": "missing.obj", "label": "top"}]}))
    with pytest.raises(MeshError, match=r"`parts\[0\].file` 'missing.obj' does not exist"):
        load_part_folder(tmp_path)
    (tmp_path / "parts.json").write_text("{oops")
    with pytest.raises(MeshError, match=r"parts.json is not valid JSON: Expecting property name enclosed in double quotes at line 1, column 2"):
        load_part_folder(tmp_path)
    (tmp_path / "parts.json").write_text(json.dumps({"parts": [{"file": "top.obj"}]}))
    with pytest.raises(MeshError, match=r"`parts\[0\]` needs \"file\" and \"label\""):
        load_part_folder(tmp_path)
    plain = tmp_path / "plain.obj"
    plain.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"mesh file 'plain.obj' has no part labels"):
        load_labeled_mesh(plain)
    with pytest.raises(MeshError, match=r"mesh file '.*none.glb' does not exist"):
        load_labeled_mesh(tmp_path / "none.glb")


def test_cli_analyze_writes_a_layout_and_picture(tmp_path, capsys):
    parts = tmp_path / "table"
    parts.mkdir()
    box([0, 0.72, 0], [1.0, 0.04, 0.7]).export(parts / "top.obj")
    for name, x, z in (("leg_front_left", -0.45, 0.3), ("leg_front_right", 0.45, 0.3),
                       ("leg_back_left", -0.45, -0.3), ("leg_back_right", 0.45, -0.3)):
        box([x, 0.35, z], [0.05, 0.70, 0.05]).export(parts / f"{name}.obj")
    out, png = tmp_path / "table.json", tmp_path / "table.png"
    assert main(["analyze", str(parts), "-o", str(out), "--category", "table", "--png", str(png)]) == 0
    layout = read_layout(out)
    assert layout.category == "table" and len(layout.support) == 8
    assert [g.parts for g in layout.equal_length] == [("leg_back_left", "leg_back_right", "leg_front_left",
                                                       "leg_front_right")]
    assert png.read_bytes()[:4] == b"\x89PNG" and "4 contacts" in capsys.readouterr().out
    assert main(["analyze", str(tmp_path / "missing"), "-o", str(out)]) == 1


def test_load_and_write_single_meshes(tmp_path):
    import trimesh

    from sdm_core.io.meshes import load_mesh, write_mesh

    mesh = trimesh.creation.box([1, 2, 3])
    for suffix in (".obj", ".ply", ".glb"):
        path = write_mesh(mesh, tmp_path / f"m{suffix}")
        again = load_mesh(path)
        assert np.allclose(again.bounds, mesh.bounds) and len(again.faces) == 12
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat nonsense\n")
    with pytest.raises(MeshError, match=r"part 'leg': cannot read broken.ply"):
        load_mesh(broken, name="leg")
    points = tmp_path / "points.obj"
    points.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(MeshError, match="points.obj holds no triangles"):
        load_mesh(points)
    with pytest.raises(MeshError, match="cannot write m.xyz: the suffix must be one of"):
        write_mesh(mesh, tmp_path / "m.xyz")
