"""The SCIP model of a refinement problem (pyscipopt), built from the core's arrays: what the `scip`
backend solves and what :mod:`sdm_core.refine.export` writes as .lp / .mps.

``separable=True`` (the backend): one ``t_k >= w_k (x_k - x0_k)^2`` per weighted continuous variable and the
objective ``sum t_k``; ``separable=False`` (the export): one epigraph variable ``objective`` bounding the
whole sum. Both scaled by OBJECTIVE_SCALE (x 1e4: normalized objective x 1e4 = objective / (D^2 1e-4)).
The arrays are prepared by :func:`model_data` (all linear algebra here, none where the model is built:
the backend builds it in a forked child).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .formulation import bounds_all, mixed_integer_rows, node_qp
from .problem import RefinementProblem
from .qp import reduce_equalities

__all__ = ["OBJECTIVE_SCALE", "ModelData", "model_data", "build"]

OBJECTIVE_SCALE = 1e4


@dataclass(frozen=True, eq=False)
class ModelData:
    """What the model is built from: numpy arrays only (the child does no linear algebra).

    ``x`` is ``[v, delta]``; ``weights`` and ``x0`` cover the continuous part, ``weights`` already
    scaled; ``start`` is a complete start point ``(n_variables,) float`` or None.
    """

    lb: np.ndarray
    ub: np.ndarray
    integer: np.ndarray
    A_eq: sp.csr_array
    b_eq: np.ndarray
    A_ub: sp.csr_array
    b_ub: np.ndarray
    weights: np.ndarray
    x0: np.ndarray
    start: np.ndarray | None = None


def model_data(problem: RefinementProblem, *, start: bool) -> ModelData | None:
    """The arrays of `problem`'s model; None when its equalities contradict each other."""
    lb, ub = bounds_all(problem)
    A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
    keep, consistent = reduce_equalities(A_eq, b_eq)
    if not consistent:
        return None
    return ModelData(lb, ub, problem.integer, A_eq[keep].tocsr(), b_eq[keep], A_ub.tocsr(), b_ub,
                      problem.weights * OBJECTIVE_SCALE, problem.x0, start_point(problem) if start else None)


def start_point(problem: RefinementProblem) -> np.ndarray | None:
    """``[v, delta]`` of the exact QP on the branches the input violates least; None if that QP fails."""
    x0 = np.clip(problem.x0, problem.lb, problem.ub)
    branches = np.argmin(problem.containment_violation(x0), axis=1).astype(np.int64)
    try:
        got = node_qp(problem).solve(branches)
    except Exception:  # noqa: BLE001 - a start point is optional; SCIP solves without one
        return None
    if not got.feasible or got.v is None:
        return None
    v = np.clip(got.v, problem.lb, problem.ub)
    delta = np.stack([branches != 0, branches != 1], axis=1).astype(float).ravel()  # delta_b = 0 enforces b
    return np.concatenate([v, delta])


def _rows(model, A, b, x, sense):
    from pyscipopt import quicksum

    for r in range(A.shape[0]):
        lo, hi = A.indptr[r], A.indptr[r + 1]
        expr = quicksum(float(val) * x[int(col)] for col, val in zip(A.indices[lo:hi], A.data[lo:hi]))
        if sense == "==":
            model.addCons(expr == float(b[r]))
        else:
            model.addCons(expr <= float(b[r]))


def build(data: ModelData, *, separable: bool):
    """The pyscipopt Model and its variables ``[v, delta]`` (then the epigraph variables)."""
    import pyscipopt
    from pyscipopt import quicksum

    model = pyscipopt.Model("sdm_refine")
    model.hideOutput()
    x = [model.addVar(name=f"x{k}", lb=float(data.lb[k]), ub=float(data.ub[k]),
                      vtype="B" if data.integer[k] else "C") for k in range(len(data.lb))]
    _rows(model, data.A_eq, data.b_eq, x, "==")
    _rows(model, data.A_ub, data.b_ub, x, "<=")
    w, x0 = data.weights, data.x0
    if separable:
        terms = np.flatnonzero(w)
        t = [model.addVar(name=f"t{k}", lb=0.0, ub=None) for k in terms]
        for k, t_k in zip(terms, t):
            model.addCons(float(w[k]) * (x[k] - float(x0[k])) * (x[k] - float(x0[k])) <= t_k)
        model.setObjective(quicksum(t), "minimize")
    else:
        t = [model.addVar(name="objective", lb=0.0, ub=None)]
        model.addCons(quicksum(float(w[k]) * (x[k] - float(x0[k])) * (x[k] - float(x0[k]))
                               for k in range(len(x0))) <= t[0])
        model.setObjective(t[0], "minimize")
    if data.start is not None:
        sol = model.createSol()
        for var, value in zip(x, data.start):
            model.setSolVal(sol, var, float(value))
        v = data.start[: len(x0)]
        if separable:
            for k, t_k in zip(terms, t):
                model.setSolVal(sol, t_k, float(w[k] * (v[k] - x0[k]) ** 2))
        else:
            model.setSolVal(sol, t[0], float(np.sum(w * (v - x0) ** 2)))
        model.addSol(sol)  # checked by SCIP when the problem is transformed (rejected if infeasible)
    return model, x
