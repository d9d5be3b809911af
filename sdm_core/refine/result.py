"""Refinement outcomes: statuses, the raw outcome of a backend, and the verified result users get."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from ..structures import Layout
from .problem import Relation

__all__ = ["Status", "BackendOutcome", "RefineResult", "BRANCH_NAMES"]

BRANCH_NAMES = ("supporter_inside", "supported_inside", "both")


class Status(str, Enum):
    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    TIME_LIMIT = "time_limit"
    ERROR = "error"

    @property
    def has_solution(self) -> bool:
        return self in (Status.OPTIMAL, Status.TIME_LIMIT)


@dataclass
class BackendOutcome:
    """What a backend returns: its status, its best point (normalized continuous values) and bounds.

    ``objective`` and ``bound`` are in normalized units (the problem's ``scale**2`` converts them);
    ``branches`` (one 0/1 per edge) may be given when the backend knows them; ``native`` is the
    backend's own status text, ``message`` anything worth reporting.
    """

    status: Status
    v: np.ndarray | None = None
    objective: float = float("nan")
    bound: float = float("nan")
    nodes: int | None = None
    branches: np.ndarray | None = None
    native: str = ""
    message: str = ""
    solve_time: float = 0.0
    polished: bool = False  # v is already the node QP's optimum on `branches`: finalize does not re-solve it


@dataclass(frozen=True, eq=False)
class RefineResult:
    """The verified result of :func:`sdm_core.refine`.

    Attributes
    ----------
    status : Status
        ``optimal`` only when the polished solution passes the independent box check within
        ``1e-6 * D`` and the backend certified optimality; ``time_limit`` with the best solution found
        (if any) and its gap; ``infeasible`` with `conflict`; ``error`` with the backend's report.
    layout : Layout or None
        The refined layout (same parts, relations and extra fields; refined boxes), None without a
        solution.
    objective, bound, gap : float
        Objective of the returned boxes (user units), the backend's certified lower bound and the
        relative gap between the backend's own objective and its bound; NaN when not applicable.
    branch : dict of str to str
        For each containment edge ``"supporter->supported"``: ``supporter_inside``,
        ``supported_inside`` or ``both``, read from the returned boxes.
    violations_before, violations_after : dict of str to float
        Largest violation per family in the user's units (input boxes, returned boxes).
    bound_active : tuple of str
        Variables at their modelling bounds (``"seat.half_size.y upper"``).
    backend : str
    solve_time, total_time : float
        Seconds in the backend, and in all of `refine` (formulation, polishing, checks).
    nodes : int or None
    conflict : tuple of Relation
        For ``infeasible``: a minimal set of relations that cannot hold together.
    message : str
    backend_report : dict
        The backend's own status, objective and bound before polishing.
    """

    status: Status
    layout: Layout | None
    input_layout: Layout
    objective: float
    bound: float
    gap: float
    branch: dict[str, str]
    violations_before: dict[str, float]
    violations_after: dict[str, float]
    bound_active: tuple[str, ...]
    backend: str
    solve_time: float
    total_time: float
    nodes: int | None
    conflict: tuple[Relation, ...] = ()
    message: str = ""
    backend_report: dict[str, Any] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)

    @property
    def max_violation_before(self) -> float:
        return max(self.violations_before.values(), default=0.0)

    @property
    def max_violation_after(self) -> float:
        return max(self.violations_after.values(), default=float("nan"))

    def report(self) -> dict[str, Any]:
        """The JSON-able ``"refinement"`` object written into a refined sdm-layout document."""

        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)

        out = {
            "backend": self.backend, "status": self.status.value, "objective": num(self.objective),
            "bound": num(self.bound), "gap": num(self.gap), "solve_time": self.solve_time,
            "total_time": self.total_time, "nodes": self.nodes,
            "max_violation_before": self.max_violation_before,
            "max_violation_after": num(self.max_violation_after) if self.layout is not None else None,
            "violations_before": dict(self.violations_before),
            "violations_after": dict(self.violations_after), "branch": dict(self.branch),
            "bound_active": list(self.bound_active), "params": dict(self.params),
        }
        if self.conflict:
            out["conflict"] = [{"family": r.family, "parts": list(r.parts), "text": r.describe()}
                               for r in self.conflict]
        if self.message:
            out["message"] = self.message
        return out

    def __repr__(self) -> str:
        return (f"RefineResult(status={self.status.value!r}, objective={self.objective:.6g}, "
                f"backend={self.backend!r}, max_violation_after={self.max_violation_after:.3g}, "
                f"total_time={self.total_time * 1e3:.2f} ms)")
