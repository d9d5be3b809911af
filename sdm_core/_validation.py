"""Shared input checks used at every public boundary.

Each check returns the cleaned value and raises with the message pattern
"`name` must be X; got Y" (plus a fix where one is known). `error` selects the exception class, so
layout readers raise :class:`~sdm_core.exceptions.LayoutError` with the JSON path as `name`.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Iterable
from numbers import Integral, Real

import numpy as np

from .exceptions import InvalidInputError

__all__ = [
    "MAX_COORDINATE",
    "check_array",
    "check_vertices",
    "check_positive",
    "check_in",
    "check_name",
    "check_open_interval",
    "check_nonnegative",
]


def short_repr(value, limit: int = 80) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_array(value, name: str, *, shape: tuple[int, ...], error=InvalidInputError,
                limit: float | None = None) -> np.ndarray:
    """Return a read-only float64 copy of `value` with the given `shape` (-1 means any length).

    Entries must be numbers (not booleans or strings), finite, and with `limit` within +-`limit`.

    >>> check_array([1, 2, 3], "center", shape=(3,)).tolist()
    [1.0, 2.0, 3.0]
    >>> check_array([1, 2], "center", shape=(3,))
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `center` must have shape (3,); got (2,) from [1, 2]
    """
    if not _numbers_only(value):
        raise error(f"`{name}` must be an array of numbers with shape {_shape_text(shape)}; "
                    f"got {short_repr(value)}") from None
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise error(f"`{name}` must be an array of numbers with shape {_shape_text(shape)}; "
                    f"got {short_repr(value)}") from None
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
        raise error(f"`{name}` must have shape {_shape_text(shape)}; got {arr.shape} from {short_repr(value)}")
    if not np.isfinite(arr).all():
        raise error(f"`{name}` must be finite; got {short_repr(value)}. Replace NaN/inf by real numbers")
    if limit is not None and arr.size and np.abs(arr).max() > limit:
        raise error(f"`{name}` must hold numbers within +-{limit:g} (the user's units); got {short_repr(value)}. "
                    "Rescale the data (a shape in metres or millimetres fits)")
    arr.flags.writeable = False
    return arr


def _numbers_only(value, depth: int = 0) -> bool:
    """True if `value` is a number or nested lists/tuples/arrays of numbers (bools and strings are not)."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    if isinstance(value, (list, tuple)):
        return depth < 8 and all(_numbers_only(v, depth + 1) for v in value)
    return isinstance(value, (Real, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


MAX_COORDINATE = 1e9
"""Largest magnitude accepted for a coordinate or a size, in the user's units. Geometry past it (a
mesh at 1e100) only arrives by mistake, and squares of such numbers overflow in the analysis."""


def check_vertices(vertices, who: str, *, error=InvalidInputError) -> np.ndarray:
    """`vertices` ``(n, 3)`` as floats, refused when NaN, infinite or beyond +-:data:`MAX_COORDINATE`;
    the messages start with `who` (``"part 'seat': seat.obj"``)."""
    arr = np.asarray(vertices, dtype=np.float64)
    finite = np.isfinite(arr)
    if not finite.all():
        bad = int((~finite).reshape(len(arr), -1).any(axis=1).sum()) if arr.ndim == 2 else int((~finite).sum())
        raise error(f"{who}: {bad} vertices are NaN or infinite; repair the mesh (e.g. trimesh's "
                    "remove_infinite_values) before loading")
    largest = float(np.abs(arr).max()) if arr.size else 0.0
    if largest > MAX_COORDINATE:
        raise error(f"{who}: vertices reach {largest:g} in magnitude; coordinates must lie within "
                    f"+-{MAX_COORDINATE:g} (the user's units): rescale the mesh")
    return arr


def _shape_text(shape) -> str:
    return str(tuple("n" if s == -1 else s for s in shape)).replace("'", "")


def _real(value, name: str, error) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise error(f"`{name}` must be a real number; got {short_repr(value)}")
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


def check_int(value, name: str, *, minimum: int | None = None, error=InvalidInputError) -> int:
    """Return `value` as an int if it is an integer (not a bool) and at least `minimum`.

    >>> check_int(0, "iterations", minimum=1)
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `iterations` must be an integer >= 1; got 0
    """
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise error(f"`{name}` must be an integer{'' if minimum is None else f' >= {minimum}'}; got {short_repr(value)}")
    if minimum is not None and value < minimum:
        raise error(f"`{name}` must be an integer >= {minimum}; got {int(value)}")
    return int(value)


def check_weights(value, name: str, *, allow_empty: bool = False, error=InvalidInputError) -> tuple[float, ...]:
    """Return `value` (a list or tuple of finite floats > 0) as a tuple."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or (not value and not allow_empty):
        raise error(f"`{name}` must be a {'' if allow_empty else 'non-empty '}list of numbers > 0; got "
                    f"{short_repr(value)}")
    return tuple(check_positive(v, f"{name}[{k}]", error=error) for k, v in enumerate(value))


def check_real_in(value, name: str, low: float, high: float, *, closed: str = "both",
                  error=InvalidInputError) -> float:
    """Return `value` as a float in ``[low, high]`` (`closed`: "both", "left" for ``[low, high)``,
    "right" for ``(low, high]``)."""
    value = _real(value, name, error)
    left, right = closed in ("both", "left"), closed in ("both", "right")
    if value < low or value > high or (value == low and not left) or (value == high and not right):
        raise error(f"`{name}` must be a float in the range {'[' if left else '('}{low:g}, {high:g}{']' if right else ')'}; "
                    f"got {value}")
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
        raise error(f"`{name}` must be one of {listed}; got {short_repr(value)}")
    return value


MAX_NAME_LENGTH = 128
_FORBIDDEN = set('/\\:*?"<>|')
_RESERVED = {"con", "prn", "aux", "nul", *(f"com{k}" for k in range(10)), *(f"lpt{k}" for k in range(10))}


def _unsafe_reason(value: str) -> str | None:
    """Why `value` cannot serve as a file name on every platform, or None when it can."""
    if len(value) > MAX_NAME_LENGTH:
        return f"is {len(value)} characters long (at most {MAX_NAME_LENGTH})"
    for ch in value:
        if ch in _FORBIDDEN:
            return f"contains {ch!r} (names become file names: no / \\ : * ? \" < > |)"
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
            label = unicodedata.name(ch, "")
            return f"contains the control or invisible character U+{ord(ch):04X}" + (f" ({label})" if label else "")
    if value.startswith("."):
        return "starts with '.' (a hidden or relative path)"
    if value.split(".")[0].lower() in _RESERVED:
        return f"is a name Windows reserves for a device ({value.split('.')[0]!r})"
    return None


def check_name(value, name: str, *, error=InvalidInputError) -> str:
    """Return `value` if it is a non-empty string that is safe as a file name.

    Part names and labels become file names (``parts/<name>.obj``, ``partvae_<label>.pt``), so a name
    holds no path separator, no character Windows forbids in file names, no control or invisible
    character (NUL, newline, the right-to-left override), does not start with ``.``, is not a reserved
    device name and has at most 128 characters. Such a name is refused, never rewritten (two rewritten
    names could collide).

    >>> check_name("leg_front_left", "name")
    'leg_front_left'
    >>> check_name("../../x", "parts[0].name")
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: `parts[0].name` must be a name that is safe as a file name; got \
'../../x', which contains '/' (names become file names: no / \\ : * ? " < > |). Rename it
    """
    if not isinstance(value, str) or not value or value != value.strip():
        raise error(f"`{name}` must be a non-empty string without surrounding spaces; got {short_repr(value)}")
    reason = _unsafe_reason(value)
    if reason is not None:
        raise error(f"`{name}` must be a name that is safe as a file name; got {short_repr(value)}, which {reason}. "
                    "Rename it")
    return value
