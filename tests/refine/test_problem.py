import subprocess
import sys
from functools import partial

import numpy as np
import pytest

import sdm_core.refine
from sdm_core.datasets import make_chair_layout, make_table_layout, perturb
from sdm_core.exceptions import InvalidInputError, LayoutError
from sdm_core.refine import ProblemKind
from sdm_core.refine.qp import reduce_equalities
from sdm_core.structures import Box, Layout, Part, Support

# the paper's MIQP (formulation="paper"); the contact formulation is tested in test_contact.py
build_problem = partial(sdm_core.refine.build_problem, formulation="paper")


def test_building_a_problem_imports_no_solver():
    code = ("import sys; from sdm_core.refine import build_problem; from sdm_core.datasets import make_chair_layout;"
            "build_problem(make_chair_layout(1)); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'pyscipopt', 'casadi', 'quadprog', 'highspy', 'gurobipy', 'torch'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_sizes_kind_and_family_rows():
    layout = make_table_layout(0, base="legs", stretchers="none")
    p = build_problem(layout)
    assert p.kind is ProblemKind.MIQP and p.n_continuous == 30 and p.n_edges == 4 and p.n_binary == 8
    assert p.integer.sum() == 8 and p.integer[:30].sum() == 0
    families = [p.relations[r].family for r in p.eq_relation]
    # 2 symmetry pairs x (1 + 2 + 3) rows, 3 equal-length rows, 4 ground rows
    assert families.count("symmetry") == 12 and families.count("equal_length") == 3 and families.count("ground") == 4
    ub_families = [p.relations[r].family for r in p.ub_relation]
    assert ub_families.count("support") == 8 and ub_families.count("stable") == 4
    assert p.A_cont.shape == (32, 30) and p.big_m.shape == (32,)
    assert "MIQP: 5 parts" in p.describe()
    qp_only = build_problem(Layout([Part("a", "a", Box([0, 0, 0], [1, 1, 1]))]))
    assert qp_only.kind is ProblemKind.QP and qp_only.n_binary == 0


def test_clean_layout_is_feasible_at_its_own_boxes():
    for layout in (make_chair_layout(4, base="legs", arms=True, stretchers="box"), make_table_layout(3)):
        p = build_problem(layout)
        v = p.x0
        assert np.abs(p.A_eq @ v - p.b_eq).max() < 1e-12
        assert (p.A_ub @ v - p.b_ub).max() < 1e-12
        assert p.containment_violation(v).min(axis=1).max() < 1e-12
        assert p.objective(v) == 0.0


def test_normalization_maps_boxes_and_objective_back():
    layout = perturb(make_chair_layout(2), 3)
    p = build_problem(layout, alpha=7.0)
    c, h = p.to_boxes(p.x0)
    assert np.allclose(c, layout.centers) and np.allclose(h, layout.half_sizes)
    v = p.x0 + 0.01
    moved_c, moved_h = p.to_boxes(v)
    expected = np.sum((moved_c - layout.centers) ** 2) + 7.0 * np.sum((moved_h - layout.half_sizes) ** 2)
    assert p.objective(v) == pytest.approx(expected, rel=1e-12)
    assert np.allclose(p.from_boxes(moved_c, moved_h), v)


def test_big_m_is_valid_and_tight_over_the_bounds():
    p = build_problem(perturb(make_chair_layout(1, base="legs", arms=True, stretchers="h"), 1))
    rng = np.random.default_rng(0)
    samples = rng.uniform(p.lb, p.ub, (2000, p.n_continuous))
    values = samples @ p.A_cont.toarray().T
    assert (values <= p.big_m + 1e-12).all()
    corners = np.where(p.A_cont.toarray() > 0, p.ub, p.lb)  # the maximizing corner of each row
    assert np.allclose(np.einsum("ij,ij->i", p.A_cont.toarray(), corners), p.big_m)


def test_side_signs_follow_the_input_centers():
    a = Part("a", "a", Box([0, 0, 0], [1, 1, 1]))
    b = Part("b", "b", Box([1.9, 0, 0], [1, 1, 1]))
    for supporter, s in (("a", 1), ("b", -1)):
        other = "b" if supporter == "a" else "a"
        p = build_problem(Layout([a, b], [Support(supporter, other, "side", "x")]))
        assert p.edges[0].t == 0 and p.edges[0].s == s


def test_dependent_equalities_are_dropped_consistently():
    A = np.array([[1.0, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0]])
    keep, ok = reduce_equalities(A, np.array([1.0, 2, 3, 2]))
    assert len(keep) == 2 and ok
    _, bad = reduce_equalities(A, np.array([1.0, 2, 3.5, 2]))
    assert not bad


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"alpha": 0}, InvalidInputError, r"`alpha` must be a float in the range \(0, inf\); got 0.0"),
    ({"eps": 0.5}, InvalidInputError, r"`eps` must be a float in the range \(0.0, 0.5\); got 0.5"),
    ({"bound_pad": -1}, InvalidInputError, r"`bound_pad` must be a float in the range \[0, inf\)"),
    ({"ground_y": float("nan")}, InvalidInputError, r"`ground_y` must be a finite float or None; got nan"),
])
def test_parameter_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        build_problem(make_chair_layout(0), **kwargs)


def test_layout_type_error():
    with pytest.raises(LayoutError, match=r"`layout` must be a Layout; got dict"):
        build_problem({})


@pytest.mark.parametrize("formulation", ["paper", "contact"])
def test_rows_are_canonical_csr_and_symmetry_bases_orthonormal(formulation):
    """The family-at-a-time assembly writes each row once with sorted, distinct columns, and the two
    in-plane rows of a symmetry pair span the plane orthogonal to its normal."""
    from sdm_core.refine.problem import _plane_bases

    for layout in (perturb(make_chair_layout(2), 2), perturb(make_table_layout(5), 5)):
        p = sdm_core.refine.build_problem(layout, formulation=formulation, cache=None)
        for A in (p.A_eq, p.A_ub, p.A_cont):
            for k in range(A.shape[0]):
                cols = A.indices[A.indptr[k]:A.indptr[k + 1]]
                assert len(cols) and np.all(np.diff(cols) > 0)
    normals = np.array([[1.0, 0, 0], [0, 0.6, 0.8], [0.48, 0.6, 0.64]])
    u1, u2 = _plane_bases(normals)
    for n, a, b in zip(normals, u1, u2):
        assert np.allclose(np.array([a, b, n]) @ np.array([a, b, n]).T, np.eye(3), atol=1e-15)
