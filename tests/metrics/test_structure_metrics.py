"""Structure metrics: violations, physical stability (analytic cases), relation precision/recall."""

import numpy as np
import pytest
import trimesh

from sdm_core.datasets import make_chair_layout, make_shape, perturb
from sdm_core.exceptions import InvalidInputError
from sdm_core.metrics import constraint_violations, physical_stability, relation_scores
from sdm_core.structures import Box, Layout, Part, Support, Symmetry


def _table(top_x: float = 0.0):
    parts = [Part("top", "top", Box([top_x, 1.05, 0], [0.5, 0.05, 0.5]))]
    for name, x, z in [("l0", -0.4, -0.4), ("l1", 0.4, -0.4), ("l2", -0.4, 0.4), ("l3", 0.4, 0.4)]:
        parts.append(Part(name, "leg", Box([x, 0.5, z], [0.05, 0.5, 0.05])))
    return Layout(parts, [Support("ground", f"l{k}") for k in range(4)] + [Support(f"l{k}", "top") for k in range(4)])


def test_violations_are_zero_on_clean_layouts_and_positive_on_perturbed_ones():
    clean = make_chair_layout(2, base="legs", arms=True, stretchers="h")
    assert max(constraint_violations(clean).values()) < 1e-9
    noisy = constraint_violations(perturb(clean, seed=3))
    assert set(noisy) == {"symmetry", "equal_length", "support", "ground", "containment", "stable", "fixed"}
    assert max(noisy.values()) > 1e-3


def test_stability_of_boxes_analytic():
    # four legs at +-0.4 (outer edges at +-0.45): the support polygon is the square of the leg footprints
    upright = physical_stability(_table())
    assert upright["stable"] and upright["margin"] == pytest.approx(0.45)
    assert upright["center_of_mass"][0] == pytest.approx(0.0)
    # the top moved far to one side: the mass centre (top volume 0.1, legs 0.01 each) leaves the square
    tipped = physical_stability(_table(top_x=3.0))
    com_x = (0.1 * 3.0 + 4 * 0.01 * 0.0) / 0.14
    assert tipped["center_of_mass"][0] == pytest.approx(com_x)
    assert not tipped["stable"] and tipped["margin"] == pytest.approx(-(com_x - 0.45))


def test_stability_from_meshes_uses_their_volumes():
    shape = make_shape("chair", 3).shape  # a swivel chair on a base
    layout = make_shape("chair", 3).layout
    parts = [(p.name, p.label, p.mesh) for p in shape.parts]
    result = physical_stability(layout, parts)
    assert result["stable"] and result["support_points"] >= 3
    # an L-shaped solid standing on its short foot: it tips over
    foot = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    foot.apply_translation([0.0, 0.1, 0.0])
    arm = trimesh.creation.box(extents=[2.0, 0.2, 0.2])
    arm.apply_translation([1.1, 0.3, 0.0])
    lay = Layout([Part("foot", "x", Box([0, 0.1, 0], [0.1, 0.1, 0.1])), Part("arm", "x", Box([1.1, 0.3, 0], [1.0, 0.1, 0.1]))],
                 [Support("ground", "foot"), Support("foot", "arm")])
    result = physical_stability(lay, [("foot", "x", foot), ("arm", "x", arm)])
    assert not result["stable"] and result["center_of_mass"][0] == pytest.approx((0.008 * 0 + 0.08 * 1.1) / 0.088)
    with pytest.raises(InvalidInputError, match="one mesh per part"):
        physical_stability(lay, [("foot", "x", foot)])


def test_relation_scores_hand_case():
    truth = _table().replace(symmetry=[Symmetry(("l0", "l1"), [1, 0, 0, 0]), Symmetry(("l2", "l3"), [1, 0, 0, 0])])
    found = truth.replace(support=list(truth.support[:6]) + [Support("l0", "l1", "side", "x")],
                          symmetry=[Symmetry(("l1", "l0"), [1, 0, 0, 0])])
    scores = relation_scores(found, truth)
    assert scores["support"]["precision"] == pytest.approx(6 / 7) and scores["support"]["recall"] == pytest.approx(6 / 8)
    assert scores["symmetry"] == {"precision": 1.0, "recall": 0.5, "f1": pytest.approx(2 / 3), "true_positives": 1,
                                  "found": 1, "truth": 2}
    assert relation_scores(truth, truth)["support"]["f1"] == 1.0
    assert np.isfinite(scores["support"]["f1"])
