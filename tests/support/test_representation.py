import numpy as np
import pytest

from sdm_core.categories import get_category
from sdm_core.datasets import CHAIR_VARIANTS, TABLE_VARIANTS, make_chair_layout, make_table_layout, perturb
from sdm_core.exceptions import InvalidInputError, LayoutError
from sdm_core.structures import Box, Layout, Part, Support
from sdm_core.support import (
    decode_layout,
    encode_layout,
    measured_equal_length_groups,
    slot_names,
    vector_length,
)
from sdm_core.support.representation import _slots_of

CASES = ([("chair", make_chair_layout, dict(zip(("base", "arms", "stretchers"), v))) for v in CHAIR_VARIANTS]
         + [("table", make_table_layout, dict(zip(("base", "shelf", "stretchers"), v))) for v in TABLE_VARIANTS])


def round_trip(layout, spec, latents=None):
    array = encode_layout(layout, spec, latents)
    slots = _slots_of(layout, spec)
    half = np.ones((spec.n_slots, 3))
    names = list(slot_names(spec))
    for k, s in enumerate(slots):
        half[s] = layout.parts[k].half_size
        names[s] = layout.parts[k].name
    return array, decode_layout(array, spec, half_sizes=half, names=names)


def relations(layout):
    return ({(e.supporter, e.supported, e.kind.value, e.axis) for e in layout.support},
            {(frozenset(s.parts), tuple(s.plane.tolist())) for s in layout.symmetry})


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(("category", "maker", "options"), CASES, ids=lambda c: str(c)[:30])
def test_round_trip_is_exact(category, maker, options, seed):
    layout = perturb(maker(seed, **options), seed)
    spec = get_category(category)
    array, back = round_trip(layout, spec, latents=np.random.default_rng(seed).normal(size=(layout.n_parts, 64)))
    assert array.shape == (spec.n_slots, 2 * spec.n_slots + 73) == (spec.n_slots, vector_length(spec))
    assert relations(back) == relations(layout)
    by_name = {p.name: p for p in back.parts}
    for part in layout.parts:
        assert np.array_equal(by_name[part.name].center, part.center) and by_name[part.name].label == part.label


def test_columns_follow_the_papers_order():
    spec = get_category("table")
    layout = make_table_layout(0, base="legs", stretchers="none")
    array = encode_layout(layout, spec)
    n = spec.n_slots
    top, leg = spec.slots.index(("top", 0)), spec.slots.index(("leg_front_left", 0))
    assert array[top, 0] == 1 and array[spec.slots.index(("shelf", 0)), 0] == 0
    assert array[leg, 1 + top] == 1 and array[top, n + 1 + leg] == 1  # leg supports top
    assert array[leg, n + 1 + leg] == 1  # the diagonal: the ground supports the leg
    assert array[leg, 2 * n + 4] == 1 and array[leg, 2 * n + 5:2 * n + 9].tolist() == [1, 0, 0, 0]
    assert np.array_equal(array[top, 2 * n + 1:2 * n + 4], layout.part("top").center)


def test_decoding_thresholds_and_makes_supports_mutual():
    spec = get_category("table")
    layout = make_table_layout(0, base="legs", stretchers="none")
    array, _ = round_trip(layout, spec)
    n = spec.n_slots
    top, leg = spec.slots.index(("top", 0)), spec.slots.index(("leg_back_right", 0))
    noisy = array * 0.8 + 0.1  # a decoder's soft output: flags at 0.1 / 0.9
    noisy[top, n + 1 + leg] = 0.2  # only the leg's side of the edge says "supports the top"
    half = np.ones((n, 3)) * 0.1
    decoded = decode_layout(noisy, spec, half_sizes=half)
    assert ("leg_back_right", "top") in {(e.supporter, e.supported) for e in decoded.support}
    assert {p.label for p in decoded.parts} == {p.label for p in layout.parts}


