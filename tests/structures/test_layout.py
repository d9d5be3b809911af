import networkx as nx
import numpy as np
import pytest

from sdm_core.exceptions import LayoutError
from sdm_core.structures import Box, EqualLength, Layout, Part, Support, Symmetry
from tests.conftest import table_parts


def P(name, center=(0, 0, 0), half=(1, 1, 1), label=None):
    return Part(name, label or name, Box(center, half))


def test_accessors(table_layout):
    lay = table_layout
    assert lay.n_parts == 5 and lay.names[0] == "top" and lay.index("leg_back_right") == 4
    assert lay.part("top").label == "top"
    assert lay.centers.shape == (5, 3) and lay.half_sizes.shape == (5, 3)
    lo, hi = lay.bounds
    assert lo[1] == 0.0 and lay.size == pytest.approx(1.0)
    with pytest.raises(KeyError, match="no part named 'desk'"):
        lay.index("desk")
    assert "n_parts=5" in repr(lay)


def test_support_graph_has_ground_kinds_and_axes(table_layout):
    g = table_layout.support_graph()
    assert isinstance(g, nx.DiGraph) and "ground" in g
    assert g.number_of_edges() == 8
    assert g.edges["ground", "leg_front_left"] == {"kind": "below", "axis": "y"}
    assert nx.is_directed_acyclic_graph(g)


def test_support_direction_follows_refinement_md():
    lay = Layout([P("a", (0, 0, 0)), P("b", (0, 2, 0)), P("c", (3, 0, 0))],
                 [Support("a", "b"), Support("b", "a", "above") if False else Support("a", "c", "side", "x")])
    assert lay.support_direction(Support("a", "b")) == (1, 1)
    assert lay.support_direction(Support("b", "a", "above")) == (1, -1)
    assert lay.support_direction(Support("a", "c", "side", "x")) == (0, 1)
    assert lay.support_direction(Support("c", "a", "side", "x")) == (0, -1)


def test_equal_length_derived_for_table_legs(table_layout):
    groups = table_layout.equal_length_groups()
    assert [(g.parts, g.axis) for g in groups] == [
        (("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right"), "y")]


def test_equal_length_explicit_list_replaces_derived(table_layout):
    assert table_layout.replace(equal_length=[]).equal_length_groups() == ()
    one = EqualLength(("leg_front_left", "leg_back_left"), "y")
    assert table_layout.replace(equal_length=[one]).equal_length_groups() == (one,)


def test_equal_length_needs_the_same_direction_and_merges_shared_parts():
    # a, b stand on the ground under t; b and c hold s (b from below, c from below); d holds s from the side
    parts = [P("a", (-2, 1, 0)), P("b", (0, 1, 0)), P("c", (2, 1, 0)), P("t", (-1, 3, 0)), P("s", (1, 3, 0)),
             P("d", (4, 3, 0))]
    support = [Support("ground", "a"), Support("ground", "b"), Support("ground", "c"), Support("a", "t"),
               Support("b", "t"), Support("b", "s"), Support("c", "s"), Support("d", "s", "side", "x")]
    groups = Layout(parts, support).equal_length_groups()
    # (ground, t) = {a, b} and (ground, s) = {b, c} share b: one merged group
    assert [(g.parts, g.axis) for g in groups] == [(("a", "b", "c"), "y")]
    # side support does not make d part of any group
    lone = Layout(parts[:2] + parts[3:4], [Support("ground", "a"), Support("a", "t"), Support("b", "t", "side", "x")])
    assert lone.equal_length_groups() == ()


