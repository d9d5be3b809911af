"""Bonmin's B-BB through CasADi.

Settings measured on these problems (docs/refinement.md): B-BB (B-Hyb returned "success" far above the
optimum, B-OA overruns its time limit from 20 parts), Ipopt's ``compl_inf_tol`` at 1e-12 (the default
leaves objectives up to 4e-7 above the optimum), dependent equalities dropped before the solve, and all
output silenced at the file-descriptor level.
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np

from .._child import run_in_child
from .._silence import silenced
from ..formulation import decode_branches
from ..problem import RefinementProblem
from ..qp import reduce_equalities
from ..result import BackendOutcome, Status
from .base import SolverBackend, register_backend

OBJECTIVE_SCALE = 1e4


@cache
def _has_bonmin() -> bool:
    import casadi

    with silenced():
        return bool(casadi.has_nlpsol("bonmin"))


STATUS = {"SUCCESS": Status.OPTIMAL, "INFEASIBLE": Status.INFEASIBLE, "LIMIT_EXCEEDED": Status.TIME_LIMIT,
          "USER_INTERRUPT": Status.TIME_LIMIT, "CONTINUOUS_UNBOUNDED": Status.ERROR, "MINLP_ERROR": Status.ERROR}
"""Bonmin's TMINLP status (CasADi's ``return_status``) -> ours (one table; anything else is ``error``). A
stop on ``bonmin.time_limit`` is LIMIT_EXCEEDED."""


@register_backend("bonmin")
class BonminBackend(SolverBackend):
    requires, extra = ("casadi",), "bonmin"
    description = "Bonmin B-BB through CasADi (the paper-era reference MINLP solver)"

    @classmethod
    def is_available(cls) -> bool:
        return super().is_available() and _has_bonmin()

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        """Bonmin in a forked child process, stopped at 1.2x `time_limit` + 0.3 s if it has not returned."""
        start = time.perf_counter()
        grace = 1.2 * time_limit + 0.3
        got = run_in_child(lambda send: self._solve_here(problem, time_limit, options), kill_at=start + grace)
        if got.kind == "ok":
            return got.value
        if got.kind == "killed":
            return BackendOutcome(Status.TIME_LIMIT, native="stopped", solve_time=time.perf_counter() - start,
                                  message=f"Bonmin did not return at its {time_limit:.3g} s limit; its process was "
                                          f"stopped after {grace:.1f} s (no solution)")
        text = got.value if got.kind == "error" else f"Bonmin's process {got.value}"
        return BackendOutcome(Status.ERROR, native="error", message=f"Bonmin failed: {str(text)[-160:]}",
                              solve_time=time.perf_counter() - start)

    def _solve_here(self, problem: RefinementProblem, time_limit: float, options) -> BackendOutcome:
        import casadi as ca

        from ..formulation import bounds_all, mixed_integer_rows

        start = time.perf_counter()
        A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
        keep, consistent = reduce_equalities(A_eq, b_eq)
        if not consistent:
            return BackendOutcome(Status.INFEASIBLE, nodes=0, native="equalities inconsistent",
                                  solve_time=time.perf_counter() - start)
        A_eq, b_eq = A_eq[keep], b_eq[keep]
        n_all, n = problem.n_variables, problem.n_continuous
        x = ca.SX.sym("x", n_all)
        w = ca.DM(problem.weights * OBJECTIVE_SCALE)
        diff = x[:n] - ca.DM(problem.x0)
        f = ca.sum1(w * diff * diff)
        g = ca.vertcat(ca.mtimes(ca.DM(A_eq.tocsc()), x), ca.mtimes(ca.DM(A_ub.tocsc()), x))
        lbg = np.concatenate([b_eq, -np.inf * np.ones(A_ub.shape[0])])
        ubg = np.concatenate([b_eq, b_ub])
        lbx, ubx = bounds_all(problem)
        opts = {"discrete": problem.integer.tolist(), "print_time": False,
                "bonmin.algorithm": "B-BB", "bonmin.time_limit": float(time_limit),
                "bonmin.print_level": 0, "bonmin.bb_log_level": 0, "bonmin.nlp_log_level": 0,
                "bonmin.fp_log_level": 0, "bonmin.lp_log_level": 0, "bonmin.milp_log_level": 0,
                "bonmin.oa_log_level": 0, "bonmin.sb": "yes", "bonmin.compl_inf_tol": 1e-12,
                "bonmin.tol": 1e-10}  # Ipopt's options go through the same "bonmin." dictionary
        opts.update(dict(options or {}))
        x_start = np.concatenate([problem.x0, np.zeros(problem.n_binary)])
        with silenced():
            solver = ca.nlpsol("refine", "bonmin", {"x": x, "f": f, "g": g}, opts)
            try:
                sol = solver(x0=x_start, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            except RuntimeError as err:  # "Uncaught error in Bonmin" on numerically hard problems
                return BackendOutcome(Status.ERROR, native="error", message=f"Bonmin failed: {str(err)[-120:]}",
                                      solve_time=time.perf_counter() - start)
            stats = solver.stats()
            v = np.array(sol["x"]).ravel()
            objective = float(sol["f"]) / OBJECTIVE_SCALE
            del solver, sol  # Bonmin's message handlers write when destroyed: keep that inside the silence
        native = str(stats.get("return_status", ""))
        status = STATUS.get(native, Status.ERROR)
        has_point = status in (Status.OPTIMAL, Status.TIME_LIMIT) and np.all(np.isfinite(v))
        branches = decode_branches(problem, v) if has_point else None
        return BackendOutcome(status, v=v[:n] if has_point else None, objective=objective if has_point else np.inf,
                              bound=objective if status is Status.OPTIMAL else -np.inf, nodes=None,
                              branches=branches, native=native, solve_time=time.perf_counter() - start)
