"""Every backend against the conformance check and against enumeration on random small layouts."""

from functools import partial

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import sdm_core.refine
from sdm_core.datasets import make_chair_layout, make_stack_layout, make_table_layout, perturb
from sdm_core.exceptions import BackendCapabilityError, BackendUnavailableError
from sdm_core.refine import ProblemKind, Status, get_backend, registered_backends
from sdm_core.refine.backends.base import _REGISTRY, PREFERENCE, SolverBackend, backend_table
from sdm_core.refine.backends.testing import check_backend
from sdm_core.refine.conflict import is_feasible
from tests.datasets.constraint_oracle import violations as oracle
from tests.deps import need
from tests.refine.conftest import backend_or_skip, small_layouts

# these tests are about the paper's MIQP (formulation="paper"); the contact formulation is tested in test_contact.py
refine = partial(sdm_core.refine.refine, formulation="paper")
build_problem = partial(sdm_core.refine.build_problem, formulation="paper")

FAST = {"disjunctive", "enumerate", "milp"}


def test_registry():
    assert registered_backends() == ["bonmin", "disjunctive", "enumerate", "gurobi", "milp", "scip"]
    assert PREFERENCE[0] == "disjunctive"
    table = {row["name"]: row for row in backend_table()}
    assert table["disjunctive"]["installed"] and table["milp"]["installed"] and table["enumerate"]["installed"]
    assert {name: row["extra"] for name, row in table.items()} == {
        "bonmin": "bonmin", "disjunctive": "", "enumerate": "", "gurobi": "gurobi", "milp": "", "scip": "scip"}


def test_backend_conformance(backend):
    check_backend(backend)


def test_every_backend_matches_enumeration_on_procedural_layouts(backend):
    truth = get_backend("enumerate")
    for seed in range(3):
        layout = perturb(make_table_layout(seed, base="legs", stretchers="none"), seed)
        expected = refine(layout, backend=truth)
        got = refine(layout, backend=backend)
        assert got.status is Status.OPTIMAL, got.message
        assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-12)
        assert max(oracle(got.layout).values()) <= 1e-6 * layout.size  # independent geometric check


def _examples(name):
    return {"disjunctive": 300, "enumerate": 20}.get(name, 100)


UNCERTIFIED_OK = {"milp", "scip", "bonmin"}  # may stop on the time limit on degenerate random layouts


@pytest.mark.parametrize("name", registered_backends())
def test_agrees_with_enumeration_on_random_small_layouts(name):
    solver = backend_or_skip(name)
    truth = get_backend("enumerate")

    @settings(max_examples=_examples(name), deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
    @given(small_layouts())
    def check(layout):
        expected = refine(layout, backend=truth)
        got = refine(layout, backend=solver, time_limit=8.0)
        if expected.status is Status.INFEASIBLE:
            assert got.status is Status.INFEASIBLE
            return
        assert expected.status is Status.OPTIMAL
        if got.status is Status.TIME_LIMIT and name in UNCERTIFIED_OK:
            # not certified: a feasible point no better than the optimum and a bound no higher (honesty)
            tol = 1e-9 * layout.size ** 2 + 1e-6 * expected.objective
            assert got.objective >= expected.objective - tol
            assert not got.bound > expected.objective + tol  # NaN: no bound claimed
            assert got.max_violation_after <= 1e-6 * layout.size
            return
        if got.status is Status.ERROR and name == "bonmin":
            assert "Bonmin failed" in got.message  # Bonmin's own failure is reported, never raised
            return
        assert got.status is Status.OPTIMAL, (got.status, got.message)
        assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-9 * layout.size**2)
        assert got.max_violation_after <= 1e-6 * layout.size

    check()


def test_clean_layouts_refine_to_themselves(backend):
    for layout in (make_chair_layout(1, base="legs", arms=True, stretchers="none"), make_table_layout(0)):
        result = refine(layout, backend=backend)
        assert result.status is Status.OPTIMAL
        assert result.objective <= 1e-12
        assert np.allclose(result.layout.centers, layout.centers, atol=1e-9)


