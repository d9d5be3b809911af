"""The backend contract and the registry."""

from __future__ import annotations

import abc
import importlib.util
import os
from collections.abc import Mapping
from typing import ClassVar

from ...exceptions import BackendCapabilityError, BackendUnavailableError
from ..problem import ProblemKind, RefinementProblem
from ..result import BackendOutcome

__all__ = ["SolverBackend", "register_backend", "registered_backends", "get_backend", "PREFERENCE",
           "backend_table"]


class SolverBackend(abc.ABC):
    """One way of solving a :class:`RefinementProblem`.

    Subclasses declare `requires` (import names), `extra` (the pip extra, "" for the default install),
    `kinds` (problem kinds they solve) and implement :meth:`solve`, which returns a
    :class:`BackendOutcome` in normalized units. Native solver output never reaches the console.
    """

    name: ClassVar[str]
    requires: ClassVar[tuple[str, ...]] = ()
    extra: ClassVar[str] = ""
    kinds: ClassVar[frozenset[ProblemKind]] = frozenset({ProblemKind.QP, ProblemKind.MIQP})
    description: ClassVar[str] = ""

    @classmethod
    def is_available(cls) -> bool:
        # found once is found for the session (an uninstall mid-session fails on import, as it would anyway)
        if cls.__dict__.get("_available"):
            return True
        found = all(importlib.util.find_spec(m) is not None for m in cls.requires)
        if found:
            cls._available = True
        return found

    @classmethod
    def can_solve(cls, problem: RefinementProblem) -> str | None:
        """None when this backend solves `problem`; otherwise the reason it does not (a sentence)."""
        if problem.kind not in cls.kinds:
            return (f"backend {cls.name!r} cannot solve {problem.kind.value} problems; it solves "
                    f"{sorted(k.value for k in cls.kinds)}")
        return None

    @abc.abstractmethod
    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0,
              options: Mapping | None = None) -> BackendOutcome:
        """Solve `problem` within `time_limit` seconds."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


_REGISTRY: dict[str, type[SolverBackend]] = {}

PREFERENCE = ("disjunctive", "scip", "milp", "bonmin", "enumerate")
"""`auto`'s order: fastest exact backend first, as measured in benchmarks/RESULTS.md."""


def register_backend(name: str):
    """Class decorator: register a backend under `name`."""

    def decorator(cls):
        if name in _REGISTRY:
            raise ValueError(f"backend {name!r} is already registered")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return decorator


def registered_backends() -> list[str]:
    """Names of all registered backends, installed or not.

    >>> registered_backends()
    ['bonmin', 'disjunctive', 'enumerate', 'gurobi', 'milp', 'scip']
    """
    return sorted(_REGISTRY)


def _install_hint(cls) -> str:
    return f"pip install 'sdm_core[{cls.extra}]'" if cls.extra else "pip install sdm_core (reinstall)"


def get_backend(backend="auto", problem: RefinementProblem | None = None) -> SolverBackend:
    """Resolve `backend` (``"auto"``, a registered name or an instance) for `problem`.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the registered names).
    BackendUnavailableError
        For a registered backend that is not installed (the message carries the pip command).
    BackendCapabilityError
        For a backend that cannot solve the problem (its :meth:`SolverBackend.can_solve` reason).
    """
    if isinstance(backend, str) and backend == "auto":
        order = PREFERENCE + tuple(sorted(set(_REGISTRY) - set(PREFERENCE)))
        for name in order:
            cls = _REGISTRY.get(name)
            if cls is not None and cls.is_available() and (problem is None or cls.can_solve(problem) is None):
                return cls()
        kind = problem.kind.value if problem is not None else "any problem"
        raise BackendUnavailableError(f"no installed backend solves {kind}; reinstall sdm_core "
                                      "(pip install sdm_core) to get the disjunctive and milp backends")
    if isinstance(backend, SolverBackend):
        solver = backend
    elif not isinstance(backend, str) or backend not in _REGISTRY:
        raise ValueError(f"unknown backend {backend!r}; registered: {registered_backends()} (or 'auto')")
    else:
        cls = _REGISTRY[backend]
        if not cls.is_available():
            raise BackendUnavailableError(f"backend {backend!r} needs {', '.join(cls.requires)}: "
                                          f"{_install_hint(cls)}")
        solver = cls()
    reason = solver.can_solve(problem) if problem is not None else None
    if reason is not None:
        raise BackendCapabilityError(reason)
    return solver


def backend_table() -> list[dict]:
    """One row per registered backend: name, installed, requires, description (for `--list-backends`)."""
    rows = []
    for name in registered_backends():
        cls = _REGISTRY[name]
        rows.append({"name": name, "installed": cls.is_available(), "requires": cls.requires,
                     "extra": cls.extra, "description": cls.description,
                     "auto_rank": PREFERENCE.index(name) + 1 if name in PREFERENCE else None})
    return rows


def require_all_backends() -> bool:
    """True when SDM_REQUIRE_ALL_BACKENDS=1 (CI): missing backends are failures, not skips."""
    return os.environ.get("SDM_REQUIRE_ALL_BACKENDS") == "1"
