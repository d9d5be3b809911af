"""Contacts on hand-made meshes with exact expected answers."""

import numpy as np
import pytest
import trimesh

from sdm_core.exceptions import InvalidInputError, MeshError
from sdm_core.structures import Shape, part_from_mesh
from sdm_core.support import detect_contacts


def box(center, extents):
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(center)
    return mesh


def table_meshes(gap=0.0):
    parts = [("top", "top", box([0, 0.72 + gap, 0], [1.0, 0.04, 0.7]))]
    for name, x, z in (("leg_front_left", -0.45, 0.3), ("leg_front_right", 0.45, 0.3),
                       ("leg_back_left", -0.45, -0.3), ("leg_back_right", 0.45, -0.3)):
        parts.append((name, name, box([x, 0.35, z], [0.05, 0.70, 0.05])))
    return parts


def pairs(contacts):
    return {(c.a, c.b) for c in contacts}


def test_table_top_touches_each_leg_from_above():
    contacts = detect_contacts(Shape.from_meshes(table_meshes(), category="table"))
    assert pairs(contacts) == {("top", leg) for leg in ("leg_front_left", "leg_front_right", "leg_back_left",
                                                        "leg_back_right")}
    for c in contacts:
        assert c.axis == "y" and c.distance == pytest.approx(0.0, abs=1e-9)
        assert c.extent > 0.05 and c.from_a.any() and (~c.from_a).any()
        assert np.all(np.abs(c.points[:, 1] - 0.70) < 0.01)  # the region is the joint, not the whole leg


def test_gap_tolerance_is_relative_to_the_shape():
    D = Shape.from_meshes(table_meshes()).diagonal
    assert len(detect_contacts(Shape.from_meshes(table_meshes(gap=0.002 * D)))) == 4  # a fraction of a percent
    assert detect_contacts(Shape.from_meshes(table_meshes(gap=0.02 * D))) == []
    assert len(detect_contacts(Shape.from_meshes(table_meshes(gap=0.02 * D)), tolerance=0.03)) == 4


def test_slightly_overlapping_parts_are_in_contact():
    contacts = detect_contacts(Shape.from_meshes(table_meshes(gap=-0.01)))
    assert len(contacts) == 4 and all(c.distance == 0.0 for c in contacts)


def test_overlapping_boxes_whose_meshes_do_not_touch():
    # an L-shaped back: its bounding box overlaps the seat's, the mesh passes behind the seat
    seat = box([0, 0.45, 0], [0.5, 0.05, 0.5])
    upright = box([0, 0.75, -0.35], [0.5, 0.6, 0.05])
    foot = box([0, 0.3, -0.1], [0.5, 0.05, 0.5])  # a sled bar running forward under the seat, not touching it
    back = trimesh.util.concatenate([upright, foot])
    shape = Shape.from_meshes([("seat", "seat", seat), ("back", "back", back)])
    b_seat, b_back = shape.parts[0].box, shape.parts[1].box
    assert np.all(np.abs(b_seat.center - b_back.center) < b_seat.half_size + b_back.half_size)  # boxes overlap
    assert detect_contacts(shape) == []


def test_side_contact_faces_sideways():
    wall = box([0, 1.0, 0], [0.1, 2.0, 1.0])
    shelf = box([0.35, 1.2, 0], [0.6, 0.04, 0.5])
    contacts = detect_contacts(Shape.from_meshes([("wall", "wall", wall), ("shelf", "shelf", shelf)]))
    assert len(contacts) == 1 and contacts[0].axis == "x"


@pytest.mark.parametrize("transform", ["translate", "scale", "subdivide"])
def test_invariant_to_translation_scale_and_remeshing(transform):
    meshes = table_meshes(gap=0.001)
    changed = []
    for name, label, mesh in meshes:
        mesh = mesh.copy()
        if transform == "translate":
            mesh.apply_translation([3.0, -2.0, 7.0])
        elif transform == "scale":
            mesh.apply_scale(25.0)
        else:
            mesh = mesh.subdivide().subdivide()
        changed.append((name, label, mesh))
    assert pairs(detect_contacts(Shape.from_meshes(changed))) == pairs(detect_contacts(Shape.from_meshes(meshes)))


def test_shape_and_part_errors():
    empty = trimesh.Trimesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), dtype=int))
    with pytest.raises(MeshError, match=r"part 'seat': the mesh is empty \(0 vertices, 0 faces\); remove the part"):
        part_from_mesh("seat", "seat", empty)
    bad = box([0, 0, 0], [1, 1, 1])
    bad.vertices[0] = [np.nan, 0, 0]
    with pytest.raises(MeshError, match=r"part 'leg': 1 vertices are NaN or infinite; repair the mesh"):
        part_from_mesh("leg", "leg", bad)
    point = trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], process=False)
    with pytest.raises(MeshError, match=r"part 'dot': all vertices coincide"):
        part_from_mesh("dot", "dot", point)
    with pytest.raises(MeshError, match=r"a shape needs at least one part; got none"):
        Shape(())
    with pytest.raises(MeshError, match=r"part name 'a' occurs twice"):
        Shape.from_meshes([("a", "a", box([0, 0, 0], [1, 1, 1])), ("a", "a", box([2, 0, 0], [1, 1, 1]))])
    from sdm_core.structures import Box, Part

    with pytest.raises(MeshError, match=r"part 'p' has no mesh; build it with part_from_mesh"):
        Shape((Part("p", "p", Box([0, 0, 0], [1, 1, 1])),))
    with pytest.raises(MeshError, match=r"`shape` must be a Shape; got list"):
        detect_contacts([])
    with pytest.raises(InvalidInputError, match=r"`tolerance` must be a float in the range \(0.0, 0.5\)"):
        detect_contacts(Shape.from_meshes(table_meshes()), tolerance=0)


def test_flat_parts_get_a_tiny_thickness_and_shape_helpers():
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 0, 1]], faces=[[0, 1, 2]], process=False)
    part = part_from_mesh("sheet", "sheet", sheet)
    assert part.half_size[1] == pytest.approx(1e-6) and part.mesh is sheet
    shape = Shape.from_meshes(table_meshes(), category="table")
    assert shape.n_parts == 5 and shape.part("top").label == "top" and shape.to_layout().category == "table"
    with pytest.raises(KeyError, match="no part named 'x'"):
        shape.part("x")
