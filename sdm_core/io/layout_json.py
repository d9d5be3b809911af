"""sdm-layout version 1: the JSON interchange format of layouts (docs/sdm-layout.md).

Reading validates the whole document and raises :class:`~sdm_core.exceptions.LayoutError` naming the
JSON path (``support[1].supported``), the bad value and the fix; unknown fields at every level (the
document, a part, a relation) are kept and written back unchanged. Writing is atomic.
"""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path
from typing import Any

from .._json import read_json_file, strict_json_loads
from .._validation import check_name
from ..exceptions import LayoutError
from ..structures import GROUND, Box, EqualLength, Layout, Part, Support, Symmetry
from ._atomic import atomic_write_text

__all__ = ["FORMAT", "VERSION", "read_layout", "write_layout", "layout_from_dict", "layout_to_dict",
           "layout_from_json", "layout_to_json"]

FORMAT = "sdm-layout"
VERSION = 1

_TOP = ("format", "version", "category", "up_axis", "parts", "support", "symmetry", "equal_length", "fixed")
_PART = ("name", "label", "center", "half_size")
_SUPPORT = ("supporter", "supported", "kind", "axis", "depth")
_SYMMETRY = ("parts", "plane")
_EQUAL = ("parts", "axis")


def _extra(obj: dict, known) -> dict:
    return {k: v for k, v in obj.items() if k not in known}


def _object(value, path: str) -> dict:
    if not isinstance(value, dict):
        raise LayoutError(f"`{path}` must be a JSON object; got {json.dumps(value)[:60]}")
    return value


def _list(doc: dict, key: str, *, required: bool = False) -> list:
    if key not in doc:
        if required:
            raise LayoutError(f"`{key}` is missing; an sdm-layout document needs a `{key}` list")
        return []
    value = doc[key]
    if not isinstance(value, list):
        raise LayoutError(f"`{key}` must be a JSON list; got {json.dumps(value)[:60]}")
    return value


def _require(obj: dict, keys, path: str) -> None:
    for key in keys:
        if key not in obj:
            raise LayoutError(f"`{path}.{key}` is missing; add it (a {path.split('[')[0]} entry needs "
                              f"{', '.join(keys)})")


def layout_from_dict(doc: Any) -> Layout:
    """Build a :class:`Layout` from a parsed sdm-layout document.

    Examples
    --------
    >>> doc = {"format": "sdm-layout", "version": 1, "category": "chair",
    ...        "parts": [{"name": "seat", "label": "seat", "center": [0, 0.45, 0],
    ...                   "half_size": [0.25, 0.03, 0.25], "color": "red"}]}
    >>> layout = layout_from_dict(doc)
    >>> layout.part("seat").extra["color"]
    'red'
    >>> layout_from_dict({**doc, "version": 2})
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.LayoutError: `version` must be 1; got 2. This reader knows sdm-layout version 1 only
    """
    doc = _object(doc, "$")
    if doc.get("format") != FORMAT:
        raise LayoutError(f"`format` must be {FORMAT!r}; got {doc.get('format')!r}. Is this an sdm-layout "
                          "document? (`sdm convert` imports StructureNet files)")
    if doc.get("version") != VERSION or isinstance(doc.get("version"), bool):
        raise LayoutError(f"`version` must be {VERSION}; got {doc.get('version')!r}. This reader knows "
                          f"sdm-layout version {VERSION} only")
    collapsed = _collapsed(doc.get("refinement"))
    parts = []
    for k, raw in enumerate(_list(doc, "parts", required=True)):
        path = f"parts[{k}]"
        raw = _object(raw, path)
        _require(raw, _PART, path)
        name = check_name(raw["name"], f"{path}.name", error=LayoutError)
        if name == GROUND:
            raise LayoutError(f"`{path}.name` must not be {GROUND!r}, the reserved virtual floor part; "
                              "rename the part")
        label = check_name(raw["label"], f"{path}.label", error=LayoutError)
        # a refinement's output may hold parts its relations collapsed to zero size, where its report says so
        box = Box.checked(raw["center"], raw["half_size"], path=path, error=LayoutError,
                          allow_zero=[a for a in range(3) if (name, a) in collapsed])
        parts.append(Part(name, label, box, extra=_extra(raw, _PART)))
    support = []
    for k, raw in enumerate(_list(doc, "support")):
        path = f"support[{k}]"
        raw = _object(raw, path)
        _require(raw, ("supporter", "supported", "kind"), path)
        support.append(Support.checked(raw["supporter"], raw["supported"], raw["kind"], raw.get("axis"),
                                       _extra(raw, _SUPPORT), path=path, error=LayoutError, depth=raw.get("depth")))
    symmetry = []
    for k, raw in enumerate(_list(doc, "symmetry")):
        path = f"symmetry[{k}]"
        raw = _object(raw, path)
        _require(raw, _SYMMETRY, path)
        symmetry.append(Symmetry.checked(raw["parts"], raw["plane"], _extra(raw, _SYMMETRY),
                                         path=path, error=LayoutError))
    equal_length = None
    if "equal_length" in doc:
        equal_length = []
        for k, raw in enumerate(_list(doc, "equal_length")):
            path = f"equal_length[{k}]"
            raw = _object(raw, path)
            _require(raw, ("parts",), path)
            equal_length.append(EqualLength.checked(raw["parts"], raw.get("axis", "y"), _extra(raw, _EQUAL),
                                                    path=path, error=LayoutError))
    fixed = doc.get("fixed", {})
    if not isinstance(fixed, dict):
        raise LayoutError(f"`fixed` must be a JSON object of part name -> attributes; got {fixed!r}")
    return Layout(parts=parts, support=support, symmetry=symmetry, equal_length=equal_length, fixed=fixed,
                  category=doc.get("category"), up_axis=doc.get("up_axis", "y"), extra=_extra(doc, _TOP))


