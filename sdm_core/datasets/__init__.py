"""Embedded procedural data: box layouts of chairs and tables (and, later, full shape collections)."""

from .procedural_layouts import (
    CHAIR_VARIANTS,
    TABLE_VARIANTS,
    make_chair_layout,
    make_layout,
    make_layouts,
    make_stack_layout,
    make_table_layout,
    perturb,
)

__all__ = [
    "CHAIR_VARIANTS",
    "TABLE_VARIANTS",
    "make_chair_layout",
    "make_layout",
    "make_layouts",
    "make_stack_layout",
    "make_table_layout",
    "perturb",
]