def test_no_backend_prints(backend, capfd):
    refine(perturb(make_chair_layout(2), 2), backend=backend)
    refine(perturb(make_chair_layout(2), 2).replace(fixed={"seat": ["center"]}), backend=backend)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_infeasible_conflicts_are_minimal():
    seat_fixed = perturb(make_chair_layout(0, base="legs", arms=False, stretchers="none"), 0)
    # a leg fixed far longer than the fixed seat allows
    idx = seat_fixed.index("leg_front_left")
    h = seat_fixed.half_sizes.copy()
    h[idx, 1] *= 1.6
    layout = seat_fixed.with_boxes(seat_fixed.centers, h).replace(
        fixed={"seat": ["center", "half_size"], "leg_front_left": ["half_size"]})
    result = refine(layout)
    assert result.status is Status.INFEASIBLE and result.layout is None
    families = {r.family for r in result.conflict}
    assert "fixed" in families and result.conflict
    problem = build_problem(layout)
    members = {problem.relations.index(r) for r in result.conflict}
    assert not is_feasible(problem, members)
    for r in members:
        assert is_feasible(problem, members - {r}), f"dropping {problem.relations[r].describe()} stays infeasible"
    assert "cannot hold together" in result.message


def test_backend_errors(monkeypatch):
    with pytest.raises(ValueError, match=r"unknown backend 'cplex'; registered: \['bonmin', 'disjunctive'"):
        get_backend("cplex")
    for name, extra in (("gurobi", "gurobi"), ("scip", "scip")):  # absent, whether installed here or not
        with monkeypatch.context() as patch:
            patch.setattr(_REGISTRY[name], "is_available", classmethod(lambda cls: False))
            with pytest.raises(BackendUnavailableError, match=rf"backend '{name}' needs \w+: pip install "
                               rf"'sdm_core\[{extra}\]'"):
                get_backend(name)
    big = build_problem(make_stack_layout(n_parts=20))
    assert big.n_edges > 16
    with pytest.raises(BackendCapabilityError, match=r"backend 'enumerate' refuses 28 containment edges"):
        refine(big.layout, backend="enumerate")

    class QPOnly(SolverBackend):
        name = "qp-only"
        kinds = frozenset({ProblemKind.QP})

        def solve(self, problem, *, time_limit=60.0, options=None):
            raise AssertionError

    with pytest.raises(BackendCapabilityError, match=r"backend 'qp-only' cannot solve MIQP problems"):
        get_backend(QPOnly(), big)


def test_partners_held_side_by_side_along_their_plane_collapse_and_are_reported(backend):
    """Found by hypothesis: symmetry across x = 0 forces equal z, a side support along z needs a side.

    The only way to satisfy both is a zero depth along z; the result says so instead of failing to build
    its boxes (the side of a collapsed pair is undefined)."""
    from sdm_core.structures import Box, Layout, Part, Support, Symmetry

    parts = [Part("p0", "x", Box([0, 1, 0], [0.156, 0.25, 0.344])), Part("p1", "x", Box([0, 0.25, 0.25], [0.25] * 3)),
             Part("p2", "x", Box([0.25, 0, 0.844], [0.25, 0.25, 0.219]))]
    support = [Support("p0", "p1", "side", "z"), Support("p1", "p2"), Support("ground", "p0"),
               Support("ground", "p1"), Support("ground", "p2")]
    layout = Layout(parts, support, [Symmetry(("p0", "p1"), [1, 0, 0, 0])])
    result = refine(layout, backend=backend, time_limit=8.0)
    if result.status is Status.ERROR and backend.name == "bonmin":
        pytest.skip(f"bonmin: {result.message}")
    assert result.status is Status.OPTIMAL, result.message
    assert "collapsed to zero size" in result.message
    assert result.layout.part("p0").half_size[2] == 0.0 == result.layout.part("p1").half_size[2]


