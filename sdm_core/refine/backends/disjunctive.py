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

from ..formulation import node_qp
from ..problem import RefinementProblem
from ..result import BackendOutcome, Status
from ..tolerances import TOL
from .base import SolverBackend, register_backend

_FEAS = TOL.feasibility
_REL = TOL.prune


def _improves(bound: float, best: float, rel: float = _REL) -> bool:
    """Whether a node with lower bound `bound` may still beat the incumbent `best` (inf: none yet)."""
    return best == np.inf or bound < best - rel * abs(best) - 1e-15


@register_backend("disjunctive")
class DisjunctiveBackend(SolverBackend):
    requires = ("quadprog", "daqp")
    description = "branch and bound over the containment disjunctions, exact QPs (DAQP, quadprog) at the nodes"

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        start = time.perf_counter()
        options = dict(options or {})
        strong = int(options.get("strong_candidates", STRONG_CANDIDATES))
        qp = node_qp(problem)
        n_edges = problem.n_edges
        root_branches = np.full(n_edges, -1, dtype=np.int64)
        root = qp.solve(root_branches)
        counter = [1]
        if not root.feasible and root.resolved:
            return BackendOutcome(Status.INFEASIBLE, nodes=1, native="root relaxation infeasible",
                                  solve_time=time.perf_counter() - start)
        best, best_v, best_branches = np.inf, None, None
        if root.feasible and n_edges and time.perf_counter() - start <= time_limit:  # a first incumbent: every edge on the branch its root violation favours
            rounded = np.argmin(problem.containment_violation(root.v), axis=1).astype(np.int64)
            first = qp.solve(rounded, start=root)
            counter[0] += 1
            if first.feasible:
                best, best_v, best_branches = first.objective, first.v, rounded
        # a node: (bound, branches, solution); solution None for an unresolved QP (its parent's point kept)
        stack = [(root.objective if root.resolved else 0.0, root_branches, root if root.resolved else None,
                  problem.x0)]
        unresolved = []  # bounds of unresolved leaves: never pruned as infeasible, never claimed optimal
        history = np.zeros((n_edges, 3))  # per edge: summed bound gains of child 0 and child 1, times measured
        while stack:
            if time.perf_counter() - start > time_limit:
                open_bound = min([b for b, *_ in stack] + unresolved)
                return BackendOutcome(Status.TIME_LIMIT, v=best_v, objective=best, bound=min(best, open_bound),
                                      nodes=counter[0], branches=best_branches, native="time limit",
                                      solve_time=time.perf_counter() - start)
            bound, branches, sol, parent_v = stack.pop()
            while True:  # strong branching may fix edges of this node; it then continues from the fixed node
                if not _improves(bound, best, qp.prune_tolerance):
                    break
                if time.perf_counter() - start > time_limit:
                    stack.append((bound, branches, sol, parent_v))  # still open: its bound counts
                    break
                point = sol.v if sol is not None else parent_v
                viol = problem.containment_violation(point)
                edge = viol.min(axis=1) if n_edges else np.zeros(0)
                edge[branches >= 0] = -np.inf
                if sol is not None and (n_edges == 0 or edge.max() <= _FEAS):
                    best, best_v = bound, sol.v
                    best_branches = (np.where(branches >= 0, branches, np.argmin(viol, axis=1)) if n_edges
                                     else branches)
                    break
                if sol is None and (n_edges == 0 or np.all(branches >= 0)):
                    unresolved.append(bound)
                    break
                step = _branch(qp, bound, branches, sol, point, edge, best, strong if sol is not None else 1,
                               counter, history)
                if step[0] == "fixed":  # one child left: it becomes this node
                    _, bound, branches, sol, parent_v = step
                    continue
                stack.extend(step[1])
                break
        elapsed = time.perf_counter() - start
        nodes = counter[0]
        open_bound = min(unresolved, default=np.inf)
        if best_v is None:
            if unresolved:
                return BackendOutcome(Status.ERROR, nodes=nodes, bound=open_bound, solve_time=elapsed,
                                      native="unresolved nodes", message=_unresolved_text(len(unresolved), qp))
            return BackendOutcome(Status.INFEASIBLE, nodes=nodes, native="every branch infeasible",
                                  solve_time=elapsed)
        if _improves(open_bound, best, qp.prune_tolerance):  # an unsolved node might still hold a better point
            return BackendOutcome(Status.TIME_LIMIT, v=best_v, objective=best, bound=open_bound, nodes=nodes,
                                  branches=best_branches, native="unresolved nodes", solve_time=elapsed,
                                  message=_unresolved_text(len(unresolved), qp))
        return BackendOutcome(Status.OPTIMAL, v=best_v, objective=best, bound=best, nodes=nodes,
                              branches=best_branches, native="tree exhausted", solve_time=elapsed, polished=True)


