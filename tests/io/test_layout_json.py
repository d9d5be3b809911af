import copy
import json
import os

import pytest

from sdm_core.datasets import make_chair_layout, make_table_layout, perturb
from sdm_core.exceptions import LayoutError
from sdm_core.io import (
    layout_from_dict,
    layout_from_json,
    layout_to_dict,
    layout_to_json,
    read_layout,
    write_layout,
)


def test_round_trip_is_exact_for_procedural_layouts(tmp_path):
    for layout in (make_chair_layout(4), perturb(make_table_layout(2), 7)):
        path = write_layout(layout, tmp_path / "x.json")
        back = read_layout(path)
        assert layout_to_dict(back) == layout_to_dict(layout)
        assert (back.centers == layout.centers).all() and (back.half_sizes == layout.half_sizes).all()


def test_a_support_depth_round_trips(table_doc):
    doc = copy.deepcopy(table_doc)
    doc["support"][4]["depth"] = [0.1, 0.25]
    layout = layout_from_dict(doc)
    assert layout.support[4].depth == (0.1, 0.25) and layout.support[3].depth is None
    assert layout_to_dict(layout) == doc and "depth" not in layout_to_dict(layout)["support"][3]


def test_unknown_fields_survive_at_every_level(table_doc):
    doc = copy.deepcopy(table_doc)
    doc["generator"] = {"name": "my-diffusion", "step": 3}
    doc["refinement"] = {"status": "optimal", "objective": 0.0}
    doc["parts"][1]["confidence"] = 0.93
    doc["support"][0]["score"] = [0.1, 0.2]
    doc["symmetry"][0]["source"] = "global"
    doc["equal_length"] = [{"parts": ["leg_front_left", "leg_back_left"], "axis": "y", "why": "user"}]
    again = layout_to_dict(layout_from_dict(doc))
    assert again == doc
    assert list(again)[:3] == ["format", "version", "category"]


def test_equal_length_absent_empty_and_fixed(table_doc):
    assert "equal_length" not in table_doc
    layout = layout_from_dict({**table_doc, "equal_length": [], "fixed": {"top": ["center", "half_size"]}})
    assert layout.equal_length == () and layout.fixed["top"] == ("center", "half_size")
    out = layout_to_dict(layout)
    assert out["equal_length"] == [] and out["fixed"] == {"top": ["center", "half_size"]}


def test_plane_is_normalized_and_axis_defaults(table_doc):
    doc = copy.deepcopy(table_doc)
    doc["symmetry"][0]["plane"] = [3, 0, 0, 0]
    doc["equal_length"] = [{"parts": ["leg_front_left", "leg_back_left"]}]
    layout = layout_from_dict(doc)
    assert layout.symmetry[0].plane.tolist() == [1, 0, 0, 0] and layout.equal_length[0].axis == "y"


def test_write_is_atomic_and_leaves_nothing_on_failure(tmp_path, table_layout, monkeypatch):
    path = tmp_path / "sub" / "out.json"
    write_layout(table_layout, path)
    before = path.read_text()
    assert oct(os.stat(path).st_mode & 0o777) != oct(0o600)  # normal permissions, not mkstemp's

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", explode)
    with pytest.raises(OSError, match="disk full"):
        write_layout(table_layout.replace(category="chair"), path)
    assert path.read_text() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.json"]  # no temporary file left


def test_json_text_helpers(table_layout):
    text = layout_to_json(table_layout, indent=None)
    assert "\n" not in text.strip() and layout_from_json(text).names == table_layout.names
    with pytest.raises(LayoutError, match=r"<string> is not valid JSON: Expecting value at line 1, column 1"):
        layout_from_json("nope")


def _mutate(doc, path, value, delete=False):
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


