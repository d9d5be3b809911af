"""Shared input checks used at every public boundary.

Each check returns the cleaned value and raises with the message pattern
"`name` must be X; got Y" (plus a fix where one is known). `error` selects the exception class, so
layout readers raise :class:`~sdm_core.exceptions.LayoutError` with the JSON path as `name`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from numbers import Real

import numpy as np

from .exceptions import InvalidInputError

__all__ = [
    "check_array",
    "check_positive",
    "check_in",
    "check_name",
    "check_open_interval",
    "check_nonnegative",
]


def _short(value, limit: int = 80) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_array(value, name: str, *, shape: tuple[int, ...], error=InvalidInputError) -> np.ndarray:
    """Return a read-only float64 copy of `value` with the given `shape` (-1 means any length).

    >>> check_array([1, 2, 3], "center", shape=(3,)).tolist()
    [1.0, 2.0, 3.0]
    >>> check_array([1, 2], "center", shape=(3,))
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `center` must have shape (3,); got (2,) from [1, 2]
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"`{name}` must be an array of numbers with shape {_shape_text(shape)}; "
                    f"got {_short(value)}") from None
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
        raise error(f"`{name}` must have shape {_shape_text(shape)}; got {arr.shape} from {_short(value)}")
    if not np.isfinite(arr).all():
        raise error(f"`{name}` must be finite; got {_short(value)}. Replace NaN/inf by real numbers")
    arr.flags.writeable = False
    return arr


def _shape_text(shape) -> str:
    return str(tuple("n" if s == -1 else s for s in shape)).replace("'", "")


def _real(value, name: str, error) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise error(f"`{name}` must be a real number; got {_short(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise error(f"`{name}` must be finite; got {value}")
    return value


def check_positive(value, name: str, *, error=InvalidInputError) -> float:
    """Return `value` as a float if it is finite and > 0.

    >>> check_positive(-1, "time_limit")
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `time_limit` must be a float in the range (0, inf); got -1.0
    """
    value = _real(value, name, error)
    if value <= 0:
        raise error(f"`{name}` must be a float in the range (0, inf); got {value}")
    return value


def check_nonnegative(value, name: str, *, error=InvalidInputError) -> float:
    """Return `value` as a float if it is finite and >= 0."""
    value = _real(value, name, error)
    if value < 0:
        raise error(f"`{name}` must be a float in the range [0, inf); got {value}")
    return value


def check_open_interval(value, name: str, low: float, high: float, *, error=InvalidInputError) -> float:
    """Return `value` as a float if ``low < value < high``."""
    value = _real(value, name, error)
    if not low < value < high:
        raise error(f"`{name}` must be a float in the range ({low}, {high}); got {value}")
    return value


def check_in(value, name: str, *, options: Iterable, error=InvalidInputError):
    """Return `value` if it is one of `options`.

    >>> check_in("w", "axis", options=("x", "y", "z"))
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `axis` must be one of 'x', 'y', 'z'; got 'w'
    """
    options = tuple(options)
    try:
        ok = value in options
    except TypeError:
        ok = False
    if not ok:
        listed = ", ".join(repr(o) for o in options)
        raise error(f"`{name}` must be one of {listed}; got {_short(value)}")
    return value


def check_name(value, name: str, *, error=InvalidInputError) -> str:
    """Return `value` if it is a non-empty string without surrounding whitespace."""
    if not isinstance(value, str) or not value or value != value.strip():
        raise error(f"`{name}` must be a non-empty string without surrounding spaces; got {_short(value)}")
    return value