def _collapsed(report) -> set[tuple[str, int]]:
    """(part, axis) pairs whose zero half size a refinement report accounts for (``bound_active`` names
    ``"seat.half_size.y lower"``); nothing for a document without a report or with another one."""
    active = report.get("bound_active") if isinstance(report, dict) else None
    if not isinstance(active, list):
        return set()
    out = set()
    for entry in active:
        if isinstance(entry, str) and entry.endswith(" lower") and ".half_size." in entry:
            name, _, axis = entry[: -len(" lower")].rpartition(".half_size.")
            if axis in ("x", "y", "z"):
                out.add((name, "xyz".index(axis)))
    return out


def layout_to_dict(layout: Layout) -> dict:
    """The sdm-layout document of `layout`; extra fields come back where they were read."""
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION}
    if layout.category is not None:
        doc["category"] = layout.category
    doc["up_axis"] = layout.up_axis
    doc["parts"] = [{"name": p.name, "label": p.label, "center": p.center.tolist(),
                     "half_size": p.half_size.tolist(), **p.extra} for p in layout.parts]
    support = []
    for edge in layout.support:
        row = {"supporter": edge.supporter, "supported": edge.supported, "kind": edge.kind.value}
        if edge.axis is not None:
            row["axis"] = edge.axis
        if edge.depth is not None:
            row["depth"] = list(edge.depth)
        support.append({**row, **edge.extra})
    doc["support"] = support
    doc["symmetry"] = [{"parts": list(s.parts), "plane": s.plane.tolist(), **s.extra} for s in layout.symmetry]
    if layout.equal_length is not None:
        doc["equal_length"] = [{"parts": list(g.parts), "axis": g.axis, **g.extra} for g in layout.equal_length]
    if layout.fixed:
        doc["fixed"] = {name: list(attrs) for name, attrs in layout.fixed.items()}
    doc.update(_deep(layout.extra))
    return doc


def _deep(value):
    """Plain dicts/lists from the read-only mappings that hold extra fields."""
    if hasattr(value, "items"):
        return {k: _deep(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_deep(v) for v in value]
    return value


def layout_from_json(text: str, *, source: str = "<string>") -> Layout:
    """Parse sdm-layout JSON text; a syntax error becomes a LayoutError with line and column."""
    return layout_from_dict(strict_json_loads(text, source=source, error=LayoutError))


def layout_to_json(layout: Layout, *, indent: int | None = 2) -> str:
    """sdm-layout JSON text of `layout` (strict JSON: no NaN)."""
    return json.dumps(layout_to_dict(layout), indent=indent, allow_nan=False) + "\n"


def read_layout(path: str | PathLike) -> Layout:
    """Read and validate an sdm-layout file.

    Raises
    ------
    LayoutError
        If the file is missing, not JSON, or any field is invalid (the message names the JSON path).
    """
    path = Path(path)
    doc = read_json_file(path, what="layout file", error=LayoutError)
    try:
        return layout_from_dict(doc)
    except LayoutError as err:
        raise LayoutError(f"{path}: {err}") from None


def write_layout(layout: Layout, path: str | PathLike, *, indent: int | None = 2) -> Path:
    """Write `layout` as sdm-layout JSON atomically (temporary file + rename); returns the path."""
    if not isinstance(layout, Layout):
        raise LayoutError(f"`layout` must be a Layout; got {type(layout).__name__}")
    return atomic_write_text(path, layout_to_json(layout, indent=indent))
