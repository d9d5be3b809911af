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
