"""The exact QP layer against an independent solver (HiGHS's QP through highspy) on fixed branches."""

import dataclasses
from functools import partial

import numpy as np
import pytest

import sdm_core.refine
from sdm_core.datasets import make_chair_layout, make_stack_layout, make_table_layout, perturb
from sdm_core.refine.formulation import node_qp as exact_qp
from tests.deps import need

# these tests are about the paper's MIQP (formulation="paper"); the contact formulation is tested in test_contact.py
build_problem = partial(sdm_core.refine.build_problem, formulation="paper")


def highs_qp(problem, branches):
    highspy = need("highspy")
    import scipy.sparse as sp

    rows = [problem.A_ub]
    rhs = [problem.b_ub]
    for e, b in enumerate(branches):
        if b >= 0:
            sl = problem.branch_rows(e, b)
            rows.append(problem.A_cont[sl])
            rhs.append(np.zeros(4))
    A = sp.vstack([problem.A_eq, *rows], format="csc")
    lo = np.concatenate([problem.b_eq, -np.inf * np.ones(sum(r.shape[0] for r in rows))])
    hi = np.concatenate([problem.b_eq, *rhs])
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("primal_feasibility_tolerance", 1e-10)
    h.setOptionValue("dual_feasibility_tolerance", 1e-10)
    lp = highspy.HighsLp()
    n = problem.n_continuous
    lp.num_col_, lp.num_row_ = n, A.shape[0]
    lp.col_cost_ = -2.0 * problem.weights * problem.x0
    lp.col_lower_, lp.col_upper_ = problem.lb, problem.ub
    lp.row_lower_, lp.row_upper_ = lo, hi
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    hessian = highspy.HighsHessian()
    hessian.dim_ = n
    hessian.format_ = highspy.HessianFormat.kTriangular
    hessian.start_ = np.arange(n + 1)
    hessian.index_ = np.arange(n)
    hessian.value_ = 2.0 * problem.weights
    model = highspy.HighsModel()
    model.lp_, model.hessian_ = lp, hessian
    h.passModel(model)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    x = np.array(h.getSolution().col_value)
    return problem.normalized_objective(x)


@pytest.mark.parametrize("seed", range(6))
def test_matches_highs_qp_on_every_branch_choice(seed):
    layout = perturb(make_table_layout(seed, base="legs", stretchers="none"), seed)
    problem = build_problem(layout)
    qp = exact_qp(problem)
    rng = np.random.default_rng(seed)
    for _ in range(6):
        branches = rng.integers(-1, 2, problem.n_edges)
        ours = qp.solve(branches)
        theirs = highs_qp(problem, branches)
        if theirs is None:
            assert not ours.feasible
        else:
            assert ours.feasible and ours.objective == pytest.approx(theirs, rel=1e-7, abs=1e-12)


def test_bounds_are_enforced_when_active():
    layout = perturb(make_chair_layout(1), 1)
    problem = build_problem(layout, bound_pad=0.0)
    # force the bound to matter: tight box on one variable
    lb = problem.lb.copy()
    ub = problem.ub.copy()
    free = exact_qp(problem).solve(np.zeros(problem.n_edges, dtype=int))
    ub[3] = free.v[3] * 0.9  # seat half size x capped below its optimum without the cap: the cap binds
    tight = dataclasses.replace(problem, ub=ub, lb=lb)
    sol = exact_qp(tight).solve(np.zeros(tight.n_edges, dtype=int))
    theirs = highs_qp(tight, np.zeros(tight.n_edges, dtype=int))
    assert theirs is not None and sol.feasible  # the cap leaves the chair feasible: both solvers find it
    assert sol.v[3] == pytest.approx(ub[3], abs=1e-9) and sol.objective == pytest.approx(theirs, rel=1e-7)


def test_highs_fallback_agrees_with_quadprog():
    layout = perturb(make_chair_layout(2, base="legs", arms=True, stretchers="h"), 2)
    qp = exact_qp(build_problem(layout))
    C, d = qp.rows_for(np.zeros(qp.problem.n_edges, dtype=int))
    z_quadprog = qp._solve(C, d)
    z_highs = qp._solve_highs(C, d)
    assert z_highs is not None and np.allclose(z_highs, z_quadprog, atol=1e-6)
    impossible = np.vstack([C, -C[:1]]), np.concatenate([d, -d[:1] - 1.0])  # a row and its violated opposite
    assert qp._solve_highs(*impossible) is None


