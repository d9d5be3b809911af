"""Structure-aware editing (the paper's editing sequence) and the watertight union."""

import json

import numpy as np
import pytest
import trimesh

from sdm_core.cli.main import main
from sdm_core.datasets import make_shape
from sdm_core.editing import ShapeEditor, StructuredShape
from sdm_core.exceptions import InvalidInputError, MeshError
from sdm_core.geometry.watertight import watertight_union
from sdm_core.io.shape_folder import read_shape_folder, write_shape_folder
from tests.deps import need

LEGS = ("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right")


def _chair():
    s = make_shape("chair", 0, base="legs", arms=True, stretchers="none")
    return StructuredShape(s.layout, tuple((p.name, p.label, p.mesh) for p in s.shape.parts))


def _touch(layout, below, above):
    """The contact formulation's support (docs/refinement.md): the supported part meets its supporter and
    ends above it."""
    lo, hi = layout.part(below), layout.part(above)
    top = lo.center[1] + lo.half_size[1]
    return hi.center[1] - hi.half_size[1] - 1e-9 <= top <= hi.center[1] + hi.half_size[1] + 1e-9


def test_the_papers_editing_sequence_on_a_procedural_chair():
    shape = _chair()
    editor = ShapeEditor(shape, backend="disjunctive")
    floor = shape.layout.bounds[0][1]
    # (b) delete an armrest: its symmetric partner goes too, with every relation naming them
    result = editor.remove("arm_left")
    assert result.accepted and set(result.removed) == {"arm_left", "arm_right"}
    layout = editor.shape.layout
    assert not {"arm_left", "arm_right"} & set(layout.names)
    assert all({e.supporter, e.supported}.isdisjoint({"arm_left", "arm_right"}) for e in layout.support)
    assert [n for n, _, _ in editor.shape.parts] == list(layout.names)
    # (d) drag one leg longer: all four follow, stand on the original floor, and the seat rises on them
    old = layout.part("leg_front_left").half_size[1]
    seat_before = layout.part("seat").center[1]
    result = editor.resize("leg_front_left", y=1.3 * old)
    assert result.accepted, result.message
    layout = editor.shape.layout
    for leg in LEGS:
        part = layout.part(leg)
        assert part.half_size[1] == pytest.approx(1.3 * old, abs=1e-9)
        assert part.center[1] - part.half_size[1] == pytest.approx(floor, abs=1e-9)
        assert _touch(layout, leg, "seat")
        mesh = editor.shape.mesh(leg)  # the leg's mesh fills its new box
        assert np.allclose(mesh.bounds, [part.center - part.half_size, part.center + part.half_size], atol=1e-9)
    # contact formulation: the legs' tops may rise into the seat up to its top face, no further
    seat = layout.part("seat")
    assert seat.center[1] > seat_before + 0.6 * old - 2 * seat.half_size[1] - 1e-9
    assert result.refinement.max_violation_after < 1e-9
    # (e) deform the back as rigidly as possible: the rest is unchanged and the contacts hold
    others = {n: editor.shape.mesh(n).vertices.copy() for n in layout.names if n != "back"}
    back = editor.shape.mesh("back").vertices.copy()
    result = editor.deform("back", handle={"axis": "y", "above": 0.8}, offset=[0.0, 0.0, 0.03],
                           anchor={"axis": "y", "below": 0.3})
    assert result.accepted, result.message
    for name, vertices in others.items():
        assert np.abs(editor.shape.mesh(name).vertices - vertices).max() < 1e-9
    moved = np.abs(editor.shape.mesh("back").vertices - back).max(axis=1)
    assert moved.max() > 0.02 and result.refinement.max_violation_after < 1e-9
    assert _touch(editor.shape.layout, "seat", "back")
    # undo walks the history back
    assert len(editor.history) == 3
    assert np.array_equal(editor.undo().mesh("back").vertices, back)
    editor.undo()
    assert editor.shape.layout.part("leg_front_left").half_size[1] == pytest.approx(old)
    editor.undo()
    assert "arm_left" in editor.shape.layout.names
    with pytest.raises(InvalidInputError, match="nothing to undo"):
        editor.undo()


