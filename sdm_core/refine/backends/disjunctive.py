"""Branch and bound over the containment disjunctions with exact convex QPs at the nodes.

Each node is the convex QP with the undecided disjunctions dropped (a valid lower bound) and the decided
ones enforced; the most violated undecided edge is branched on, depth first, children in order of their
bound, with the incumbent pruning. A node whose QP no solver resolves (see :mod:`sdm_core.refine.qp`)
keeps its parent's bound and is branched further; one left at a leaf makes the result uncertified
(``time_limit`` with the gap) rather than wrongly optimal. The equalities are eliminated once (null-space basis) and every node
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
        if not root.feasible and root.resolved:
            return BackendOutcome(Status.INFEASIBLE, nodes=nodes, native="root relaxation infeasible",
                                  solve_time=time.perf_counter() - start)
        best, best_v, best_branches = np.inf, None, None
        # a node: (bound, branches, v); v is None for an unresolved QP (its parent's bound and point kept)
        stack = [(root.objective if root.resolved else 0.0, root_branches, root.v if root.resolved else None,
                  problem.x0)]
        unresolved = []  # bounds of unresolved leaves: never pruned as infeasible, never claimed optimal
        while stack:
            if time.perf_counter() - start > time_limit:
                open_bound = min([b for b, *_ in stack] + unresolved)
                return BackendOutcome(Status.TIME_LIMIT, v=best_v, objective=best, bound=min(best, open_bound),
                                      nodes=nodes, branches=best_branches, native="time limit",
                                      solve_time=time.perf_counter() - start)
            bound, branches, v, parent_v = stack.pop()
            if not _improves(bound, best):
                continue
            point = v if v is not None else parent_v
            viol = problem.containment_violation(point)
            edge = viol.min(axis=1) if n_edges else np.zeros(0)
            edge[branches >= 0] = -np.inf
            if v is not None and (n_edges == 0 or edge.max() <= _FEAS):
                best, best_v = bound, v
                best_branches = np.where(branches >= 0, branches, np.argmin(viol, axis=1)) if n_edges else branches
                continue
            if v is None and (n_edges == 0 or np.all(branches >= 0)):
                unresolved.append(bound)
                continue
            e = int(np.argmax(edge))
            children = []
            for b in (0, 1):
                child = branches.copy()
                child[e] = b
                sol = qp.solve(child)
                nodes += 1
                if sol.feasible and _improves(sol.objective, best):
                    children.append((sol.objective, child, sol.v, sol.v))
                elif not sol.resolved and _improves(bound, best):
                    children.append((bound, child, None, point))
            children.sort(key=lambda item: -item[0])  # the better child is popped first
            stack.extend(children)
        elapsed = time.perf_counter() - start
        open_bound = min(unresolved, default=np.inf)
        if best_v is None:
            if unresolved:
                return BackendOutcome(Status.ERROR, nodes=nodes, bound=open_bound, solve_time=elapsed,
                                      native="unresolved nodes", message=_unresolved_text(len(unresolved), qp))
            return BackendOutcome(Status.INFEASIBLE, nodes=nodes, native="every branch infeasible",
                                  solve_time=elapsed)
        if _improves(open_bound, best):  # an unsolved node might still hold a better point
            return BackendOutcome(Status.TIME_LIMIT, v=best_v, objective=best, bound=open_bound, nodes=nodes,
                                  branches=best_branches, native="unresolved nodes", solve_time=elapsed,
                                  message=_unresolved_text(len(unresolved), qp))
        return BackendOutcome(Status.OPTIMAL, v=best_v, objective=best, bound=best, nodes=nodes,
                              branches=best_branches, native="tree exhausted", solve_time=elapsed)


def _unresolved_text(count: int, qp) -> str:
    return (f"not certified: {count} node QP(s) are feasible (by an LP) but quadprog, DAQP and HiGHS returned no "
            f"optimum ({qp.unresolved} unresolved QP solves in all); the bound keeps their parents' values")
