"""Solver backends, one module each, registered by name; `get_backend("auto")` picks the fastest."""

from . import bonmin, disjunctive, enumerate, gurobi, milp, scip  # noqa: F401  (registration)
from .base import PREFERENCE, SolverBackend, backend_table, get_backend, register_backend, registered_backends

__all__ = ["PREFERENCE", "SolverBackend", "backend_table", "get_backend", "register_backend",
           "registered_backends"]