def test_relaxation_baseline_survives_a_relaxation_highs_fails_at_the_tight_tolerance():
    """Chair instance 1 of the benchmark: HiGHS 1.16's QP solver reports a solve error at 1e-10; the
    baseline retries at 1e-7 and its relaxed objective is a lower bound of the exact optimum."""
    import math

    from sdm_core.bench.refine import make_instances, relaxation_baseline
    from sdm_core.refine import refine

    layout = make_instances("chair", 6, range(2), False)[1]
    objective, violations = relaxation_baseline(layout)
    assert violations is not None and math.isfinite(objective)
    assert objective <= refine(layout).objective + 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_the_quadprog_fallback_agrees_with_daqp_on_every_branch_choice(seed, monkeypatch):
    """Where DAQP stops without a verdict (cycling, iteration limit) quadprog solves the node QP; here DAQP is
    made to fail everywhere and every node quadprog (or HiGHS) resolves must get DAQP's own answer; the rest
    stay unresolved, never wrongly pruned."""
    import daqp

    layout = perturb(make_chair_layout(seed, base="legs", arms=True, stretchers="h"), seed)
    problem = build_problem(layout)
    rng = np.random.default_rng(seed)
    choices = [rng.integers(-1, 2, problem.n_edges) for _ in range(12)]
    truth = [exact_qp(problem).solve(b) for b in choices]
    assert all(t.feasible for t in truth)

    def cycling(H, f, A, bupper, blower, *args, **kwargs):
        return np.zeros(H.shape[0]), 0.0, -2, {}  # DAQP's exit flag -2: cycling detected

    monkeypatch.setattr(daqp, "solve", cycling)
    qp = type(exact_qp(problem))(problem)
    monkeypatch.setattr(qp, "_solve_warm", lambda branches, active: (None, None))  # the workspace fails too
    resolved = 0
    for branches, expected in zip(choices, truth):
        got = qp.solve(branches)
        if not got.resolved:  # degenerate nodes (a size at exactly 0) defeat quadprog: honest, never pruned
            continue
        resolved += 1
        assert got.feasible == expected.feasible
        if expected.feasible:
            assert got.objective == pytest.approx(expected.objective, rel=1e-8, abs=1e-14)
    assert qp.fallbacks >= len(choices) and resolved >= len(choices) // 2


def test_an_infeasible_node_is_confirmed_by_an_lp_before_it_is_pruned():
    """DAQP's infeasibility verdict is checked by an LP: the dense one for given rows, the sparse one over
    the original rows for branches; a node the LP calls feasible is never pruned."""
    layout = perturb(make_chair_layout(0, base="legs", arms=True, stretchers="h"), 0)
    qp = type(exact_qp(build_problem(layout)))(build_problem(layout))
    rows = np.zeros((2, qp.dim))
    rows[0, 0], rows[1, 0] = 1.0, -1.0  # z_0 <= -1 and z_0 >= 1
    assert qp._solve(rows, np.array([-1.0, -1.0])) is None and qp.unresolved == 0 and qp.lp_checks == 1
    assert qp._lp_feasible_sparse(np.zeros(qp.problem.n_edges, dtype=int))  # the chair's own branches hold
    assert not qp._lp_feasible(rows, np.array([-1.0, -1.0]))


def test_the_sparse_node_solver_agrees_with_the_exact_one():
    """PIQP in the original sparse variables (layouts above DENSE_MAX_VARIABLES) against the dense exact QP on
    random branch choices of a 30-part stack and an analyzed real table: same verdicts, objectives within
    PIQP's 1e-10 (normalized) tolerance."""
    from sdm_core.refine.qp import ExactQP, SparseQP

    for layout in (perturb(make_stack_layout(1, n_parts=30), 1), perturb(make_table_layout(3), 3)):
        problem = build_problem(layout)
        dense, sparse = ExactQP(problem), SparseQP(problem)
        rng = np.random.default_rng(0)
        for _ in range(12):
            branches = rng.integers(-1, 2, problem.n_edges)
            a, b = dense.solve(branches), sparse.solve(branches)
            assert a.feasible == b.feasible and b.resolved
            if a.feasible:
                assert b.objective == pytest.approx(a.objective, rel=1e-6, abs=2e-10)
                assert b.objective >= a.objective - 2e-10  # never below the exact optimum by more than the tolerance


