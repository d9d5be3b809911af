import pytest
from hypothesis import given, settings

from sdm_core.datasets import make_chair_layout, make_table_layout, perturb
from sdm_core.refine import compute_violations
from tests.datasets.constraint_oracle import violations as oracle
from tests.refine.conftest import small_layouts


@pytest.mark.parametrize("formulation", ["paper", "contact"])
@pytest.mark.parametrize("seed", range(10))
def test_agrees_with_the_test_oracle_on_perturbed_layouts(seed, formulation):
    for layout in (perturb(make_chair_layout(seed), seed), perturb(make_table_layout(seed), seed, strength=2.0)):
        ours = compute_violations(layout, formulation=formulation)
        theirs = oracle(layout, formulation=formulation)
        for family, value in theirs.items():
            assert ours[family] == pytest.approx(value, abs=1e-12), family
        assert ours["fixed"] == 0.0


@settings(max_examples=100, deadline=None, derandomize=True)
@given(small_layouts())
def test_agrees_with_the_oracle_on_random_layouts(layout):
    for formulation in ("paper", "contact"):
        ours = compute_violations(layout, eps=0.15, formulation=formulation)
        theirs = oracle(layout, eps=0.15, formulation=formulation)
        for family, value in theirs.items():
            assert ours[family] == pytest.approx(value, abs=1e-12), (formulation, family)


def test_fixed_is_measured_against_the_reference():
    layout = make_chair_layout(0).replace(fixed={"seat": ["center"]})
    moved = layout.with_boxes(layout.centers + [[0.0, 0.01, 0.0]] * layout.n_parts, layout.half_sizes)
    assert compute_violations(moved, reference=layout)["fixed"] == pytest.approx(0.01)
    assert compute_violations(moved)["fixed"] == 0.0


@pytest.mark.parametrize("formulation", ["paper", "contact"])
def test_several_sets_of_boxes_in_one_pass_match_one_at_a_time(formulation):
    """violations_of_boxes (the refinement checks its input and its result this way) gives, for each set of
    boxes, what compute_violations gives for that set against the same reference."""
    from sdm_core.refine.violations import violations_of_boxes

    reference = make_chair_layout(3).replace(fixed={"seat": ["center", "half_size"]})
    sets = [perturb(reference, seed, strength=2.0) for seed in range(3)]
    together = violations_of_boxes(reference, [(s.centers, s.half_sizes) for s in sets], formulation=formulation)
    for layout, got in zip(sets, together):
        assert got == compute_violations(layout, reference=reference, formulation=formulation)
    assert max(together[0].values()) > 0 and together[0]["fixed"] > 0
