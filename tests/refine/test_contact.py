"""The contact formulation (docs/refinement.md, "Formulations"): exact answers on constructed layouts, the
same optimum from every backend, and the paper's formulation unchanged beside it."""

import dataclasses

import numpy as np
import pytest

from sdm_core.datasets import make_chair_layout, make_layout, make_stack_layout, make_table_layout, perturb
from sdm_core.exceptions import InvalidInputError
from sdm_core.refine import (
    Status,
    build_problem,
    compute_violations,
    get_backend,
    refine,
    registered_backends,
)
from sdm_core.refine.contact import nesting, stable_bounds
from sdm_core.structures import Box, Layout, Part, Support
from tests.datasets.constraint_oracle import violations as oracle
from tests.refine.conftest import backend_or_skip


def _legs_and_apron(gap=0.0):
    """Two legs on the floor and an apron between them, touching (or `gap` apart from) the left leg's side."""
    parts = [Part("leg_left", "leg", Box([-0.5, 0.4, 0], [0.05, 0.4, 0.05])),
             Part("leg_right", "leg", Box([0.5, 0.4, 0], [0.05, 0.4, 0.05])),
             Part("apron", "stretcher", Box([0.0, 0.7, 0.0], [0.45 - gap / 2, 0.05, 0.02]))]
    support = [Support("ground", "leg_left"), Support("ground", "leg_right"),
               Support("leg_left", "apron", "side", "x"), Support("leg_right", "apron", "side", "x")]
    return Layout(parts, support)


def test_parts_that_touch_without_overlap_are_a_fixed_point():
    layout = _legs_and_apron()
    result = refine(layout)
    assert result.status is Status.OPTIMAL and result.objective == pytest.approx(0.0, abs=1e-14)
    assert np.allclose(result.layout.centers, layout.centers, atol=1e-12)
    # the paper's band asks the legs to reach 10-20 % of the apron's half length into it
    paper = refine(layout, formulation="paper")
    assert paper.status is Status.OPTIMAL and paper.objective > 1e-4
    assert paper.violations_before["support"] == pytest.approx(0.1 * 0.45, rel=1e-9)


def test_an_apron_between_two_legs_nests_in_neither_and_keeps_overlapping():
    layout = _legs_and_apron()
    modes = [m for m in nesting(layout) if m]
    # across x: y (the apron within the legs' height) and z (the apron thinner than the legs)
    assert modes == [((1, "supported_inside"), (2, "supported_inside"))] * 2
    wide = layout.replace(parts=[p if p.name != "apron" else Part("apron", "stretcher", Box([0, 0.82, 0], [0.45, 0.05, 0.02]))
                                 for p in layout.parts])  # the apron pokes above the legs' tops by 0.07
    assert [m for m in nesting(wide) if m][0][0] == (1, "overlap")
    result = refine(wide)
    assert result.status is Status.OPTIMAL and result.objective == pytest.approx(0.0, abs=1e-14)


def test_a_gap_closes_to_touching_with_the_exact_optimum():
    # the apron is 0.02 short of each leg. By symmetry each leg's face moves by d (centre) + h (size) and
    # the apron grows by g: minimise 2 d^2 + 2 alpha h^2 + alpha g^2 on d + h + g = 0.02. Lagrange:
    # d = l/4, h = l/(4 alpha), g = l/(2 alpha) with l = 0.02 / (1/4 + 1/(4 alpha) + 1/(2 alpha))
    layout = _legs_and_apron(gap=0.04)
    result = refine(layout)
    alpha = 10.0
    lam = 0.02 / (0.25 + 0.25 / alpha + 0.5 / alpha)
    d, h, g = lam / 4, lam / (4 * alpha), lam / (2 * alpha)
    assert result.status is Status.OPTIMAL
    assert result.objective == pytest.approx(2 * d**2 + 2 * alpha * h**2 + alpha * g**2, rel=1e-9)
    assert result.layout.part("apron").half_size[0] == pytest.approx(0.43 + g, rel=1e-9)
    assert result.layout.part("leg_left").center[0] == pytest.approx(-0.5 + d, rel=1e-9)


