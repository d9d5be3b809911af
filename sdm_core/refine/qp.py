"""Exact convex QPs of a refinement problem with a fixed choice of containment branches.

The equalities are reduced once per problem: linearly dependent rows are dropped by a pivoted QR (with a
consistency check), then eliminated through a null-space basis ``v = v_p + N z``. The reduced objective
is strictly convex (diagonal positive weights, N of full column rank), so each QP is solved exactly by
the Goldfarb-Idnani dual active-set method (quadprog) with the Cholesky factor computed once. When
quadprog reports failure (it does on linearly dependent active constraints, calling a feasible QP
inconsistent; analyzed real shapes give many repeated and parallel rows), DAQP's dual active set solves
the same reduced problem or reports it infeasible; an LP (HiGHS) then confirms the infeasibility. A node
that the LP calls feasible but neither DAQP nor HiGHS's QP solves is *unresolved*: the branch and bound
keeps its parent's bound for it instead of pruning it, so a result is never called optimal on a guess.
(Measured on an analyzed real table, 24 parts and 46 containment edges: 71 of 180 node QPs fail in
quadprog; DAQP solves or refutes all but 2 in 0.1 s in all, where HiGHS's QP took 31 s and failed on 24
feasible ones.) Bounds are added only when the unbounded solution leaves them (a relaxation whose
solution is feasible is optimal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from .problem import RefinementProblem
from .tolerances import TOL

__all__ = ["ExactQP", "SparseQP", "QPSolution", "highs_qp", "node_lp_feasible", "reduce_equalities", "DENSE_MAX_VARIABLES"]

_RANK_TOL = TOL.rank
_FEAS_TOL = TOL.feasibility  # normalized units
_UNRESOLVED = object()  # a node QP feasible by an LP that no QP solver solved
_ACTIVE, _IMMUTABLE = 1, 4  # DAQP's constraint sense bits: in the working set; never changes (inactive: off)


@dataclass(frozen=True)
class QPSolution:
    """A node QP's outcome: `feasible`, the normalized continuous values `v` and the objective."""

    feasible: bool
    v: np.ndarray | None
    objective: float  # normalized; inf when infeasible
    resolved: bool = True  # False: feasible by an LP, yet no QP solver returned its optimum (see ExactQP)
    z: np.ndarray | None = None  # the reduced point
    active: np.ndarray | None = None  # rows of the workspace active at the optimum (a warm start for children)


REDUCE_MAX_ENTRIES = 4_000_000
"""Largest dense equality matrix (rows x columns) :func:`reduce_equalities` factorizes (about 0.2 s);
past it every row is kept and the solver's presolve drops the dependent ones (a 1000-part stack's QR
took 28 s)."""


def reduce_equalities(A, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """Indices of a maximal independent subset of the rows of ``A v = b`` and whether all rows agree.

    Pivoted QR of ``A.T`` (dense or sparse `A`); a dropped row is consistent when the kept rows'
    least-squares solution satisfies it to 1e-9. Above REDUCE_MAX_ENTRIES every row is returned as
    kept and consistent (the solver decides).
    """
    if A.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), True
    if A.shape[0] * A.shape[1] > REDUCE_MAX_ENTRIES:
        return np.arange(A.shape[0]), True
    A = A.toarray() if hasattr(A, "toarray") else np.asarray(A)
    _, R, piv = la.qr(A.T, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > _RANK_TOL * max(diag[0], 1.0)))
    keep = np.sort(piv[:rank])
    if rank == A.shape[0]:
        return keep, True
    x, *_ = la.lstsq(A[keep], b[keep])
    residual = np.abs(A @ x - b)
    return keep, bool(residual.max() <= _FEAS_TOL)


