import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sdm_core.exceptions import LayoutError
from sdm_core.io import import_structurenet, layout_to_dict, read_layout, write_layout

DATA = Path(__file__).parent / "data" / "structurenet_chair.json"


@pytest.fixture
def doc():
    return json.loads(DATA.read_text())


def edges(layout):
    return {(e.supporter, e.supported, e.kind.value, e.axis) for e in layout.support}


def test_chair_with_category_map(doc):
    result = import_structurenet(DATA, category="chair")
    lay = result.layout
    assert lay.category == "chair"
    assert lay.names == ("seat", "back", "leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right",
                         "stretcher")
    # leaves of one single-slot label are merged into one box
    assert lay.part("seat").center.tolist() == pytest.approx([0, 0.45, 0])
    assert lay.part("seat").half_size.tolist() == pytest.approx([0.25, 0.03, 0.25])
    assert result.sources["back"] == ("chair/chair_back/back_surface", "chair/chair_back/back_frame")
    legs = ("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right")
    assert edges(lay) == ({("ground", leg, "below", None) for leg in legs}
                          | {(leg, "seat", "below", None) for leg in legs}
                          | {("seat", "back", "below", None),
                             ("leg_front_left", "stretcher", "side", "z"),
                             ("leg_back_left", "stretcher", "side", "z")})
    assert [(s.parts, s.plane.tolist()) for s in lay.symmetry] == [
        (("leg_front_left", "leg_front_right"), [1, 0, 0, 0]), (("leg_back_left", "leg_back_right"), [1, 0, 0, 0])]
    text = "\n".join(result.warnings)
    assert "10.0 degrees off the world axes" in text
    assert "edges[6]` refers to children 0, 9 of 5; skipped" in text
    assert "1 ROT_SYM edge(s) not encoded" in text
    assert "1 repeated symmetry edge(s) merged" in text
    assert "part 'seat' merges 2 leaves" in text


def test_raw_import_keeps_every_leaf(doc):
    lay = import_structurenet(doc).layout
    assert lay.category == "chair" and lay.n_parts == 9
    assert [p.label for p in lay.parts].count("leg") == 4 and "leg_0" in lay.names
    assert ("ground", "leg_0", "below", None) in edges(lay)
    # the seat is two slabs: the lower one sits on the legs, the upper on it, the back on the upper
    assert {("leg_0", "seat_frame", "below", None), ("seat_frame", "seat_surface", "below", None),
            ("seat_surface", "back_frame", "below", None)} <= edges(lay)


def test_oriented_boxes_are_reexpressed_along_the_nearest_axes(doc):
    # rotate a leg by 90 degrees about y: its x and z sizes swap, with no warning
    leg = doc["children"][2]["children"][0]["children"][0]
    c = leg["box"][:3]
    leg["box"] = [*c, 0.08, 0.42, 0.04, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0]  # axis1 = z, axis2 = y
    result = import_structurenet(doc, category="chair")
    assert result.layout.part("leg_front_left").half_size.tolist() == pytest.approx([0.02, 0.21, 0.04])
    assert not any("leg" in w and "degrees" in w for w in result.warnings)
    # a 30 degree box is aligned and reported
    a = math.radians(30)
    leg["box"] = [*c, 0.04, 0.42, 0.04, math.cos(a), 0.0, math.sin(a), 0.0, 1.0, 0.0]
    warned = import_structurenet(doc, category="chair").warnings
    assert any("30.0 degrees off" in w for w in warned)


def test_robust_to_generated_messiness(doc):
    messy = copy.deepcopy(doc)
    root_edges = messy["edges"]
    root_edges += copy.deepcopy(root_edges)  # every edge twice
    base = messy["children"][2]["children"][0]
    base["edges"] += [{"part_a": 0, "part_b": 1, "type": "REF_SYM"}] * 3  # many symmetry edges per pair
    base["edges"].append({"part_a": 0, "part_b": 2, "type": "REF_SYM"})  # leg_fl would get a second partner
    base["edges"].append("garbage")
    base["edges"].append({"part_a": True, "part_b": 1, "type": "ADJ"})
    result = import_structurenet(messy, category="chair")
    clean = import_structurenet(doc, category="chair")
    assert edges(result.layout) == edges(clean.layout)
    assert [s.parts for s in result.layout.symmetry] == [s.parts for s in clean.layout.symmetry]
    text = "\n".join(result.warnings)
    assert "4 repeated symmetry edge(s) merged" in text
    assert "a part has at most one symmetric partner" in text
    assert "is not an object; skipped" in text


