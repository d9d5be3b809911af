import json

import pytest

from sdm_core.categories import (
    builtin_categories,
    category_from_dict,
    category_to_dict,
    get_category,
    load_category,
)
from sdm_core.exceptions import CategoryError
from sdm_core.structures import SupportKind

# label counts of the paper's dataset table
PAPER_LABELS = {"airplane": 14, "car": 7, "chair": 10, "table": 9, "mug": 2, "monitor": 3, "guitar": 3}


def test_builtin_categories_have_the_papers_label_counts():
    assert set(builtin_categories()) == set(PAPER_LABELS)
    for name, count in PAPER_LABELS.items():
        spec = get_category(name)
        assert spec.name == name and spec.n_labels == count


def test_chair_and_table_labels_are_the_issue_lists():
    assert get_category("chair").labels == (
        "seat", "back", "arm_left", "arm_right", "leg_front_left", "leg_front_right", "leg_back_left",
        "leg_back_right", "stretcher", "base")
    assert get_category("table").labels == (
        "top", "leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right", "leg_center", "foot",
        "shelf", "stretcher")


@pytest.mark.parametrize("name", sorted(PAPER_LABELS))
def test_every_builtin_is_consistent(name):
    spec = get_category(name)
    for a, b in spec.partners.items():
        assert spec.partners[b] == a
        # left/right partners are named as such
        assert {a.rsplit("_", 1)[-1], b.rsplit("_", 1)[-1]} == {"left", "right"}
    assert any(key[0] == "ground" for key in spec.support), "something must stand on the ground"
    assert category_from_dict(category_to_dict(spec)).labels == spec.labels


def test_chair_look_up_table_and_slots():
    chair = get_category("chair")
    assert chair.support_rule("ground", "leg_back_left").kind is SupportKind.BELOW
    assert chair.support_rule("leg_front_left", "stretcher").kind is SupportKind.SIDE
    assert chair.support_rule("leg_front_left", "stretcher").axis is None  # geometry decides
    assert chair.max_count["stretcher"] == 4 and chair.n_slots == 13
    assert get_category("chair") is chair  # cached


def test_users_category_file_round_trip(tmp_path):
    doc = category_to_dict(get_category("mug"))
    doc["name"] = "cup"
    doc["labels"].append("saucer")
    doc["support"].append({"supporter": "saucer", "supported": "body", "kind": "below"})
    path = tmp_path / "cup.json"
    path.write_text(json.dumps(doc))
    spec = load_category(path)
    assert spec.name == "cup" and spec.labels == ("body", "handle", "saucer") and spec.anchors == ("ground",)
    hanging = category_from_dict({**doc, "anchors": ["ceiling", "ground"]})
    assert hanging.anchors == ("ceiling", "ground") and category_to_dict(hanging)["anchors"] == ["ceiling", "ground"]
    assert spec.support_rule("body", "handle").kind is SupportKind.SIDE


def _doc(**changes):
    doc = {"format": "sdm-category", "version": 1, "name": "c", "labels": ["a", "b"], "partners": {},
           "max_count": {}, "support": [{"supporter": "ground", "supported": "a", "kind": "below"}]}
    doc.update(changes)
    return doc


@pytest.mark.parametrize(("doc", "match"), [
    ([], r"the document must be a JSON object; got list"),
    (_doc(format="x"), r"`format`/`version` must be 'sdm-category'/1; got 'x'/1"),
    (_doc(version=2), r"`format`/`version` must be 'sdm-category'/1; got 'sdm-category'/2"),
    ({k: v for k, v in _doc().items() if k != "labels"}, r"`labels` is missing; add it"),
    (_doc(labels="ab"), r"`labels` must be a JSON list; got 'ab'"),
    (_doc(name=3), r"`name` must be a JSON string; got 3"),
    (_doc(support=[{"supporter": "a"}]), r"`support\[0\]` must be an object with supporter, supported and kind"),
    (_doc(support=[{"supporter": "a", "supported": "b", "kind": "on"}]), r"`support\[0\].kind` must be one of"),
    (_doc(support=[{"supporter": "a", "supported": "b", "kind": "below", "axis": "x"}]),
     r"`support\[0\].axis` must be 'x' or 'z' on a 'side' rule only; got 'x'"),
    (_doc(support=[{"supporter": "a", "supported": "b", "kind": "below"}] * 2), r"`support\[1\]` repeats the rule"),
    (_doc(labels=["a", "a"]), r"<dict>: category 'c': `labels` must be unique"),
    (_doc(anchors="ceiling"), r"`anchors` must be a JSON list; got 'ceiling'"),
    (_doc(anchors=["roof"]), r"category 'c': `anchors` must list 'ground' and/or 'ceiling' \(what holds the shape "
                             r"from outside\); got \('roof',\)"),
    (_doc(anchors=[]), r"`anchors` must list 'ground' and/or 'ceiling'"),
])
def test_category_document_errors(doc, match):
    with pytest.raises(CategoryError, match=match):
        category_from_dict(doc)


def test_category_lookup_and_file_errors(tmp_path):
    with pytest.raises(CategoryError, match=r"`category` must be one of 'airplane'.*got 'sofa'. For your own category"):
        get_category("sofa")
    with pytest.raises(CategoryError, match=r"category file '.*missing.json' does not exist"):
        load_category(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    with pytest.raises(CategoryError, match=r"category file '.*bad.json' is not valid JSON"):
        load_category(bad)