class ExactQP:
    """Reduced, factorized data of one problem; :meth:`solve` takes a branch per containment edge.

    Node QPs are solved in a DAQP workspace that persists between nodes (:meth:`_solve_warm`): it is set
    up once per structure with every row a node may enforce (the inequalities, both branches of every
    edge, the variable bounds), so its factorization of ``C G^-1 C^T``'s building block ``C R^-1`` is
    computed once; a node switches its undecided edges' rows off (DAQP's immutable-inactive sense) and
    starts from the active set of its parent (:attr:`QPSolution.active`).
    """

    prune_tolerance = TOL.prune  # relative margin of the branch and bound's pruning (active sets: exact)

    def __init__(self, problem: RefinementProblem):
        self.problem = problem
        # the factorization depends only on the structure and alpha: shared by problems of one structure
        shared = problem.structure.setdefault("qp", {}) if problem.structure is not None else {}
        fact = shared.get(problem.alpha)
        if fact is None:
            fact = shared[problem.alpha] = _factorize(problem)
        self._fact = fact
        self.kept_rows, self.N, self.dim = fact["kept"], fact["N"], fact["dim"]
        self.ub_C, self.cont_C, self.bound_C = fact["ub_C"], fact["cont_C"], fact["bound_C"]
        self.G = fact.get("G")
        b = problem.b_eq
        if fact["r"]:
            from scipy.linalg import lapack

            y, _ = lapack.dtrtrs(fact["R1T"], b[fact["piv"]], lower=1)
            self.vp = fact["Q1"] @ y
            self.consistent = bool(np.max(np.abs(problem.A_eq @ self.vp - b)) <= _FEAS_TOL)
        else:
            self.vp = np.zeros(problem.n_continuous)
            self.consistent = True
        if self.dim:
            self.a = -2.0 * self.N.T @ (problem.weights * (self.vp - problem.x0))
        m_ub, m_cont, n = problem.A_ub.shape[0], problem.A_cont.shape[0], problem.n_continuous
        d = self.d_all = np.empty(m_ub + m_cont + 2 * n)
        if m_ub:
            np.subtract(problem.b_ub, problem.A_ub @ self.vp, out=d[:m_ub])
        if m_cont:
            np.negative(problem.A_cont @ self.vp, out=d[m_ub:m_ub + m_cont])
        np.subtract(problem.ub, self.vp, out=d[m_ub + m_cont:m_ub + m_cont + n])
        np.subtract(self.vp, problem.lb, out=d[m_ub + m_cont + n:])
        self.ub_d, self.cont_d, self.bound_d = d[:m_ub], d[m_ub:m_ub + m_cont], d[m_ub + m_cont:]
        self._token = object()  # which problem a pooled workspace holds the data of
        self.n_solves = self.fallbacks = self.unresolved = self.lp_checks = 0

    @property
    def Rinv(self) -> np.ndarray:
        """``U^-1`` of the reduced Hessian's Cholesky factor ``G = U^T U`` (quadprog's input; computed when a
        node first needs quadprog, shared by the structure)."""
        rinv = self._fact.get("Rinv")
        if rinv is None:
            rinv = self._fact["Rinv"] = _inverse_cholesky(self.G)
        return rinv

    def rows_for(self, branches) -> tuple[np.ndarray, np.ndarray]:
        """(C, d) of ``C z <= d``: the inequalities, the chosen branch of every decided edge, the bounds.

        `branches` is a sequence with one entry per edge: 0, 1, or -1 (undecided: dropped).
        """
        rows = self.problem.decided_rows(branches)
        return (np.vstack([self.ub_C, self.cont_C[rows], self.bound_C]),
                np.concatenate([self.ub_d, self.cont_d[rows], self.bound_d]))

    def solve(self, branches, *, start: QPSolution | None = None) -> QPSolution:
        """The exact optimum with the given branches (normalized units).

        `start` (the parent node's solution) warm-starts DAQP from its active set.
        """
        if not self.consistent:
            return QPSolution(False, None, np.inf)
        self.n_solves += 1
        branches = np.asarray(branches, dtype=np.int64)
        active = None
        fact = self._fact
        if not self.problem.n_edges and not fact.get("seen"):
            # a QP without containment edges is solved once per layout: for a structure met the first time a
            # plain DAQP call with the bounds added lazily costs less than setting a workspace up over every
            # row; the next layout of the structure sets the workspace up and shares it (measured side by
            # side, benchmarks/refine_ab.py: cold contact refinements 10-20% faster, cached ones as fast)
            fact["seen"] = True
            z = self._solve_lazy(branches)
        else:
            got, flag = self._solve_warm(branches, None if start is None else start.active)
            if got is not None:
                z, active = got
            else:
                C, d = self.rows_for(branches)
                z = self._solve(C, d, branches=branches, daqp_flag=flag)
        if z is _UNRESOLVED:
            return QPSolution(False, None, np.inf, resolved=False)
        if z is None:
            return QPSolution(False, None, np.inf)
        v = self.vp + self.N @ z
        return QPSolution(True, v, self.problem.normalized_objective(v), z=z, active=active)

    def _solve_lazy(self, branches: np.ndarray):
        """z (or None / _UNRESOLVED) with only the bound rows the solution needs: a relaxation whose solution
        keeps the other bounds is the optimum with all of them; one that leaves a bound is solved again with
        it (an infeasible relaxation is infeasible with every bound)."""
        rows = self.problem.decided_rows(branches)
        C0, d0 = np.vstack([self.ub_C, self.cont_C[rows]]), np.concatenate([self.ub_d, self.cont_d[rows]])
        carried = np.zeros(0, dtype=np.int64)
        lb, ub = self.problem.lb, self.problem.ub
        while True:
            C = np.vstack([C0, self.bound_C[carried]]) if len(carried) else C0
            d = np.concatenate([d0, self.bound_d[carried]]) if len(carried) else d0
            z = self._solve(C, d, branches=branches)
            if z is None or z is _UNRESOLVED:
                return z
            v = self.vp + self.N @ z
            outside = np.flatnonzero(np.concatenate([v - ub, lb - v]) > _FEAS_TOL)
            outside = outside[~np.isin(outside, carried)]  # carried ones hold within the solve's tolerance
            if not len(outside):
                return z
            carried = np.union1d(carried, outside)

    def _solve_warm(self, branches: np.ndarray, active) -> tuple[tuple[np.ndarray, np.ndarray] | None, int | None]:
        """((z, active rows), 1) from the pooled DAQP workspace of this structure, or (None, DAQP's exit flag)
        when it gives no optimum that holds every enforced row within the feasibility tolerance (the caller
        falls back; flag -1: DAQP's infeasibility verdict from a cold start, which an LP then checks)."""
        if self.dim == 0:
            return None, None
        import daqp

        fact = self._fact
        rows = fact["m_ub"] + self.problem.decided_rows(branches)
        enforced = fact["root_enforced"].copy()
        enforced[rows] = True
        sense = fact["root_sense"].copy()
        sense[rows] = 0
        pool = fact["workspaces"]
        try:
            entry = pool.pop()
        except IndexError:
            entry = None
        if entry is None:
            model = daqp.Model()
            flag, _ = model.setup(self.G, -self.a, fact["C_all"], self.d_all, np.full(len(self.d_all), -1e30), sense)
            if flag < 0:
                return None, None
            model.settings = {"primal_tol": _FEAS_TOL}
            entry = [model, self._token]
        elif entry[1] is not self._token:
            entry[0].update(f=-self.a, bupper=self.d_all)
            entry[1] = self._token
        model, flag = entry[0], None
        try:
            for warm in ((active,) if active is None else (active, None)):
                start = sense.copy()
                if warm is not None:
                    start[warm[enforced[warm]]] |= _ACTIVE
                model.update(sense=start)
                z, _, flag, info = model.solve()
                if flag == 1:
                    z = np.asarray(z, dtype=float)
                    if np.max((fact["C_all"] @ z - self.d_all)[enforced], initial=0.0) <= _FEAS_TOL:
                        return (z, np.flatnonzero(np.asarray(info["lam"]) != 0.0)), 1
                    flag = 0  # an optimum outside the tolerance: no verdict
        finally:
            pool.append(entry)
        return None, flag

    def _solve(self, C: np.ndarray, d: np.ndarray, *, branches=None, daqp_flag=None) -> np.ndarray | None:
        """The reduced QP ``min 1/2 z'Gz - a'z`` s.t. ``C z <= d``: z, None (infeasible) or _UNRESOLVED.

        DAQP first (unless `daqp_flag` says how the workspace's DAQP already ended); where it fails,
        quadprog (a second dual active-set method); an infeasibility either reports is confirmed by an LP
        (over the original sparse rows of `branches` when given) before the node is called infeasible; a
        node the LP calls feasible that no QP solver solves (HiGHS's QP last, capped at 1 s) is unresolved.
        """
        if self.dim == 0:
            return np.zeros(0) if np.all(d >= -_FEAS_TOL) else None
        if C.shape[0] == 0:
            return np.linalg.solve(self.G, self.a)  # the unconstrained minimizer
        flag = daqp_flag
        if flag is None:
            z, flag = self._solve_daqp(C, d)
            if z is not None:
                return z
        self.fallbacks += 1
        if flag != -1:  # DAQP stopped without a verdict (cycling, iteration limit): quadprog tries
            z = self._solve_quadprog(C, d)
            if z is not None:
                return z
        # DAQP (or quadprog) says infeasible: an LP decides; a feasible node no QP solver solves stays unresolved
        self.lp_checks += 1
        feasible = self._lp_feasible(C, d) if branches is None else self._lp_feasible_sparse(branches)
        if not feasible:
            return None
        # feasible only within the LP's slack (a degenerate node: parts at zero size, faces exactly flush):
        # DAQP with the rows relaxed by that slack, the point accepted within twice it
        z, _ = self._solve_daqp(C, d + _FEAS_TOL, tolerance=2 * _FEAS_TOL, d_check=d)
        if z is None:
            z = self._solve_quadprog(C, d) if flag == -1 else None
        if z is None:
            z = self._solve_highs(C, d, time_limit=1.0)
        if z is not None:
            return z
        self.unresolved += 1
        return _UNRESOLVED

    def _solve_quadprog(self, C: np.ndarray, d: np.ndarray) -> np.ndarray | None:
        import quadprog

        try:
            z = quadprog.solve_qp(self.Rinv, self.a, -C.T, -d, 0, factorized=True)[0]
        except ValueError:  # "constraints are inconsistent": infeasible, or a degenerate active set
            return None
        return z if np.max(C @ z - d) <= _FEAS_TOL else None

    def _solve_daqp(self, C: np.ndarray, d: np.ndarray, *, tolerance: float = _FEAS_TOL,
                    d_check=None) -> tuple[np.ndarray | None, int]:
        """(z, DAQP's exit flag): z when DAQP reports an optimum that holds ``C z <= d_check`` (default `d`)
        within `tolerance`."""
        import daqp

        z, _, flag, _ = daqp.solve(self.G, -self.a, np.ascontiguousarray(C), np.ascontiguousarray(d),
                                   np.full(len(d), -1e30), primal_tol=_FEAS_TOL)
        d_check = d if d_check is None else d_check
        if flag == 1 and np.max(C @ z - d_check, initial=0.0) <= tolerance:
            return np.asarray(z, dtype=float), flag
        return None, flag

    def _lp_feasible_sparse(self, branches) -> bool:
        """:func:`node_lp_feasible` of this problem."""
        return node_lp_feasible(self.problem, branches)

    def _lp_feasible(self, C: np.ndarray, d: np.ndarray) -> bool:
        """Whether ``C z <= d`` holds within 1e-9 for some z: the smallest largest violation, by HiGHS."""
        from scipy.optimize import linprog

        A = np.hstack([C, -np.ones((len(d), 1))])
        cost = np.zeros(C.shape[1] + 1)
        cost[-1] = 1.0
        res = linprog(cost, A_ub=A, b_ub=d, bounds=[(None, None)] * (C.shape[1] + 1), method="highs")
        return bool(res.status == 0 and res.fun <= _FEAS_TOL)

    def _solve_highs(self, C: np.ndarray, d: np.ndarray, *, time_limit: float = 30.0) -> np.ndarray | None:
        """The same reduced QP by HiGHS (the last resort when quadprog and DAQP fail)."""
        import scipy.sparse as sp

        dim = self.dim
        free = np.full(dim, np.inf)
        z = highs_qp(sp.csc_array(np.tril(self.G)), -self.a, sp.csc_array(C), np.full(len(d), -np.inf), d,
                     -free, free, time_limit=time_limit)
        return z if z is not None and np.max(C @ z - d, initial=0.0) <= TOL.highs_accept else None