STRONG_CANDIDATES = 8
"""Violated edges whose two children are solved before one is branched on (strong branching)."""
LOOKAHEAD = 1
"""Strong branching stops at the first candidate that does not beat the best one so far."""


def _branch(qp, bound, branches, sol, point, edge, best, candidates, counter, history):
    """Children of a node: ("split", [children...]) to push, or ("fixed", bound, branches, sol, point) when
    one child is left (the other infeasible or no better than the incumbent): it replaces the node.

    Reliability branching: of the `candidates` most violated undecided edges, those never measured are
    strong-branched (both children solved); an edge with one child infeasible or pruned fixes the other at
    once (no node is spent on it). Measured edges are scored by their average bound gains (pseudo-costs).
    The edge whose weaker child gains most is branched on (ties: the product of the gains).
    """
    order = np.argsort(-edge, kind="stable")
    order = [int(e) for e in order[:candidates] if edge[e] > _FEAS]
    if not order:  # an unresolved node: its point satisfies the edges yet its QP is unsolved
        order = [int(np.flatnonzero(branches < 0)[0])]
    start = sol
    best_score, best_edge, best_children = None, None, None

    def children_of(e):
        out = []
        for b in (0, 1):
            child = branches.copy()
            child[e] = b
            got = qp.solve(child, start=start)
            counter[0] += 1
            if got.feasible and _improves(got.objective, best, qp.prune_tolerance):
                out.append((got.objective, child, got, got.v))
            elif not got.resolved and _improves(bound, best, qp.prune_tolerance):
                out.append((bound, child, None, point))
        if len(out) == 2:
            history[e] += (out[0][0] - bound, out[1][0] - bound, 1.0)
        return out

    stale = 0  # candidates in a row that did not improve the best score (lookahead)
    for e in order:
        if stale >= LOOKAHEAD:
            break
        if history[e, 2] >= 1 and len(order) > 1:
            gains = history[e, :2] / history[e, 2]
            children = None
        else:
            children = children_of(e)
            if len(children) < 2:
                return ("fixed", *children[0]) if children else ("split", [])
            gains = np.array([children[0][0] - bound, children[1][0] - bound])
        lo, hi = sorted(gains)
        score = (lo, (lo + 1e-12) * (hi + 1e-12))
        if best_score is None or score > best_score:
            best_score, best_edge, best_children = score, e, children
            stale = 0
        else:
            stale += 1
    if best_children is None:  # the best edge was scored by its history: its children are solved now
        best_children = children_of(best_edge)
        if len(best_children) < 2:
            return ("fixed", *best_children[0]) if best_children else ("split", [])
    best_children.sort(key=lambda item: -item[0])  # the better child is popped first
    return "split", best_children


def _unresolved_text(count: int, qp) -> str:
    return (f"not certified: {count} node QP(s) are feasible (by an LP) but quadprog, DAQP and HiGHS returned no "
            f"optimum ({qp.unresolved} unresolved QP solves in all); the bound keeps their parents' values")