def test_a_shelf_held_by_four_legs_and_a_bracket_under_a_top_are_fixed_points():
    legs = [(f"leg_{k}", x, z) for k, (x, z) in enumerate([(-0.5, -0.3), (0.5, -0.3), (-0.5, 0.3), (0.5, 0.3)])]
    parts = [Part(n, "leg", Box([x, 0.4, z], [0.05, 0.4, 0.05])) for n, x, z in legs]
    parts.append(Part("top", "top", Box([0, 0.82, 0], [0.6, 0.02, 0.4])))
    # the shelf is cut into the legs: it overlaps each leg by 0.03 along x and along z (nested in neither)
    parts.append(Part("shelf", "shelf", Box([0, 0.2, 0], [0.48, 0.02, 0.28])))
    parts.append(Part("bracket", "bracket", Box([-0.3, 0.77, -0.25], [0.05, 0.03, 0.02])))  # glued under the top
    support = [Support("ground", n) for n, _, _ in legs] + [Support(n, "top") for n, _, _ in legs]
    support += [Support(n, "shelf", "side", "x") for n, _, _ in legs] + [Support("bracket", "top")]
    layout = Layout(parts, support)
    shelf_modes = nesting(layout)[len(legs) * 2]
    assert shelf_modes == ((1, "supported_inside"), (2, "overlap"))
    for formulation, moved in (("contact", False), ("paper", True)):
        result = refine(layout, formulation=formulation)
        assert result.status is Status.OPTIMAL
        assert (result.objective > 1e-6) is moved, formulation
    # the bracket (below only, over nothing but the top's footprint): stable holds on both axes
    assert set(stable_bounds(layout, "contact")) == {layout.names.index("top")}


def test_stable_is_kept_only_where_the_input_holds_it():
    seat = Part("seat", "seat", Box([0, 0.5, 0], [0.4, 0.05, 0.4]))
    post = Part("post", "leg", Box([0, 0.225, 0], [0.05, 0.225, 0.05]))
    back = Part("back", "back", Box([0, 0.9, -0.41], [0.4, 0.35, 0.03]))  # its centre behind the seat's edge
    layout = Layout([post, seat, back], [Support("ground", "post"), Support("post", "seat"), Support("seat", "back")])
    contact, paper = stable_bounds(layout, "contact"), stable_bounds(layout, "paper")
    assert paper[2] == ((0, 1, 1), (2, 1, 1)) and contact[2] == ((0, 1, 1),)  # z dropped: back behind the seat
    assert refine(layout).objective == pytest.approx(0.0, abs=1e-14)
    moved = refine(layout, formulation="paper")
    assert moved.layout.part("back").center[2] > -0.4 - 1e-9  # the paper pulls it over the seat


@pytest.mark.parametrize("name", registered_backends())
def test_every_backend_finds_the_same_contact_optimum(name):
    solver = backend_or_skip(name)
    reference = get_backend("enumerate")
    layouts = [perturb(make_table_layout(s, base="legs", stretchers="h"), s, strength=2.0) for s in range(2)]
    layouts += [perturb(make_chair_layout(2, base="legs", arms=True, stretchers="box"), 2, strength=2.0),
                perturb(make_stack_layout(1, n_parts=10), 1, strength=2.0), perturb(make_layout("airplane", 3), 3)]
    for layout in layouts:
        assert build_problem(layout).n_binary == 0
        expected = refine(layout, backend=reference)
        got = refine(layout, backend=solver)
        assert expected.status is Status.OPTIMAL and got.status is Status.OPTIMAL, got.message
        assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-12)
        after = compute_violations(got.layout, reference=layout)
        assert max(after.values()) <= 1e-6 * layout.size


def test_clean_procedural_layouts_are_fixed_points_of_both_formulations():
    for seed in range(6):
        for layout in (make_chair_layout(seed), make_table_layout(seed), make_stack_layout(seed, n_parts=12),
                       make_layout("airplane", seed)):
            for formulation in ("contact", "paper"):
                assert max(oracle(layout, formulation=formulation).values()) <= 1e-12, (layout.category, seed)
            assert refine(layout).objective == pytest.approx(0.0, abs=1e-14)