def node_lp_feasible(problem: RefinementProblem, branches) -> bool:
    """Whether a node's rows hold within 1e-9 for some point inside the bounds, by a HiGHS LP over the
    original sparse rows (equalities, inequalities, the chosen branches; bounds as column bounds).
    Anything but HiGHS's proof of infeasibility counts as feasible: a node is never pruned on a guess."""
    import highspy
    import scipy.sparse as sp

    from ._silence import silenced

    rows = problem.decided_rows(branches)
    blocks = [problem.A_eq, problem.A_ub] + ([problem.A_cont[rows]] if len(rows) else [])
    A = sp.vstack(blocks, format="csc")
    m_eq, m_ub = problem.A_eq.shape[0], problem.A_ub.shape[0]
    inf = highspy.kHighsInf
    upper = np.concatenate([problem.b_eq, problem.b_ub, np.zeros(A.shape[0] - m_eq - m_ub)]) + _FEAS_TOL
    lower = np.concatenate([problem.b_eq - _FEAS_TOL, np.full(A.shape[0] - m_eq, -inf)])
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = A.shape[1], A.shape[0]
    lp.col_cost_ = np.zeros(A.shape[1])
    lp.col_lower_, lp.col_upper_ = problem.lb - _FEAS_TOL, problem.ub + _FEAS_TOL
    lp.row_lower_, lp.row_upper_ = lower, upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    with silenced():
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("time_limit", 5.0)
        h.passModel(lp)
        h.run()
    return h.getModelStatus() != highspy.HighsModelStatus.kInfeasible


