"""The analysis on constructed shapes built the way real furniture is (touching parts, side-held aprons,
shelves cut into legs, brackets, shapes mirrored both ways): each test shows one cause of a miss on real
meshes removed, with the exact expected relations, and refine(analyze(shape)) leaves the shape as it is."""

import numpy as np
import pytest

from sdm_core.categories import get_category
from sdm_core.refine import refine
from sdm_core.structures import Shape
from sdm_core.support import analyze_layout, analyze_support, detect_symmetric_pairs
from sdm_core.support.kinds import read_contact
from tests.support.test_contacts import box

CORNERS = {"leg_front_left": (-0.5, 0.3), "leg_front_right": (0.5, 0.3), "leg_back_left": (-0.5, -0.3),
           "leg_back_right": (0.5, -0.3)}


def edges(analysis):
    return {(e.supporter, e.supported, e.kind.value, e.axis) for e in analysis.support}


def _table(*extra, legs_to=0.75):
    parts = [("top", "top", box([0, legs_to + 0.02, 0], [1.2, 0.04, 0.8]))]
    parts += [(n, n, box([x, legs_to / 2, z], [0.06, legs_to, 0.06])) for n, (x, z) in CORNERS.items()]
    return parts + list(extra)


def _fixed_point(shape, category="table"):
    layout = analyze_layout(shape, category=category)
    result = refine(layout)
    assert result.status.value == "optimal", result.message
    diagonal = np.linalg.norm(np.ptp(np.vstack([layout.centers - layout.half_sizes,
                                                layout.centers + layout.half_sizes]), axis=0))
    move = np.abs(result.layout.centers - layout.centers).max() + np.abs(result.layout.half_sizes - layout.half_sizes).max()
    return move / diagonal


def test_an_apron_flush_with_the_legs_tops_is_held_from_the_side():
    # the apron's top is flush with the legs' tops (both touch the table top): along y it lies within
    # the legs' height, along x it butts against them. Normals alone read the big flush face.
    apron = ("stretcher_0", "stretcher", box([0, 0.7, 0.3], [0.94, 0.1, 0.02]))
    shape = Shape.from_meshes(_table(apron), category="table")
    result = analyze_support(shape, category=get_category("table"))
    assert {("leg_front_left", "stretcher_0", "side", "x"), ("leg_front_right", "stretcher_0", "side", "x")} <= edges(result)
    assert _fixed_point(shape) < 1e-9


def test_a_stretcher_whose_end_is_inserted_into_a_leg_runs_along_its_length():
    # inserted 0.02 deep: the stretcher's sides inside the leg face x and y, its end faces z
    stretcher = ("stretcher_0", "stretcher", box([-0.5, 0.3, 0.0], [0.03, 0.05, 0.58]))
    shape = Shape.from_meshes(_table(stretcher), category="table")
    result = analyze_support(shape, category=get_category("table"))
    assert ("leg_front_left", "stretcher_0", "side", "z") in edges(result)
    assert ("leg_back_left", "stretcher_0", "side", "z") in edges(result)
    reading = next(r for i, j, r in result.readings if {i, j} == {"leg_front_left", "stretcher_0"})
    # along x and y the stretcher lies within the leg (nested), along z its end is 0.02 into the leg's 0.06
    assert reading.ratios[1] == pytest.approx(1.0) and reading.ratios[2] == pytest.approx(0.02 / 0.06)
    assert reading.ambiguous == (2,)


def test_a_through_tenon_is_held_along_the_stretchers_length():
    # the stretcher passes through both back legs (it sticks out 0.01 beyond each): along x the legs lie
    # within it, along y and z it lies within them, so every axis overlaps fully; the parts lie furthest
    # apart along x (the leg at the stretcher's end), though its sides inside the leg face y and z
    stretcher = ("stretcher_0", "stretcher", box([0, 0.3, -0.3], [1.08, 0.04, 0.04]))
    shape = Shape.from_meshes(_table(stretcher), category="table")
    result = analyze_support(shape, category=get_category("table"))
    assert {("leg_back_left", "stretcher_0", "side", "x"), ("leg_back_right", "stretcher_0", "side", "x")} <= edges(result)
    reading = next(r for i, j, r in result.readings if {i, j} == {"leg_back_left", "stretcher_0"})
    assert reading.ambiguous == (0, 1) and reading.offsets[0] > reading.offsets[1]  # z: centred on each other
    assert reading.weights[0] < max(reading.weights[1], reading.weights[2])  # the normals would say otherwise
    assert _fixed_point(shape) < 1e-9


def test_an_arm_set_into_the_seats_side_is_held_from_the_side():
    # the arm's lower end is sunk into the seat's left edge: it overlaps the seat along every axis
    seat = ("seat", "seat", box([0, 0.45, 0], [1.0, 0.1, 0.9]))
    legs = [(n, n, box([x * 0.8, 0.2, z * 1.2], [0.06, 0.4, 0.06])) for n, (x, z) in CORNERS.items()]
    arm = ("arm_left", "arm_left", box([-0.48, 0.65, 0.05], [0.08, 0.5, 0.7]))
    shape = Shape.from_meshes([seat, *legs, arm], category="chair")
    got = edges(analyze_support(shape, category=get_category("chair")))
    assert ("seat", "arm_left", "side", "x") in got