def test_an_impossible_edit_is_rejected_with_the_conflicting_relations():
    editor = ShapeEditor(_chair(), backend="disjunctive")
    seat_height = editor.shape.layout.part("seat").center[1]
    result = editor.resize("leg_front_left", y=seat_height, fix=["seat"])  # the leg would reach past the seat
    assert not result.accepted and result.refinement.status.value == "infeasible"
    named = {relation.describe() for relation in result.refinement.conflict}
    assert "fixed seat.center" in named and "support leg_front_left -> seat" in named
    assert "rejected (infeasible" in result.message and "fixed seat.center" in result.message
    assert editor.shape is result.shape and not editor.history  # the shape stays as it was


def test_move_keeps_the_symmetric_partner_mirrored():
    editor = ShapeEditor(_chair(), backend="disjunctive")
    arm = editor.shape.layout.part("arm_left")
    result = editor.move("arm_left", z=arm.center[2] - 0.02)
    assert result.accepted, result.message
    left, right = editor.shape.layout.part("arm_left"), editor.shape.layout.part("arm_right")
    assert left.center[2] == pytest.approx(arm.center[2] - 0.02, abs=1e-9)
    assert right.center[2] == pytest.approx(left.center[2], abs=1e-9)  # mirrored across x = 0
    assert right.center[0] == pytest.approx(-left.center[0], abs=1e-9)


def test_an_edit_that_contradicts_an_earlier_one_is_refused_naming_it_until_released():
    """The issue's two-move sequence: the second move of the other front leg contradicts the first through
    their symmetry and is refused, naming the first move; after release(leg_front_left) it is applied."""
    editor = ShapeEditor(_chair(), backend="disjunctive")
    first = editor.move("leg_front_left", x=-0.2)
    assert first.accepted and editor.held == {"leg_front_left": {"center.x": 1}}
    left = editor.shape.layout.part("leg_front_left").center.copy()
    second = editor.move("leg_front_right", x=0.5)
    assert not second.accepted and second.contradicts == ((1, "move leg_front_left center x=-0.2"),)
    assert ("it contradicts edit 1 (move leg_front_left center x=-0.2) through symmetry leg_front_left <-> "
            "leg_front_right; undo it or release leg_front_left to let it go") in second.message
    assert np.array_equal(editor.shape.layout.part("leg_front_left").center, left) and len(editor.history) == 1
    released = editor.release("leg_front_left")
    assert released.accepted and released.released == ("leg_front_left.center.x",) and editor.held == {}
    assert released.shape is editor.shape and "released leg_front_left.center.x" in released.message
    third = editor.move("leg_front_right", x=0.5)
    assert third.accepted, third.message
    layout = editor.shape.layout
    assert layout.part("leg_front_right").center[0] == pytest.approx(0.5, abs=1e-9)
    assert layout.part("leg_front_left").center[0] == pytest.approx(-0.5, abs=1e-9)
    assert editor.held == {"leg_front_right": {"center.x": 3}}
    editor.undo()  # the move: the release's state comes back (nothing held)
    assert editor.held == {} and editor.shape.layout.part("leg_front_left").center[0] == pytest.approx(-0.2)
    editor.undo()  # the release: edit 1 holds again
    assert editor.held == {"leg_front_left": {"center.x": 1}}
    assert "nothing (no earlier edit holds it)" in editor.release("seat").message


