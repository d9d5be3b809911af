"""Depth ranges of support edges learned from shapes (sdm_core.support.depth): exact values on procedural
layouts (which sink every part by 0.15 of its half size), clipping, and the JSON rows a model keeps."""

import pytest

from sdm_core.datasets import make_chair_layout, make_table_layout, perturb
from sdm_core.exceptions import InvalidInputError
from sdm_core.refine import Status, compute_violations, refine
from sdm_core.structures import Box, Layout, Part, Support
from sdm_core.support import DepthRange, support_depths, with_depths
from sdm_core.support.depth import depths_from_json, depths_to_json, edge_depths


def test_procedural_layouts_sink_every_part_by_the_same_share():
    chair = make_chair_layout(3, arms=True, base="legs", stretchers="h")
    depths = edge_depths(chair)
    assert len(depths) == sum(e.supporter != "ground" for e in chair.support)
    assert {d for _, d in depths} == {0.15}
    assert ("seat", "arm_left", "below", None) in dict(depths)
    assert ("leg_front_left", "stretcher", "side", "z") in dict(depths) or \
           ("leg_front_left", "stretcher", "side", "x") in dict(depths)


def test_ranges_span_the_shapes_and_clip_gaps_and_passing_through():
    def two(y_top, half=0.1):  # a block of top 1.0 and a slab of half height `half` centred at y_top
        return Layout([Part("a", "block", Box([0, 0.5, 0], [0.5, 0.5, 0.5])),
                       Part("b", "slab", Box([0, y_top, 0], [0.4, half, 0.4]))],
                      [Support("ground", "a"), Support("a", "b")])

    # depths (1.0 - (y - 0.1)) / 0.1: 0.5, 1.0, a gap of 0.001 (-0.01) and 3 (passing through, clipped)
    ranges = support_depths([two(1.05), two(1.0), two(1.101), two(0.9, half=0.1 / 3)])
    (kind, r), = ranges.items()
    assert kind == ("block", "slab", "below", None)
    assert r.low == 0.0 and r.high == 2.0 and r.edges == 4
    r = support_depths([two(1.05), two(1.0)])[kind]
    assert (r.low, r.high) == pytest.approx((0.5, 1.0))


def test_with_depths_sets_the_ranges_of_known_edge_kinds_only():
    chair = make_chair_layout(1, arms=True, base="legs", stretchers="none")
    ranges = {("seat", "arm_left", "below", None): DepthRange(0.1, 0.2, 3)}
    out = with_depths(chair, ranges)
    changed = [e for e in out.support if e.depth is not None]
    assert [(e.supporter, e.supported, e.depth) for e in changed] == [("seat", "arm_left", (0.1, 0.2))]
    assert with_depths(chair, {}) is chair
    # an edge with a range of its own keeps it
    assert with_depths(out, {("seat", "arm_left", "below", None): DepthRange(0.0, 2.0, 1)}).support == out.support


def test_refined_generated_like_layouts_reach_their_supporters_as_the_data_does():
    data = [make_table_layout(s, base="legs") for s in range(4)]
    ranges = support_depths(data)
    moved = perturb(make_table_layout(9, base="legs"), 9, strength=3.0)
    result = refine(with_depths(moved, ranges))
    assert result.status is Status.OPTIMAL
    assert max(compute_violations(result.layout, reference=with_depths(moved, ranges)).values()) <= 1e-6
    for kind, depth in edge_depths(result.layout):
        assert ranges[kind].low - 1e-6 <= depth <= ranges[kind].high + 1e-6


def test_json_rows_round_trip_and_bad_rows_are_named():
    ranges = support_depths([make_chair_layout(s, arms=True) for s in range(3)])
    assert depths_from_json(depths_to_json(ranges)) == ranges
    assert depths_from_json(None) == {}
    with pytest.raises(InvalidInputError, match=r"`support_depths` must be a list of rows; got dict"):
        depths_from_json({})
    with pytest.raises(InvalidInputError, match=r"`support_depths\[0\]` must hold supporter, supported, kind, axis, "
                                                r"depth \[low, high\] and edges; got \{'depth': \[0, 1\]\}"):
        depths_from_json([{"depth": [0, 1]}])
    row = {"supporter": "a", "supported": "b", "kind": "below", "axis": None, "depth": [0.5, 0.1], "edges": 2}
    with pytest.raises(InvalidInputError, match=r"`m.json: support_depths\[0\].depth` must be \[low, high\] with "
                                                r"0 <= low <= high <= 2; got \[0.5, 0.1\]"):
        depths_from_json([row], "m.json: support_depths")
    with pytest.raises(InvalidInputError, match=r"`layouts` must hold Layout objects; got dict"):
        support_depths([{}])


def test_below_edges_with_an_explicit_y_axis_are_the_same_kind():
    parts = [Part("a", "block", Box([0, 0.5, 0], [0.5, 0.5, 0.5])), Part("b", "slab", Box([0, 1.05, 0], [0.4, 0.1, 0.4]))]
    with_y = Layout(parts, [Support("ground", "a"), Support("a", "b", "below", "y")])
    without = Layout(parts, [Support("ground", "a"), Support("a", "b")])
    assert support_depths([with_y]) == support_depths([without])
    assert with_depths(without, support_depths([with_y])).support[1].depth == (0.5, 0.5)
