"""Relations between parts: support edges, symmetry pairs, equal-length groups."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from .._validation import MAX_COORDINATE, check_array, check_in, check_name, short_repr
from ..exceptions import InvalidInputError
from .box import GROUND, frozen_mapping

__all__ = ["AXES", "MAX_DEPTH", "SupportKind", "Support", "Symmetry", "EqualLength", "axis_index"]

AXES = ("x", "y", "z")


def axis_index(axis: str) -> int:
    """Index of ``"x"``, ``"y"`` or ``"z"``.

    >>> axis_index("z")
    2
    """
    return AXES.index(axis)


class SupportKind(str, Enum):
    """Huang et al. 2016's three support sub-structures."""

    BELOW = "below"  # the supporter is underneath (the usual case)
    ABOVE = "above"  # the supported part hangs under the supporter
    SIDE = "side"  # held from the side along x or z


@dataclass(frozen=True)
class Support:
    """`supporter` holds `supported` (part names; the supporter may be ``"ground"``).

    Parameters
    ----------
    supporter, supported : str
    kind : SupportKind or {"below", "above", "side"}
    axis : {"x", "z"}, optional
        Required for ``side``; ``below``/``above`` act along y (``axis="y"`` or None).
    extra : mapping, optional
        Unknown JSON fields, preserved.
    depth : (float, float), optional
        How far the supported part reaches into its supporter along the support direction, as the
        range ``[low, high]`` in units of the supported part's half size along that axis (``0 <= low <=
        high <= 2``): the refinement keeps the overlap of the two boxes in it, under either formulation,
        instead of the formulation's own range (``contact``: ``[0, 2]``, touching up to passing through;
        ``paper``: ``[eps, 2 eps]``). Generated shapes get the range their model's training shapes show
        (docs/refinement.md, "Depth ranges"). Not for ground edges (they are exact).

    >>> Support("seat", "arm", depth=(0.15, 0.15)).depth
    (0.15, 0.15)
    >>> Support("seat", "arm", depth=(0.3, 0.1))
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `depth` must be [low, high] with 0 <= low <= high <= 2 (in units of the supported part's half size); got [0.3, 0.1]. Give the range in increasing order
    """

    supporter: str
    supported: str
    kind: SupportKind = SupportKind.BELOW
    axis: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)
    depth: tuple[float, float] | None = None

    def __post_init__(self):
        self._check("", InvalidInputError)

    def _check(self, path: str, error) -> None:
        check_name(self.supporter, f"{path}supporter", error=error)
        check_name(self.supported, f"{path}supported", error=error)
        kind = check_in(self.kind, f"{path}kind", options=[k.value for k in SupportKind], error=error)
        object.__setattr__(self, "kind", SupportKind(kind))
        if self.kind is SupportKind.SIDE:
            if self.axis is None:
                raise error(f"`{path}axis` must be given for a 'side' support; got nothing. "
                            "Add \"axis\": \"x\" or \"axis\": \"z\"")
            check_in(self.axis, f"{path}axis", options=("x", "z"), error=error)
        elif self.axis is not None:
            check_in(self.axis, f"{path}axis", options=("y",), error=error)
        object.__setattr__(self, "extra", frozen_mapping(self.extra, f"{path}extra", error))
        if self.depth is not None:
            object.__setattr__(self, "depth", _check_depth(self.depth, f"{path}depth", self.supporter, error))

    @classmethod
    def checked(cls, supporter, supported, kind, axis, extra, *, path: str, error, depth=None) -> Support:
        obj = object.__new__(cls)
        for key, value in zip(("supporter", "supported", "kind", "axis", "extra", "depth"),
                              (supporter, supported, kind, axis, extra, depth)):
            object.__setattr__(obj, key, value)
        obj._check(f"{path}.", error)
        return obj

    @property
    def axis_name(self) -> str:
        """The axis the support acts along: y for below/above, `axis` for side."""
        return "y" if self.kind is not SupportKind.SIDE else self.axis


MAX_DEPTH = 2.0
"""Largest depth of a support (in units of the supported part's half size): it passes right through."""


