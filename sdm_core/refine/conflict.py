"""A minimal set of conflicting relations of an infeasible problem (deletion filter).

Start from all relations (infeasible together); drop each in turn and keep it dropped when the rest stays
infeasible. What remains is irreducible: removing any member makes the others feasible. Each test is a
MILP feasibility check with no objective (HiGHS through ``scipy.optimize.milp``).
"""

from __future__ import annotations

import numpy as np

from ._silence import silenced
from .formulation import bounds_all, mixed_integer_rows
from .problem import RefinementProblem, Relation

__all__ = ["find_conflict", "feasibility", "is_feasible"]


def feasibility(problem: RefinementProblem, relations: set[int], *, time_limit: float = 10.0) -> bool | None:
    """Whether the constraints of the given relations (plus the variable bounds) can hold together:
    True, False, or None when HiGHS decides neither within `time_limit` seconds."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem, relations=relations)
    n = problem.n_variables
    constraints = []
    if A_eq.shape[0]:
        constraints.append(LinearConstraint(A_eq, b_eq, b_eq))
    if A_ub.shape[0]:
        constraints.append(LinearConstraint(A_ub, -np.inf, b_ub))
    lb, ub = bounds_all(problem)
    with silenced():
        result = milp(np.zeros(n), constraints=constraints, integrality=problem.integer.astype(int),
                      bounds=Bounds(lb, ub), options={"time_limit": time_limit, "presolve": True})
    if result.status == 0:
        return True
    return False if result.status == 2 else None


def is_feasible(problem: RefinementProblem, relations: set[int], *, time_limit: float = 10.0) -> bool:
    """:func:`feasibility` with an undecided test counted as feasible (not proven infeasible)."""
    return feasibility(problem, relations, time_limit=time_limit) is not False


def find_conflict(problem: RefinementProblem, *, time_limit: float = 30.0,
                  deadline: float | None = None) -> tuple[tuple[Relation, ...], bool]:
    """A minimal infeasible subset of `problem.relations` (empty if the problem is not proven infeasible)
    and whether it is minimal.

    The deletion filter drops a relation only when the rest is proven infeasible, so what it returns is
    always infeasible together. `time_limit` caps each test; at `deadline` (a ``time.perf_counter()``
    value) the search stops and returns the relations not yet dropped, marked not minimal; a test that
    times out keeps its relation and also marks the result not minimal.
    """
    import time

    def limit() -> float:
        return time_limit if deadline is None else max(min(time_limit, deadline - time.perf_counter()), 0.05)

    active = set(range(len(problem.relations)))
    if feasibility(problem, active, time_limit=limit()) is not False:
        return (), True
    minimal = True
    for r in sorted(active):
        if deadline is not None and time.perf_counter() > deadline:
            minimal = False
            break
        verdict = feasibility(problem, active - {r}, time_limit=limit())
        if verdict is False:
            active = active - {r}
        elif verdict is None:
            minimal = False
    return tuple(problem.relations[r] for r in sorted(active)), minimal