def test_with_boxes_and_replace_revalidate(table_layout):
    c, h = table_layout.centers + 1.0, table_layout.half_sizes * 2.0
    moved = table_layout.with_boxes(c, h)
    assert np.allclose(moved.centers, c) and np.allclose(moved.half_sizes, h)
    assert moved.support == table_layout.support
    with pytest.raises(LayoutError, match=r"`centers` and `half_sizes` must have shape \(5, 3\); got \(5, 2\)"):
        table_layout.with_boxes(c[:, :2], h)
    bad = h.copy()
    bad[2, 1] = -1
    with pytest.raises(LayoutError, match=r"`parts\[2\].half_size` must be > 0 on every axis"):
        table_layout.with_boxes(c, bad)
    with pytest.raises(LayoutError, match=r"`support\[0\].supported` must name a part"):
        table_layout.replace(parts=table_layout.parts[:1])


def test_relation_free_layout_is_valid():
    lay = Layout([P("only")])
    assert lay.support == () and lay.equal_length_groups() == ()


def _layout(**changes):
    parts = table_parts()
    base = dict(parts=parts, support=[Support("ground", "leg_front_left"), Support("leg_front_left", "top")])
    base.update(changes)
    return Layout(**base)


@pytest.mark.parametrize(("changes", "match"), [
    ({"parts": []}, r"`parts` must hold at least one part; got an empty list"),
    ({"parts": "abc"}, r"`parts` must be a list of Part; got str"),
    ({"parts": [1]}, r"`parts\[0\]` must be a Part; got int"),
    ({"parts": [P("a"), P("a")], "support": []}, r"`parts\[1\].name` must be unique; got 'a', already used by parts\[0\]"),
    ({"support": [Support("leg_front_left", "desk")]},
     r"`support\[0\].supported` must name a part of the layout; got 'desk' \(parts: 'top', 'leg_front_left'"),
    ({"support": [Support("desk", "top")]}, r"`support\[0\].supporter` must name a part of the layout; got 'desk'"),
    ({"support": [Support("top", "ground")]},
     r"`support\[0\].supported` must name a part of the layout; got 'ground', which can only be a supporter"),
    ({"support": [Support("top", "top")]}, r"`support\[0\]` must relate two different parts; got 'top' supporting itself"),
    ({"support": [Support("ground", "top", "below"), Support("ground", "leg_back_left", "below", "y"),
                  Support("ground", "leg_front_left", "below"), Support("ground", "top", "below")]},
     r"`support\[3\]` repeats support\[0\] \('ground' -> 'top'\); remove the duplicate edge"),
    ({"support": [Support("leg_front_left", "top"), Support("top", "leg_back_left"),
                  Support("leg_back_left", "leg_front_left")]},
     r"`support` must form no cycle; got the cycle leg_front_left -> top -> leg_back_left -> leg_front_left"),
    ({"support": [Support("leg_front_left", "leg_back_left", "side", "x")]},
     r"`support\[0\]` is a 'side' support along x whose two centers are equal along x \(both -0.4\)"),
    ({"symmetry": [Symmetry(("leg_front_left", "leg_front_right"), [1, 0, 0, 0]),
                   Symmetry(("leg_back_left", "leg_front_left"), [0, 0, 1, 0])]},
     r"`symmetry\[1\].parts\[1\]` names 'leg_front_left', which is already in symmetry\[0\]"),
    ({"symmetry": [Symmetry(("leg_front_left", "nope"), [1, 0, 0, 0])]},
     r"`symmetry\[0\].parts\[1\]` must name a part of the layout; got 'nope'"),
    ({"equal_length": [EqualLength(("top", "nope"))]}, r"`equal_length\[0\].parts\[1\]` must name a part"),
    ({"equal_length": "x"}, r"`equal_length` must be a list of EqualLength; got str"),
    ({"fixed": {"nope": ["center"]}}, r"`fixed.nope` must name a part of the layout; got 'nope'"),
    ({"fixed": {"top": "center"}}, r"`fixed.top` must be a non-empty list drawn from \['center', 'half_size', 'center.x', 'center.y', "
     r"'center.z', 'half_size.x', 'half_size.y', 'half_size.z'\]; got 'center'"),
    ({"fixed": {"top": []}}, r"`fixed.top` must be a non-empty list"),
    ({"fixed": {"top": ["size"]}}, r"`fixed.top\[0\]` must be one of \['center', 'half_size', 'center.x'.*\]; got 'size'"),
    ({"fixed": {"top": ["center.w"]}}, r"`fixed.top\[0\]` must be one of .*; got 'center.w'"),
    ({"fixed": {"top": ["center", "center.x"]}},
     r"`fixed.top` lists 'center' and 'center.x': 'center' already holds every axis; keep one"),
    ({"fixed": {"top": ["center", "center"]}}, r"`fixed.top` must not repeat an attribute"),
    ({"fixed": [("top", "center")]}, r"`fixed` must map part names to lists"),
    ({"up_axis": "z"}, r"`up_axis` must be 'y'; got 'z'. Rotate the layout"),
    ({"category": ""}, r"`category` must be a non-empty string or absent; got ''"),
    ({"extra": [1]}, r"`extra` must be a mapping of extra fields; got list"),
])
def test_layout_errors(changes, match):
    with pytest.raises(LayoutError, match=match):
        _layout(**changes)


