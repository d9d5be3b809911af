import numpy as np
import pytest

from sdm_core._validation import (
    check_array,
    check_in,
    check_name,
    check_nonnegative,
    check_open_interval,
    check_positive,
)
from sdm_core.exceptions import InvalidInputError, LayoutError


def test_check_array_returns_read_only_float_copy():
    src = [1, 2, 3]
    arr = check_array(src, "v", shape=(3,))
    assert arr.dtype == np.float64 and not arr.flags.writeable
    assert check_array(np.zeros((5, 3)), "m", shape=(-1, 3)).shape == (5, 3)


@pytest.mark.parametrize(("value", "match"), [
    ([1, 2], r"`v` must have shape \(3,\); got \(2,\)"),
    ([[1, 2, 3]], r"`v` must have shape \(3,\); got \(1, 3\)"),
    ([1, float("nan"), 3], r"`v` must be finite; got \[1, nan, 3\]"),
    ([1, float("inf"), 3], r"`v` must be finite"),
    (["a", "b", "c"], r"`v` must be an array of numbers with shape \(3,\)"),
    ([[1], [2, 3]], r"`v` must be an array of numbers"),
])
def test_check_array_errors(value, match):
    with pytest.raises(InvalidInputError, match=match):
        check_array(value, "v", shape=(3,))


def test_check_array_error_class_is_selectable():
    with pytest.raises(LayoutError, match=r"`parts\[0\].center` must have shape \(n, 3\)"):
        check_array([1, 2], "parts[0].center", shape=(-1, 3), error=LayoutError)


def test_scalar_checks():
    assert check_positive(2, "t") == 2.0
    assert check_nonnegative(0, "s") == 0.0
    assert check_open_interval(0.5, "e", 0, 1) == 0.5
    assert check_in("x", "axis", options="xyz") == "x"
    assert check_name("seat", "name") == "seat"


@pytest.mark.parametrize(("call", "match"), [
    (lambda: check_positive(0, "t"), r"`t` must be a float in the range \(0, inf\); got 0.0"),
    (lambda: check_positive("1", "t"), r"`t` must be a real number; got '1'"),
    (lambda: check_positive(True, "t"), r"`t` must be a real number; got True"),
    (lambda: check_positive(float("nan"), "t"), r"`t` must be finite; got nan"),
    (lambda: check_nonnegative(-1, "s"), r"`s` must be a float in the range \[0, inf\); got -1.0"),
    (lambda: check_open_interval(1, "e", 0, 1), r"`e` must be a float in the range \(0, 1\); got 1.0"),
    (lambda: check_in("w", "axis", options=("x", "y")), r"`axis` must be one of 'x', 'y'; got 'w'"),
    (lambda: check_in([1], "axis", options=("x",)), r"`axis` must be one of 'x'; got \[1\]"),
    (lambda: check_name("", "name"), r"`name` must be a non-empty string"),
    (lambda: check_name(" a", "name"), r"`name` must be a non-empty string without surrounding spaces"),
    (lambda: check_name(3, "name"), r"`name` must be a non-empty string.*got 3"),
])
def test_scalar_check_errors(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call()