def test_decoded_opposite_edges_and_cycles_keep_the_stronger_edges():
    # a decoder's soft output that says seat -> back, back -> arm_left and arm_left -> seat (a cycle, as
    # relations learned from shapes of different structures can combine), and both leg <-> seat
    spec = get_category("chair")
    layout = make_chair_layout(0, base="legs", arms=True, stretchers="none")
    array, _ = round_trip(layout, spec)
    n = spec.n_slots
    seat, back, arm, leg = (spec.slots.index((label, 0)) for label in ("seat", "back", "arm_left", "leg_front_left"))
    soft = array * 0.8 + 0.1
    soft[seat, 1 + back] = 0.95  # seat supports back: the strongest
    soft[back, 1 + arm], soft[arm, n + 1 + back] = 0.7, 0.1  # back supports arm_left
    soft[arm, 1 + seat] = 0.6  # arm_left supports seat: the weakest edge of the cycle
    soft[seat, 1 + arm], soft[arm, n + 1 + seat] = 0.1, 0.1
    soft[seat, 1 + leg] = 0.55  # seat supports leg, weaker than leg supports seat (0.9)
    decoded = decode_layout(soft, spec, half_sizes=np.ones((n, 3)) * 0.1, valid=False)  # flags on their own
    edges = {(e.supporter, e.supported) for e in decoded.support}
    assert {("seat", "back"), ("back", "arm_left"), ("leg_front_left", "seat")} <= edges
    assert ("arm_left", "seat") not in edges and ("seat", "leg_front_left") not in edges


def test_decode_kinds_come_from_the_look_up_table():
    spec = get_category("chair")
    layout = make_chair_layout(0, base="legs", arms=False, stretchers="h")
    _, back = round_trip(layout, spec)
    kinds = {(e.supporter, e.supported): (e.kind.value, e.axis) for e in back.support}
    assert kinds[("leg_front_left", "stretcher_0")] == ("side", "z")
    assert kinds[("stretcher_0", "stretcher_2")] == ("side", "x")


def test_representation_errors():
    spec = get_category("mug")
    lamp = Layout([Part("lamp", "lamp", Box([0, 0, 0], [1, 1, 1]))])
    with pytest.raises(LayoutError, match=r"`parts\[0\].label` must be a label of category 'mug'; got 'lamp'"):
        encode_layout(lamp, spec)
    two = Layout([Part("h0", "handle", Box([0, 0, 0], [1, 1, 1])), Part("h1", "handle", Box([3, 0, 0], [1, 1, 1]))])
    with pytest.raises(LayoutError, match=r"'handle' has more parts than its 1 slot"):
        encode_layout(two, spec)
    body = Layout([Part("body", "body", Box([0, 0, 0], [1, 1, 1]))], [Support("ground", "body")])
    with pytest.raises(InvalidInputError, match=r"`latents` must have shape \(1, d\)"):
        encode_layout(body, spec, latents=np.zeros((2, 64)))
    with pytest.raises(InvalidInputError, match=r"`array` must have shape \(2, 13 \+ latent\); got \(3, 5\)"):
        decode_layout(np.zeros((3, 5)), spec, half_sizes=np.ones((2, 3)))
    with pytest.raises(InvalidInputError, match=r"`half_sizes` must have shape \(2, 3\)"):
        decode_layout(np.zeros((2, 77)), spec, half_sizes=np.ones((3, 3)))
    with pytest.raises(LayoutError, match=r"no slot exists"):
        decode_layout(np.zeros((2, 77)), spec, half_sizes=np.ones((2, 3)), valid=False)
    # decoded validly, the most probable structure the rules allow still has the body every mug has
    assert [p.name for p in decode_layout(np.zeros((2, 77)), spec, half_sizes=np.ones((2, 3))).parts] == ["body"]