def test_large_layouts_use_the_sparse_node_solver():
    from sdm_core.refine.qp import DENSE_MAX_VARIABLES, ExactQP, SparseQP

    small, large = build_problem(make_stack_layout(0, n_parts=30)), build_problem(make_stack_layout(0, n_parts=120))
    assert small.n_continuous <= DENSE_MAX_VARIABLES < large.n_continuous
    assert isinstance(exact_qp(small), ExactQP) and isinstance(exact_qp(large), SparseQP)


def test_a_node_no_solver_resolves_is_never_pruned_as_infeasible(monkeypatch):
    """A node QP that an LP calls feasible but no QP solver solves keeps its parent's bound: the branch and
    bound then reports an uncertified result instead of a wrong optimum or a wrong 'infeasible'."""
    from sdm_core.refine.qp import ExactQP

    refine = partial(sdm_core.refine.refine, formulation="paper")
    layout = perturb(make_table_layout(0, base="legs", stretchers="none"), 0)
    honest = refine(layout, backend="disjunctive")
    assert honest.status.value == "optimal"
    real, real_warm = ExactQP._solve, ExactQP._solve_warm

    def flaky_warm(self, branches, active):
        return (None, 0) if (branches >= 0).any() else real_warm(self, branches, active)

    def flaky(self, C, d, **kwargs):
        if len(d) > self.ub_C.shape[0] + self.bound_C.shape[0]:  # every node with a decided edge: nothing solves it
            self.unresolved += 1
            from sdm_core.refine.qp import _UNRESOLVED

            return _UNRESOLVED
        return real(self, C, d, **kwargs)

    monkeypatch.setattr(ExactQP, "_solve", flaky)
    monkeypatch.setattr(ExactQP, "_solve_warm", flaky_warm)
    got = refine(layout, backend="disjunctive")
    assert got.status.value in ("time_limit", "error") and got.status.value != "optimal"
    assert "not certified:" in got.backend_report["message"]
    assert "node QP(s) are feasible (by an LP) but quadprog, DAQP and HiGHS returned no optimum" in \
        got.backend_report["message"]


def test_problems_of_one_structure_share_a_workspace_and_each_gets_its_own_optimum():
    """The DAQP workspace is kept per structure and handed from problem to problem (their data swapped in);
    alternating between two layouts of one structure gives each the optimum a private solver gives it."""
    from sdm_core.refine.problem import StructureCache
    from sdm_core.refine.qp import ExactQP

    cache = StructureCache()
    first = perturb(make_table_layout(1, base="legs", stretchers="none"), 0)
    grown = first.half_sizes.copy()
    grown[first.names.index("top")] *= [1.05, 0.9, 1.1]  # other data, the same structure
    layouts = (first, first.with_boxes(first.centers, grown))
    a, b = (build_problem(layout, cache=cache) for layout in layouts)
    assert a.structure is b.structure
    qa, qb = ExactQP(a), ExactQP(b)
    alone_a, alone_b = (ExactQP(build_problem(layout, cache=None)) for layout in layouts)
    rng = np.random.default_rng(3)
    for _ in range(6):
        branches = rng.integers(-1, 2, a.n_edges)
        for shared, alone in ((qa, alone_a), (qb, alone_b)):
            got, want = shared.solve(branches), alone.solve(branches)
            assert got.feasible == want.feasible
            if want.feasible:
                assert got.objective == pytest.approx(want.objective, rel=1e-9, abs=1e-14)
    root = np.full(a.n_edges, -1)
    assert abs(qa.solve(root).objective - qb.solve(root).objective) > 1e-4  # a stale workspace would show
    assert len(a.structure["qp"][a.alpha]["workspaces"]) == 1  # one workspace served both
    assert qa.fallbacks == qb.fallbacks == 0


def test_a_warm_start_from_another_node_gives_the_cold_answer():
    """Children start from their parent's active set; any active set (here: another branch choice's) must
    lead to the same optimum as a cold start."""
    problem = build_problem(perturb(make_chair_layout(4, base="legs", arms=True, stretchers="h"), 4))
    qp = exact_qp(problem)
    rng = np.random.default_rng(0)
    previous = qp.solve(np.full(problem.n_edges, -1))
    for _ in range(10):
        branches = rng.integers(-1, 2, problem.n_edges)
        warm, cold = qp.solve(branches, start=previous), qp.solve(branches)
        assert warm.feasible == cold.feasible
        if cold.feasible:
            assert warm.objective == pytest.approx(cold.objective, rel=1e-9, abs=1e-14)
            previous = warm