BAD = [
    (("format",), "structurenet", False, r"`format` must be 'sdm-layout'; got 'structurenet'"),
    (("version",), 2, False, r"`version` must be 1; got 2"),
    (("version",), True, False, r"`version` must be 1; got True"),
    (("parts",), None, True, r"`parts` is missing; an sdm-layout document needs a `parts` list"),
    (("parts",), {}, False, r"`parts` must be a JSON list; got \{\}"),
    (("parts",), [], False, r"`parts` must hold at least one part; got an empty list"),
    (("parts", 0), "seat", False, r"`parts\[0\]` must be a JSON object; got \"seat\""),
    (("parts", 1, "label"), None, True, r"`parts\[1\].label` is missing; add it"),
    (("parts", 1, "name"), "ground", False, r"`parts\[1\].name` must not be 'ground'"),
    (("parts", 1, "name"), "top", False, r"`parts\[1\].name` must be unique; got 'top', already used by parts\[0\]"),
    (("parts", 1, "name"), 7, False, r"`parts\[1\].name` must be a non-empty string"),
    (("parts", 2, "half_size"), [0.1, 0, 0.1], False, r"`parts\[2\].half_size` must be > 0 on every axis; got \[0.1, 0.0, 0.1\]"),
    (("parts", 2, "half_size"), [0.1, -2, 0.1], False, r"`parts\[2\].half_size` must be > 0"),
    (("parts", 2, "center"), [0, float("nan"), 0], False, r"`parts\[2\].center` must be finite; got \[0, nan, 0\]"),
    (("parts", 2, "center"), [0, 1], False, r"`parts\[2\].center` must have shape \(3,\); got \(2,\)"),
    (("parts", 2, "center"), "middle", False, r"`parts\[2\].center` must be an array of numbers"),
    (("support", 4, "supported"), "desk", False, r"`support\[4\].supported` must name a part of the layout; got 'desk'"),
    (("support", 4, "supporter"), "lamp", False, r"`support\[4\].supporter` must name a part of the layout; got 'lamp'"),
    (("support", 4, "kind"), "under", False, r"`support\[4\].kind` must be one of 'below', 'above', 'side'; got 'under'"),
    (("support", 4, "kind"), "side", False, r"`support\[4\].axis` must be given for a 'side' support; got nothing"),
    (("support", 4, "axis"), "x", False, r"`support\[4\].axis` must be one of 'y'; got 'x'"),
    (("support", 4), {"supporter": "leg_front_left", "supported": "top", "kind": "side", "axis": "y"}, False,
     r"`support\[4\].axis` must be one of 'x', 'z'; got 'y'"),
    (("support", 4, "depth"), [0.3, 0.1], False, r"`support\[4\].depth` must be \[low, high\] with 0 <= low <= high <= 2"),
    (("support", 4, "depth"), 0.2, False, r"`support\[4\].depth` must have shape \(2,\); got \(\)"),
    (("support", 0, "depth"), [0.1, 0.2], False, r"`support\[0\].depth` is not for a ground edge"),
    (("support", 0, "kind"), None, True, r"`support\[0\].kind` is missing"),
    (("support", 0, "supported"), "ground", False, r"`support\[0\].supported` must name a part of the layout; got 'ground'"),
    (("support", 0), {"supporter": "ground", "supported": "top", "kind": "above"}, False,
     r"`support\[0\].kind` must be 'below' when the supporter is 'ground'; got 'above'"),
    (("support", 0), {"supporter": "top", "supported": "leg_front_left", "kind": "above"}, False,
     r"`support` must form no cycle; got the cycle top -> leg_front_left -> top"),
    (("support", 4), {"supporter": "top", "supported": "top", "kind": "below"}, False,
     r"`support\[4\]` must relate two different parts"),
    (("symmetry", 1, "parts"), ["leg_front_left", "leg_back_left"], False,
     r"`symmetry\[1\].parts\[0\]` names 'leg_front_left', which is already in symmetry\[0\]"),
    (("symmetry", 0, "plane"), [0, 0, 0, 1], False, r"`symmetry\[0\].plane` must have a non-zero normal"),
    (("symmetry", 0, "plane"), None, True, r"`symmetry\[0\].plane` is missing"),
    (("symmetry", 0, "parts"), ["top"], False, r"`symmetry\[0\].parts` must list exactly two part names"),
    (("equal_length",), [{"parts": ["top", "top"]}], False, r"`equal_length\[0\].parts` must not repeat a part"),
    (("equal_length",), [{"parts": ["top", "leg_front_left"], "axis": "q"}], False, r"`equal_length\[0\].axis` must be one of"),
    (("equal_length",), {"parts": []}, False, r"`equal_length` must be a JSON list"),
    (("fixed",), {"top": ["centre"]}, False, r"`fixed.top\[0\]` must be one of \['center', 'half_size', 'center.x'.*\]; got 'centre'"),
    (("fixed",), ["top"], False, r"`fixed` must be a JSON object of part name -> attributes"),
    (("up_axis",), "z", False, r"`up_axis` must be 'y'; got 'z'"),
]


@pytest.mark.parametrize(("path", "value", "delete", "match"), BAD, ids=[m[:40] for *_, m in BAD])
def test_every_bad_document_is_rejected_with_its_path(table_doc, path, value, delete, match):
    doc = _mutate(table_doc, path, value, delete)
    with pytest.raises(LayoutError, match=match):
        layout_from_dict(doc)


def test_read_layout_errors_name_the_file(tmp_path, table_doc):
    with pytest.raises(LayoutError, match=r"layout file '.*nope.json' does not exist"):
        read_layout(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "sdm-layout",')
    with pytest.raises(LayoutError, match=r"layout file '.*bad.json' is not valid JSON: Expecting property name"):
        read_layout(bad)
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(LayoutError, match=r"is not UTF-8 text"):
        read_layout(binary)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(_mutate(table_doc, ("parts", 0, "half_size"), [1, 1, 0])))
    with pytest.raises(LayoutError, match=r"wrong.json: `parts\[0\].half_size` must be > 0"):
        read_layout(wrong)
    with pytest.raises(LayoutError, match=r"`\$` must be a JSON object; got \[1\]"):
        layout_from_dict([1])


def test_write_refuses_non_layouts(tmp_path):
    with pytest.raises(LayoutError, match=r"`layout` must be a Layout; got dict"):
        write_layout({}, tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_non_finite_values_are_never_written(tmp_path, table_layout):
    # a layout cannot hold NaN, and the writer is strict JSON
    assert "NaN" not in layout_to_json(table_layout)
