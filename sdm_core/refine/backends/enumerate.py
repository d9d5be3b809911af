"""Every containment assignment (2^E), one exact convex QP each: the ground truth for tests."""

from __future__ import annotations

import itertools
import time

import numpy as np

from ...exceptions import BackendCapabilityError
from ..formulation import node_qp
from ..problem import RefinementProblem
from ..result import BackendOutcome, Status
from .base import SolverBackend, register_backend

MAX_EDGES = 16


@register_backend("enumerate")
class EnumerateBackend(SolverBackend):
    requires = ("quadprog",)
    description = f"all 2^E containment assignments, one exact QP each (refuses E > {MAX_EDGES})"

    @classmethod
    def can_solve(cls, problem: RefinementProblem) -> str | None:
        if problem.n_edges > MAX_EDGES:
            return (f"backend 'enumerate' refuses {problem.n_edges} containment edges (2^{problem.n_edges} QPs); "
                    f"it handles at most {MAX_EDGES}. Use 'disjunctive' or 'scip'")
        return super().can_solve(problem)

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        reason = self.can_solve(problem)
        if reason is not None:  # called directly, not through get_backend
            raise BackendCapabilityError(reason)
        start = time.perf_counter()
        qp = node_qp(problem)
        relaxation = qp.solve(np.full(problem.n_edges, -1, dtype=np.int64))  # a valid bound if stopped early
        if not relaxation.feasible:
            return BackendOutcome(Status.INFEASIBLE, nodes=1, native="relaxation infeasible",
                                  solve_time=time.perf_counter() - start)
        best, best_v, best_b, count = np.inf, None, None, 1
        for assignment in itertools.product((0, 1), repeat=problem.n_edges):
            if time.perf_counter() - start > time_limit:
                status = Status.TIME_LIMIT
                return BackendOutcome(status, v=best_v, objective=best, bound=relaxation.objective,
                                      nodes=count, branches=best_b, native="time limit",
                                      solve_time=time.perf_counter() - start)
            branches = np.array(assignment, dtype=np.int64)
            sol = qp.solve(branches)
            count += 1
            if sol.feasible and sol.objective < best:
                best, best_v, best_b = sol.objective, sol.v, branches
        elapsed = time.perf_counter() - start
        if best_v is None:
            return BackendOutcome(Status.INFEASIBLE, nodes=count, native="every assignment infeasible",
                                  solve_time=elapsed)
        return BackendOutcome(Status.OPTIMAL, v=best_v, objective=best, bound=best, nodes=count, branches=best_b,
                              native="enumerated", solve_time=elapsed)
