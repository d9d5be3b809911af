"""The formulation core that every backend, the polishing, the conflict search and the export share.

- :func:`mixed_integer_rows` and :func:`bounds_all`: the MIQP over all variables ``[v, delta]`` (big-M
  containment rows and the one-branch-per-edge rows) as sparse arrays;
- :func:`node_qp`: the problem's convex node-QP solver (``ExactQP`` or ``SparseQP``, see
  :mod:`sdm_core.refine.qp`), built once per problem and held here, not on the (immutable) problem;
- :func:`decode_branches`: the containment branch of every edge from a solver's binary values.

Backends only translate these arrays to and from their solver.
"""

from __future__ import annotations

import weakref

import numpy as np
import scipy.sparse as sp

from .problem import RefinementProblem
from .qp import DENSE_MAX_VARIABLES, ExactQP, SparseQP

__all__ = ["node_qp", "mixed_integer_rows", "bounds_all", "decode_branches"]

_NODE_QPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # problem -> its node-QP solver


def node_qp(problem: RefinementProblem) -> ExactQP | SparseQP:
    """The problem's node-QP solver, built once per problem: :class:`ExactQP` (dense, eliminated
    equalities, active sets) up to DENSE_MAX_VARIABLES continuous variables, :class:`SparseQP` (PIQP in
    the original sparse variables) above. Its factorization is shared by problems of one structure."""
    qp = _NODE_QPS.get(problem)
    if qp is None:
        kind = ExactQP if problem.n_continuous <= DENSE_MAX_VARIABLES else SparseQP
        qp = _NODE_QPS[problem] = kind(problem)
    return qp


def decode_branches(problem: RefinementProblem, delta) -> np.ndarray | None:
    """(E,) int: branch 0 where ``delta_1`` is 0 (supporter inside), else 1, from a solver's binaries
    (``2E`` values, or all ``n_variables`` values); None without containment edges."""
    if not problem.n_edges:
        return None
    delta = np.asarray(delta, dtype=float)
    if delta.shape[0] == problem.n_variables:
        delta = delta[problem.n_continuous:]
    pairs = np.round(delta).reshape(-1, 2)
    return np.where(pairs[:, 0] < 0.5, 0, 1).astype(np.int64)


def mixed_integer_rows(problem: RefinementProblem, *, relations=None):
    """Rows over all variables ``[v, delta]``: (A_eq, b_eq, A_ub, b_ub) as sparse arrays.

    The containment rows become ``A_cont v - big_m * delta <= 0`` and ``delta_1 + delta_2 <= 1``.
    With `relations` (a set of relation indices) only rows of those relations are kept (the deletion
    filter of the conflict search uses this).
    """
    n, E = problem.n_continuous, problem.n_edges
    keep_eq = np.ones(problem.A_eq.shape[0], bool) if relations is None else np.isin(problem.eq_relation, list(relations))
    keep_ub = np.ones(problem.A_ub.shape[0], bool) if relations is None else np.isin(problem.ub_relation, list(relations))
    keep_edge = np.ones(E, bool) if relations is None else np.isin(problem.cont_relation, list(relations))
    A_eq = sp.hstack([problem.A_eq[keep_eq], sp.csr_array((int(keep_eq.sum()), 2 * E))], format="csr")
    b_eq = problem.b_eq[keep_eq]
    blocks, rhs = [sp.hstack([problem.A_ub[keep_ub], sp.csr_array((int(keep_ub.sum()), 2 * E))])], [problem.b_ub[keep_ub]]
    edges = np.flatnonzero(keep_edge)
    if len(edges):
        rows = np.concatenate([np.arange(8 * e, 8 * e + 8) for e in edges])
        cols = np.concatenate([[2 * e] * 4 + [2 * e + 1] * 4 for e in edges])
        M = sp.csr_array((-problem.big_m[rows], (np.arange(len(rows)), cols)), shape=(len(rows), 2 * E))
        blocks.append(sp.hstack([problem.A_cont[rows], M]))
        rhs.append(np.zeros(len(rows)))
        pick = sp.csr_array((np.ones(2 * len(edges)), (np.repeat(np.arange(len(edges)), 2),
                             np.concatenate([[n + 2 * e, n + 2 * e + 1] for e in edges]))),
                            shape=(len(edges), n + 2 * E))
        blocks.append(pick)
        rhs.append(np.ones(len(edges)))
    A_ub = sp.vstack(blocks, format="csr") if blocks else sp.csr_array((0, n + 2 * E))
    return A_eq, b_eq, A_ub, np.concatenate(rhs)


def bounds_all(problem: RefinementProblem) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds over ``[v, delta]``."""
    E = problem.n_edges
    return np.concatenate([problem.lb, np.zeros(2 * E)]), np.concatenate([problem.ub, np.ones(2 * E)])
