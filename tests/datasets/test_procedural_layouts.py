import numpy as np
import pytest

from sdm_core.categories import get_category
from sdm_core.datasets import (
    CHAIR_VARIANTS,
    TABLE_VARIANTS,
    make_bookcase_layout,
    make_chair_layout,
    make_layout,
    make_layouts,
    make_stack_layout,
    make_table_layout,
    perturb,
)
from sdm_core.exceptions import InvalidInputError
from sdm_core.io import layout_to_dict
from sdm_core.structures import check_layout_labels
from tests.datasets.constraint_oracle import violations

CHAIRS = [dict(zip(("base", "arms", "stretchers"), v)) for v in CHAIR_VARIANTS]
TABLES = [dict(zip(("base", "shelf", "stretchers"), v)) for v in TABLE_VARIANTS]


def test_there_is_real_structural_variety():
    assert len(CHAIR_VARIANTS) >= 6 and len(TABLE_VARIANTS) >= 6
    chair_counts = {make_chair_layout(0, **v).n_parts for v in CHAIRS}
    table_counts = {make_table_layout(0, **v).n_parts for v in TABLES}
    assert len(chair_counts) >= 5 and len(table_counts) >= 4
    # seeds alone pick varied structures too
    picked = {tuple(make_chair_layout(s).extra["procedural"][k] for k in ("base", "arms", "stretchers"))
              for s in range(40)}
    assert len(picked) >= 6


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("options", CHAIRS + TABLES, ids=lambda o: "-".join(map(str, o.values())))
def test_clean_layouts_satisfy_every_refinement_constraint_exactly(options, seed):
    maker = make_chair_layout if "arms" in options else make_table_layout
    layout = maker(seed, **options)
    check_layout_labels(layout, get_category(layout.category))
    worst = violations(layout)
    assert max(worst.values()) < 1e-12, worst


@pytest.mark.parametrize("eps", [0.05, 0.2])
def test_clean_layouts_follow_their_eps(eps):
    layout = make_chair_layout(1, base="legs", arms=True, stretchers="h", eps=eps)
    assert max(violations(layout, eps=eps).values()) < 1e-12
    assert violations(layout, eps=0.1)["support"] > 1e-4  # built for another band


def test_structure_of_a_chair_is_what_it_says():
    chair = make_chair_layout(2, base="legs", arms=True, stretchers="box")
    labels = [p.label for p in chair.parts]
    assert labels.count("stretcher") == 4 and "arm_left" in labels and "base" not in labels
    pairs = {frozenset(s.parts) for s in chair.symmetry}
    assert frozenset(("arm_left", "arm_right")) in pairs and frozenset(("stretcher_0", "stretcher_1")) in pairs
    assert all(s.plane.tolist() == [1, 0, 0, 0] for s in chair.symmetry)
    grounded = sorted(e.supported for e in chair.support if e.supporter == "ground")
    assert grounded == sorted(("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right"))
    assert min(p.center[1] - p.half_size[1] for p in chair.parts) == 0.0
    # left parts are on -x, the front on +z
    assert chair.part("arm_left").center[0] < 0 < chair.part("arm_right").center[0]
    assert chair.part("leg_front_left").center[2] > 0 > chair.part("back").center[2]


def test_swivel_chair_and_pedestal_table():
    swivel = make_chair_layout(0, base="swivel", arms=False)
    assert [(e.supporter, e.supported) for e in swivel.support] == [("ground", "base"), ("base", "seat"),
                                                                    ("seat", "back")]
    pedestal = make_table_layout(0, base="pedestal")
    assert sorted(p.label for p in pedestal.parts) == ["foot", "leg_center", "top"]
    shelf = make_table_layout(0, base="legs", shelf=True, stretchers="h")
    assert {e.supporter for e in shelf.support if e.supported == "shelf"} == {"stretcher_0", "stretcher_1"}


def test_deterministic_under_a_seed():
    a, b = make_layouts("chair", 5, seed=3, perturbed=True), make_layouts("chair", 5, seed=3, perturbed=True)
    assert [layout_to_dict(x) for x in a] == [layout_to_dict(x) for x in b]
    assert layout_to_dict(make_chair_layout(3)) != layout_to_dict(make_chair_layout(4))
    assert layout_to_dict(make_layout("table", 2)) == layout_to_dict(make_table_layout(2))


