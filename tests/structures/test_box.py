import numpy as np
import pytest

from sdm_core.exceptions import InvalidInputError, LayoutError
from sdm_core.structures import Box, Part


def test_box_corners_volume_and_immutability():
    box = Box([1, 2, 3], [0.5, 1, 2])
    assert box.lower.tolist() == [0.5, 1, 1] and box.upper.tolist() == [1.5, 3, 5]
    assert box.volume == pytest.approx(8.0)
    with pytest.raises(ValueError, match="assignment destination is read-only"):
        box.center[0] = 9.0  # read-only array
    with pytest.raises(AttributeError, match="cannot assign to field 'center'"):
        box.center = np.zeros(3)


def test_box_from_bounds_round_trip():
    box = Box.from_bounds([0, 0, 0], [2, 4, 6])
    assert box.center.tolist() == [1, 2, 3] and box.half_size.tolist() == [1, 2, 3]


@pytest.mark.parametrize(("center", "half", "match"), [
    ([0, 0, 0], [1, 0, 1], r"`half_size` must be > 0 on every axis; got \[1.0, 0.0, 1.0\]"),
    ([0, 0, 0], [1, -1, 1], r"`half_size` must be > 0 on every axis"),
    ([0, 0], [1, 1, 1], r"`center` must have shape \(3,\)"),
    ([0, float("nan"), 0], [1, 1, 1], r"`center` must be finite"),
])
def test_box_errors(center, half, match):
    with pytest.raises(InvalidInputError, match=match):
        Box(center, half)


def test_box_checked_names_the_path():
    with pytest.raises(LayoutError, match=r"`parts\[3\].half_size` must be > 0"):
        Box.checked([0, 0, 0], [1, 1, 0], path="parts[3]", error=LayoutError)


def test_part_keeps_extra_and_mesh_and_copies_extra():
    extra = {"color": [1, 0, 0]}
    part = Part("seat", "seat", Box([0, 0, 0], [1, 1, 1]), mesh="MESH", extra=extra)
    extra["color"][0] = 5
    assert part.extra["color"] == [1, 0, 0] and part.mesh == "MESH"
    moved = part.with_box(Box([1, 1, 1], [1, 1, 1]))
    assert moved.center.tolist() == [1, 1, 1] and moved.mesh == "MESH" and moved.extra["color"] == [1, 0, 0]
    assert "seat" in repr(part)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"name": "ground"}, r"`name` must not be 'ground', the reserved virtual floor part"),
    ({"name": ""}, r"`name` must be a non-empty string"),
    ({"label": None}, r"`label` must be a non-empty string"),
    ({"box": [0, 0, 0]}, r"`box` must be a Box; got list"),
    ({"extra": [1]}, r"`extra` must be a mapping of extra fields; got list"),
])
def test_part_errors(kwargs, match):
    args = {"name": "a", "label": "a", "box": Box([0, 0, 0], [1, 1, 1]), **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        Part(**args)