def test_the_formulation_is_checked():
    with pytest.raises(InvalidInputError, match=r"`formulation` must be one of \['contact', 'paper'\]; got 'exact'"):
        refine(make_chair_layout(0), formulation="exact")
    with pytest.raises(InvalidInputError, match=r"`formulation` must be one of"):
        compute_violations(make_chair_layout(0), formulation=None)


def _stack_with_depth(depth, sink=0.0):
    """A block on the floor and a slab on it, the slab sunk `sink` into the block, its edge of range `depth`."""
    parts = [Part("block", "block", Box([0, 0.5, 0], [0.4, 0.5, 0.4])),
             Part("slab", "slab", Box([0, 1.0 + 0.2 - sink, 0], [0.3, 0.2, 0.3]))]
    return Layout(parts, [Support("ground", "block"), Support("block", "slab", depth=depth)])


@pytest.mark.parametrize("formulation", ["contact", "paper"])
def test_a_depth_range_replaces_the_formulations_own(formulation):
    # the slab reaches 0.3 into the block: 1.5 of its half height; contact admits that, paper does not,
    # and a range of [0.5, 0.5] asks for exactly 0.1
    deep = _stack_with_depth(None, sink=0.3)
    assert compute_violations(deep)["support"] == 0.0
    ranged = _stack_with_depth((0.5, 0.5), sink=0.3)
    expected = 0.3 - 0.5 * 0.2
    for f in ("contact", "paper"):
        assert compute_violations(ranged, formulation=f)["support"] == pytest.approx(expected, abs=1e-12)
        assert oracle(ranged, formulation=f)["support"] == pytest.approx(expected, abs=1e-12)
    result = refine(ranged, formulation=formulation)
    assert result.status is Status.OPTIMAL, result.message
    block, slab = result.layout.part("block"), result.layout.part("slab")
    overlap = (block.center[1] + block.half_size[1]) - (slab.center[1] - slab.half_size[1])
    assert overlap == pytest.approx(0.5 * slab.half_size[1], abs=1e-9)
    assert result.layout.support[1].depth == (0.5, 0.5)  # the refined layout keeps the range
    assert oracle(result.layout, formulation=formulation)["support"] <= 1e-9
    # the range is part of the problem's structure: the same boxes without it are another problem
    assert build_problem(ranged).A_ub.toarray().tolist() != build_problem(deep).A_ub.toarray().tolist()


def test_an_infeasible_refinement_names_the_depth_range_in_its_conflict():
    # both boxes pinned where the slab reaches 1.5 of its half height into the block, and a range of [0.5, 0.5]
    pinned = {"block": ("center", "half_size"), "slab": ("center", "half_size")}
    layout = dataclasses.replace(_stack_with_depth((0.5, 0.5), sink=0.3), fixed=pinned)
    result = refine(layout)
    assert result.status is Status.INFEASIBLE
    assert "support block -> slab (depth 0.5 to 0.5 of slab's half size)" in result.message
    assert [r.detail for r in result.conflict if r.family == "support"] == ["depth 0.5 to 0.5 of slab's half size"]
    # an edge without a range says nothing more
    plain = dataclasses.replace(layout, support=[Support("ground", "block"), Support("block", "slab")],
                                fixed={"slab": ("center",)})
    assert all(r.detail == "" for r in build_problem(plain).relations)


@pytest.mark.parametrize("name", registered_backends())
def test_every_backend_keeps_a_depth_range(name):
    solver = backend_or_skip(name)
    from sdm_core.support import support_depths, with_depths

    chair = make_chair_layout(2, base="legs", arms=True, stretchers="box")
    ranges = support_depths([chair])  # 0.15 on every edge, as the procedural shapes sink their parts
    layout = with_depths(perturb(chair, 2, strength=2.0), ranges)
    assert all(e.depth == (0.15, 0.15) for e in layout.support if e.supporter != "ground")
    expected = refine(layout, backend=get_backend("enumerate"))
    got = refine(layout, backend=solver)
    assert expected.status is Status.OPTIMAL and got.status is Status.OPTIMAL, got.message
    assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-12)
    assert max(compute_violations(got.layout, reference=layout).values()) <= 1e-6 * layout.size
    assert oracle(got.layout, formulation="contact")["support"] <= 1e-6 * layout.size  # the ranges, independently
