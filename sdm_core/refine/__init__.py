"""Exact refinement of part boxes (docs/refinement.md): formulation, backends, verified results.

``sdm_core.refine`` is both this package and a function: calling it calls :func:`refine`, so
``sdm_core.refine(layout)`` and ``from sdm_core.refine import refine`` both work. Importing it loads no
solver; each backend imports its solver when it runs.
"""

import sys as _sys
import types as _types

from .api import refine, refine_boxes, refine_many
from .backends import (
    PREFERENCE,
    SolverBackend,
    backend_table,
    get_backend,
    register_backend,
    registered_backends,
)
from .conflict import find_conflict
from .problem import FAMILIES, ProblemKind, RefinementProblem, Relation, build_problem
from .result import BackendOutcome, RefineResult, Status
from .violations import compute_violations

__all__ = [
    "FAMILIES",
    "PREFERENCE",
    "BackendOutcome",
    "ProblemKind",
    "RefineResult",
    "RefinementProblem",
    "Relation",
    "SolverBackend",
    "Status",
    "backend_table",
    "build_problem",
    "compute_violations",
    "find_conflict",
    "get_backend",
    "refine",
    "refine_boxes",
    "refine_many",
    "register_backend",
    "registered_backends",
]


class _CallableModule(_types.ModuleType):
    """Lets ``sdm_core.refine(layout, ...)`` call :func:`refine` although the name is a package."""

    def __call__(self, layout, **kwargs):
        return refine(layout, **kwargs)


_sys.modules[__name__].__class__ = _CallableModule