def test_a_shelf_cut_into_four_legs_is_held_from_the_side_and_is_no_support_of_them():
    shelf = ("shelf_0", "shelf", box([0, 0.2, 0], [1.04, 0.04, 0.64]))  # overlaps each leg by 0.02 in x and z
    shape = Shape.from_meshes(_table(shelf), category="table")
    result = analyze_support(shape, category=get_category("table"))
    held = {(s, t, k) for s, t, k, _ in edges(result) if t == "shelf_0"}
    assert held == {(leg, "shelf_0", "side") for leg in CORNERS}
    assert _fixed_point(shape) < 1e-9


def test_a_small_bracket_under_a_large_top_is_found_and_supports_it():
    # a corner bracket glued to a leg's side and under the top: it stands on nothing, but it reaches the
    # floor through the leg, so it holds the top from below (alone under the top it would hang from it)
    bracket = ("stretcher_0", "stretcher", box([-0.43, 0.7, -0.3], [0.08, 0.1, 0.03]))
    shape = Shape.from_meshes(_table(bracket), category="table")
    got = edges(analyze_support(shape, category=get_category("table")))
    assert {("stretcher_0", "top", "below", None), ("leg_back_left", "stretcher_0", "side", "x")} <= got
    alone = Shape.from_meshes(_table(("stretcher_0", "stretcher", box([-0.3, 0.7, -0.2], [0.08, 0.1, 0.03]))))
    assert ("top", "stretcher_0", "above", None) in edges(analyze_support(alone))


def test_a_spindle_standing_on_a_shelf_is_held_from_below_although_the_table_says_stretchers_hold_shelves():
    shelf = ("shelf_0", "shelf", box([0, 0.2, 0], [1.04, 0.04, 0.64]))
    apron = ("stretcher_0", "stretcher", box([0, 0.7, 0.3], [0.94, 0.1, 0.02]))
    spindle = ("stretcher_1", "stretcher", box([0, 0.435, 0.3], [0.02, 0.43, 0.02]))  # shelf top to apron bottom
    shape = Shape.from_meshes(_table(shelf, apron, spindle), category="table")
    got = edges(analyze_support(shape, category=get_category("table")))
    assert ("shelf_0", "stretcher_1", "below", None) in got  # the rule stretcher -> shelf is contradicted
    assert ("stretcher_1", "stretcher_0", "below", None) in got


def test_a_part_inside_another_is_reported_not_expressed():
    inside = ("knob", "knob", box([0, 0.77, 0], [0.02, 0.02, 0.02]))  # strictly within the top on every axis
    shape = Shape.from_meshes(_table(inside))
    result = analyze_support(shape)
    assert all("knob" not in (e.supporter, e.supported) for e in result.support)
    assert result.unexpressed == ("top - knob: the boxes nest along every axis (one part inside the other): "
                                  "no direction in which one follows the other",)


def test_a_table_mirrored_both_ways_pairs_its_legs_left_to_right():
    shape = Shape.from_meshes(_table(), category="table")
    pairs = {frozenset(s.parts): tuple(np.round(s.plane, 9)) for s in detect_symmetric_pairs(shape)}
    assert pairs == {frozenset(("leg_front_left", "leg_front_right")): (1, 0, 0, 0),
                     frozenset(("leg_back_left", "leg_back_right")): (1, 0, 0, 0)}


def test_local_pairs_only_for_what_the_global_plane_leaves_unexplained():
    # a front and a back apron mirror each other front to back, but each maps onto itself left to right
    aprons = [("stretcher_0", "stretcher", box([0, 0.7, 0.3], [0.94, 0.1, 0.02])),
              ("stretcher_1", "stretcher", box([0, 0.7, -0.3], [0.94, 0.1, 0.02]))]
    # two knobs on the left only: unexplained by x = 0, paired across their own bisector (no y tilt: the
    # centres' 0.001 offset in y is below the contact tolerance)
    knobs = [("knob_0", "knob", box([-0.3, 0.8, 0.1], [0.05, 0.02, 0.05])),
             ("knob_1", "knob", box([-0.3, 0.801, -0.1], [0.05, 0.02, 0.05]))]
    shape = Shape.from_meshes(_table(*aprons, *knobs))
    pairs = {frozenset(s.parts): s for s in detect_symmetric_pairs(shape, plane=[1, 0, 0, 0])}
    assert frozenset(("stretcher_0", "stretcher_1")) not in pairs
    assert np.allclose(pairs[frozenset(("knob_0", "knob_1"))].plane, [0, 0, 1, 0])