def test_a_later_edit_never_moves_what_an_earlier_edit_set():
    """A sequence of moves and resizes on different parts: after every accepted edit, every coordinate an
    earlier accepted edit set has its value still; only the coordinates the edit sets are held (a moved
    leg may still lengthen: its center's y follows)."""
    editor = ShapeEditor(_chair(), backend="disjunctive")
    layout = editor.shape.layout
    edits = [("move", "arm_left", {"z": layout.part("arm_left").center[2] - 0.02}),
             ("resize", "leg_back_left", {"y": 1.1 * layout.part("leg_back_left").half_size[1]}),
             ("move", "back", {"z": layout.part("back").center[2] - 0.01}),
             ("resize", "seat", {"x": 0.95 * layout.part("seat").half_size[0]}),
             ("move", "leg_front_left", {"z": layout.part("leg_front_left").center[2] + 0.01})]
    expected = {}  # (part, attribute, axis) -> value set by an accepted edit
    for kind, part, values in edits:
        result = editor.resize(part, **values) if kind == "resize" else editor.move(part, **values)
        if result.accepted:
            attr = "half_size" if kind == "resize" else "center"
            expected.update({(part, attr, axis): value for axis, value in values.items()})
        now = editor.shape.layout
        for (name, attr, axis), value in expected.items():
            assert getattr(now.part(name), attr)["xyz".index(axis)] == pytest.approx(value, abs=1e-9), (kind, part)
    assert len(expected) >= 4
    assert editor.held["leg_back_left"] == {"half_size.y": 2}


@pytest.mark.parametrize(("op", "message"), [
    ("nope", "an edit must be a JSON object"),
    ({"op": "bend", "part": "seat"}, "`op` must be one of"),
    ({"op": "remove", "part": "wing"}, "must be one of the shape's parts"),
    ({"op": "resize", "part": "seat"}, "the resize edit needs `half_size`"),
    ({"op": "resize", "part": "seat", "half_size": {"w": 1}}, "axes must be x, y or z; got 'w'"),
    ({"op": "resize", "part": "seat", "half_size": {"y": -1}}, r"`half_size.y` must be > 0; got -1"),
    ({"op": "move", "part": "seat", "center": {"y": float("nan")}}, "`center.y` must be a finite number"),
    ({"op": "remove", "part": "seat", "fix": ["wing"]}, "`fix` names 'wing'"),
    ({"op": "deform", "part": "back", "offset": [0, 1]}, "`offset` of the deform edit must be 3 finite numbers"),
    ({"op": "deform", "part": "back", "offset": [0, 0, 1]}, "the deform edit needs `handle`"),
    ({"op": "deform", "part": "back", "offset": [0, 0, 1], "handle": {"axis": "q"}}, "`handle` must be"),
    ({"op": "deform", "part": "back", "offset": [0, 0, 1], "handle": {"axis": "y", "above": 2.0}},
     "selects no vertex of the part"),
    ({"op": "deform", "part": "back", "offset": [0, 0, 1], "handle": {"vertices": [10 ** 9]}},
     r"`handle.vertices` must be indices in \[0, "),
    ({"op": "release", "part": "nope"}, "must be one of the shape's parts"),
    ({"op": "release", "part": "seat", "center": {"x": 1}}, r"the release edit takes only `part`; got \['center'\]"),
])
def test_edit_errors_name_the_field(op, message):
    editor = ShapeEditor(_chair())
    with pytest.raises(InvalidInputError, match=message):
        editor.apply(op)


def test_watertight_union_of_two_overlapping_cubes_is_exact():
    a = trimesh.creation.box(extents=[1, 1, 1])
    b = trimesh.creation.box(extents=[1, 1, 1])
    b.apply_translation([0.5, 0, 0])
    result = watertight_union([("a", "x", a), ("b", "x", b)])
    assert result.volume == pytest.approx(1.5, rel=1e-6) and result.genus == 0 and result.components == 1
    assert result.mesh.is_watertight and result.mesh.volume == pytest.approx(1.5, rel=1e-6)
    assert result.repaired == {}
    ring = trimesh.creation.annulus(r_min=0.5, r_max=1.0, height=0.2)
    assert watertight_union([("ring", "x", ring)]).genus == 1