def _check_depth(value, name: str, supporter: str, error) -> tuple[float, float]:
    if supporter == GROUND:
        raise error(f"`{name}` is not for a ground edge (a part on the floor touches it exactly); got "
                    f"{short_repr(value)}. Remove it")
    low, high = check_array(value, name, shape=(2,), error=error).tolist()
    if not 0.0 <= low <= high <= MAX_DEPTH:
        raise error(f"`{name}` must be [low, high] with 0 <= low <= high <= {MAX_DEPTH:g} (in units of the "
                    f"supported part's half size); got [{low:g}, {high:g}]. "
                    + ("Give the range in increasing order" if 0 <= high < low <= MAX_DEPTH else "Keep both ends in that range"))
    return (low, high)


@dataclass(frozen=True, eq=False)
class Symmetry:
    """Reflection pair: `parts` mirror each other across ``plane`` (a x + b y + c z + d = 0).

    The plane is normalized on construction (unit normal).

    >>> Symmetry(("arm_l", "arm_r"), [2, 0, 0, 0]).plane.tolist()
    [1.0, 0.0, 0.0, 0.0]
    """

    parts: tuple[str, str]
    plane: np.ndarray
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self._check("", InvalidInputError)

    def _check(self, path: str, error) -> None:
        parts = self.parts
        if isinstance(parts, str) or not hasattr(parts, "__len__") or len(parts) != 2:
            raise error(f"`{path}parts` must list exactly two part names; got {parts!r}")
        parts = tuple(check_name(p, f"{path}parts[{k}]", error=error) for k, p in enumerate(parts))
        if parts[0] == parts[1]:
            raise error(f"`{path}parts` must name two different parts; got {list(parts)!r}. "
                        "A self-symmetric part is not a pair: leave it out")
        object.__setattr__(self, "parts", parts)
        plane = np.array(check_array(self.plane, f"{path}plane", shape=(4,), error=error))
        big = float(np.abs(plane[:3]).max())
        norm = big * float(np.linalg.norm(plane[:3] / big)) if big > 0 else 0.0  # no overflow at 1e308
        if norm <= 1e-12:
            raise error(f"`{path}plane` must have a non-zero normal (a, b, c); got {plane.tolist()}")
        plane = (plane / big) / (norm / big)
        if abs(plane[3]) > MAX_COORDINATE:
            raise error(f"`{path}plane` must pass within +-{MAX_COORDINATE:g} of the origin (d of the unit-normal "
                        f"plane); got {plane[3]:g} from {self.plane!r}")
        plane.flags.writeable = False
        object.__setattr__(self, "plane", plane)
        object.__setattr__(self, "extra", frozen_mapping(self.extra, f"{path}extra", error))

    @classmethod
    def checked(cls, parts, plane, extra, *, path: str, error) -> Symmetry:
        obj = object.__new__(cls)
        for key, value in zip(("parts", "plane", "extra"), (parts, plane, extra)):
            object.__setattr__(obj, key, value)
        obj._check(f"{path}.", error)
        return obj

    @property
    def normal(self) -> np.ndarray:
        """(3,) float, unit length."""
        return self.plane[:3]

    @property
    def offset(self) -> float:
        return float(self.plane[3])

    def __repr__(self) -> str:
        return f"Symmetry({self.parts!r}, plane={self.plane.tolist()})"


@dataclass(frozen=True)
class EqualLength:
    """Parts whose half sizes along `axis` must be equal (the legs of a table)."""

    parts: tuple[str, ...]
    axis: str = "y"
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self):
        self._check("", InvalidInputError)

    def _check(self, path: str, error) -> None:
        parts = self.parts
        if isinstance(parts, str) or not hasattr(parts, "__len__") or len(parts) < 2:
            raise error(f"`{path}parts` must list at least two part names; got {parts!r}")
        parts = tuple(check_name(p, f"{path}parts[{k}]", error=error) for k, p in enumerate(parts))
        if len(set(parts)) != len(parts):
            raise error(f"`{path}parts` must not repeat a part; got {list(parts)!r}")
        object.__setattr__(self, "parts", parts)
        check_in(self.axis, f"{path}axis", options=AXES, error=error)
        object.__setattr__(self, "extra", frozen_mapping(self.extra, f"{path}extra", error))

    @classmethod
    def checked(cls, parts, axis, extra, *, path: str, error) -> EqualLength:
        obj = object.__new__(cls)
        for key, value in zip(("parts", "axis", "extra"), (parts, axis, extra)):
            object.__setattr__(obj, key, value)
        obj._check(f"{path}.", error)
        return obj