def test_equal_length_groups_keep_only_agreeing_lengths():
    layout = make_table_layout(0, base="legs", stretchers="none")
    legs = ("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right")
    assert [g.parts for g in measured_equal_length_groups(layout)] == [legs]
    h = layout.half_sizes.copy()
    short = [layout.index("leg_back_left"), layout.index("leg_back_right")]
    h[short, 1] *= 0.8  # two shorter legs (a drawer above them)
    uneven = layout.with_boxes(layout.centers, h)
    groups = {g.parts for g in measured_equal_length_groups(uneven)}
    assert groups == {("leg_front_left", "leg_front_right"), ("leg_back_left", "leg_back_right")}
    assert {g.parts for g in measured_equal_length_groups(uneven, tolerance=0.3)} == {legs}
    with pytest.raises(InvalidInputError, match=r"`tolerance` must be a float in the range \(0.0, 1.0\)"):
        measured_equal_length_groups(layout, tolerance=0)


def test_decoded_planes_near_an_axis_are_snapped_onto_it():
    spec = get_category("chair")
    layout = make_chair_layout(0, base="legs", arms=True, stretchers="none")
    array, _ = round_trip(layout, spec)
    n = spec.n_slots
    arm = list(slot_names(spec)).index("arm_left")
    # what a network decodes for the x = 0.02 plane: a normal 10 degrees off the x axis, not normalized
    tilt = np.radians(10.0)
    array[arm, 2 * n + 5:2 * n + 9] = 2.0 * np.array([np.cos(tilt), np.sin(tilt), 0.0, -0.02 * np.cos(tilt)])
    half = np.ones((n, 3))
    pair = [s for s in decode_layout(array, spec, half_sizes=half).symmetry if "arm_left" in s.parts][0]
    assert np.allclose(pair.plane, [1.0, 0.0, 0.0, -0.02])  # the plane still crosses the x axis at 0.02
    # 20 degrees off is left as decoded (normalized)
    tilt = np.radians(20.0)
    array[arm, 2 * n + 5:2 * n + 9] = [np.cos(tilt), np.sin(tilt), 0.0, 0.0]
    pair = [s for s in decode_layout(array, spec, half_sizes=half).symmetry if "arm_left" in s.parts][0]
    assert np.allclose(pair.plane, [np.cos(tilt), np.sin(tilt), 0.0, 0.0])


@pytest.mark.parametrize("n, d", [(1, 0), (3, 64), (17, 8)])
def test_the_vector_blocks_tile_the_vector_in_the_documented_order(n, d):
    """Every column belongs to exactly one block, in the module table's order: existence, supports,
    supported-by, center, partner flag, plane, latent."""
    from sdm_core.support import vector_blocks

    b = vector_blocks(n, d)
    columns = [[b.existence], range(b.width)[b.supports], range(b.width)[b.supported_by], range(b.width)[b.center],
               [b.has_partner], range(b.width)[b.plane], range(b.width)[b.latent]]
    flat = [c for block in columns for c in block]
    assert flat == list(range(b.width)) and b.width == 2 * n + 9 + d and b.structure_width == 2 * n + 9
    assert [len(c) for c in columns] == [1, n, n, 3, 1, 4, d]


def test_encoded_blocks_hold_what_their_names_say():
    from sdm_core.support import vector_blocks

    spec = get_category("chair")
    layout = make_chair_layout(1)
    array = encode_layout(layout, spec)
    b = vector_blocks(spec)
    slots = dict(zip(layout.names, _slots_of(layout, spec)))
    seat, back = slots["seat"], slots["back"]
    assert array[seat, b.existence] == 1.0 and np.allclose(array[seat, b.center], layout.part("seat").center)
    assert array[seat, b.supports][back] == 1.0 and array[back, b.supported_by][seat] == 1.0
    left, right = slots["leg_front_left"], slots["leg_front_right"]
    assert array[left, b.supported_by][left] == 1.0  # the diagonal: held by the ground
    assert array[left, b.has_partner] == array[right, b.has_partner] == 1.0
    assert np.allclose(array[left, b.plane], [1, 0, 0, 0]) and not array[:, b.latent].any()
