"""Frozen data classes of sdm_core: boxes, parts, relations, layouts, category specifications."""

from .box import GROUND, Box, Part
from .category import CategorySpec, SupportRule
from .checks import check_layout_labels
from .layout import FIXABLE, Layout, fixed_axes
from .relations import AXES, MAX_DEPTH, EqualLength, Support, SupportKind, Symmetry, axis_index
from .shape import Shape, part_from_mesh

__all__ = [
    "AXES",
    "FIXABLE",
    "MAX_DEPTH",
    "fixed_axes",
    "GROUND",
    "Box",
    "CategorySpec",
    "EqualLength",
    "Layout",
    "Part",
    "Shape",
    "Support",
    "SupportKind",
    "SupportRule",
    "Symmetry",
    "axis_index",
    "check_layout_labels",
    "part_from_mesh",
]
