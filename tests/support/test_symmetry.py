import numpy as np
import pytest

from sdm_core.categories import get_category
from sdm_core.exceptions import InvalidInputError, MeshError
from sdm_core.structures import Shape
from sdm_core.support import detect_global_symmetry, detect_symmetric_pairs
from tests.support.test_contacts import box, table_meshes
from tests.support.test_graph import chair_meshes


def pairs(found):
    return {frozenset(s.parts) for s in found}


def test_chair_pairs_across_the_global_plane():
    shape = Shape.from_meshes(chair_meshes(), category="chair")
    plane = detect_global_symmetry(shape)
    assert np.allclose(plane, [1, 0, 0, 0], atol=1e-9)
    found = detect_symmetric_pairs(shape, category=get_category("chair"))
    assert pairs(found) == {frozenset(p) for p in (("arm_left", "arm_right"), ("leg_front_left", "leg_front_right"),
                                                   ("leg_back_left", "leg_back_right"))}
    assert all(np.allclose(s.plane, [1, 0, 0, 0]) for s in found)


def test_translated_shape_keeps_its_plane_and_pairs():
    moved = []
    for name, label, mesh in chair_meshes():
        mesh = mesh.copy()
        mesh.apply_translation([2.0, 0.5, -1.0])
        moved.append((name, label, mesh))
    shape = Shape.from_meshes(moved)
    assert np.allclose(detect_global_symmetry(shape), [1, 0, 0, -2.0], atol=1e-9)
    assert len(detect_symmetric_pairs(shape)) == 3


def test_no_global_plane_but_a_local_pair():
    parts = [("base", "base", box([0, 0.1, 0], [2.0, 0.2, 1.0])),
             ("tower", "tower", box([0.7, 1.0, 0.3], [0.3, 1.6, 0.2])),  # breaks every global symmetry
             ("knob_a", "knob", box([-0.9, 0.3, -0.2], [0.1, 0.2, 0.1])),
             ("knob_b", "knob", box([-0.5, 0.3, -0.2], [0.1, 0.2, 0.1]))]
    shape = Shape.from_meshes(parts)
    assert detect_global_symmetry(shape) is None
    found = detect_symmetric_pairs(shape)
    assert pairs(found) == {frozenset(("knob_a", "knob_b"))}
    assert np.allclose(found[0].plane, [1, 0, 0, 0.7], atol=1e-9)  # the bisector x = -0.7


def test_self_symmetric_parts_are_not_pairs():
    shape = Shape.from_meshes(table_meshes())
    found = detect_symmetric_pairs(shape)
    assert all("top" not in s.parts for s in found) and len(found) == 2


def test_symmetry_errors():
    with pytest.raises(MeshError, match=r"`shape` must be a Shape; got NoneType"):
        detect_global_symmetry(None)
    with pytest.raises(InvalidInputError, match=r"`tolerance` must be a float in the range \(0.0, 1.0\)"):
        detect_symmetric_pairs(Shape.from_meshes(table_meshes()), tolerance=2)


def test_a_given_plane_is_checked_and_scaled_to_a_unit_normal():
    shape = Shape.from_meshes(table_meshes())
    for bad in ([1, 0, 0], [np.nan, 0, 0, 0], "x"):
        with pytest.raises(InvalidInputError, match=r"`plane` must be 4 finite numbers \[a, b, c, d\]"):
            detect_symmetric_pairs(shape, plane=bad)
    with pytest.raises(InvalidInputError, match=r"`plane` must have a non-zero normal \(a, b, c\); got \[0.0, 0.0, 0.0, 1.0\]"):
        detect_symmetric_pairs(shape, plane=[0, 0, 0, 1])
    assert pairs(detect_symmetric_pairs(shape, plane=[2, 0, 0, 0])) == pairs(detect_symmetric_pairs(shape, plane=[1, 0, 0, 0]))


def test_parts_pair_only_when_their_labels_may_be_partners():
    # a top and a shelf of one size and place mirror each other (and themselves), but a top is no
    # shelf's partner; two knobs of one label, or a left and a right one, are
    parts = [("top", "top", box([0, 1.0, 0], [1.0, 0.05, 0.6])), ("shelf", "shelf", box([0, 1.0, 0], [1.0, 0.05, 0.6])),
             ("knob_left", "knob_left", box([-0.4, 0.5, 0], [0.1, 0.1, 0.1])),
             ("knob_right", "knob_right", box([0.4, 0.5, 0], [0.1, 0.1, 0.1]))]
    found = pairs(detect_symmetric_pairs(Shape.from_meshes(parts), plane=[1, 0, 0, 0]))
    assert found == {frozenset(("knob_left", "knob_right"))}
