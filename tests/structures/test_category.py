import pytest

from sdm_core.categories import get_category
from sdm_core.datasets import make_chair_layout
from sdm_core.exceptions import CategoryError, LayoutError
from sdm_core.structures import Box, CategorySpec, Layout, Part, SupportKind, SupportRule, check_layout_labels


def test_spec_defaults_partners_and_slots():
    spec = CategorySpec("c", ["a", "b", "s"], partners={"a": "b"}, max_count={"s": 3},
                        support={("ground", "a"): SupportRule(SupportKind.BELOW)})
    assert spec.partner("a") == "b" and spec.partner("b") == "a" and spec.partner("s") is None
    assert spec.max_count == {"a": 1, "b": 1, "s": 3}
    assert spec.slots == (("a", 0), ("b", 0), ("s", 0), ("s", 1), ("s", 2)) and spec.n_slots == 5
    assert spec.label_index("s") == 2 and spec.support_rule("ground", "a").kind is SupportKind.BELOW
    assert spec.support_rule("a", "b") is None
    with pytest.raises(CategoryError, match=r"label 'z' is not in category 'c'"):
        spec.label_index("z")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"labels": []}, r"`labels` must list at least one label; got none"),
    ({"labels": ["a", "a"]}, r"`labels` must be unique; got \['a'\] more than once"),
    ({"labels": ["ground"]}, r"`labels\[0\]` must not be 'ground'"),
    ({"labels": [""]}, r"`labels\[0\]` must be a non-empty string"),
    ({"partners": {"a": "z"}}, r"`partners` names unknown label 'z'"),
    ({"partners": {"a": "a"}}, r"`partners.a` must be another label; got itself"),
    ({"partners": {"a": "b", "c": "b"}}, r"`partners.b` is both 'a' and 'c'"),
    ({"support": {("z", "a"): SupportRule(SupportKind.BELOW)}}, r"`support` supporter 'z' is not a label"),
    ({"support": {("a", "z"): SupportRule(SupportKind.BELOW)}}, r"`support` supported 'z' is not a label"),
    ({"support": {"a": SupportRule(SupportKind.BELOW)}}, r"`support` keys must be \(supporter, supported\)"),
    ({"support": {("a", "b"): "below"}}, r"`support\[a, b\]` must be a SupportRule"),
    ({"support": {("ground", "b"): SupportRule(SupportKind.SIDE, "x")}}, r"the ground supports only from 'below'"),
    ({"max_count": {"z": 2}}, r"`max_count` names unknown label 'z'"),
    ({"max_count": {"a": 0}}, r"`max_count.a` must be an integer >= 1; got 0"),
    ({"max_count": {"a": True}}, r"`max_count.a` must be an integer >= 1; got True"),
])
def test_spec_errors(kwargs, match):
    args = {"name": "c", "labels": ["a", "b", "c"], **kwargs}
    with pytest.raises(CategoryError, match=match):
        CategorySpec(**args)


def test_check_layout_labels():
    chair = get_category("chair")
    check_layout_labels(make_chair_layout(0, base="legs", stretchers="box", arms=True), chair)
    lamp = Layout([Part("l", "lamp", Box([0, 0, 0], [1, 1, 1]))])
    with pytest.raises(LayoutError, match=r"`parts\[0\].label` must be a label of category 'chair'; got 'lamp'"):
        check_layout_labels(lamp, chair)
    seats = Layout([Part(f"s{k}", "seat", Box([3 * k, 0, 0], [1, 1, 1])) for k in range(2)])
    with pytest.raises(LayoutError, match=r"`parts\[1\].label` 'seat' occurs 2 times; category 'chair' allows at most 1"):
        check_layout_labels(seats, chair)