def test_watertight_union_repairs_parts_and_refuses_flat_ones():
    cube = trimesh.creation.box(extents=[1, 1, 1])
    soup = trimesh.Trimesh(cube.vertices[cube.faces].reshape(-1, 3), np.arange(36).reshape(12, 3), process=False)
    opened = trimesh.Trimesh(cube.vertices, cube.faces[:-1], process=False)  # one triangle missing
    result = watertight_union([("soup", "x", soup), ("open", "x", opened)])
    assert set(result.repaired) == {"soup", "open"} and result.volume == pytest.approx(1.0, rel=1e-6)
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(MeshError, match="part 'sheet' cannot be made a closed solid"):
        watertight_union([("sheet", "x", flat)])
    with pytest.raises(MeshError, match="at least one mesh"):
        watertight_union([])


def test_a_soup_refused_by_manifold3d_with_its_own_error_is_repaired_not_raised():
    """manifold3d 4 raises its own ManifoldError ("Not manifold") for a triangle soup where 2.x/3.x gave a
    status; either way the part is refused and then repaired (the locked version is the one tested)."""
    import manifold3d

    from sdm_core.geometry.watertight import _manifold

    cube = trimesh.creation.box(extents=[1, 1, 1])
    soup = trimesh.Trimesh(cube.vertices[cube.faces].reshape(-1, 3), np.arange(36).reshape(12, 3), process=False)
    if hasattr(manifold3d, "ManifoldError"):
        with pytest.raises(manifold3d.ManifoldError, match="Not manifold"):
            manifold3d.Manifold(manifold3d.Mesh(np.asarray(soup.vertices, np.float32),
                                                np.asarray(soup.faces, np.uint32)))
    assert _manifold(soup.vertices, soup.faces) is None
    assert _manifold(cube.vertices, cube.faces).volume() == pytest.approx(1.0, rel=1e-6)
    result = watertight_union([("soup", "x", soup)])
    assert result.repaired == {"soup": "merged vertices, oriented faces, filled holes"}
    assert result.mesh.is_watertight and result.volume == pytest.approx(1.0, rel=1e-6)


def test_watertight_chair_volume_matches_a_winding_number_estimate():
    igl = need("igl")
    shape = make_shape("chair", 5, base="legs", arms=True, stretchers="h").shape
    result = watertight_union([(p.name, p.label, p.mesh) for p in shape.parts])
    assert result.mesh.is_watertight and result.components == 1
    lo, hi = result.mesh.bounds
    points = np.random.default_rng(0).uniform(lo, hi, size=(400000, 3))
    inside = np.zeros(len(points), dtype=bool)
    for p in shape.parts:  # an independent oracle: libigl's winding numbers of the separate parts
        inside |= igl.fast_winding_number(np.asarray(p.mesh.vertices, float), np.asarray(p.mesh.faces, np.int64),
                                          points) > 0.5
    estimate = inside.mean() * np.prod(hi - lo)
    assert result.volume == pytest.approx(estimate, rel=0.01)


