"""Defaults of the library's parameters that the command line exposes too: written once, read by the
functions' signatures and by the `sdm` flags (whose help prints them)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["REFINE", "ANALYSIS", "RefineDefaults", "AnalysisDefaults"]


@dataclass(frozen=True)
class RefineDefaults:
    backend: str = "auto"
    alpha: float = 10.0
    eps: float = 0.1
    time_limit: float = 60.0
    bound_pad: float = 0.25
    formulation: str = "contact"


@dataclass(frozen=True)
class AnalysisDefaults:
    tolerance: float = 0.005
    length_tolerance: float = 0.05


REFINE = RefineDefaults()
"""The defaults of :func:`sdm_core.refine.refine` and ``sdm refine``."""
ANALYSIS = AnalysisDefaults()
"""The defaults of :func:`sdm_core.support.analyze_shape` and ``sdm analyze``."""
