"""Procedural shape collections: exact boxes, clean truth, own connectivity, determinism, variety."""

import numpy as np
import pytest

from sdm_core.categories import builtin_categories, get_category
from sdm_core.datasets import (
    CATEGORIES,
    CHAIR_VARIANTS,
    OBJECT_VARIANTS,
    TABLE_VARIANTS,
    make_layout,
    make_shape,
    make_shapes,
)
from sdm_core.exceptions import InvalidInputError
from sdm_core.structures.checks import check_layout_labels
from tests.datasets.constraint_oracle import violations

STRUCTURES = ([("chair", dict(zip(("base", "arms", "stretchers"), v))) for v in CHAIR_VARIANTS]
              + [("table", dict(zip(("base", "shelf", "stretchers"), v))) for v in TABLE_VARIANTS]
              + [(c, {"variant": v}) for c, vs in OBJECT_VARIANTS.items() for v in vs])


def test_every_builtin_category_has_a_collection():
    assert set(CATEGORIES) == set(builtin_categories())
    assert len(CHAIR_VARIANTS) >= 6 and len(TABLE_VARIANTS) >= 6
    # airplanes, cars and monitors have three or more structures; mugs (2 labels) and guitars (3 labels in a
    # chain) have two, the styles add the rest of their variety
    assert all(len(OBJECT_VARIANTS[c]) >= 3 for c in ("airplane", "car", "monitor"))


@pytest.mark.parametrize("category,options", STRUCTURES, ids=[f"{c}-{'-'.join(map(str, o.values()))}"
                                                              for c, o in STRUCTURES])
def test_meshes_fill_their_boxes_and_the_truth_is_clean(category, options):
    for seed in (0, 1):
        s = make_shape(category, seed, **options)
        check_layout_labels(s.layout, get_category(category))
        assert max(violations(s.layout).values()) < 1e-12
        for part in s.shape.parts:
            box = s.layout.part(part.name).box
            assert np.allclose(part.mesh.bounds, [box.lower, box.upper], atol=1e-12)
            assert part.mesh.is_watertight and part.mesh.volume > 0
            assert len(part.mesh.faces) not in (4800, 19200, 76800)  # never the template's connectivity
        assert s.layout.extra["procedural"]["styles"] == s.variant["styles"]


def test_symmetric_partners_are_mirror_images():
    s = make_shape("airplane", 3, variant="jet")
    for sym in s.layout.symmetry:
        a, b = (s.shape.part(n).mesh for n in sym.parts)
        mirrored = np.sort(np.round(a.vertices * [-1, 1, 1], 9), axis=0)
        assert np.allclose(mirrored, np.sort(np.round(b.vertices, 9), axis=0), atol=1e-9)


def test_deterministic_under_a_seed_and_varied_across_seeds():
    a, b = make_shapes("chair", 3, seed=5), make_shapes("chair", 3, seed=5)
    for x, y in zip(a, b):
        assert x.variant == y.variant
        for p, q in zip(x.shape.parts, y.shape.parts):
            assert np.array_equal(p.mesh.vertices, q.mesh.vertices) and np.array_equal(p.mesh.faces, q.mesh.faces)
    shapes = make_shapes("chair", 40, seed=0)
    structures = {(s.variant["base"], s.variant["arms"], s.variant["stretchers"]) for s in shapes}
    assert len(structures) >= 6
    assert len({s.variant["styles"]["leg"] for s in shapes if "leg" in s.variant["styles"]}) == 4


def test_refining_a_clean_shape_layout_changes_nothing():
    import sdm_core

    for category in ("airplane", "car", "monitor", "guitar", "mug"):
        result = sdm_core.refine(make_shape(category, 4).layout)
        assert result.status.value == "optimal" and result.objective < 1e-9


def test_errors():
    with pytest.raises(InvalidInputError, match="`category` must be one of"):
        make_shape("boat")
    with pytest.raises(InvalidInputError, match="`variant` must be one of 'jet', 'airliner'"):
        make_shape("airplane", 0, variant="zeppelin")
    with pytest.raises(InvalidInputError, match="`n` must be an integer >= 0; got -1"):
        make_shapes("mug", -1)
    assert make_layout("stack", 0, n_parts=6).n_parts == 6