def test_cli_edit_writes_the_edited_folder_and_rejects_impossible_edits(tmp_path, capsys):
    shape = _chair()
    write_shape_folder(tmp_path / "in", shape.layout, shape.parts, preview=False)
    script = tmp_path / "edits.json"
    script.write_text(json.dumps([{"op": "remove", "part": "arm_right"}]))
    height = shape.layout.part("leg_front_left").half_size[1]
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--script", str(script),
                 "--resize", "leg_back_left", f"y={1.2 * height}", "--watertight"]) == 0
    layout, parts = read_shape_folder(tmp_path / "out")
    assert "arm_left" not in layout.names and layout.part("leg_front_left").half_size[1] == pytest.approx(1.2 * height)
    assert layout.extra["watertight"]["components"] >= 1 and (tmp_path / "out" / "watertight.obj").exists()
    reports = json.loads((tmp_path / "out" / "edits.json").read_text())
    assert [r["operation"]["op"] for r in reports] == ["remove", "resize"]
    assert (tmp_path / "out" / "edits.png").read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    seat = shape.layout.part("seat").center[1]
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "bad"), "--script", str(tmp_path / "fix.json")
                 ]) == 1
    assert "fix.json' cannot be read: No such file or directory" in capsys.readouterr().err
    (tmp_path / "fix.json").write_text(json.dumps([{"op": "resize", "part": "leg_front_left",
                                                    "half_size": {"y": seat}, "fix": ["seat"]}]))
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "bad"), "--script", str(tmp_path / "fix.json")
                 ]) == 3
    out = capsys.readouterr().out
    assert "rejected (infeasible" in out and "fixed seat.center" in out and not (tmp_path / "bad").exists()
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "bad"), "--resize", "seat", "y:0.3"]) == 1
    assert "--resize values must look like y=0.3" in capsys.readouterr().err
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "bad")]) == 1
    assert "no edit given" in capsys.readouterr().err


def test_cli_edit_analyzes_a_part_folder_without_a_layout(tmp_path, capsys):
    shape = _chair()
    (tmp_path / "parts").mkdir()
    for name, _, mesh in shape.parts:
        mesh.export(tmp_path / "parts" / f"{name}.obj")
    assert main(["edit", str(tmp_path / "parts"), "-o", str(tmp_path / "out"), "--category", "chair",
                 "--remove", "arm_left", "--no-png"]) == 0
    layout, _ = read_shape_folder(tmp_path / "out")
    assert {"arm_left", "arm_right"}.isdisjoint(layout.names) and "seat" in layout.names


def test_cli_edit_release_and_deform(tmp_path, capsys):
    """--move, --release and --deform in command-line order: the contradicting move is refused (exit 3,
    naming the first move), and applied after --release; --deform moves the back's top vertices."""
    need("igl")
    shape = _chair()
    write_shape_folder(tmp_path / "in", shape.layout, shape.parts)
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "bad"), "--move", "leg_front_left", "x=-0.2",
                 "--move", "leg_front_right", "x=0.5", "--no-png"]) == 3
    out = capsys.readouterr().out
    assert "it contradicts edit 1 (move leg_front_left center x=-0.2)" in out and not (tmp_path / "bad").exists()
    assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--move", "leg_front_left", "x=-0.2",
                 "--release", "leg_front_left", "--move", "leg_front_right", "x=0.5",
                 "--deform", "back", "handle=y>0.8", "offset=0,0,-0.03", "anchor=y<0.2"]) == 0
    layout, _ = read_shape_folder(tmp_path / "out")
    assert layout.part("leg_front_left").center[0] == pytest.approx(-0.5, abs=1e-9)
    reports = json.loads((tmp_path / "out" / "edits.json").read_text())
    assert [r["operation"]["op"] for r in reports] == ["move", "release", "move", "deform"]
    assert reports[1]["refinement"] is None and reports[1]["released"] == ["leg_front_left.center.x"]
    assert reports[3]["operation"]["handle"] == {"axis": "y", "above": 0.8}
    assert reports[3]["operation"]["anchor"] == {"axis": "y", "below": 0.2}
    for args, message in [(["--deform", "back", "offset=0,0,1", "anchor=y<0.2"], "--deform back needs handle="),
                          (["--deform", "back", "handle=y>0.8", "offset=0,1"], "offset must be three numbers"),
                          (["--deform", "back", "handle=y=0.8", "offset=0,0,1"], "--deform handle must look like y>0.8"),
                          (["--deform", "back", "size=1", "offset=0,0,1"], "takes handle=..., offset=... and anchor="),
                          (["--deform", "back"], "--deform needs PART handle=")]:
        assert main(["edit", str(tmp_path / "in"), "-o", str(tmp_path / "bad2")] + args) == 1, args
        assert message in capsys.readouterr().err, args
