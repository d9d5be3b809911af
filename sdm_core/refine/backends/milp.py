"""Outer approximation: a HiGHS MILP master (``scipy.optimize.milp``) with linear cuts of the separable
quadratic objective, and an exact convex QP for each integer assignment the master proposes.

The master has one epigraph variable per continuous variable, ``eta_k >= w_k (v_k - x0_k)^2``, replaced
by tangent cuts. Its optimum is a lower bound; the exact QP of its containment assignment gives a feasible
point and an upper bound; cuts are added at both points and the loop runs until the certified gap is at
most 1e-9 relative. Because a cut at the QP optimum of an assignment makes the master's value for that
assignment at least the QP optimum (first-order optimality), the loop ends after finitely many masters.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .._silence import silenced
from ..formulation import bounds_all, decode_branches, mixed_integer_rows, node_qp
from ..problem import ProblemKind, RefinementProblem
from ..qp import reduce_equalities
from ..result import BackendOutcome, Status
from ..tolerances import TOL
from .base import SolverBackend, register_backend

GAP = TOL.milp_gap
"""Relative gap at which the loop stops certified."""
CONVERGED = TOL.milp_converged
"""Relative gap below which a repeated assignment counts as convergence (the master's MIP tolerances are
1e-7 absolute on an objective scaled to about 100, so its bound is exact only to about 1e-9 relative)."""


MASTER_STATUS = {0: Status.OPTIMAL, 1: Status.TIME_LIMIT, 2: Status.INFEASIBLE, 3: Status.ERROR, 4: Status.ERROR}
"""scipy.optimize.milp's status of a master problem -> ours (one table; anything else is ``error``): 0 solved,
1 iteration or time limit, 2 infeasible, 3 unbounded, 4 other (HiGHS failed). The loop's own verdict
(``optimal`` when the gap closes or the master repeats an assignment) is decided from the bounds."""


@register_backend("milp")
class MilpBackend(SolverBackend):
    requires = ("scipy", "quadprog")
    kinds = frozenset({ProblemKind.QP, ProblemKind.MIQP})
    description = "outer approximation: HiGHS MILP master (scipy.optimize.milp) + exact QP per assignment"

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        from scipy.optimize import Bounds, LinearConstraint, milp

        start = time.perf_counter()
        options = dict(options or {})
        max_rounds = int(options.get("max_rounds", 100))
        qp = node_qp(problem)
        if not qp.consistent:
            return BackendOutcome(Status.INFEASIBLE, nodes=0, native="equalities inconsistent",
                                  solve_time=time.perf_counter() - start)
        n, E = problem.n_continuous, problem.n_edges
        n_all = n + 2 * E
        A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
        keep, _ = reduce_equalities(A_eq, b_eq)
        A_eq, b_eq = A_eq[keep], b_eq[keep]
        w, x0 = problem.weights, problem.x0
        lb, ub = bounds_all(problem)
        relaxation = qp.solve(np.full(E, -1, dtype=np.int64))
        if not relaxation.feasible:
            return BackendOutcome(Status.INFEASIBLE, nodes=1, native="continuous relaxation infeasible",
                                  solve_time=time.perf_counter() - start)
        # objective scaled so that HiGHS's absolute feasibility tolerance (1e-7) is far below the gap target
        S = 1e2 / max(relaxation.objective, 1e-6)
        eta_ub = S * w * np.maximum((problem.ub - x0) ** 2, (problem.lb - x0) ** 2)
        n_ext = n_all + n + 1  # [v, delta, eta (per variable), theta (total)]
        lb_all = np.concatenate([lb, np.zeros(n + 1)])
        ub_all = np.concatenate([ub, eta_ub, [eta_ub.sum()]])
        integrality = np.concatenate([problem.integer.astype(int), np.zeros(n + 1, dtype=int)])
        cost = np.zeros(n_ext)
        cost[-1] = 1.0
        A_eq_all = sp.hstack([A_eq, sp.csr_array((A_eq.shape[0], n + 1))], format="csr")
        A_ub_all = sp.hstack([A_ub, sp.csr_array((A_ub.shape[0], n + 1))], format="csr")
        # theta >= sum(eta)
        total = sp.csr_array(np.concatenate([np.zeros(n_all), np.ones(n), [-1.0]])[None, :])
        cut_rows: list[sp.csr_array] = [total]
        cut_rhs: list[np.ndarray] = [np.zeros(1)]
        eye_eta = sp.eye_array(n, format="csr")

        def add_cuts(a: np.ndarray) -> None:
            """Tangents of each term (eta_k) and of the whole objective (theta) at `a`."""
            slope = S * 2.0 * w * (a - x0)
            rhs = S * w * (a * a - x0 * x0)
            cut_rows.append(sp.hstack([sp.diags_array(slope, format="csr"), sp.csr_array((n, 2 * E)), -eye_eta,
                                       sp.csr_array((n, 1))], format="csr"))
            cut_rhs.append(rhs)
            cut_rows.append(sp.csr_array(np.concatenate([slope, np.zeros(2 * E + n), [-1.0]])[None, :]))
            cut_rhs.append(np.array([rhs.sum()]))

        add_cuts(x0.copy())
        add_cuts(relaxation.v)
        best, best_v, best_b = np.inf, None, None
        lower = relaxation.objective
        rounds = 0
        converged = False
        failure = ""
        seen: set[bytes] = set()
        while rounds < max_rounds:
            remaining = time_limit - (time.perf_counter() - start)
            if remaining <= 0:
                break
            rounds += 1
            constraints = [LinearConstraint(sp.vstack([A_ub_all, *cut_rows], format="csr"), -np.inf,
                                            np.concatenate([b_ub, *cut_rhs]))]
            if A_eq_all.shape[0]:
                constraints.append(LinearConstraint(A_eq_all, b_eq, b_eq))
            with silenced():  # HiGHS inside scipy prints some diagnostics directly
                master = milp(cost, constraints=constraints, integrality=integrality, bounds=Bounds(lb_all, ub_all),
                              options={"time_limit": remaining, "mip_rel_gap": 1e-12, "presolve": True})
            verdict = MASTER_STATUS.get(master.status, Status.ERROR)
            if verdict is Status.INFEASIBLE and best_v is None:
                return BackendOutcome(Status.INFEASIBLE, nodes=rounds, native="master infeasible",
                                      solve_time=time.perf_counter() - start)
            if verdict is Status.ERROR:
                failure = f"HiGHS's master failed (scipy milp status {master.status}: {master.message})"
                break
            if master.x is None:
                break
            bound = getattr(master, "mip_dual_bound", None)
            value = float(bound) if bound is not None and np.isfinite(bound) else float(master.fun)
            lower = max(lower, value / S)
            branches = decode_branches(problem, master.x[n:n_all]) if E else np.zeros(0, dtype=np.int64)
            key = branches.tobytes()
            sol = qp.solve(branches)
            if sol.feasible and sol.objective < best:
                best, best_v, best_b = sol.objective, sol.v, branches
            if best - lower <= GAP * max(abs(best), 1e-12):
                break
            if key in seen and best - lower <= CONVERGED * max(best, 1e-9):
                # the master proposed an assignment it has seen: its cuts at that assignment's QP optimum make
                # the master's value there the optimum up to HiGHS's own tolerance, so the loop has converged
                converged = True
                break
            seen.add(key)
            if sol.feasible:
                add_cuts(sol.v)
            add_cuts(master.x[:n])
        elapsed = time.perf_counter() - start
        if best_v is None:
            if failure:
                return BackendOutcome(Status.ERROR, nodes=rounds, bound=lower, native="master failed", message=failure,
                                      solve_time=elapsed)
            return BackendOutcome(Status.TIME_LIMIT, nodes=rounds, bound=lower, native="no assignment solved",
                                  solve_time=elapsed)
        gap_ok = best - lower <= GAP * max(abs(best), 1e-12) or best - lower <= TOL.zero_gap or converged
        status = Status.OPTIMAL if gap_ok else Status.TIME_LIMIT
        if failure and not gap_ok:
            return BackendOutcome(Status.TIME_LIMIT, v=best_v, objective=best, bound=min(lower, best), nodes=rounds,
                                  branches=best_b, native="master failed", solve_time=elapsed,
                                  message=f"{failure}; the best assignment so far is returned, not certified")
        message = "" if gap_ok and not converged else (
            f"converged: the master repeated its assignment with relative gap {(best - lower) / max(best, 1e-12):.2g} "
            "(HiGHS's tolerance)" if converged else f"stopped after {rounds} masters with gap {best - lower:.3g}")
        return BackendOutcome(status, v=best_v, objective=best, bound=min(lower, best), nodes=rounds,
                              branches=best_b, native=f"{rounds} master(s)", solve_time=elapsed, message=message)