DENSE_MAX_VARIABLES = 240
"""Up to this many continuous variables (40 parts) node QPs are eliminated and solved densely
(:class:`ExactQP`); above it the dense QR and active sets grow as n^3 (24 s for the QR alone at 400 parts),
and :class:`SparseQP` solves them in the original sparse variables."""


class SparseQP:
    """Node QPs of large problems in the original sparse variables, by PIQP's proximal interior point.

    The same interface as :class:`ExactQP` (``solve(branches)``): equalities stay equalities, bounds stay
    column bounds, a sparse factorization per solve (O(n) per iteration for these banded structures:
    0.14 s for the root of a 1000-part stack). The optimum is met to PIQP's tolerance (1e-10 absolute
    and relative, in normalized units) rather than to an active set; a node PIQP certifies primal
    infeasible is infeasible; any other stop (iteration limit, numerical trouble) leaves it unresolved.
    """

    TOLERANCE = TOL.sparse_qp
    prune_tolerance = 100 * TOL.sparse_qp
    """Relative: PIQP's objective is not a certified bound (measured up to 1.3e-10 relative above the exact
    node optimum on 45-part stacks), so the branch and bound prunes with this margin: `optimal` on large
    layouts means within 1e-8 relative of the optimum."""

    def __init__(self, problem: RefinementProblem):
        import scipy.sparse as sp

        self.problem = problem
        self.dim = problem.n_continuous
        self.P = sp.diags_array(2.0 * problem.weights, format="csc")
        self.c = -2.0 * problem.weights * problem.x0
        self.A_eq = sp.csc_array(problem.A_eq)
        self.consistent = True  # an inconsistent system is found by the root solve (primal infeasible)
        self.n_solves = self.fallbacks = self.unresolved = self.lp_checks = 0

    def solve(self, branches, *, start=None) -> QPSolution:
        """The optimum with the given branches (normalized units); `start` is ignored (interior point).

        As for :class:`ExactQP`: a node PIQP certifies primal infeasible is infeasible; one it stops on
        without a verdict (iteration limit, numerical trouble: degenerate real structures) is decided by
        the LP of :func:`node_lp_feasible`, and a feasible one is solved again with its rows relaxed by the
        LP's slack (the point accepted within twice it), then by HiGHS's QP (1 s); only a node none of them
        decides is unresolved.
        """
        problem = self.problem
        self.n_solves += 1
        status, v = self._piqp(branches, 0.0)
        if status == "solved":
            return QPSolution(True, v, problem.normalized_objective(v))
        if status == "infeasible":
            return QPSolution(False, None, np.inf)
        self.fallbacks += 1
        self.lp_checks += 1
        if not node_lp_feasible(problem, branches):
            return QPSolution(False, None, np.inf)
        status, v = self._piqp(branches, _FEAS_TOL)
        if status != "solved":
            v = self._highs(branches)
        if v is not None and self._violation(branches, v) <= 2 * _FEAS_TOL:
            return QPSolution(True, v, problem.normalized_objective(v))
        self.unresolved += 1
        return QPSolution(False, None, np.inf, resolved=False)

    def _rows(self, branches):
        import scipy.sparse as sp

        problem = self.problem
        rows = problem.decided_rows(branches)
        G = sp.vstack([problem.A_ub] + ([problem.A_cont[rows]] if len(rows) else []), format="csc")
        h = np.concatenate([problem.b_ub, np.zeros(G.shape[0] - problem.A_ub.shape[0])])
        return G, h

    def _piqp(self, branches, slack: float):
        """PIQP on the node's rows, inequalities and bounds relaxed by `slack`: ("solved", v), ("infeasible",
        None) or ("stopped", None)."""
        import piqp

        problem = self.problem
        G, h = self._rows(branches)
        solver = piqp.SparseSolver()
        solver.settings.verbose = False
        solver.settings.eps_abs = solver.settings.eps_rel = self.TOLERANCE
        solver.setup(self.P, self.c, self.A_eq, problem.b_eq, G, np.full(len(h), -np.inf), h + slack,
                     problem.lb - slack, problem.ub + slack)
        status = solver.solve()
        if status == piqp.PIQP_SOLVED:
            return "solved", np.clip(np.array(solver.result.x), problem.lb, problem.ub)
        if status == piqp.PIQP_PRIMAL_INFEASIBLE and not slack:
            return "infeasible", None
        return "stopped", None

    def _highs(self, branches) -> np.ndarray | None:
        import scipy.sparse as sp

        problem = self.problem
        G, h = self._rows(branches)
        A = sp.vstack([self.A_eq, G], format="csc")
        lower = np.concatenate([problem.b_eq, np.full(len(h), -np.inf)])
        upper = np.concatenate([problem.b_eq, h])
        v = highs_qp(sp.diags_array(2.0 * problem.weights, format="csc"), self.c, A, lower, upper, problem.lb,
                     problem.ub, time_limit=1.0)
        return None if v is None else np.clip(v, problem.lb, problem.ub)

    def _violation(self, branches, v: np.ndarray) -> float:
        """Largest violation of the node's rows at `v` (equalities both ways)."""
        G, h = self._rows(branches)
        eq = np.abs(self.A_eq @ v - self.problem.b_eq)
        return float(max(np.max(G @ v - h, initial=0.0), np.max(eq, initial=0.0)))