def test_a_refinement_with_collapsed_parts_is_written_and_read_back_with_its_report(tmp_path):
    from sdm_core.exceptions import LayoutError
    from sdm_core.io import layout_to_dict, read_layout, write_layout
    from sdm_core.structures import Box, Layout, Part, Support, Symmetry

    parts = [Part("p0", "x", Box([0, 1, 0], [0.156, 0.25, 0.344])), Part("p1", "x", Box([0, 0.25, 0.25], [0.25] * 3)),
             Part("p2", "x", Box([0.25, 0, 0.844], [0.25, 0.25, 0.219]))]
    support = [Support("p0", "p1", "side", "z"), Support("p1", "p2"), Support("ground", "p0"),
               Support("ground", "p1"), Support("ground", "p2")]
    result = refine(Layout(parts, support, [Symmetry(("p0", "p1"), [1, 0, 0, 0])]), backend="disjunctive")
    doc = result.layout.replace(extra={**result.layout.extra, "refinement": result.report()})
    back = read_layout(write_layout(doc, tmp_path / "refined.json"))
    assert np.array_equal(back.half_sizes, result.layout.half_sizes) and back.part("p0").half_size[2] == 0.0
    assert [(e.supporter, e.supported) for e in back.support] == [(e.supporter, e.supported) for e in layout_support(
        result.layout)]
    # without the report a zero size is still an input error
    write_layout(result.layout, tmp_path / "bare.json")
    with pytest.raises(LayoutError, match=r"`parts\[0\].half_size` must be > 0 on every axis"):
        read_layout(tmp_path / "bare.json")
    assert "refinement" in layout_to_dict(doc)


def layout_support(layout):
    return layout.support


def test_milp_reports_optimal_when_its_master_repeats_an_assignment(monkeypatch):
    """A repeated assignment is convergence (the cuts at its QP optimum pin the master's value there). HiGHS's
    tolerance can leave a relative gap of a few 1e-9 above the 1e-9 target (seen on perturb(chair 8), which
    used to be reported as a time limit after 0.5 s); here the gap test is made impossible so that only the repeat
    can end the loop."""
    from sdm_core.refine.backends import milp

    monkeypatch.setattr(milp, "GAP", -1.0)  # a gap test that never passes
    layout = perturb(make_chair_layout(8), 8)
    got = refine(layout, backend="milp", time_limit=30.0)
    assert got.status is Status.OPTIMAL, got.message
    assert got.backend_report["message"].startswith("converged: the master repeated its assignment with relative gap")
    assert got.objective == pytest.approx(refine(layout, backend="disjunctive").objective, rel=1e-9)


@pytest.mark.parametrize("native, expected", [("SUCCESS", "optimal"), ("INFEASIBLE", "infeasible"),
                                              ("LIMIT_EXCEEDED", "time_limit"), ("USER_INTERRUPT", "time_limit"),
                                              ("MINLP_ERROR", "error"), ("CONTINUOUS_UNBOUNDED", "error"),
                                              ("SOMETHING_NEW", "error")])
def test_bonmin_statuses_map_through_its_table(native, expected, monkeypatch):
    """Bonmin's return status becomes ours through one table; a status the table does not know is an error."""
    casadi = need("casadi")
    from sdm_core.refine.backends.bonmin import BonminBackend

    problem = sdm_core.refine.build_problem(perturb(make_chair_layout(0), 0), formulation="paper")
    point = np.concatenate([problem.x0, np.zeros(problem.n_binary)])

    class FakeSolver:
        def __call__(self, **kwargs):
            return {"x": casadi.DM(point), "f": casadi.DM(0.0)}

        def stats(self):
            return {"return_status": native, "success": native == "SUCCESS"}

    monkeypatch.setattr(casadi, "nlpsol", lambda *args, **kwargs: FakeSolver())
    outcome = BonminBackend()._solve_here(problem, 5.0, {})
    assert outcome.status.value == expected and outcome.native == native
    assert (outcome.v is not None) == (expected in ("optimal", "time_limit"))


@pytest.mark.parametrize("status, expected", [(2, "infeasible"), (3, "error"), (4, "error")])
def test_milp_master_statuses_map_through_its_table(status, expected, monkeypatch):
    """The milp backend's master problems: HiGHS's infeasible verdict before any assignment is infeasible;
    unbounded or failed masters are errors with HiGHS's message, never a time limit."""
    import scipy.optimize

    from sdm_core.refine.backends.milp import MASTER_STATUS

    assert MASTER_STATUS[0].value == "optimal" and MASTER_STATUS[1].value == "time_limit"

    class Failed:
        x, fun, mip_dual_bound, message = None, np.nan, None, "fake master"

    Failed.status = status
    monkeypatch.setattr(scipy.optimize, "milp", lambda *args, **kwargs: Failed())
    result = sdm_core.refine.refine(perturb(make_chair_layout(1), 1), backend="milp", formulation="paper")
    assert result.status.value == expected
    if expected == "error":
        assert f"HiGHS's master failed (scipy milp status {status}: fake master)" in result.message
