"""The errors sdm_core raises on purpose.

Every error subclasses :class:`SdmError` *and* the builtin it stands for, so callers can catch either
``except sdm_core.LayoutError`` or ``except ValueError``.
"""

from __future__ import annotations

__all__ = [
    "SdmError",
    "InvalidInputError",
    "LayoutError",
    "CategoryError",
    "MeshError",
    "MissingDependencyError",
    "BackendUnavailableError",
    "BackendCapabilityError",
    "InfeasibleError",
    "SolverTimeout",
    "RefinementFailedError",
    "CheckpointError",
    "TrainingDivergedError",
]


class SdmError(Exception):
    """Base of every error sdm_core raises on purpose."""


class InvalidInputError(SdmError, ValueError):
    """A value passed to a public function is out of its domain (shape, range, finiteness)."""


class LayoutError(InvalidInputError):
    """A layout (or sdm-layout document) is malformed; the message names the JSON path and the fix."""


class CategoryError(InvalidInputError):
    """A category specification is malformed or unknown."""


class MeshError(InvalidInputError):
    """A part mesh is empty, non-finite or otherwise unusable."""


class MissingDependencyError(SdmError, ImportError):
    """An optional package is not installed; the message names the pip extra that brings it."""


class BackendUnavailableError(MissingDependencyError):
    """A registered solver backend is not installed; the message carries the pip command."""


class BackendCapabilityError(SdmError, ValueError):
    """A backend cannot solve the kind of problem it was given."""


class RefinementFailedError(SdmError, RuntimeError):
    """A refinement did not produce a certified solution (raised only with ``strict=True``)."""


class InfeasibleError(RefinementFailedError):
    """The refinement problem has no feasible point; the message names the conflicting relations."""


class SolverTimeout(RefinementFailedError, TimeoutError):
    """The solver reached its time limit before certifying optimality."""


class CheckpointError(SdmError, RuntimeError):
    """A training checkpoint cannot be read (damaged, truncated, or of another model)."""


class TrainingDivergedError(SdmError, RuntimeError):
    """A training loss became NaN or infinite; the last checkpoint written before it is kept."""
