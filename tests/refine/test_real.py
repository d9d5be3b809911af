"""The frozen real cases: the 12 development shapes of ../shared/realdev analyzed by `sdm analyze --category`
(tests/refine/data/real, written 2026-12-17), refined by the default backend. Every one must certify
optimal and agree with the outer-approximation backend (an independent method)."""

from functools import partial
from pathlib import Path

import pytest

import sdm_core.refine
from sdm_core import read_layout
from sdm_core.refine.result import Status

# these tests are about the paper's MIQP (formulation="paper"); the contact formulation is tested in test_contact.py
refine = partial(sdm_core.refine.refine, formulation="paper")

REAL = sorted((Path(__file__).parent / "data" / "real").glob("*.json"))
# Table13 (24 parts, 46 containment edges): milp takes ~13 s; its optimum, certified by milp and scip
TABLE13_OPTIMUM = 26.85708465326943


def test_the_frozen_real_cases_are_all_there():
    assert len(REAL) == 12


@pytest.mark.parametrize("path", REAL, ids=[p.stem for p in REAL])
def test_a_real_structure_certifies_optimal_with_the_default_backend(path):
    layout = read_layout(path)
    got = refine(layout)
    assert got.backend == "disjunctive" and got.status is Status.OPTIMAL, got.message
    assert got.max_violation_after <= 1e-6 * layout.size
    if path.stem == "Table13":
        assert got.objective == pytest.approx(TABLE13_OPTIMUM, rel=1e-9)
        return
    other = refine(layout, backend="milp", time_limit=60.0)
    assert other.status is Status.OPTIMAL
    assert got.objective == pytest.approx(other.objective, rel=1e-8, abs=1e-12 * layout.size**2)


@pytest.mark.parametrize("name", ["Table13", "ChairArms4"])
def test_the_sparse_node_solver_certifies_the_degenerate_real_structures(name, monkeypatch):
    """PIQP (the node solver of layouts above 40 parts) forced onto the real structures with most containment
    edges: it stops without a verdict on hundreds of their degenerate infeasible nodes, which the LP then
    refutes; both certify optimal with the dense solver's optimum (within PIQP's accuracy)."""
    import sdm_core.refine.formulation as formulation

    layout = read_layout(Path(__file__).parent / "data" / "real" / f"{name}.json")
    dense = refine(layout)
    monkeypatch.setattr(formulation, "DENSE_MAX_VARIABLES", 0)
    sparse = refine(layout)
    assert dense.status is sparse.status is Status.OPTIMAL, sparse.message
    assert sparse.objective == pytest.approx(dense.objective, rel=1e-7)