def _factorize(problem: RefinementProblem) -> dict:
    """The data-independent part of the reduced QP: null space, reduced Hessian, projected rows.

    One pivoted QR of ``A_eq^T`` gives the rank, the independent rows, a particular-solution operator and
    the null space: ``A[piv[:r]] = R[:r, :r]^T Q[:, :r]^T`` and ``Q[:, r:]`` spans the null space. LAPACK
    is called directly (scipy.linalg's wrappers cost more than these small factorizations).
    """
    from scipy.linalg import lapack

    n = problem.n_continuous
    m = problem.A_eq.shape[0]
    if m:
        qr, jpvt, tau, _, info = lapack.dgeqp3(np.asfortranarray(problem.A_eq.toarray().T))
        if info:
            raise np.linalg.LinAlgError(f"LAPACK dgeqp3 failed (info {info})")
        k = min(n, m)
        full = np.zeros((n, n), order="F")
        full[:, :k] = qr[:, :k]
        Q, _, info = lapack.dorgqr(full, tau, lwork=max(3 * n, 1), overwrite_a=True)
        if info:
            raise np.linalg.LinAlgError(f"LAPACK dorgqr failed (info {info})")
        piv = jpvt - 1
        diag = np.abs(np.diagonal(qr)[:k])
        r = int(np.sum(diag > _RANK_TOL * max(diag[0] if k else 1.0, 1.0)))
        R1T = np.asfortranarray(np.triu(qr[:r, :r]).T)
        fact = {"r": r, "kept": np.sort(piv[:r]), "piv": piv[:r], "Q1": Q[:, :r], "R1T": R1T,
                "N": np.ascontiguousarray(Q[:, r:])}
    else:
        fact = {"r": 0, "kept": np.zeros(0, dtype=np.int64), "piv": None, "Q1": None, "R1T": None, "N": np.eye(n)}
    N = fact["N"]
    fact["dim"] = dim = N.shape[1]
    if dim:
        fact["G"] = 2.0 * (N.T * problem.weights) @ N
    m_ub, m_cont = problem.A_ub.shape[0], problem.A_cont.shape[0]
    # every row a node may enforce, in one array: the inequalities, both branches of every edge, the bounds
    C_all = np.empty((m_ub + m_cont + 2 * n, dim))
    if m_ub:
        C_all[:m_ub] = problem.A_ub @ N
    if m_cont:
        C_all[m_ub:m_ub + m_cont] = problem.A_cont @ N
    C_all[m_ub + m_cont:m_ub + m_cont + n] = N
    np.negative(N, out=C_all[m_ub + m_cont + n:])
    fact["C_all"] = C_all
    fact["ub_C"], fact["cont_C"], fact["bound_C"] = C_all[:m_ub], C_all[m_ub:m_ub + m_cont], C_all[m_ub + m_cont:]
    fact["workspaces"] = []  # DAQP workspaces set up on C_all (see ExactQP._solve_warm); one per concurrent user
    fact["m_ub"] = m_ub
    fact["root_enforced"] = enforced = np.ones(C_all.shape[0], dtype=bool)  # every edge undecided
    enforced[m_ub:m_ub + m_cont] = False
    fact["root_sense"] = np.where(enforced, 0, _IMMUTABLE).astype(np.int32)
    return fact