def test_ground_only_supports_from_below():
    with pytest.raises(LayoutError, match=r"`support\[0\].kind` must be 'below' when the supporter is 'ground'; got 'side'"):
        _layout(support=[Support("ground", "top", "side", "x")])


def test_fixed_is_read_only(table_layout):
    lay = table_layout.replace(fixed={"top": ["center"]})
    assert lay.fixed["top"] == ("center",)
    with pytest.raises(TypeError, match="this mapping is read-only; build a new object with the changed values"):
        lay.fixed["top"] = ("half_size",)


def test_the_same_bad_box_is_the_same_error_wherever_it_is_built(tmp_path):
    """A zero half size raises LayoutError (an InvalidInputError) from Box, a Layout's with_boxes, an
    sdm-layout file and refine_boxes alike, each naming where the box is."""
    from sdm_core.datasets import make_table_layout
    from sdm_core.io import read_layout, write_layout
    from sdm_core.refine import refine_boxes

    with pytest.raises(LayoutError, match=r"`half_size` must be > 0 on every axis; got \[1.0, 0.0, 1.0\]"):
        Box([0, 0, 0], [1, 0, 1])
    layout = make_table_layout(0)
    halves = layout.half_sizes.copy()
    halves[1, 1] = 0.0
    with pytest.raises(LayoutError, match=r"`parts\[1\].half_size` must be > 0 on every axis"):
        layout.with_boxes(layout.centers, halves)
    with pytest.raises(LayoutError, match=r"`parts\[0\].half_size` must be > 0 on every axis"):
        refine_boxes([[0, 0, 0]], [[1, 0, 1]])
    write_layout(layout, tmp_path / "t.json")
    text = (tmp_path / "t.json").read_text().replace('"half_size": [', '"half_size": [0, 0, 0, ', 1)
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(LayoutError, match=r"parts\[0\].half_size"):
        read_layout(tmp_path / "bad.json")


def test_derived_data_is_computed_once_kept_out_of_the_value_and_not_carried_to_new_boxes():
    from sdm_core.datasets import make_table_layout

    layout = make_table_layout(0)
    calls = []
    first = layout.derived("k", lambda: calls.append(1) or len(calls))
    assert first == layout.derived("k", lambda: calls.append(1) or len(calls)) == 1 and calls == [1]
    moved = layout.with_boxes(layout.centers + 0.01, layout.half_sizes)
    assert moved.derived("k", lambda: 7) == 7 and layout.replace(category="x").derived("k", lambda: 8) == 8
    import dataclasses

    assert "_derived" not in {f.name for f in dataclasses.fields(layout)}  # no part of the value
    assert moved.name_to_index == layout.name_to_index and moved.equal_length_groups() == layout.equal_length_groups()