def test_a_base_off_its_tops_centre_pairs_left_to_right_and_no_apron_front_to_back():
    # the top sits 0.08 off the base's centre in x: no plane verifies for the whole shape; each pair of
    # legs mirrors across its own plane, and that plane maps the front and the back apron onto themselves
    # (alike as they are, they mirror each other only front to back: no pair)
    aprons = [("stretcher_0", "stretcher", box([0, 0.7, 0.3], [0.94, 0.1, 0.02])),
              ("stretcher_1", "stretcher", box([0, 0.7, -0.3], [0.94, 0.1, 0.02]))]
    parts = [("top", "top", box([0.08, 0.77, 0], [1.2, 0.04, 0.8])), *_table(*aprons)[1:]]
    shape = Shape.from_meshes(parts, category="table")
    from sdm_core.support import detect_global_symmetry

    assert detect_global_symmetry(shape) is None
    pairs = {frozenset(s.parts): s for s in detect_symmetric_pairs(shape, category=get_category("table"))}
    assert set(pairs) == {frozenset(("leg_front_left", "leg_front_right")), frozenset(("leg_back_left", "leg_back_right"))}
    assert all(np.allclose(s.plane, [1, 0, 0, 0]) for s in pairs.values())


def test_mirror_images_of_different_lengths_are_no_pair():
    # 0.54 against 0.43: a 20 % size change the refinement would have to make
    sides = [("stretcher_0", "stretcher", box([-0.5, 0.7, 0], [0.02, 0.1, 0.54])),
             ("stretcher_1", "stretcher", box([0.5, 0.7, 0], [0.02, 0.1, 0.43]))]
    pairs = {frozenset(s.parts) for s in detect_symmetric_pairs(Shape.from_meshes(_table(*sides)), plane=[1, 0, 0, 0])}
    assert frozenset(("stretcher_0", "stretcher_1")) not in pairs


def test_read_contact_on_exact_boxes():
    seat = (np.array([0.0, 0.5, 0.0]), np.array([0.4, 0.05, 0.4]))
    leg = (np.array([0.3, 0.225, 0.3]), np.array([0.05, 0.225, 0.05]))
    reading = read_contact(leg, seat, np.array([0.0, 1.0, 0.0]), 1e-6)
    assert reading.axis == 1 and reading.ambiguous == (1,) and reading.ratios[1] == 0.0
    assert reading.ratios[0] == reading.ratios[2] == pytest.approx(1.0)  # the leg within the seat's footprint
    assert reading.orders[0].tolist() == [False, True]  # across x only the seat could hold the leg (inside it)
    tie = read_contact((np.zeros(3), np.ones(3)), (np.array([1.5, 1.4, 0.0]), np.ones(3)), np.array([0.2, 0.7, 0.1]), 1e-6)
    assert tie.ambiguous == (0, 1) and tie.axis == 0 and "furthest apart along x" in tie.why
    assert tie.ratios[:2] == pytest.approx([0.25, 0.3]) and tie.offsets == pytest.approx([0.75, 0.7, 0.0])


def test_a_slightly_turned_table_is_mirrored_across_a_vertical_plane_nearest_left_right():
    # turned by 1.5 degrees about y: no axis-aligned plane verifies; the principal planes do, made
    # vertical (a tilt in y would ask the legs on the floor to differ in height), the left-right one first
    import trimesh

    from sdm_core.support import detect_global_symmetry

    turn = trimesh.transformations.rotation_matrix(np.radians(1.5), [0, 1, 0])
    parts = []
    for name, label, mesh in _table():
        mesh = mesh.copy()
        mesh.apply_transform(turn)
        parts.append((name, label, mesh))
    shape = Shape.from_meshes(parts, category="table")
    plane = detect_global_symmetry(shape)
    assert plane is not None and plane[1] == 0.0 and abs(plane[0]) > abs(plane[2])
    pairs = {frozenset(s.parts) for s in detect_symmetric_pairs(shape, category=get_category("table"))}
    assert pairs == {frozenset(("leg_front_left", "leg_front_right")), frozenset(("leg_back_left", "leg_back_right"))}
    assert _fixed_point(shape) < 0.005


def test_analyze_layout_checks_labels_against_its_category():
    from sdm_core.exceptions import LayoutError

    shape = Shape.from_meshes(_table(("drawer", "drawer", box([0, 0.5, 0], [0.3, 0.1, 0.3]))), category="table")
    with pytest.raises(LayoutError, match=r"`parts\[5\].label` must be a label of category 'table'; got 'drawer'"):
        analyze_layout(shape, category="table")


def test_a_vertex_no_face_uses_is_not_part_of_the_box():
    import trimesh

    leg = box([-0.5, 0.375, 0.3], [0.06, 0.75, 0.06])
    stray = trimesh.Trimesh(np.vstack([leg.vertices, [[-0.5, 5.0, 0.3]]]), leg.faces, process=False)
    parts = _table()
    parts[1] = ("leg_front_left", "leg_front_left", stray)
    shape = Shape.from_meshes(parts, category="table")
    assert shape.part("leg_front_left").box.half_size[1] == pytest.approx(0.375)
    layout = analyze_layout(shape, category="table")
    assert len(layout.symmetry) == 2
