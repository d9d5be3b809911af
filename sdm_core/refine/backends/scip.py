"""SCIP (pyscipopt): the MIQP with the quadratic objective in one epigraph constraint.

Measured on these problems (docs/refinement.md): ``limits/gap 0`` does not terminate, and default tolerances
can accept a point 1e-3 above the optimum, so the objective is scaled (x 1e4, i.e. divided by
``D^2 * 1e-4``), ``numerics/feastol`` is 1e-9, the relative gap 1e-6 and the absolute gap 1e-3 in scaled
units, 1e-7 D^2 (measured here: with a fixed seat SCIP's bound stalled at a 3e-4 relative gap for 60 s, 500k
nodes). A stop on the gap limit counts as optimal only when the bound is within 1e-7 D^2 of the best point;
otherwise the status is ``time_limit`` (not certified). A relative gap of 1e-4 was tried and let a point
6e-5 above the optimum through as "optimal" on a random 5-part layout. The result is then polished (exact
QP on SCIP's branches) by `refine`. SCIP's "error in LP solver" on
numerically hard nodes becomes the status ``error``, never an exception.
"""

from __future__ import annotations

import time

import numpy as np

from ..problem import RefinementProblem
from ..qp import reduce_equalities
from ..result import BackendOutcome, Status
from ._silence import silenced
from .base import SolverBackend, register_backend

_STATUS = {"optimal": Status.OPTIMAL, "gaplimit": Status.OPTIMAL, "infeasible": Status.INFEASIBLE,
           "timelimit": Status.TIME_LIMIT, "inforunbd": Status.INFEASIBLE}
OBJECTIVE_SCALE = 1e4  # normalized objective * 1e4 = objective / (D^2 * 1e-4)
#: a gap-limit stop counts as optimal only when the bound is this close (normalized units, 1e-7 D^2)
_CERTIFIED_GAP = 1e-7


def _rows(model, A, b, x, sense):
    from pyscipopt import quicksum

    A = A.tocsr()
    for r in range(A.shape[0]):
        lo, hi = A.indptr[r], A.indptr[r + 1]
        expr = quicksum(float(val) * x[int(col)] for col, val in zip(A.indices[lo:hi], A.data[lo:hi]))
        if sense == "==":
            model.addCons(expr == float(b[r]))
        else:
            model.addCons(expr <= float(b[r]))


@register_backend("scip")
class ScipBackend(SolverBackend):
    requires, extra = ("pyscipopt",), "scip"
    description = "SCIP through pyscipopt; quadratic objective as one epigraph constraint"

    def build_model(self, problem: RefinementProblem):
        """The pyscipopt Model of `problem` and its variables; (None, None) when its equalities contradict."""
        import pyscipopt
        from pyscipopt import quicksum

        from .common import bounds_all, mixed_integer_rows

        model = pyscipopt.Model("sdm_refine")
        model.hideOutput()
        lb, ub = bounds_all(problem)
        integer = problem.integer
        x = [model.addVar(name=f"x{k}", lb=float(lb[k]), ub=float(ub[k]), vtype="B" if integer[k] else "C")
             for k in range(problem.n_variables)]
        A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
        keep, consistent = reduce_equalities(A_eq.toarray(), b_eq)
        if not consistent:
            return None, None
        _rows(model, A_eq[keep], b_eq[keep], x, "==")
        _rows(model, A_ub, b_ub, x, "<=")
        t = model.addVar(name="objective", lb=0.0, ub=None)
        w, x0 = problem.weights * OBJECTIVE_SCALE, problem.x0
        model.addCons(quicksum(float(w[k]) * (x[k] - float(x0[k])) * (x[k] - float(x0[k]))
                               for k in range(problem.n_continuous)) <= t)
        model.setObjective(t, "minimize")
        return model, x

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        start = time.perf_counter()
        with silenced():
            model, x = self.build_model(problem)
        if model is None:
            return BackendOutcome(Status.INFEASIBLE, nodes=0, native="equalities inconsistent",
                                  solve_time=time.perf_counter() - start)
        with silenced():
            model.setParam("limits/time", float(time_limit))
            model.setParam("numerics/feastol", 1e-9)
            model.setParam("limits/gap", 1e-6)
            # an absolute gap of 1e-3 in scaled units is 1e-7 D^2 in the user units; SCIP's bound stalls at
            # a ~3e-4 relative gap on some layouts (the outer approximation of the epigraph): time_limit
            model.setParam("limits/absgap", 1e-3)
            model.setParam("display/verblevel", 0)
            for key, value in dict(options or {}).items():
                model.setParam(key, value)
            try:
                model.optimize()
            except Exception as err:  # SCIP raises a bare Exception on LP numerical trouble
                return BackendOutcome(Status.ERROR, native="error", message=f"SCIP failed: {err}",
                                      solve_time=time.perf_counter() - start)
            native = model.getStatus()
            n_sols = model.getNSols()
            v = np.array([model.getVal(var) for var in x]) if n_sols else None
            primal = model.getPrimalbound() / OBJECTIVE_SCALE if n_sols else np.inf
            dual = model.getDualbound() / OBJECTIVE_SCALE
            nodes = int(model.getNNodes())
        status = _STATUS.get(native, Status.ERROR)
        message = ""
        if native == "gaplimit" and primal - dual > _CERTIFIED_GAP:
            # stopped on the relative gap with the bound short of the optimum: not a proof of optimality
            status = Status.TIME_LIMIT
            message = (f"SCIP stopped at its gap limit with a lower bound {primal - dual:.3g} (normalized units) "
                       "below its best point, which is therefore not certified optimal; use backend='disjunctive' "
                       "for an exact answer")
        branches = None
        if v is not None and problem.n_edges:
            delta = np.round(v[problem.n_continuous:]).reshape(-1, 2)
            branches = np.where(delta[:, 0] < 0.5, 0, 1).astype(np.int64)
        return BackendOutcome(status, v=None if v is None else v[: problem.n_continuous], objective=primal,
                              bound=dual, nodes=nodes, branches=branches, native=native, message=message,
                              solve_time=time.perf_counter() - start)
