"""Support graphs of hand-made meshes with exact expected relations."""

import networkx as nx
import pytest
import trimesh

from sdm_core.categories import get_category
from sdm_core.exceptions import MeshError
from sdm_core.structures import CategorySpec, Shape, SupportKind, SupportRule
from sdm_core.support import analyze_support
from tests.support.test_contacts import box, table_meshes

LEGS = ("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right")


def edges(analysis):
    return {(e.supporter, e.supported, e.kind.value, e.axis) for e in analysis.support}


def test_four_legged_table():
    shape = Shape.from_meshes(table_meshes(), category="table")
    result = analyze_support(shape)
    assert edges(result) == ({("ground", leg, "below", None) for leg in LEGS}
                             | {(leg, "top", "below", None) for leg in LEGS})
    assert set(result.anchors) == set(LEGS) and result.broken == ()
    g = result.graph
    assert nx.is_directed_acyclic_graph(g) and g.edges["leg_back_left", "top"]["kind"] == "below"
    assert [grp.parts for grp in shape.to_layout(support=result.support).equal_length_groups()] == [LEGS]


def chair_meshes():
    parts = [("seat", "seat", box([0, 0.45, 0], [0.5, 0.06, 0.5]))]
    for name, x, z in (("leg_front_left", -0.22, 0.22), ("leg_front_right", 0.22, 0.22),
                       ("leg_back_left", -0.22, -0.22), ("leg_back_right", 0.22, -0.22)):
        parts.append((name, name, box([x, 0.21, z], [0.05, 0.42, 0.05])))
    parts.append(("back", "back", box([0, 0.78, -0.225], [0.5, 0.6, 0.05])))
    parts.append(("arm_left", "arm_left", box([-0.225, 0.6, 0.05], [0.05, 0.24, 0.3])))
    parts.append(("arm_right", "arm_right", box([0.225, 0.6, 0.05], [0.05, 0.24, 0.3])))
    return parts


def test_chair_with_arms_and_back():
    result = analyze_support(Shape.from_meshes(chair_meshes(), category="chair"), category=get_category("chair"))
    e = edges(result)
    assert {("ground", leg, "below", None) for leg in LEGS} <= e
    assert {(leg, "seat", "below", None) for leg in LEGS} <= e
    assert {("seat", "back", "below", None), ("seat", "arm_left", "below", None),
            ("seat", "arm_right", "below", None)} <= e


def test_hanging_lamp_is_supported_from_above():
    mount = box([0, 2.0, 0], [0.2, 0.04, 0.2])
    cord = box([0, 1.6, 0], [0.02, 0.76, 0.02])
    shade = box([0, 1.1, 0], [0.5, 0.3, 0.5])
    shape = Shape.from_meshes([("mount", "mount", mount), ("cord", "cord", cord), ("shade", "shade", shade)])
    result = analyze_support(shape, ground=None, ceiling="auto")
    assert edges(result) == {("mount", "cord", "above", None), ("cord", "shade", "above", None)}
    assert result.anchors == ("mount",)


def test_shelf_held_from_the_side():
    wall = box([0, 1.0, 0], [0.1, 2.0, 1.0])
    shelf = box([0.35, 1.2, 0], [0.6, 0.04, 0.5])
    result = analyze_support(Shape.from_meshes([("wall", "wall", wall), ("shelf", "shelf", shelf)]))
    assert edges(result) == {("ground", "wall", "below", None), ("wall", "shelf", "side", "x")}


def test_look_up_table_wins_over_geometry():
    # a leg that does not reach the floor would hang from the top by geometry; the table says legs hold tops
    meshes = table_meshes()
    meshes[1] = (meshes[1][0], meshes[1][1], box([-0.45, 0.4, 0.3], [0.05, 0.6, 0.05]))
    shape = Shape.from_meshes(meshes, category="table")
    plain = edges(analyze_support(shape))
    assert ("top", "leg_front_left", "above", None) in plain
    ruled = edges(analyze_support(shape, category=get_category("table")))
    assert ("leg_front_left", "top", "below", None) in ruled


