"""Reading and writing: sdm-layout JSON, StructureNet import, atomic writes."""

from ._atomic import atomic_write_bytes, atomic_write_text
from .layout_json import (
    layout_from_dict,
    layout_from_json,
    layout_to_dict,
    layout_to_json,
    read_layout,
    write_layout,
)
from .structurenet import StructureNetImport, import_structurenet

__all__ = [
    "StructureNetImport",
    "atomic_write_bytes",
    "atomic_write_text",
    "import_structurenet",
    "layout_from_dict",
    "layout_from_json",
    "layout_to_dict",
    "layout_to_json",
    "read_layout",
    "write_layout",
]
