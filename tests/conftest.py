"""Shared fixtures: small hand-made layouts with exact, known relations."""

from __future__ import annotations

import pytest

from sdm_core.structures import Box, Layout, Part, Support, Symmetry


def table_parts(leg_height=0.7, top_half=0.02):
    """A four-legged table: legs at (+-0.4, +-0.3), top resting on them (contact band centred)."""
    parts = [Part("top", "top", Box([0, leg_height + top_half * (1 - 0.15), 0], [0.5, top_half, 0.35]))]
    for name, x, z in (("leg_front_left", -0.4, 0.3), ("leg_front_right", 0.4, 0.3),
                       ("leg_back_left", -0.4, -0.3), ("leg_back_right", 0.4, -0.3)):
        parts.append(Part(name, name, Box([x, leg_height / 2, z], [0.03, leg_height / 2, 0.03])))
    return parts


@pytest.fixture
def table_layout() -> Layout:
    parts = table_parts()
    legs = [p.name for p in parts[1:]]
    support = [Support("ground", leg) for leg in legs] + [Support(leg, "top") for leg in legs]
    symmetry = [Symmetry(("leg_front_left", "leg_front_right"), [1, 0, 0, 0]),
                Symmetry(("leg_back_left", "leg_back_right"), [1, 0, 0, 0])]
    return Layout(parts, support, symmetry, category="table")


@pytest.fixture
def table_doc(table_layout) -> dict:
    from sdm_core.io import layout_to_dict

    return layout_to_dict(table_layout)