def test_cycles_from_the_table_are_broken_and_reported():
    a = box([0, 0.5, 0], [1, 1, 1])
    b = box([1.0, 0.5, 0], [1, 1, 1])  # a large face shared with a
    c = box([0.5, 1.5, 0], [0.4, 1, 0.4])  # small contacts with a and b
    shape = Shape.from_meshes([("a", "x", a), ("b", "y", b), ("c", "z", c)])
    spec = CategorySpec("loop", ("x", "y", "z"), support={
        ("x", "y"): SupportRule(SupportKind.SIDE, "x"), ("y", "z"): SupportRule(SupportKind.BELOW),
        ("z", "x"): SupportRule(SupportKind.ABOVE)})
    result = analyze_support(shape, category=spec)
    assert len(result.broken) == 1 and "broken by dropping" in result.broken[0]
    assert nx.is_directed_acyclic_graph(result.graph)
    assert ("a", "b", "side", "x") in edges(result)  # the big joint survives


def test_analysis_errors():
    with pytest.raises(MeshError, match=r"`shape` must be a Shape; got dict"):
        analyze_support({})
    with pytest.raises(MeshError, match=r"`ground` must be 'auto', a height or None; got 'floor'"):
        analyze_support(Shape.from_meshes(table_meshes()), ground="floor")


def test_invariance_to_scale_and_translation():
    base = edges(analyze_support(Shape.from_meshes(chair_meshes())))
    moved = []
    for name, label, mesh in chair_meshes():
        mesh = mesh.copy()
        mesh.apply_scale(10.0)
        mesh.apply_translation([5.0, 3.0, -2.0])
        moved.append((name, label, mesh))
    assert edges(analyze_support(Shape.from_meshes(moved))) == base
    sub = [(n, lab, trimesh.Trimesh(m.vertices, m.faces).subdivide()) for n, lab, m in chair_meshes()]
    assert edges(analyze_support(Shape.from_meshes(sub))) == base


def test_open_top_and_a_stretcher_of_two_components():
    """A non-watertight top (its sides removed) and one stretcher part made of two disjoint bars."""
    parts = table_meshes()
    top = parts[0][2]
    keep = abs(top.face_normals[:, 1]) > 0.5  # only the top and bottom faces: an open mesh
    open_top = trimesh.Trimesh(top.vertices, top.faces[keep])
    assert not open_top.is_watertight
    bars = trimesh.util.concatenate([box([0, 0.2, z], [0.85, 0.04, 0.04]) for z in (0.3, -0.3)])
    assert len(bars.split(only_watertight=False)) == 2
    shape = Shape.from_meshes([("top", "top", open_top)] + parts[1:] + [("stretcher", "stretcher", bars)])
    result = analyze_support(shape)
    assert edges(result) == ({("ground", leg, "below", None) for leg in LEGS}
                             | {(leg, "top", "below", None) for leg in LEGS}
                             | {(leg, "stretcher", "side", "x") for leg in LEGS})


def test_analyze_shape_always_answers_a_pair_and_analyze_layout_a_layout():
    """One shape of answer per function (was analyze_layout(return_analysis=True) changing its type)."""
    from sdm_core.datasets import make_shape
    from sdm_core.structures import Layout
    from sdm_core.support import SupportAnalysis, analyze_layout, analyze_shape

    shape = make_shape("table", 0).shape
    layout, analysis = analyze_shape(shape, category="table")
    assert isinstance(layout, Layout) and isinstance(analysis, SupportAnalysis)
    alone = analyze_layout(shape, category="table")
    assert isinstance(alone, Layout) and alone.names == layout.names
    assert [(e.supporter, e.supported) for e in alone.support] == [(e.supporter, e.supported) for e in layout.support]
    with pytest.raises(TypeError):
        analyze_layout(shape, return_analysis=True)
