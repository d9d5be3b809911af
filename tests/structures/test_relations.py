import pytest

from sdm_core.exceptions import InvalidInputError
from sdm_core.structures import EqualLength, Support, SupportKind, Symmetry, axis_index


def test_support_kinds_and_axes():
    assert Support("a", "b").kind is SupportKind.BELOW and Support("a", "b").axis_name == "y"
    assert Support("a", "b", "above").axis_name == "y"
    assert Support("a", "b", "side", "z").axis_name == "z"
    assert Support("a", "b", "below", "y").axis == "y"
    assert Support("a", "b") == Support("a", "b", extra={"x": 1})  # extra fields do not change identity
    assert axis_index("x") == 0


@pytest.mark.parametrize(("args", "match"), [
    (("a", "b", "sideways"), r"`kind` must be one of 'below', 'above', 'side'; got 'sideways'"),
    (("a", "b", "side"), r"`axis` must be given for a 'side' support; got nothing"),
    (("a", "b", "side", "y"), r"`axis` must be one of 'x', 'z'; got 'y'"),
    (("a", "b", "below", "x"), r"`axis` must be one of 'y'; got 'x'"),
    (("", "b"), r"`supporter` must be a non-empty string"),
    (("a", 3), r"`supported` must be a non-empty string"),
])
def test_support_errors(args, match):
    with pytest.raises(InvalidInputError, match=match):
        Support(*args)


def test_symmetry_normalizes_the_plane():
    sym = Symmetry(["a", "b"], [0, 0, 2, 1])
    assert sym.parts == ("a", "b")
    assert sym.normal.tolist() == [0, 0, 1] and sym.offset == 0.5


@pytest.mark.parametrize(("parts", "plane", "match"), [
    (("a",), [1, 0, 0, 0], r"`parts` must list exactly two part names; got \('a',\)"),
    ("ab", [1, 0, 0, 0], r"`parts` must list exactly two part names; got 'ab'"),
    (("a", "a"), [1, 0, 0, 0], r"`parts` must name two different parts.*self-symmetric"),
    (("a", "b"), [0, 0, 0, 1], r"`plane` must have a non-zero normal \(a, b, c\); got \[0.0, 0.0, 0.0, 1.0\]"),
    (("a", "b"), [1, 0, 0], r"`plane` must have shape \(4,\)"),
])
def test_symmetry_errors(parts, plane, match):
    with pytest.raises(InvalidInputError, match=match):
        Symmetry(parts, plane)


@pytest.mark.parametrize(("parts", "axis", "match"), [
    (("a",), "y", r"`parts` must list at least two part names"),
    (("a", "a"), "y", r"`parts` must not repeat a part; got \['a', 'a'\]"),
    (("a", "b"), "w", r"`axis` must be one of 'x', 'y', 'z'; got 'w'"),
])
def test_equal_length_errors(parts, axis, match):
    with pytest.raises(InvalidInputError, match=match):
        EqualLength(parts, axis)


def test_a_support_depth_is_a_checked_pair():
    assert Support("a", "b", depth=[0, 2]).depth == (0.0, 2.0)
    assert Support("a", "b", depth=(0.15, 0.15)) != Support("a", "b")  # the range is part of the relation


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"depth": (0.3, 0.1)}, r"`depth` must be \[low, high\] with 0 <= low <= high <= 2 \(in units of the supported "
                            r"part's half size\); got \[0.3, 0.1\]. Give the range in increasing order"),
    ({"depth": (-0.1, 0.5)}, r"`depth` must be \[low, high\] .*got \[-0.1, 0.5\]. Keep both ends in that range"),
    ({"depth": (0.5, 2.5)}, r"got \[0.5, 2.5\]. Keep both ends in that range"),
    ({"depth": (3, 1)}, r"got \[3, 1\]. Keep both ends in that range"),  # reordered it is still out
    ({"depth": (0.5,)}, r"`depth` must have shape \(2,\); got \(1,\)"),
    ({"depth": ("a", 1)}, r"`depth` must be an array of numbers with shape \(2,\)"),
    ({"depth": (0.0, float("nan"))}, r"`depth` must be finite"),
])
def test_support_depth_errors(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        Support("a", "b", **kwargs)


def test_a_ground_edge_has_no_depth():
    with pytest.raises(InvalidInputError, match=r"`depth` is not for a ground edge \(a part on the floor touches it "
                                                r"exactly\); got \(0.1, 0.2\). Remove it"):
        Support("ground", "b", depth=(0.1, 0.2))
