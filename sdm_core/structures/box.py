"""Axis-aligned part boxes and parts."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import MAX_COORDINATE, check_array, check_name
from ..exceptions import InvalidInputError, LayoutError

__all__ = ["Box", "Part", "GROUND"]

GROUND = "ground"
"""Reserved name of the virtual part that supports everything standing on the floor."""


class FrozenDict(dict):
    """A read-only dict that pickles (MappingProxyType does not): extra fields, `fixed`, indexes."""

    def _readonly(self, *args, **kwargs):
        raise TypeError("this mapping is read-only; build a new object with the changed values")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _readonly

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __hash__(self):  # so frozen dataclasses holding one stay hashable
        return hash(tuple(sorted(self.items(), key=repr)))


def frozen_mapping(value, name: str, error) -> Mapping[str, Any]:
    if value is None:
        return FrozenDict()
    if not isinstance(value, Mapping):
        raise error(f"`{name}` must be a mapping of extra fields; got {type(value).__name__}")
    import copy

    return FrozenDict(copy.deepcopy(dict(value)))


@dataclass(frozen=True, eq=False)  # eq=False: arrays have no truth value
class Box:
    """Axis-aligned box of one part (y up).

    Parameters
    ----------
    center : (3,) float
    half_size : (3,) float
        Strictly positive half lengths along x, y, z.

    Examples
    --------
    >>> box = Box([0, 0.5, 0], [0.25, 0.25, 0.25])
    >>> box.lower.tolist(), box.upper.tolist()
    ([-0.25, 0.25, -0.25], [0.25, 0.75, 0.25])
    """

    center: np.ndarray
    half_size: np.ndarray

    def __post_init__(self):
        self._check("center", "half_size", LayoutError)

    def _check(self, center_name: str, half_name: str, error, allow_zero=False) -> None:
        object.__setattr__(self, "center", check_array(self.center, center_name, shape=(3,), error=error,
                                                       limit=MAX_COORDINATE))
        half = check_array(self.half_size, half_name, shape=(3,), error=error, limit=MAX_COORDINATE)
        zero_ok = np.zeros(3, dtype=bool)
        if allow_zero is True:
            zero_ok[:] = True
        elif allow_zero:
            zero_ok[list(allow_zero)] = True
        if np.any(half < 0) or np.any((half == 0) & ~zero_ok):
            raise error(f"`{half_name}` must be > 0 on every axis; got {half.tolist()}. "
                        "Give a strictly positive half length (a flat part still needs a small thickness)")
        object.__setattr__(self, "half_size", half)

    @classmethod
    def checked(cls, center, half_size, *, path: str, error=None, allow_zero=False) -> Box:
        """Build a box whose errors name `path` (``parts[2]``) and raise `error` (default LayoutError: a bad
        box is the same error wherever it is built).

        ``allow_zero`` admits zero half sizes (True: on every axis; a collection of axis indices: on
        those): only refinement results use it, for parts that the relations collapse (reported; a
        document is read back with them only where its refinement report names the collapse).
        """
        box = object.__new__(cls)
        object.__setattr__(box, "center", center)
        object.__setattr__(box, "half_size", half_size)
        box._check(f"{path}.center", f"{path}.half_size", error or LayoutError, allow_zero)
        return box

    @classmethod
    def trusted(cls, center: np.ndarray, half_size: np.ndarray) -> Box:
        """A box from read-only (3,) float arrays already checked as :meth:`checked` would (no copy)."""
        box = object.__new__(cls)
        object.__setattr__(box, "center", center)
        object.__setattr__(box, "half_size", half_size)
        return box

    @classmethod
    def from_bounds(cls, lower, upper) -> Box:
        """Box spanning the corners `lower` and `upper` ((3,) float each, ``lower < upper``)."""
        lower = check_array(lower, "lower", shape=(3,))
        upper = check_array(upper, "upper", shape=(3,))
        return cls((lower + upper) / 2.0, (upper - lower) / 2.0)

    @property
    def lower(self) -> np.ndarray:
        """(3,) float: the corner with the smallest coordinates."""
        return self.center - self.half_size

    @property
    def upper(self) -> np.ndarray:
        """(3,) float: the corner with the largest coordinates."""
        return self.center + self.half_size

    @property
    def volume(self) -> float:
        return float(np.prod(2.0 * self.half_size))

    def __repr__(self) -> str:
        return f"Box(center={self.center.tolist()}, half_size={self.half_size.tolist()})"


@dataclass(frozen=True, eq=False)
class Part:
    """One part of a shape: a unique `name`, a semantic `label` from the category, its box.

    Parameters
    ----------
    name : str
        Unique within a layout; ``"ground"`` is reserved.
    label : str
        The semantic part type (``"leg_front_left"``); several parts may share one.
    box : Box
    mesh : object, optional
        The part's surface (a ``trimesh.Trimesh``); kept as given and never written to sdm-layout.
    extra : mapping, optional
        Unknown fields of the part's JSON object, preserved on round trip.
    """

    name: str
    label: str
    box: Box
    mesh: Any = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        check_name(self.name, "name")
        if self.name == GROUND:
            raise InvalidInputError(f"`name` must not be {GROUND!r}, the reserved virtual floor part; "
                                    "rename the part")
        check_name(self.label, "label")
        if not isinstance(self.box, Box):
            raise InvalidInputError(f"`box` must be a Box; got {type(self.box).__name__}")
        object.__setattr__(self, "extra", frozen_mapping(self.extra, "extra", InvalidInputError))

    @property
    def center(self) -> np.ndarray:
        return self.box.center

    @property
    def half_size(self) -> np.ndarray:
        return self.box.half_size

    def with_box(self, box: Box) -> Part:
        """The same part with another box (mesh and extra fields kept)."""
        if not isinstance(box, Box):
            raise InvalidInputError(f"`box` must be a Box; got {type(box).__name__}")
        part = object.__new__(Part)  # name, label and extra were checked when this part was made
        part.__dict__.update(self.__dict__)
        object.__setattr__(part, "box", box)
        return part

    def __repr__(self) -> str:
        return f"Part({self.name!r}, {self.label!r}, {self.box!r})"