def test_result_is_a_valid_round_trippable_layout(tmp_path):
    lay = import_structurenet(DATA.read_text(), category="chair").layout  # JSON text works too
    again = read_layout(write_layout(lay, tmp_path / "c.json"))
    assert layout_to_dict(again) == layout_to_dict(lay)
    assert np.all(again.half_sizes > 0)


def test_unmapped_category_keeps_leaf_names(doc):
    result = import_structurenet(doc, category="mug")
    assert result.layout.category == "mug" and "leg_0" in result.layout.names
    assert any("no PartNet label map for category 'mug'" in w for w in result.warnings)


@pytest.mark.parametrize(("mutate", "match"), [
    (lambda d: d.pop("label"), r"`\$.label` must be a non-empty string; got None"),
    (lambda d: d["children"][0]["children"][0].pop("box"), r"`\$.children\[0\].children\[0\].box` is missing"),
    (lambda d: d["children"][0]["children"][0].update(box=[0] * 11),
     r"`\$.children\[0\].children\[0\].box` must have shape \(12,\); got \(11,\)"),
    (lambda d: d["children"][0]["children"][0].update(box=[0, 0, 0, 1, 1, 1, 1, 0, 0, 2, 0, 0]),
     r"`\$.children\[0\].children\[0\].box` has degenerate axes"),
    (lambda d: d["children"][0]["children"][0].update(box=[0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1, 0]),
     r"`\$.children\[0\].children\[0\].box` sizes must be > 0; got \[1.0, 0.0, 1.0\]"),
    (lambda d: d["children"][0]["children"][0].update(box=[0, float("nan"), 0, 1, 1, 1, 1, 0, 0, 0, 1, 0]),
     r"`\$.children\[0\].children\[0\].box` must be finite"),
    (lambda d: d.update(children="x"), r"`\$.children` must be a list; got str"),
    (lambda d: d.update(children=[3]), r"`\$.children\[0\]` must be a node object; got int"),
    (lambda d: d.update(edges={}), r"`\$.edges` must be a list; got dict"),
])
def test_bad_hierarchies(doc, mutate, match):
    mutate(doc)
    with pytest.raises(LayoutError, match=match):
        import_structurenet(doc)


def test_bad_sources_and_parameters(tmp_path):
    with pytest.raises(LayoutError, match=r"StructureNet file '.*none.json' does not exist"):
        import_structurenet(tmp_path / "none.json")
    with pytest.raises(LayoutError, match=r"StructureNet input is not valid JSON"):
        import_structurenet("{broken")
    listed = tmp_path / "list.json"
    listed.write_text("[1]")
    with pytest.raises(LayoutError, match=r"`\$` must be a JSON object \(the root node\); got list"):
        import_structurenet(listed)
    with pytest.raises(LayoutError, match=r"`\$.box` is missing; every leaf needs its 12-number box"):
        import_structurenet({"label": "chair", "children": []})
    with pytest.raises(LayoutError, match=r"`max_axis_angle` must be a float in the range \(0.0, 90.0\)"):
        import_structurenet(DATA, max_axis_angle=0)
    with pytest.raises(LayoutError, match=r"`contact_tolerance` must be a float in the range"):
        import_structurenet(DATA, contact_tolerance=2)
    with pytest.raises(LayoutError, match=r"`ground_tolerance` must be a float in the range"):
        import_structurenet(DATA, ground_tolerance=-1)


def test_unmatched_leaf_is_kept_with_a_warning_and_specs_are_accepted(doc):
    from sdm_core.categories import get_category

    doc["children"][1]["children"][0]["label"] = "headrest"  # no rule; "chair_back" still matches it
    doc["children"][2]["children"][0]["children"][4]["label"] = "footrest"
    doc["children"][2]["label"] = "chair_support"
    doc["children"][2]["children"][0]["label"] = "frame"
    result = import_structurenet(doc, category=get_category("chair"))
    assert "footrest" in [p.label for p in result.layout.parts]
    assert any("'chair/chair_support/frame/footrest' matches no chair label" in w for w in result.warnings)