def _inverse_cholesky(G: np.ndarray) -> np.ndarray:
    """``U^-1`` for ``G = U^T U`` (quadprog's factorized input)."""
    from scipy.linalg import lapack

    U, info = lapack.dpotrf(G, lower=0, clean=1)
    if info:
        raise np.linalg.LinAlgError(f"the reduced Hessian is not positive definite (LAPACK dpotrf info {info})")
    Uinv, info = lapack.dtrtri(U, lower=0)
    if info:
        raise np.linalg.LinAlgError(f"LAPACK dtrtri failed (info {info})")
    return Uinv


def highs_qp(lower_hessian, cost, A, row_lower, row_upper, col_lower, col_upper, *,
             tolerance: float = 1e-10, time_limit: float = 30.0) -> np.ndarray | None:
    """Minimize ``1/2 x^T H x + cost^T x`` s.t. ``row_lower <= A x <= row_upper``, column bounds, by HiGHS.

    `lower_hessian` is the lower triangle of H as a sparse matrix, `A` sparse. Returns x, or None unless
    HiGHS reports an optimum within `time_limit` seconds. Output is silenced.
    """
    import highspy
    import scipy.sparse as sp

    from ._silence import silenced

    A = sp.csc_array(A)
    H = sp.csc_array(lower_hessian)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = A.shape[1], A.shape[0]
    lp.col_cost_ = np.asarray(cost, dtype=float)
    lp.col_lower_, lp.col_upper_ = np.asarray(col_lower, dtype=float), np.asarray(col_upper, dtype=float)
    lp.row_lower_, lp.row_upper_ = np.asarray(row_lower, dtype=float), np.asarray(row_upper, dtype=float)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    hessian = highspy.HighsHessian()
    hessian.dim_ = H.shape[0]
    hessian.format_ = highspy.HessianFormat.kTriangular
    hessian.start_, hessian.index_, hessian.value_ = H.indptr, H.indices, H.data
    model = highspy.HighsModel()
    model.lp_, model.hessian_ = lp, hessian
    with silenced():
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("primal_feasibility_tolerance", tolerance)
        h.setOptionValue("dual_feasibility_tolerance", tolerance)
        # HiGHS 1.16's QP solver can cycle on degenerate relaxations (found on a 14-part stack): bounded
        h.setOptionValue("time_limit", float(time_limit))
        h.passModel(model)
        h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.array(h.getSolution().col_value)
