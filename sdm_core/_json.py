"""Strict JSON for documents users hand in (layouts, parts.json, edit scripts, categories, StructureNet).

Python's ``json`` accepts what JSON does not (``NaN``, ``Infinity``), keeps the last of duplicate keys
silently, turns a 400-digit integer into an int that overflows later as a float, and recurses without a
bound. :func:`strict_json_loads` refuses each of these with a message naming the source and the place.
"""

from __future__ import annotations

import json

from .exceptions import InvalidInputError

__all__ = ["MAX_DEPTH", "MAX_INTEGER_DIGITS", "read_json_file", "strict_json_loads"]

MAX_DEPTH = 64
"""Deepest nesting of arrays and objects accepted (a layout needs 4; StructureNet trees a few dozen)."""

MAX_INTEGER_DIGITS = 18
"""Longest integer literal accepted; longer ones cannot be coordinates, counts or indices."""


class _Refused(Exception):
    pass


def _pairs(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"the key {key!r} appears twice in one object; keep one of them")
        out[key] = value
    return out


def _constant(name):
    raise _Refused(f"{name} is not a JSON number; write a finite number")


def _integer(text: str):
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise _Refused(f"the integer {text[:24]}... has {len(text.lstrip('-'))} digits (at most {MAX_INTEGER_DIGITS})")
    return int(text)


def _depth_before(text: str, limit: int) -> int | None:
    """Index at which the nesting of `text` passes `limit` (strings skipped), or None."""
    depth, in_string, escaped = 0, False, False
    for i, ch in enumerate(text):
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return i
        elif ch in "]}":
            depth -= 1
    return None


def strict_json_loads(text: str, *, source: str = "<string>", error=InvalidInputError, max_depth: int = MAX_DEPTH):
    """Parse `text` as strict JSON.

    Raises `error` (an :class:`InvalidInputError` subclass) naming `source` for invalid JSON, duplicate
    keys, ``NaN``/``Infinity``, integer literals longer than 18 digits and nesting deeper than
    `max_depth`.

    >>> strict_json_loads('{"a": [1, 2.5]}')
    {'a': [1, 2.5]}
    >>> strict_json_loads('{"a": 1, "a": 2}', source="chair.json")
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.InvalidInputError: chair.json is not valid: the key 'a' appears twice in one object; keep one of them
    """
    at = _depth_before(text, max_depth)
    if at is not None:
        line = text.count("\n", 0, at) + 1
        raise error(f"{source} is not valid: it nests arrays and objects deeper than {max_depth} levels "
                    f"(at line {line}); no sdm_core document needs that")
    try:
        return json.loads(text, object_pairs_hook=_pairs, parse_constant=_constant, parse_int=_integer)
    except _Refused as err:
        raise error(f"{source} is not valid: {err}") from None
    except json.JSONDecodeError as err:
        raise error(f"{source} is not valid JSON: {err.msg} at line {err.lineno}, column {err.colno}") from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise error(f"{source} is not valid: it nests too deeply") from None


def read_json_file(path, *, what: str, error=InvalidInputError, max_depth: int = MAX_DEPTH):
    """Read and strictly parse the JSON file `path`; every failure is `error` naming `what` and the path
    (missing, a folder, unreadable, not UTF-8, not valid strict JSON)."""
    from pathlib import Path

    path = Path(path)
    where = f"{what} {str(path)!r}"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{where} does not exist") from None
    except IsADirectoryError:
        raise error(f"{where} is a folder; give the .json file inside it") from None
    except UnicodeDecodeError:
        raise error(f"{where} is not UTF-8 text") from None
    except OSError as err:
        raise error(f"{where} cannot be read: {err.strerror or err}") from None
    return strict_json_loads(text, source=where, error=error, max_depth=max_depth)
