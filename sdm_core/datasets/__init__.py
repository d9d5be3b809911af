"""Embedded procedural data: box layouts and labeled shape collections of the seven categories."""

from .dataset import Dataset, Split, load
from .preparation import (
    PrepareConfig,
    PrepareReport,
    ShapeSource,
    folder_sources,
    prepare,
    procedural_sources,
)
from .procedural_layouts import (
    CHAIR_VARIANTS,
    TABLE_VARIANTS,
    make_bookcase_layout,
    make_chair_layout,
    make_layout,
    make_layouts,
    make_stack_layout,
    make_table_layout,
    perturb,
)
from .procedural_objects import (
    OBJECT_VARIANTS,
    make_airplane_layout,
    make_car_layout,
    make_guitar_layout,
    make_monitor_layout,
    make_mug_layout,
)
from .procedural_shapes import CATEGORIES, ProceduralShape, make_shape, make_shapes

__all__ = [
    "CATEGORIES",
    "Dataset",
    "Split",
    "load",
    "CHAIR_VARIANTS",
    "OBJECT_VARIANTS",
    "PrepareConfig",
    "PrepareReport",
    "ProceduralShape",
    "ShapeSource",
    "TABLE_VARIANTS",
    "folder_sources",
    "make_airplane_layout",
    "make_car_layout",
    "make_chair_layout",
    "make_guitar_layout",
    "make_layout",
    "make_layouts",
    "make_monitor_layout",
    "make_mug_layout",
    "make_shape",
    "make_shapes",
    "make_bookcase_layout",
    "make_stack_layout",
    "make_table_layout",
    "perturb",
    "prepare",
    "procedural_sources",
]
