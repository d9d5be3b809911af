"""Gurobi (gurobipy), optional: the MIQP handed over as matrices; never required."""

from __future__ import annotations

import time

import numpy as np

from .._silence import silenced
from ..problem import RefinementProblem
from ..result import BackendOutcome, Status
from .base import SolverBackend, register_backend

_STATUS = {2: Status.OPTIMAL, 3: Status.INFEASIBLE, 9: Status.TIME_LIMIT}  # GRB.OPTIMAL, INFEASIBLE, TIME_LIMIT


@register_backend("gurobi")
class GurobiBackend(SolverBackend):
    requires = ("gurobipy",)
    extra = "gurobi"
    description = "Gurobi through gurobipy (optional, licensed)"

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:  # pragma: no cover - needs gurobipy
        import gurobipy as gp
        import scipy.sparse as sp

        from ..formulation import bounds_all, decode_branches, mixed_integer_rows

        start = time.perf_counter()
        A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
        lb, ub = bounds_all(problem)
        with silenced():
            env = gp.Env(empty=True)
            env.setParam("OutputFlag", 0)
            env.start()
            model = gp.Model(env=env)
            model.Params.TimeLimit = float(time_limit)
            x = model.addMVar(problem.n_variables, lb=lb, ub=ub,
                              vtype=np.where(problem.integer, "B", "C").tolist())
            if A_eq.shape[0]:
                model.addMConstr(A_eq, x, "=", b_eq)
            if A_ub.shape[0]:
                model.addMConstr(A_ub, x, "<", b_ub)
            n = problem.n_continuous
            Q = sp.diags_array(np.concatenate([problem.weights, np.zeros(problem.n_binary)]), format="csr")
            c = np.concatenate([-2.0 * problem.weights * problem.x0, np.zeros(problem.n_binary)])
            model.setMObjective(Q, c, float(np.sum(problem.weights * problem.x0**2)), sense=gp.GRB.MINIMIZE)
            for key, value in dict(options or {}).items():
                model.setParam(key, value)
            model.optimize()
            status = _STATUS.get(model.Status, Status.ERROR)
            has = model.SolCount > 0
            v = np.array(x.X) if has else None
            objective = float(model.ObjVal) if has else np.inf
            bound = float(model.ObjBound) if status is not Status.INFEASIBLE else np.inf
            nodes = int(model.NodeCount)
        branches = decode_branches(problem, v) if v is not None else None
        return BackendOutcome(status, v=None if v is None else v[:n], objective=objective, bound=bound, nodes=nodes,
                              branches=branches, native=str(model.Status), solve_time=time.perf_counter() - start)
