"""Moved to :mod:`sdm_core.refine._silence` (kept for one backend module still importing it here)."""

from .._silence import silenced

__all__ = ["silenced"]
