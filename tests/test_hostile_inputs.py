"""Untrusted input: names that would leave the output folder, extreme numbers, loose JSON, damaged
caches, concurrent writers, and the CLI's answer to each (a message and exit 1, never a traceback)."""

from __future__ import annotations

import copy
import json
import os
import time

import numpy as np
import pytest
import trimesh

from sdm_core.cli.main import main
from sdm_core.datasets import make_chair_layout, make_shape, perturb
from sdm_core.exceptions import InvalidInputError, LayoutError, MeshError
from sdm_core.io import layout_from_dict, layout_to_dict, read_layout, write_layout
from sdm_core.io._lock import FolderInUseError, folder_lock
from sdm_core.io.meshes import load_labeled_mesh, load_part_folder
from sdm_core.io.shape_folder import read_shape_folder, write_shape_folder
from sdm_core.refine import build_problem, refine
from sdm_core.structures import Box, Part, Symmetry

TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
HOSTILE_NAMES = ["../../X", "a/b", "..\\x", "seat\x00", "seat\nleg", "leg\u202eright", ".hidden", "CON", "x" * 129,
                 "c:d"]


def _chair_doc():
    return layout_to_dict(perturb(make_chair_layout(1), 1))


def _files_outside(root, start):
    """Files below `root` not below `start`, as relative paths."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and start not in p.parents)


# -- names that become paths --------------------------------------------------------------------------

@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_unsafe_part_names_are_refused_in_layouts(name):
    doc = _chair_doc()
    doc["parts"][0]["name"] = name
    with pytest.raises(LayoutError, match=r"`parts\[0\]\.name` must be a name that is safe as a file name; got .*"
                       r"Rename it"):
        layout_from_dict(doc)
    with pytest.raises(InvalidInputError, match=r"`name` must be a name that is safe as a file name"):
        Part(name, "seat", Box([0, 0, 0], [1, 1, 1]))


def test_unsafe_names_in_part_folders_obj_groups_and_manifests(tmp_path):
    folder = tmp_path / "parts"
    folder.mkdir()
    (folder / "a.obj").write_text(TETRA)
    (folder / "parts.json").write_text(json.dumps({"parts": [{"file": "a.obj", "label": "seat", "name": "../../X"}]}))
    with pytest.raises(MeshError, match=r"`parts.json parts\[0\]\.name` must be a name that is safe as a file "
                       r"name; got '../../X', which contains '/'"):
        load_part_folder(folder)
    (folder / "parts.json").write_text(json.dumps({"parts": [{"file": "../../etc/passwd", "label": "seat"}]}))
    with pytest.raises(MeshError, match=r"`parts\[0\]\.file` must name a file inside"):
        load_part_folder(folder)
    (folder / "parts.json").write_text(json.dumps({"parts": [{"file": 3, "label": "seat"}]}))
    with pytest.raises(MeshError, match=r"`parts\[0\]\.file` must be a file name \(a string\); got 3"):
        load_part_folder(folder)
    (folder / "parts.json").write_text('{"a.obj": "seat", "a.obj": "back"}')
    with pytest.raises(MeshError, match=r"the key 'a.obj' appears twice in one object"):
        load_part_folder(folder)
    group = tmp_path / "g.obj"
    group.write_text("g ../../X\n" + TETRA)
    with pytest.raises(MeshError, match=r"`g.obj: group name` must be a name that is safe as a file name"):
        load_labeled_mesh(group)
    group.write_text("g leg\u202eright\n" + TETRA)
    with pytest.raises(MeshError, match=r"U\+202E \(RIGHT-TO-LEFT OVERRIDE\)"):
        load_labeled_mesh(group)


def test_refine_meshes_and_edit_never_write_outside_the_output_folder(tmp_path, capsys):
    shape = make_shape("mug", 1, variant="handle")
    src = tmp_path / "work" / "in"
    write_shape_folder(src, shape.layout, [(p.name, p.label, p.mesh) for p in shape.shape.parts], preview=False)
    doc = json.loads((src / "layout.json").read_text())
    doc["parts"][0]["name"] = "../../X"
    (src / "layout.json").write_text(json.dumps(doc))
    before = _files_outside(tmp_path, tmp_path / "work")
    assert main(["refine", str(src), "-o", str(tmp_path / "work" / "out"), "--meshes"]) == 1
    assert "must be a name that is safe as a file name" in capsys.readouterr().err
    assert main(["edit", str(src), "-o", str(tmp_path / "work" / "edited"), "--remove", "handle"]) == 1
    assert "must be a name that is safe as a file name" in capsys.readouterr().err
    assert _files_outside(tmp_path, tmp_path / "work") == before
    assert not (tmp_path / "X.obj").exists() and not (tmp_path / "work" / "out").exists()


def test_every_part_file_is_resolved_inside_its_folder(tmp_path):
    from sdm_core.io._atomic import inside

    assert inside(tmp_path, "parts", "seat.obj") == tmp_path / "parts" / "seat.obj"
    (tmp_path / "parts").mkdir()
    os.symlink(tmp_path.parent, tmp_path / "parts" / "up")  # a link that leads out
    with pytest.raises(InvalidInputError, match=r"lies outside the folder .* \(a symbolic link leads out of it: it "
                       r"resolves to .*\); nothing is read or written there"):
        inside(tmp_path, "parts", "up", "x.obj")


# -- numbers --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [1e308, 1e200, -1e100, 2e9])
def test_coordinates_and_sizes_beyond_the_stated_range_are_refused(value):
    doc = _chair_doc()
    doc["parts"][0]["center"] = [value, 0, 0]
    with pytest.raises(LayoutError, match=r"`parts\[0\]\.center` must hold numbers within \+-1e\+09"):
        layout_from_dict(doc)
    doc = _chair_doc()
    doc["parts"][1]["half_size"] = [0.1, abs(value), 0.1]
    with pytest.raises(LayoutError, match=r"`parts\[1\]\.half_size` must hold numbers within \+-1e\+09"):
        layout_from_dict(doc)


def test_a_huge_plane_normal_normalizes_and_a_far_plane_is_refused():
    plane = Symmetry(("a", "b"), [1e308, 1e308, 0, 0]).plane
    assert plane.tolist() == pytest.approx([2 ** -0.5, 2 ** -0.5, 0, 0], abs=1e-15)
    with pytest.raises(InvalidInputError, match=r"`plane` must pass within \+-1e\+09 of the origin"):
        Symmetry(("a", "b"), [1e-5, 0, 0, 1e6])


@pytest.mark.parametrize("value", [1e308, 1e150])
def test_meshes_with_extreme_vertices_are_refused_by_analyze_and_register(tmp_path, capsys, value):
    folder = tmp_path / "parts"
    folder.mkdir()
    trimesh.creation.box(extents=[1, 0.1, 1]).export(folder / "seat.obj")
    leg = trimesh.creation.box(extents=[0.1, 1, 0.1])
    leg.vertices[0] = [value, 0, 0]
    leg.export(folder / "leg_front_left.obj")
    assert main(["analyze", str(folder), "-o", str(tmp_path / "a.json")]) == 1
    err = capsys.readouterr().err
    assert "part 'leg_front_left': leg_front_left.obj: vertices reach" in err and "rescale the mesh" in err
    assert main(["register", str(folder / "leg_front_left.obj"), "-o", str(tmp_path / "r.obj")]) == 1
    assert "vertices reach" in capsys.readouterr().err
    assert not (tmp_path / "a.json").exists() and not (tmp_path / "r.obj").exists()


def test_strings_and_booleans_are_not_coordinates():
    for bad in (["0.5", 0, 0], [True, 0, 0], [0, None, 0]):
        doc = _chair_doc()
        doc["parts"][0]["center"] = bad
        with pytest.raises(LayoutError, match=r"`parts\[0\]\.center` must be an array of numbers with shape \(3,\)"):
            layout_from_dict(doc)


# -- strict JSON ----------------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "message"), [
    ('{"format": "sdm-layout", "format": "x"}', "the key 'format' appears twice in one object"),
    ('{"a": NaN}', "NaN is not a JSON number"),
    ('{"a": -Infinity}', "-Infinity is not a JSON number"),
    ('{"a": ' + "9" * 400 + "}", "has 400 digits"),
    ('{"a": ' + "[" * 600 + "]" * 600 + "}", "nests arrays and objects deeper than 64 levels"),
])
def test_layout_files_are_strict_json(tmp_path, capsys, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(LayoutError, match=message):
        read_layout(path)
    assert main(["validate", str(path)]) == 1 and message in capsys.readouterr().err


def test_a_deep_structurenet_file_and_a_damaged_model_are_messages(tmp_path, capsys):
    leaf = '{"box": [0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 1, 0], "label": "x"'
    text = (leaf + ', "children": [') * 3000 + leaf + "}" + "]}" * 3000  # 3,000 levels of nodes
    (tmp_path / "sn.json").write_text(text)
    assert main(["convert", str(tmp_path / "sn.json"), "-o", str(tmp_path / "c.json")]) == 1
    assert "nests arrays and objects deeper than 64 levels" in capsys.readouterr().err
    for body, message in (("{bad", "is not valid JSON"), ('{"format": "sdm-model"}', "it lacks 'resolution'"),
                          ('["sdm-model"]', "`format` must be 'sdm-model'")):
        (tmp_path / "m").mkdir(exist_ok=True)
        (tmp_path / "m" / "model.json").write_text(body)
        assert main(["generate", str(tmp_path / "m"), "-n", "1", "-o", str(tmp_path / "g")]) == 1
        assert message in capsys.readouterr().err


def test_a_refinement_report_allows_only_the_zero_sizes_it_names(tmp_path):
    doc = _chair_doc()
    doc["refinement"] = {}
    doc["parts"][0]["half_size"] = [0, 0, 0]
    with pytest.raises(LayoutError, match=r"`parts\[0\]\.half_size` must be > 0 on every axis"):
        layout_from_dict(doc)
    name = doc["parts"][0]["name"]
    doc["refinement"] = {"bound_active": [f"{name}.half_size.z lower"]}
    doc["parts"][0]["half_size"] = [0.2, 0.02, 0]
    layout = layout_from_dict(doc)  # the report accounts for this zero
    assert layout.part(name).half_size[2] == 0.0
    with pytest.raises(LayoutError, match=rf"part '{name}' has 0 along z \(collapsed by an earlier refinement\)"):
        build_problem(layout)
    doc["parts"][0]["half_size"] = [0.2, 0, 0]  # y is not named
    with pytest.raises(LayoutError, match=r"must be > 0 on every axis"):
        layout_from_dict(doc)


# -- output paths, disk, folders --------------------------------------------------------------------------

def test_output_paths_that_cannot_be_written_are_messages(tmp_path, capsys, monkeypatch):
    good = write_layout(perturb(make_chair_layout(1), 1), tmp_path / "in.json")
    (tmp_path / "folder").mkdir()
    cases = [
        (["refine", str(good), "-o", str(tmp_path / "folder")], "is a folder; give a file name to write"),
        (["refine", str(good), "-o", "/proc/version/x.json"], "cannot write here"),
        (["refine", str(good), "-o", str(tmp_path / "o.json"), "--report", str(tmp_path / "folder")],
         "is a folder; give a file name to write"),
        (["validate", str(tmp_path / "folder")], "is a folder; give the .json file inside it"),
    ]
    for args, message in cases:
        assert main(args) == 1, args
        assert message in capsys.readouterr().err, args

    import sdm_core.io._atomic as atomic

    real = atomic.os.replace

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", full)
    assert main(["refine", str(good), "-o", str(tmp_path / "full.json")]) == 1
    assert "No space left on device (the previous file, if any, is kept)" in capsys.readouterr().err
    monkeypatch.setattr(atomic.os, "replace", real)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "in.json"]


def _hold_lock(folder, ready):
    with folder_lock(folder, what="sdm prepare"):
        ready.set()
        time.sleep(60)


def test_an_output_folder_in_use_is_refused_and_a_killed_holder_leaves_no_lock(tmp_path, capsys):
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    ready = ctx.Event()
    proc = ctx.Process(target=_hold_lock, args=(tmp_path / "out", ready))
    proc.start()
    try:
        assert ready.wait(20)
        with pytest.raises(FolderInUseError, match=rf"'.*out' is in use \(sdm prepare, process {proc.pid}\); wait "
                           r"for it to finish or write into another folder"):
            with folder_lock(tmp_path / "out", what="sdm prepare"):
                pass
        # a second `sdm prepare` into the folder is refused before it touches anything
        capsys.readouterr()
        assert main(["prepare", "mug", "--procedural", "2", "-o", str(tmp_path / "out")]) == 1
        assert f"is in use (sdm prepare, process {proc.pid})" in capsys.readouterr().err
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".sdm-lock"]
    finally:
        proc.kill()  # kill -9: the kernel drops the lock with the process
        proc.join()
    with folder_lock(tmp_path / "out", what="sdm train") as lock:
        assert lock.read_text() == f"sdm train, process {os.getpid()}"
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match=r"`out_dir` '.*file' is a file; give a folder for the dataset"):
        from sdm_core.datasets.preparation import prepare, procedural_sources

        prepare(procedural_sources("mug", 1), tmp_path / "file", progress=False)


def test_a_damaged_cached_shape_is_prepared_again(tmp_path):
    from sdm_core.datasets import load
    from sdm_core.datasets.preparation import PrepareConfig, prepare, procedural_sources
    from sdm_core.geometry import RegistrationConfig

    quick = PrepareConfig(resolution="4.8k", registration=RegistrationConfig(
        iterations=2, stiffness=(10.0, 1.0), fine_stiffness=(), samples=3000, quality_points=500))
    out = tmp_path / "mugs"
    first = prepare(procedural_sources("mug", 2), out, config=quick, progress=False)
    assert first.n_ok == 2
    victim = out / "shapes" / f"{first.done[0]}.npz"
    intact = victim.read_bytes()
    victim.write_bytes(intact[: len(intact) // 2])  # truncated
    again = prepare(procedural_sources("mug", 2), out, config=quick, progress=False)
    assert again.done == [first.done[0]] and again.cached == [first.done[1]]
    assert victim.read_bytes() == intact  # prepared again, bit for bit
    data = load(out)
    assert len(data.train) + len(data.test) == 2


# -- edit scripts -----------------------------------------------------------------------------------------

def test_edit_script_fields_are_checked(tmp_path, capsys):
    shape = make_shape("mug", 1, variant="handle")
    src = tmp_path / "in"
    write_shape_folder(src, shape.layout, [(p.name, p.label, p.mesh) for p in shape.shape.parts], preview=False)
    cases = [
        ([{"op": "remove", "part": "handle", "fix": "body"}], "`fix` must be a list of part names; got 'body' "
                                                             "(write ['body'])"),
        ([{"op": "remove", "part": ["handle"]}], "`part` of the remove edit must be one of the shape's parts"),
        ([{"op": "move", "part": "handle", "center": {"x": 1e300}}], "`center.x` must be a finite number within"),
        ('[{"op": "remove", "op": "move", "part": "handle"}]', "the key 'op' appears twice"),
    ]
    for script, message in cases:
        (tmp_path / "s.json").write_text(script if isinstance(script, str) else json.dumps(script))
        assert main(["edit", str(src), "-o", str(tmp_path / "out"), "--script", str(tmp_path / "s.json")]) == 1
        assert message in capsys.readouterr().err, message
    assert not (tmp_path / "out").exists()


# -- mesh parsers ----------------------------------------------------------------------------------------

@pytest.mark.parametrize(("body", "message"), [
    ("g a\nv 0 0 0\nv 1 0 x\nv 0 1 0\nf 1 2 3\n", "g.obj line 3: vertex '1 0 x' is not three numbers"),
    ("g a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 q\n", "g.obj line 5: face index 'q' is not an integer"),
    ("g a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "g.obj line 5: face index 9 refers to no vertex"),
    ("g a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "g.obj line 5: face index 0 refers to no vertex"),
    ("g a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "g.obj line 5: face index -4 refers to no vertex"),
    ("g a\nv 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "g.obj line 2: a vertex needs three coordinates; got 2"),
    ("g a\nv 0 0 0\nv 1 0 0\nf 1 2\n", "g.obj line 4: a face needs at least three vertices; got 2"),
])
def test_the_labeled_obj_parser_names_the_line(tmp_path, capsys, body, message):
    (tmp_path / "g.obj").write_text(body)
    with pytest.raises(MeshError, match=message):
        load_labeled_mesh(tmp_path / "g.obj")
    assert main(["analyze", str(tmp_path / "g.obj"), "-o", str(tmp_path / "a.json")]) == 1
    assert message in capsys.readouterr().err


def test_binary_garbage_and_broken_scenes_are_named(tmp_path, capsys):
    folder = tmp_path / "parts"
    folder.mkdir()
    (folder / "seat.obj").write_bytes(bytes(range(256)) * 8)
    with pytest.raises(MeshError, match=r"part 'seat': seat.obj is not a text file, and OBJ files are text"):
        load_part_folder(folder)
    glb = tmp_path / "seat.glb"  # a GLB that declares a terabyte buffer it does not hold
    header = json.dumps({
        "asset": {"version": "2.0"}, "buffers": [{"byteLength": 10 ** 12}],
        "bufferViews": [{"buffer": 0, "byteLength": 10 ** 12}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 10 ** 10, "type": "VEC3"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "nodes": [{"mesh": 0, "name": "seat"}],
        "scenes": [{"nodes": [0]}]}).encode()
    header += b" " * (-len(header) % 4)
    glb.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (20 + len(header)).to_bytes(4, "little")
                    + len(header).to_bytes(4, "little") + b"JSON" + header)
    message = r"seat.glb declares 1,000,000,000,000 bytes of buffer data but the file holds \d+; it is truncated"
    with pytest.raises(MeshError, match=message):
        load_labeled_mesh(glb)
    (folder / "seat.obj").unlink()
    glb.rename(folder / "seat.glb")
    with pytest.raises(MeshError, match=r"part 'seat': " + message):
        load_part_folder(folder)


def test_a_shape_folder_round_trip_still_works(tmp_path):
    shape = make_shape("chair", 2)
    parts = [(p.name, p.label, p.mesh) for p in shape.shape.parts]
    write_shape_folder(tmp_path / "s", shape.layout, parts, preview=False)
    layout, back = read_shape_folder(tmp_path / "s")
    assert layout.names == shape.layout.names and len(back) == len(parts)
    result = refine(layout)
    assert result.status.value == "optimal"
    assert np.isfinite(result.layout.centers).all() and copy.deepcopy(layout).names == layout.names


def test_a_scene_with_more_nodes_than_any_shape_has_parts_is_refused_before_loading(tmp_path):
    scene = trimesh.Scene()
    unit = trimesh.creation.box()
    for k in range(1001):
        scene.add_geometry(unit, node_name=f"p{k}", geom_name="g")
    (tmp_path / "many.glb").write_bytes(scene.export(file_type="glb"))
    with pytest.raises(MeshError, match=r"many.glb declares 1,002 nodes; a shape has at most 1000 parts"):
        load_labeled_mesh(tmp_path / "many.glb")


def test_prepare_names_the_part_that_cannot_be_registered(tmp_path):
    from sdm_core.datasets.preparation import PrepareConfig, folder_sources, prepare
    from sdm_core.geometry import RegistrationConfig

    shape = tmp_path / "src" / "flat_leg"
    shape.mkdir(parents=True)
    trimesh.creation.box(extents=[1, 0.04, 0.7]).apply_translation([0, 0.72, 0]).export(shape / "top.obj")
    for name, x, z in (("leg_front_left", -0.45, 0.3), ("leg_front_right", 0.45, 0.3)):
        leg = trimesh.creation.box(extents=[0.05, 0.7, 0.05]).apply_translation([x, 0.35, z])
        if name == "leg_front_right":  # every vertex on one vertical line: no surface at all
            v = leg.vertices.copy()
            v[:, [0, 2]] = v[:, [0, 2]].mean(axis=0)
            leg.vertices = v
        leg.export(shape / f"{name}.obj")
    report = prepare(folder_sources(tmp_path / "src"), tmp_path / "ds", progress=False,
                     config=PrepareConfig(category="table", resolution="4.8k", registration=RegistrationConfig(
                         iterations=2, stiffness=(10.0, 1.0), fine_stiffness=(), samples=3000, quality_points=500)))
    assert report.failed == {"flat_leg": "MeshError: part 'leg_front_right': the mesh has no surface area to "
                                         "sample; it needs at least one non-degenerate face"}


def test_a_denormal_half_size_is_refused_not_scaled_to_infinity(tmp_path, capsys):
    """Found by benchmarks/fuzz.py: a half size of 5e-324 passed as positive, and carrying the part mesh onto
    its refined box scaled it by 1e321 (NaN vertices, a traceback from the preview)."""
    shape = make_shape("mug", 1, variant="handle")
    src = tmp_path / "in"
    write_shape_folder(src, shape.layout, [(p.name, p.label, p.mesh) for p in shape.shape.parts], preview=False)
    doc = json.loads((src / "layout.json").read_text())
    doc["parts"][0]["half_size"][0] = 5e-324
    (src / "layout.json").write_text(json.dumps(doc))
    assert main(["refine", str(src), "-o", str(tmp_path / "out"), "--meshes"]) == 1
    assert ("`parts[0].half_size` must be 0 (collapsed) or at least 1e-13 of the layout's size"
            in capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


# -- found by a hostile review of the commands ---------------------------------------------------------

def test_category_files_with_lists_where_labels_belong_are_messages():
    from sdm_core.categories import category_from_dict
    from sdm_core.exceptions import CategoryError

    doc = {"format": "sdm-category", "version": 1, "name": "x", "labels": ["seat", "leg"]}
    with pytest.raises(CategoryError, match=r"`partners` names unknown label \['leg'\]"):
        category_from_dict({**doc, "partners": {"seat": ["leg"]}})
    with pytest.raises(CategoryError, match=r"`support\[0\]\.supporter` must be a label \(a string\); got \['leg'\]"):
        category_from_dict({**doc, "support": [{"supporter": ["leg"], "supported": "seat", "kind": "below"}]})


def test_numbers_that_break_the_numerics_are_refused_at_the_boundary(tmp_path, capsys):
    from sdm_core.geometry import register_part

    layout = perturb(make_chair_layout(1), 1)
    with pytest.raises(InvalidInputError, match=r"`alpha` must be a float in the range \(0, 1e\+06\]; got 1e\+20"):
        build_problem(layout, alpha=1e20)
    with pytest.raises(InvalidInputError, match=r"min_extent must be in \[1e-6, 1\)"):
        register_part(trimesh.creation.box(), resolution="4.8k", min_extent=1e-16)
    good = write_layout(layout, tmp_path / "in.json")
    assert main(["refine", str(good), "-o", str(tmp_path / "o.json"), "--alpha", "1e20"]) == 1
    assert "`alpha` must be a float in the range (0, 1e+06]" in capsys.readouterr().err
    for args, message in (
        (["demo", "--layouts-only", "--seed", "-1", "-o", str(tmp_path / "d")], "must be an integer in [0, 2**32)"),
        (["generate", str(tmp_path), "-n", "1000000000", "-o", str(tmp_path / "g")], "must be an integer in [0, 100,000]"),
        (["prepare", "chair", "--procedural", "1000000000", "-o", str(tmp_path / "p")], "[1, 1,000,000]"),
        (["evaluate", str(tmp_path), str(tmp_path), "-o", str(tmp_path / "e.json"), "--points", "300000000"],
         "[1, 100,000]"),
        (["train", str(tmp_path), "-o", str(tmp_path / "m"), "--device", "foo"], "must be cpu, cuda or cuda:N"),
    ):
        with pytest.raises(SystemExit, match="^2$"):
            main(args)
        assert message in capsys.readouterr().err, args
    assert not any((tmp_path / name).exists() for name in ("o.json", "d", "g", "p", "e.json", "m"))


def test_evaluate_names_every_unreadable_shape(tmp_path, capsys):
    ref = tmp_path / "ref"
    ref.mkdir()
    for k in range(3):
        np.save(ref / f"r{k}.npy", np.random.default_rng(k).random((100, 3)))
    cases = [("garbage.obj", bytes(range(256)) * 12, "garbage.obj is not a text file"),
             ("objects.npy", None, "not a NumPy array file"),
             ("empty.npy", np.zeros((0, 3)), "the point cloud is empty"),
             ("words.npy", np.array([["a", "b", "c"]]), "must hold an (N, 3) array of numbers"),
             ("huge.npy", np.full((10, 3), 1e300), "vertices reach 1e+300 in magnitude")]
    for name, content, message in cases:
        gen = tmp_path / f"gen_{name}"
        gen.mkdir()
        if isinstance(content, bytes):
            (gen / name).write_bytes(content)
        elif content is None:
            np.save(gen / name, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        else:
            np.save(gen / name, content)
        assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "r.json"), "--emd", "none"]) == 1, name
        assert message in capsys.readouterr().err, name
    assert not (tmp_path / "r.json").exists()


def test_repeated_adjacency_edges_are_expanded_once(monkeypatch):
    import sdm_core.io.structurenet as sn

    calls = []
    real = sn._closest_leaf_pairs
    monkeypatch.setattr(sn, "_closest_leaf_pairs", lambda *a: calls.append(1) or real(*a))

    def leaf(label, c):
        return {"label": label, "box": [*c, 0.05, 0.05, 0.05, 1, 0, 0, 0, 1, 0]}

    doc = {"label": "thing", "children": [
        {"label": "a", "children": [leaf("x", (k * 0.1, 0, 0)) for k in range(5)]},
        {"label": "b", "children": [leaf("y", (k * 0.1, 0.1, 0)) for k in range(5)]}],
        "edges": [{"part_a": 0, "part_b": 1, "type": "ADJ"}] * 200 + [{"part_a": 1, "part_b": 0, "type": "ADJ"}]}
    layout = sn.import_structurenet(doc).layout
    assert len(calls) == 1 and layout.n_parts == 10


def test_a_shape_folder_written_again_loses_the_removed_parts(tmp_path, capsys):
    shape = make_shape("chair", 4, base="legs", arms=True, stretchers="none")
    folder = tmp_path / "chair"
    write_shape_folder(folder, shape.layout, [(p.name, p.label, p.mesh) for p in shape.shape.parts], preview=False)
    assert main(["edit", str(folder), "-o", str(folder), "--remove", "arm_left", "--no-png"]) == 0
    names = {p.stem for p in (folder / "parts").glob("*.obj")}
    assert "arm_left" not in names and "arm_right" not in names
    assert names == set(read_shape_folder(folder)[0].names)
    assert main(["analyze", str(folder), "-o", str(tmp_path / "again.json")]) == 0
    assert set(read_layout(tmp_path / "again.json").names) == names


def test_many_file_refine_never_writes_one_output_over_another(tmp_path, capsys):
    src = tmp_path / "in"
    layout = perturb(make_chair_layout(1), 1)
    for name in ("x.json", "x.report.json", "summary.json"):
        write_layout(layout, src / name)
    for other in ("x.report.json", "summary.json"):
        assert main(["refine", str(src / "x.json"), str(src / other), "-o", str(tmp_path / "out")]) == 1
        assert "a name the outputs use (summary.json, NAME.report.json); rename it" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert main(["refine", str(src / "x.json"), str(tmp_path / "in" / ".." / "in" / "x.json"), "-o",
                 str(tmp_path / "one")]) == 0  # one file named twice is one input
    assert json.loads((tmp_path / "one" / "summary.json").read_text())["inputs"] == 1


def test_refine_output_flags_that_would_overwrite_each_other_are_refused(tmp_path, capsys):
    good = write_layout(perturb(make_chair_layout(1), 1), tmp_path / "in.json")
    same = str(tmp_path / "same.json")
    for args, message in (
        (["-o", same, "--report", same], "-o, --report and --export must name different files"),
        (["-o", str(tmp_path / "o.json"), "--export", str(tmp_path / "x.json")],
         "--export must name a .lp or .mps file; got"),
    ):
        assert main(["refine", str(good), *args]) == 1
        assert message in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.json"]
    folder = tmp_path / "parts"
    folder.mkdir()
    trimesh.creation.box().export(folder / "seat.obj")
    assert main(["analyze", str(folder), "-o", str(tmp_path / "a.json"), "--length-tolerance", "-1"]) == 1
    assert "`--length-tolerance` must be a float in the range (0.0, 1.0); got -1.0" in capsys.readouterr().err
