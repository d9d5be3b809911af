"""Moved to :mod:`sdm_core.refine.formulation` (kept for one backend module still importing it here)."""

from ..formulation import bounds_all, mixed_integer_rows, node_qp

exact_qp = node_qp

__all__ = ["exact_qp", "mixed_integer_rows", "bounds_all"]
