"""Structure-aware editing of structured shapes (the paper's "Editability"): an application of the layers
below it (geometry to carry and deform meshes, io to read and write shape folders, support to analyze a
shape without a layout, refine to keep every relation), imported by none of them.

:class:`ShapeEditor` applies remove, resize, move and deform edits to a :class:`StructuredShape`, each
refined exactly with the edit as hard constraints; see :mod:`sdm_core.editing.editor`.
"""

from .editor import EditResult, ShapeEditor, StructuredShape

__all__ = ["EditResult", "ShapeEditor", "StructuredShape"]
