"""A minimal set of conflicting relations of an infeasible problem (deletion filter).

Start from all relations (infeasible together); drop each in turn and keep it dropped when the rest stays
infeasible. What remains is irreducible: removing any member makes the others feasible. Each test is a
MILP feasibility check with no objective (HiGHS through ``scipy.optimize.milp``).
"""

from __future__ import annotations

import numpy as np

from .backends._silence import silenced
from .backends.common import bounds_all, mixed_integer_rows
from .problem import RefinementProblem, Relation

__all__ = ["find_conflict", "is_feasible"]


def is_feasible(problem: RefinementProblem, relations: set[int], *, time_limit: float = 10.0) -> bool:
    """Whether the constraints of the given relations (plus the variable bounds) can hold together."""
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
    return result.status == 0


def find_conflict(problem: RefinementProblem, *, time_limit: float = 30.0) -> tuple[Relation, ...]:
    """A minimal infeasible subset of `problem.relations` (empty if the problem is feasible)."""
    active = set(range(len(problem.relations)))
    if is_feasible(problem, active, time_limit=time_limit):
        return ()
    for r in sorted(active):
        trial = active - {r}
        if not is_feasible(problem, trial, time_limit=time_limit):
            active = trial
    return tuple(problem.relations[r] for r in sorted(active))