@pytest.mark.parametrize("seed", range(8))
def test_perturb_looks_like_decoder_output(seed):
    clean = make_chair_layout(seed, base="legs", arms=True, stretchers="h")
    noisy = perturb(clean, seed)
    assert noisy.names == clean.names and noisy.support == clean.support
    assert len(noisy.symmetry) == len(clean.symmetry)
    worst = violations(noisy)
    # gaps/overlaps, asymmetry and unequal legs all appear
    assert worst["support"] > 1e-3 and worst["symmetry"] > 1e-3 and worst["equal_length"] > 1e-4
    assert (noisy.half_sizes > 0).all()
    assert np.abs(noisy.centers - clean.centers).max() < 0.1 * clean.size  # small, not a new shape
    assert noisy.extra["perturbed"] == {"seed": seed, "strength": 1.0}
    assert perturb(clean, seed, strength=0.0).centers.tolist() == clean.centers.tolist()


def test_perturb_keeps_side_supports_on_their_side():
    for seed in range(30):
        clean = make_table_layout(seed, base="legs", stretchers="box")
        noisy = perturb(clean, seed, strength=5.0)
        for edge in clean.support:
            assert clean.support_direction(edge) == noisy.support_direction(edge)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: make_chair_layout(0, base="swivel", stretchers="h"), r"`stretchers` must be 'none' for a swivel chair"),
    (lambda: make_chair_layout(0, base="stool"), r"`base` must be one of 'legs', 'swivel'; got 'stool'"),
    (lambda: make_chair_layout(0, stretchers="x"), r"`stretchers` must be one of 'none', 'h', 'box'"),
    (lambda: make_chair_layout(0, eps=0.7), r"`eps` must be a float in the range \(0.0, 0.5\)"),
    (lambda: make_table_layout(0, base="pedestal", shelf=True), r"`shelf` needs base='legs' and stretchers='h'"),
    (lambda: make_table_layout(0, base="pedestal", stretchers="box"), r"`stretchers` must be 'none' for a pedestal table"),
    (lambda: make_table_layout(0, base="trestle"), r"`base` must be one of 'legs', 'pedestal', 'column'"),
    (lambda: make_layout("boat"), r"`category` must be one of 'airplane', 'car', .* for procedural layouts; got 'boat'"),
    (lambda: make_layouts("chair", -1), r"`n` must be an integer >= 0; got -1"),
    (lambda: perturb("chair"), r"`layout` must be a Layout; got str"),
    (lambda: perturb(make_chair_layout(0), strength=-1), r"`strength` must be a float in the range \[0, inf\)"),
])
def test_errors(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call()


@pytest.mark.parametrize("n", [2, 3, 5, 6, 7, 10, 14, 20, 30])
def test_stacks_are_clean_and_sized(n):
    layout = make_stack_layout(n, n_parts=n)
    assert layout.n_parts == n and max(violations(layout).values()) < 1e-12
    assert {p.label for p in layout.parts} <= {"post", "slab"}


def test_stack_errors():
    with pytest.raises(InvalidInputError, match=r"`n_parts` must be an integer >= 2; got 1"):
        make_stack_layout(0, n_parts=1)


@pytest.mark.parametrize("seed", range(12))
def test_bookcases_are_clean_under_both_formulations_and_refine_to_themselves(seed):
    from sdm_core.refine import refine

    layout = make_bookcase_layout(seed)
    shelves = sum(p.label == "shelf" for p in layout.parts)
    assert 2 <= shelves <= 6 and layout.n_parts == 3 + shelves + layout.extra["procedural"]["back"]
    for formulation in ("paper", "contact"):
        assert max(violations(layout, formulation=formulation).values()) < 1e-12
        result = refine(layout, formulation=formulation)
        assert result.status.value == "optimal" and result.objective < 1e-20
    held = [e for e in layout.support if e.kind.value == "side"]
    assert len(held) == 2 * (shelves + layout.extra["procedural"]["back"]) and {e.axis for e in held} == {"x"}
    assert [s.parts for s in layout.symmetry] == [("side_left", "side_right")]


@pytest.mark.parametrize("kwargs, match", [
    (dict(shelves=1), r"`shelves` must be an integer in \[2, 6\]; got 1"),
    (dict(shelves=7), r"`shelves` must be an integer in \[2, 6\]; got 7"),
    (dict(shelves=True), r"`shelves` must be an integer in \[2, 6\]; got True"),
    (dict(eps=0.6), r"`eps`")])
def test_bookcase_errors(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        make_bookcase_layout(0, **kwargs)


def test_stack_layouts_take_the_seed_first_like_every_layout_maker():
    layout = make_stack_layout(3, n_parts=6)
    assert layout.n_parts == 6 and layout.extra["procedural"] == {"n_parts": 6, "seed": 3}
    with pytest.raises(TypeError, match="n_parts"):
        make_stack_layout(30)  # the old (n_parts, seed) order fails loudly instead of meaning seed 30
