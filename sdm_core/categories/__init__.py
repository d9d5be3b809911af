"""Built-in category data (one JSON file per category) and the loader for users' own categories.

The file format (``"format": "sdm-category", "version": 1``)::

    {"format": "sdm-category", "version": 1, "name": "mug",
     "labels": ["body", "handle"],
     "partners": {},                                  # label -> symmetric partner label
     "max_count": {},                                 # label -> most parts per shape (default 1)
     "anchors": ["ground"],                           # what holds it: "ground" and/or "ceiling"
     "rules": {"exclusive": [], "together": [], "required": ["body"]},  # valid structures
     "support": [{"supporter": "ground", "supported": "body", "kind": "below"},
                 {"supporter": "body", "supported": "handle", "kind": "side"}]}

`support` is the paper's look-up table of sub-structure kinds; a ``side`` rule may carry an ``axis``
(``x``/``z``) or leave it to geometry.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from os import PathLike
from pathlib import Path

from .._json import read_json_file
from ..exceptions import CategoryError
from ..structures import CategorySpec, SupportKind, SupportRule

__all__ = ["as_category", "builtin_categories", "get_category", "load_category", "category_from_dict",
           "category_to_dict"]

_FORMAT = "sdm-category"


def builtin_categories() -> tuple[str, ...]:
    """Names of the categories shipped with the package.

    >>> builtin_categories()
    ('airplane', 'car', 'chair', 'guitar', 'monitor', 'mug', 'table')
    """
    files = resources.files(__name__).iterdir()
    return tuple(sorted(f.name[:-5] for f in files if f.name.endswith(".json")))


def as_category(category) -> CategorySpec | None:
    """`category` as a spec: None stays None, a :class:`CategorySpec` is itself, a string names a
    built-in category.

    >>> as_category("mug").name, as_category(None)
    ('mug', None)
    >>> as_category(3)
    Traceback (most recent call last):
    ...
    sdm_core.exceptions.CategoryError: `category` must be a CategorySpec, a built-in name or None; got 3
    """
    if category is None or isinstance(category, CategorySpec):
        return category
    if isinstance(category, str):
        return get_category(category)
    raise CategoryError(f"`category` must be a CategorySpec, a built-in name or None; got {category!r}"[:200])


@cache
def get_category(name: str) -> CategorySpec:
    """The built-in category `name` (cached).

    Raises
    ------
    CategoryError
        If `name` is not built in (the message lists the built-in names and how to load a file).
    """
    names = builtin_categories()
    if name not in names:
        raise CategoryError(f"`category` must be one of {', '.join(map(repr, names))}; got {name!r}. "
                            "For your own category, load its JSON file with load_category(path)")
    text = resources.files(__name__).joinpath(f"{name}.json").read_text(encoding="utf-8")
    return category_from_dict(json.loads(text), source=f"built-in {name}.json")


def load_category(path: str | PathLike) -> CategorySpec:
    """Read a category specification from a JSON file (format above)."""
    path = Path(path)
    doc = read_json_file(path, what="category file", error=CategoryError)
    return category_from_dict(doc, source=str(path))


def category_from_dict(doc, *, source: str = "<dict>") -> CategorySpec:
    """Build a CategorySpec from a parsed sdm-category document; errors name the JSON path."""
    where = f"{source}: "
    if not isinstance(doc, dict):
        raise CategoryError(f"{where}the document must be a JSON object; got {type(doc).__name__}")
    if doc.get("format") != _FORMAT or doc.get("version") != 1:
        raise CategoryError(f"{where}`format`/`version` must be {_FORMAT!r}/1; got "
                            f"{doc.get('format')!r}/{doc.get('version')!r}")
    for key, kind in (("name", str), ("labels", list), ("partners", dict), ("max_count", dict),
                      ("support", list), ("anchors", list), ("rules", dict)):
        if key not in doc and key in ("name", "labels"):
            raise CategoryError(f"{where}`{key}` is missing; add it")
        if key in doc and not isinstance(doc[key], kind):
            raise CategoryError(f"{where}`{key}` must be a JSON {'string' if kind is str else kind.__name__}; "
                                f"got {doc[key]!r}")
    rules = {}
    for k, row in enumerate(doc.get("support", [])):
        path = f"support[{k}]"
        if not isinstance(row, dict) or not {"supporter", "supported", "kind"} <= set(row):
            raise CategoryError(f"{where}`{path}` must be an object with supporter, supported and kind; got {row!r}")
        kinds = [k.value for k in SupportKind]
        if row["kind"] not in kinds:
            raise CategoryError(f"{where}`{path}.kind` must be one of {kinds}; got {row['kind']!r}")
        axis = row.get("axis")
        if axis is not None and (row["kind"] != "side" or axis not in ("x", "z")):
            raise CategoryError(f"{where}`{path}.axis` must be 'x' or 'z' on a 'side' rule only; got {axis!r}")
        for end in ("supporter", "supported"):
            if not isinstance(row[end], str):
                raise CategoryError(f"{where}`{path}.{end}` must be a label (a string); got {row[end]!r}"[:300])
        key = (row["supporter"], row["supported"])
        if key in rules:
            raise CategoryError(f"{where}`{path}` repeats the rule for {key}; keep one")
        rules[key] = SupportRule(SupportKind(row["kind"]), axis)
    try:
        return CategorySpec(
            name=doc["name"], labels=tuple(doc["labels"]), partners=doc.get("partners", {}),
            support=rules, max_count=doc.get("max_count", {}), description=doc.get("description", ""),
            anchors=tuple(doc.get("anchors", ["ground"])), rules=doc.get("rules", {}))
    except CategoryError as err:
        raise CategoryError(f"{where}{err}") from None


def category_to_dict(spec: CategorySpec) -> dict:
    """The sdm-category document of `spec` (inverse of :func:`category_from_dict`)."""
    partners = {}
    for a, b in spec.partners.items():
        if b not in partners:
            partners[a] = b
    support = []
    for (a, b), rule in spec.support.items():
        row = {"supporter": a, "supported": b, "kind": rule.kind.value}
        if rule.axis is not None:
            row["axis"] = rule.axis
        support.append(row)
    return {"format": _FORMAT, "version": 1, "name": spec.name, "description": spec.description,
            "labels": list(spec.labels), "partners": partners,
            "max_count": {k: v for k, v in spec.max_count.items() if v != 1}, "support": support,
            "anchors": list(spec.anchors), "rules": {k: [list(g) for g in v] if k != "required" else list(v)
                                                     for k, v in spec.rules.items()}}
