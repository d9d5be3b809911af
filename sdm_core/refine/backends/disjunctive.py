"""Branch and bound over the containment disjunctions with exact convex QPs at the nodes.

Each node is the convex QP with the undecided disjunctions dropped (a valid lower bound) and the decided
ones enforced; the most violated undecided edge is branched on, depth first, children in order of their
bound, with the incumbent pruning. The equalities are eliminated once (null-space basis) and every node
QP is solved exactly by a dual active-set method with the Cholesky factor reused across nodes
(:mod:`sdm_core.refine.qp`). The problem's structure (few edges, most satisfied by the relaxation)
keeps trees tiny.
"""

from __future__ import annotations

import time

import numpy as np

from ..problem import RefinementProblem
from ..result import BackendOutcome, Status
from .base import SolverBackend, register_backend
from .common import exact_qp

_FEAS = 1e-9
_REL = 1e-10


def _improves(bound: float, best: float) -> bool:
    """Whether a node with lower bound `bound` may still beat the incumbent `best` (inf: none yet)."""
    return best == np.inf or bound < best - _REL * abs(best) - 1e-15


@register_backend("disjunctive")
class DisjunctiveBackend(SolverBackend):
    requires = ("quadprog",)
    description = "branch and bound over the containment disjunctions, exact QPs (quadprog) at the nodes"

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        start = time.perf_counter()
        qp = exact_qp(problem)
        n_edges = problem.n_edges
        root_branches = np.full(n_edges, -1, dtype=np.int64)
        root = qp.solve(root_branches)
        nodes = 1
        if not root.feasible:
            return BackendOutcome(Status.INFEASIBLE, nodes=nodes, native="root relaxation infeasible",
                                  solve_time=time.perf_counter() - start)
        best, best_v, best_branches = np.inf, None, None
        stack = [(root, root_branches)]
        while stack:
            if time.perf_counter() - start > time_limit:
                open_bound = min(node.objective for node, _ in stack)
                status = Status.TIME_LIMIT
                return BackendOutcome(status, v=best_v, objective=best, bound=min(best, open_bound), nodes=nodes,
                                      branches=best_branches, native="time limit",
                                      solve_time=time.perf_counter() - start)
            node, branches = stack.pop()
            if not _improves(node.objective, best):
                continue
            viol = problem.containment_violation(node.v)
            edge = viol.min(axis=1) if n_edges else np.zeros(0)
            edge[branches >= 0] = -np.inf
            if n_edges == 0 or edge.max() <= _FEAS:
                best, best_v = node.objective, node.v
                best_branches = np.where(branches >= 0, branches, np.argmin(viol, axis=1)) if n_edges else branches
                continue
            e = int(np.argmax(edge))
            children = []
            for b in (0, 1):
                child = branches.copy()
                child[e] = b
                sol = qp.solve(child)
                nodes += 1
                if sol.feasible and _improves(sol.objective, best):
                    children.append((sol, child))
            children.sort(key=lambda item: -item[0].objective)  # the better child is popped first
            stack.extend(children)
        elapsed = time.perf_counter() - start
        if best_v is None:
            return BackendOutcome(Status.INFEASIBLE, nodes=nodes, native="every branch infeasible",
                                  solve_time=elapsed)
        return BackendOutcome(Status.OPTIMAL, v=best_v, objective=best, bound=best, nodes=nodes,
                              branches=best_branches, native="tree exhausted", solve_time=elapsed)
